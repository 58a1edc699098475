format: mrbt-spec/1
task_space: lockedroom
provenance:
  source: hand-written
  model: null
  date: 2026-12-13
  transcript: null
  verification_report: null
  notes: >-
    Drop-safe variant of experiments/specs/lockedroom.yaml for the stochastic dynamics: the reach-goal
    navigate mask also allows pickup, so a key dropped into the only passage (the cell beyond an
    open doorway) can be picked up again; with the paper's go-to mask {left, right, forward} that
    state is a trap (`python -m verify.stochastic_search env=lockedroom`). Under the deterministic dynamics
    the key is never dropped (drop is masked everywhere), so pickup there is a no-op; `python -m verify.run
    spec=experiments/specs/lockedroom_drop_safe.yaml` passes every check (20.0 s here). The original notes follow.
    Verified with `python -m verify.run spec=experiments/specs/lockedroom.yaml` (Z3, LockedRoom
    19x19, H=25, N=10). psi_1 includes the occlusion case (the door cell reads -1 while the agent
    stands in the doorway), without which non-regressive maximal reward fails (paper, Example 1).
subtasks:
  - name: open key-room door
    completion: "door_state[task.room_color] == OPEN or missing(door_state[task.room_color])"
    proximity: "adjacent(agent_pos, door_pos[task.room_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, toggle]
  - name: pick up key
    completion: "carrying_color == task.key_color or door_state[task.door_color] != LOCKED"
    proximity: "adjacent(agent_pos, key_pos[task.key_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, pickup]
  - name: unlock locked door
    completion: "door_state[task.door_color] == OPEN or missing(door_state[task.door_color])"
    proximity: "adjacent(agent_pos, door_pos[task.door_color])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, toggle]
  - name: reach goal
    completion: "missing(goal_pos)"
    proximity: "adjacent(agent_pos, goal_pos)"
    navigate_mask: [left, right, forward, pickup]
    interact_mask: [left, right, forward]
