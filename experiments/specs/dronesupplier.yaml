format: mrbt-spec/1
task_space: dronesupplier
provenance:
  source: hand-written
  model: null
  date: 2026-12-13
  transcript: null
  verification_report: null
  notes: >-
    Verified with `python -m verify.run spec=experiments/specs/dronesupplier.yaml` (Z3,
    DroneSupplier 24x24 training layout, H=25, N=10). The episode ends when the mission door
    opens, so "key carried or mission door open" persists to the end.
subtasks:
  - name: open the box
    completion: "missing(box_pos[task.box_color])"
    proximity: "adjacent(agent_pos, box_pos[task.box_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, toggle]
  - name: pick up the key
    completion: "carrying_color == task.key_color or door_state[task.door_color] == OPEN"
    proximity: "adjacent(agent_pos, key_pos[task.key_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, pickup]
  - name: open the door
    completion: "door_state[task.door_color] == OPEN"
    proximity: "adjacent(agent_pos, door_pos[task.door_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, toggle]
