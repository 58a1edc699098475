format: mrbt-spec/1
task_space: pickandplace
provenance:
  source: hand-written
  model: null
  date: 2026-12-13
  transcript: null
  verification_report: null
  notes: >-
    Hand-written after the paper's generated subtasks (pick block / move to target). psi_1 is the
    block_held predicate (closed gripper, block between the fingers); phi_1 puts the grip within
    0.02 m of the block centre on each axis, where closing grasps it. The go-to mask of subtask 1
    adds "open" to the six moves so that a gripper closed on nothing can reopen; near the block
    every action is allowed. psi_2 is the task goal (block within 0.05 m of the target on each
    axis); phi_2 is the wider 0.1 m box around the target (a threshold equal to psi_2's lets the
    block reach the target before proximity holds, the counterexample the paper reports), and
    subtask 2 never offers "open", so a carried block is not released on purpose. Not yet
    verified.
subtasks:
  - name: pick block
    completion: "block_held"
    proximity: "abs(grip_pos[0] - block_pos[0]) <= 0.02 and abs(grip_pos[1] - block_pos[1]) <= 0.02 and abs(grip_pos[2] - block_pos[2]) <= 0.02"
    navigate_mask: [+x, -x, +y, -y, +z, -z, open]
    interact_mask: [+x, -x, +y, -y, +z, -z, open, close]
  - name: move to target
    completion: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.05 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.05 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.05"
    proximity: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.1 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.1 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.1"
    navigate_mask: [+x, -x, +y, -y, +z, -z]
    interact_mask: [+x, -x, +y, -y, +z, -z, close]
