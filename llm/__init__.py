"""The paper's automated pipeline: an LLM proposes MRBT subtasks, formulas and masks, the
verifier checks each formula, failures go back to the LLM as debug prompts.

Modules: prompts (versioned texts in prompts/), client (OpenAI-compatible chat completions),
transcript (record / replay), replies (parse and validate replies, never execute them),
verifier (the loop's verifier interface and its Z3 adapter), pipeline (the refinement loop),
output (spec file with provenance, reports), config and generate (the CLI).
"""
