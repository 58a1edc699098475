"""Reply parsing and validation: structured answers out of text, precise problems otherwise."""

import json

import pytest

import envs
from llm.replies import ReplyError, extract_json, parse_formula_reply, parse_masks, parse_subtasks

LR = envs.task_space("lockedroom")
DK = envs.task_space("doorkey")


def problems(fn, *args, **kw) -> str:
    with pytest.raises(ReplyError) as e:
        fn(*args, **kw)
    return "\n".join(e.value.problems)


def test_json_is_found_bare_fenced_or_in_prose():
    assert extract_json('{"a": 1}') == {"a": 1}
    assert extract_json('Here you go:\n```json\n{"a": 2}\n```\nDone.') == {"a": 2}
    assert extract_json('Sure! {"a": 3} Hope that helps {"b": 4}') == {"a": 3}
    assert extract_json('```\n{"a": 5}\n```') == {"a": 5}


def test_json_problems_are_named():
    assert "empty" in problems(extract_json, "")
    assert "empty" in problems(extract_json, "   \n")
    assert "no JSON object" in problems(extract_json, "The subtasks are: open the door, then go.")
    msg = problems(extract_json, '{"subtasks": [{"name": "open door", "descr')
    assert "malformed or incomplete" in msg and "line 1" in msg
    assert "cut off" in problems(extract_json, '{"subtasks": [', finish_reason="length")
    assert "not an object" in problems(extract_json, "[1, 2]")


def test_subtasks_are_validated():
    reply = json.dumps({"subtasks": [{"name": "  pick   up key ", "description": "get it"}, {"name": "reach goal"}]})
    assert parse_subtasks(reply, 8) == [("pick up key", "get it"), ("reach goal", "")]
    many = json.dumps({"subtasks": [{"name": f"s{i}", "description": ""} for i in range(100)]})
    assert "has 100 entries; give between 1 and 8" in problems(parse_subtasks, many, 8)
    assert "between 1 and 8" in problems(parse_subtasks, '{"subtasks": []}', 8)
    dup = json.dumps({"subtasks": [{"name": "A"}, {"name": "a"}]})
    assert "repeats an earlier subtask name" in problems(parse_subtasks, dup, 8)
    assert "must be a list" in problems(parse_subtasks, '{"subtasks": "open the door"}', 8)
    assert "subtasks[0] must be an object" in problems(parse_subtasks, '{"subtasks": ["open"]}', 8)
    msg = problems(parse_subtasks, '{"steps": []}', 8)
    assert "missing key 'subtasks'" in msg and "unexpected key 'steps'" in msg


def test_formulas_go_through_the_parser():
    ok = '{"completion": "door_state[task.room_color] == OPEN"}'
    assert parse_formula_reply(ok, "completion", LR) == "door_state[task.room_color] == OPEN"
    msg = problems(parse_formula_reply, '{"completion": "door_open[task.room_color] == OPEN"}', "completion", LR)
    assert "unknown name 'door_open'" in msg and "door_pos" in msg  # the parser's hint comes along
    msg = problems(parse_formula_reply, '{"completion": "door_state[task.room] == OPEN"}', "completion", LR)
    assert "unknown task variable 'room'" in msg
    msg = problems(parse_formula_reply, '{"completion": 3}', "completion", LR)
    assert "must be a string" in msg
    msg = problems(parse_formula_reply, '{"proximity": "x"}', "completion", LR)
    assert "missing key 'completion'" in msg


def test_formulas_must_read_the_state_and_the_task():
    assert "constant" in problems(parse_formula_reply, '{"completion": "True"}', "completion", LR)
    msg = problems(parse_formula_reply, '{"completion": "door_state[GREEN] == OPEN or carrying_color == RED"}',
                   "completion", LR)
    assert "names a fixed color (GREEN, RED)" in msg and "(task.key_color, task.room_color, task.door_color)" in msg
    # the goal is no task object: formulas about it need no task variable
    assert parse_formula_reply('{"completion": "agent_pos == goal_pos"}', "completion", LR)
    # DoorKey has no task variables: fixed colours are the only way to name things
    assert parse_formula_reply('{"completion": "door_state[YELLOW] == OPEN"}', "completion", DK)
    assert parse_formula_reply('{"completion": "door_state[GREEN] == OPEN"}', "completion", LR,
                               require_task_vars=False)


def test_masks_by_name_or_by_vector():
    nav, inter = parse_masks('{"navigate_mask": ["forward", "left", "right"], "interact_mask": ["toggle"]}', LR)
    assert nav == ["left", "right", "forward"] and inter == ["toggle"]  # in action order
    nav, inter = parse_masks('{"navigate_mask": [1,1,1,0,0,0,0], "interact_mask": [1,1,0,0,0,1,0]}', LR)
    assert nav == ["left", "right", "forward"] and inter == ["left", "right", "toggle"]
    msg = problems(parse_masks, '{"navigate_mask": [1,1,1,0,0], "interact_mask": ["toggle"]}', LR)
    assert "0/1 vector of length 5, but there are 7 actions" in msg
    msg = problems(parse_masks, '{"navigate_mask": ["left", "jump"], "interact_mask": ["Toggle"]}', LR)
    assert "navigate_mask[1] is the unknown action 'jump'" in msg
    assert "interact_mask[0] is the unknown action 'Toggle' (did you mean 'toggle'?)" in msg
    msg = problems(parse_masks, json.dumps({"navigate_mask": ["left"] * 9, "interact_mask": []}), LR)
    assert "9 entries, but there are only 7 actions" in msg and "'interact_mask' is empty" in msg
    msg = problems(parse_masks, '{"navigate_mask": ["left", "left"], "interact_mask": [0,0,0,0,0,0,0]}', LR)
    assert "repeats the action 'left'" in msg and "allows no action" in msg
