# python -m llm.generate config=lockedroom [llm.mode=live|record|replay] [key=value ...]
# Every key and its default: llm/config.py (SCHEMA). Server, model and key come from
# MRBT_LLM_BASE_URL / MRBT_LLM_MODEL / MRBT_LLM_API_KEY unless set here or on the command line.
task_space: lockedroom
out: results/llm/lockedroom
llm:
  mode: live
  timeout_s: 120
  max_retries: 3
pipeline:
  prompt_version: v1
  max_subtasks: 8
  max_corrections: 3
  max_rounds: 5
verify:
  enabled: true
  # Measured with verify.verify_spec (2-core CPU, shared): at H=25 the paper's first psi_1
  # ("door open") is inconclusive after 120 s on maximal_reward (the fixed psi_1 passes in 15 s),
  # so inconclusive=accept would let the wrong formula through; at H=18 it fails in ~30 s with a
  # counterexample and the fixed psi_1 passes in ~4 s. Whole story at H=18: 5m50s wall.
  horizon: 18
  n_distinct: 10
  timeout_s: 120
  inconclusive: reject
