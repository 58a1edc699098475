"""Prompt files: complete, rendered from the task space's own declaration, in sync with the parser."""

import pytest

import envs
from llm.prompts import STAGES, PromptError, PromptSet
from mrbt_jax.logic import parser

PROMPTS = PromptSet.load("v1")


@pytest.mark.parametrize("name", envs.task_space_names())
def test_system_prompt_carries_the_task_space(name):
    space = envs.task_space(name)
    text = PROMPTS.system(space)
    assert space.schema.describe() in text  # the schema's own text, not a restatement
    assert space.template in text and space.goal in text
    for a in space.actions:
        assert a in text
    for var in space.task_vars:
        assert f"task.{var}" in text
    assert "$" not in text  # every placeholder filled


def test_grammar_lists_exactly_the_parsers_functions():
    text = PROMPTS.texts["system"]
    block = text.split("  functions:\n", 1)[1].split("\n\n", 1)[0]
    listed = {line.strip().split("(", 1)[0] for line in block.splitlines()}
    assert listed == set(parser._FUNCTIONS)
    assert "attribute access" in text and "JSON" in text


def test_every_stage_renders():
    ts = envs.task_space("lockedroom")
    assert set(PROMPTS.texts) == set(STAGES)
    assert '"subtasks"' in PROMPTS.subtasks(8) and "1 and 8" in PROMPTS.subtasks(8)
    assert '"completion"' in PROMPTS.completion(2, 4, "pick up key", "get the key")
    assert "psi_2 is:\n  carrying_type == KEY" in PROMPTS.proximity(2, 4, "pick up key", "carrying_type == KEY")
    assert '["left", "right", "forward", "pickup", "drop", "toggle", "done"]' in PROMPTS.masks(ts, 1, 4, "x")
    assert "- bad thing" in PROMPTS.correction("masks", ["bad thing"])
    dbg = PROMPTS.debug("completion", 1, "open door", "door_state[task.room_color] == OPEN", ["- x: fail"], 0)
    assert "numbers subtasks from 0: its subtask 0 and psi_0 / phi_0 are subtask 1 here" in dbg


def test_unknown_version_is_a_clear_error():
    with pytest.raises(PromptError, match="prompt versions available: v1"):
        PromptSet.load("v9")
