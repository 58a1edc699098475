format: mrbt-spec/1
task_space: pickandplace
provenance:
  source: hand-written
  model: null
  date: 2026-12-20
  transcript: null
  verification_report: null
  notes: >-
    Hand-written after the paper's generated subtasks (pick block / move to target), with the proximity
    tests and masks of the original's verified functions (llm_functions/pickandplace/z3_subtask_functions_gpt5.py,
    action_masks/pickandplace_action_masks_llm.json in npotteig/bt_as_reward), changed only where
    verification with the symbolic Fetch model (verify/fetch_model.py) finds a fault
    (envs/fetch/README.md, "Fidelity"). phi_1: the grip within 0.05 m of the block horizontally
    (the original's test), or the block within 0.1 m of the target horizontally (a pushed or
    dropped block can reach the target away from the grip). psi_1: block_held (closed gripper,
    block between the fingers) or the task goal: open fingers push the block along the table, so
    they can push it onto a target without ever holding it, and "block_held" alone fails completion
    correctness (Z3 finds that push). psi_2 is the task goal (block within 0.05 m of the target on
    each axis). phi_2: the block within 0.1 m of the target horizontally. The original tests the
    grip within 0.08 m of the target; Z3 finds both a block pushed onto the target with the grip
    0.097 m away and a held block that covers 0.034 m in one step, so psi_2 would become true
    without phi_2 (the original's model moves the grip 0.015 m per action; ours is measured).
    Masks as the original's: go-to of subtask 1 the six moves, near the block every action;
    subtask 2 never offers "open", so a carried block is not released on purpose. All five
    specifications pass (python -m verify.run config=pickandplace).
subtasks:
  - name: pick block
    completion: "block_held or (abs(block_pos[0] - target_pos[GREEN][0]) <= 0.05 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.05 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.05)"
    proximity: "(abs(grip_pos[0] - block_pos[0]) <= 0.05 and abs(grip_pos[1] - block_pos[1]) <= 0.05) or (abs(block_pos[0] - target_pos[GREEN][0]) <= 0.1 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.1)"
    navigate_mask: [+x, -x, +y, -y, +z, -z]
    interact_mask: [+x, -x, +y, -y, +z, -z, open, close]
  - name: move to target
    completion: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.05 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.05 and abs(block_pos[2] - target_pos[GREEN][2]) <= 0.05"
    proximity: "abs(block_pos[0] - target_pos[GREEN][0]) <= 0.1 and abs(block_pos[1] - target_pos[GREEN][1]) <= 0.1"
    navigate_mask: [+x, -x, +y, -y, +z, -z]
    interact_mask: [+x, -x, +y, -y, +z, -z, close]
