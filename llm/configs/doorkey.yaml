# python -m llm.generate config=doorkey [llm.mode=live|record|replay] [key=value ...]
# Every key and its default: llm/config.py (SCHEMA). Server, model and key come from
# MRBT_LLM_BASE_URL / MRBT_LLM_MODEL / MRBT_LLM_API_KEY unless set here or on the command line.
task_space: doorkey
out: results/llm/doorkey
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
  horizon: 25
  n_distinct: 10
  timeout_s: 60
  inconclusive: accept
