format: mrbt-spec/1
task_space: doorkey
provenance:
  source: hand-written
  model: null
  date: 2026-12-13
  transcript: null
  verification_report: null
  notes: >-
    Drop-safe variant of experiments/specs/doorkey.yaml for the stochastic dynamics: the reach-goal
    navigate mask also allows pickup, so a key dropped into the only passage (the cell beyond an
    open doorway) can be picked up again; with the paper's go-to mask {left, right, forward} that
    state is a trap (`python -m verify.stochastic_search env=doorkey`). Under the deterministic dynamics
    the key is never dropped (drop is masked everywhere), so pickup there is a no-op; `python -m verify.run
    spec=experiments/specs/doorkey_drop_safe.yaml` passes every check (6.5 s here). The original notes follow.
    Verified with `python -m verify.run spec=experiments/specs/doorkey.yaml` (Z3, DoorKey-16x16,
    H=25, N=10). psi_1 counts an unlocked door as "key acquired" so that it persists after the
    key is used and dropped; "door_state != LOCKED" (rather than "== OPEN") because an unlocked
    door can be closed again without the key, which would otherwise complete the subtask away
    from the key (a counterexample Z3 found).
subtasks:
  - name: acquire key
    completion: "carrying_type == KEY or door_state[YELLOW] != LOCKED"
    proximity: "adjacent(agent_pos, key_pos[YELLOW])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, pickup]
  - name: open door
    completion: "door_state[YELLOW] == OPEN or missing(door_state[YELLOW])"
    proximity: "adjacent(agent_pos, door_pos[YELLOW])"
    navigate_mask: [left, right, forward]
    interact_mask: [left, right, toggle]
  - name: reach goal
    completion: "missing(goal_pos)"
    proximity: "adjacent(agent_pos, goal_pos)"
    navigate_mask: [left, right, forward, pickup]
    interact_mask: [left, right, forward]
