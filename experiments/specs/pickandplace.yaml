format: mrbt-spec/1
task_space: pickandplace
provenance:
  source: hand-written
  model: null
  date: 2026-12-13
  transcript: null
  verification_report: null
  notes: >-
    Hand-written after the paper's generated subtasks (pick block / move to target); revised after verification
    with the symbolic Fetch model (verify/fetch_model.py, docs/verification.md "Fetch"). psi_1 is
    block_held (closed gripper, block between the fingers) or the task goal: open fingers push the
    block along the table (seen in the simulator, up to 0.015 m per step), so they can push it onto
    a target on the table without ever holding it, and "block_held" alone fails completion
    correctness (Z3 finds that push). phi_1 puts the grip within
    0.04 m of the block on each axis (the first version's 0.02 m cannot be proved: in the step a
    grasp starts the block may move up to 0.02 m relative to the grip, measured 0.015 m), or the
    block in the wide box around the target that phi_2 uses (a pushed or dropped block can reach
    the target away from the grip). psi_2 is the task goal (block within 0.05 m of the target on
    each axis); phi_2 is the box 0.1 m wide in x, y and 0.2 m in z around the target: a dropped
    block falls up to 0.13 m per step, so the first version's 0.1 m in z let the block reach the
    target before proximity held (the counterexample the paper reports). The go-to mask of subtask
    1 adds "open" to the six moves so that a gripper closed on nothing can reopen; near the block
    every action is allowed; subtask 2 never offers "open", so a carried block is not released on
    purpose. All five specifications pass (python -m verify.run config=pickandplace).
subtasks:
  - name: pick block
    completion: "block_held or (abs(block_pos[0] - target_pos[GREEN][0]) <= 0.05 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.05 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.05)"
    proximity: "(abs(grip_pos[0] - block_pos[0]) <= 0.04 and abs(grip_pos[1] - block_pos[1]) <= 0.04 and abs(grip_pos[2] - block_pos[2]) <= 0.04) or (abs(block_pos[0] - target_pos[GREEN][0]) <= 0.1 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.1 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.2)"
    navigate_mask: [+x, -x, +y, -y, +z, -z, open]
    interact_mask: [+x, -x, +y, -y, +z, -z, open, close]
  - name: move to target
    completion: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.05 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.05 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.05"
    proximity: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.1 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.1 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.2"
    navigate_mask: [+x, -x, +y, -y, +z, -z]
    interact_mask: [+x, -x, +y, -y, +z, -z, close]
