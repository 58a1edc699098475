"""Formula parser: a corpus of valid formulas and of invalid ones, each rejected with a clear message."""

import pytest

import envs
from mrbt_jax.logic import BOOL, FLOAT, INT, FormulaError, ir, parse_formula

LR = envs.task_space("lockedroom")

VALID = [
    "door_state[task.room_color] == OPEN or door_state[task.room_color] == -1",
    "manhattan(agent_pos, door_pos[task.room_color]) <= 1 or missing(door_pos[task.room_color])",
    "carrying_type == KEY and carrying_color == task.key_color",
    "adjacent(agent_pos, key_pos[task.key_color])",
    "front_pos == key_pos[task.key_color]",
    "agent_pos == goal_pos or missing(goal_pos)",
    "not (door_state[task.door_color] == LOCKED)",
    "0 <= agent_pos[0] < 19",
    "abs(agent_pos[0] - goal_pos[0]) + abs(agent_pos[1] - goal_pos[1]) <= 2",
    "min(agent_pos[0], agent_pos[1]) > 0 and max(agent_pos[0], 3) >= 3",
    "(1 if carrying_type == KEY else 0) == 1",
    "door_state[RED] != -1",
    "key_pos[carrying_color] == -1",
    "task.key_color == task.door_color",
    "chebyshev(agent_pos, goal_pos) <= 1",
    "agent_dir == EAST",
    "True",
    "(door_state[task.room_color] == OPEN\n or missing(door_state[task.room_color]))",
]


@pytest.mark.parametrize("text", VALID)
def test_valid_formulas_parse_to_bool(text):
    f = parse_formula(text, LR)
    assert f.type == BOOL


def test_ir_shapes():
    f = parse_formula("manhattan(agent_pos, door_pos[task.room_color]) <= 1", LR)
    cmp = f.expr
    assert isinstance(cmp, ir.Compare) and cmp.op == "<="
    call = cmp.a
    assert isinstance(call, ir.Call) and call.fn == "manhattan" and call.type == INT
    idx = call.args[1]
    assert isinstance(idx, ir.Index) and isinstance(idx.index, ir.TaskVar) and idx.type.dims == (2,)
    chain = parse_formula("0 <= agent_pos[0] < 19", LR).expr
    assert isinstance(chain, ir.BoolOp) and chain.op == "and" and len(chain.args) == 2
    pp = envs.task_space("pickandplace")
    assert parse_formula("block_pos[0] * 0.5 + 1", pp, expect=None).type == FLOAT  # an int literal meets a float


# (formula, words the message must contain)
INVALID = [
    # one arithmetic semantics: no float meets an integer of the state; integers stay inside int32
    ("agent_pos[0] * 1.0 > 100.0", "float literal 1.0 in an integer formula: `*` combines it with the integer operand "
                                   "`agent_pos[0]`"),
    ("manhattan(agent_pos, goal_pos) <= 1.5", "float literal 1.5 in an integer formula"),
    ("agent_pos[0] + 0.5 > goal_pos[1]", "float literal 0.5"),
    ("(1.5 if missing(goal_pos) else 2) < agent_pos[0]",
     "combines the float `1.5 if missing(goal_pos) else 2` with the "
                                                          "integer operand `agent_pos[0]`"),
    ("max(agent_pos[0], 2.0) > 3", "float literal 2.0"),
    ("carrying_type * 65536 * 65536 == KEY * 65536 * 65536 or door_state[YELLOW] != LOCKED",
     "integer overflow: `carrying_type * 65536 * 65536` ranges over [-4294967296, 42949672960], outside int32"),
    ("agent_pos[0] * 2147483647 > 1", "integer overflow: `agent_pos[0] * 2147483647` ranges over [0, 38654705646]"),
    ("-(agent_pos[0] - 2147483647 - 1) > 0", "integer overflow: `-(agent_pos[0] - 2147483647 - 1)`"),
    ("agent_pos[0] == 4294967296", "integer literal 4294967296 is outside int32"),
    ("abs(goal_pos[0] * 200000000 - 2000000000) > 0", "integer overflow"),
    ("door_state[task.room_color] ==", "syntax error"),
    ("door_state[task.room_color] = OPEN", "syntax error"),
    ("(agent_pos[0] < 3", "syntax error"),
    ("", "empty formula"),
    ("agent_pos.x == 1", "attribute access"),
    ("task.room_color.real == 1", "attribute access"),
    ("os.system('ls')", "only the built-in formula functions"),
    ("__import__('os').system('ls')", "only the built-in formula functions"),
    ("__import__('os')", "unknown function '__import__'"),
    ("__builtins__", "not allowed"),
    ("open('/etc/passwd')", "unknown function 'open'"),
    ("eval('1')", "unknown function 'eval'"),
    ("lambda: True", "lambda expressions are not allowed"),
    ("[x for x in agent_pos]", "list comprehensions are not allowed"),
    ("any(x > 0 for x in agent_pos)", "unknown function 'any'"),
    ("max(x for x in agent_pos) > 0", "generator expressions are not allowed"),
    ("{1: 2}", "dict literals are not allowed"),
    ("agent_pos == (1, 2)", "tuple literals are not allowed"),
    ("(y := 1) == 1", "assignment expressions"),
    ("f'{agent_pos}' == 'x'", "f-strings are not allowed"),
    ("door_stat[task.room_color] == OPEN", "unknown name 'door_stat'"),
    ("door_state[task.rooom_color] == OPEN", "unknown task variable 'rooom_color'"),
    ("door_state[0] == OPEN", "indexed by a color"),
    ("door_state[carrying_type] == OPEN", "indexed by a color"),
    ("agent_pos[task.key_color] == 1", "integer literal"),
    ("agent_pos[2] == 1", "out of range"),
    ("agent_pos[0:1] == 1", "slices are not allowed"),
    ("carrying_type and True", "needs a bool operand"),
    ("agent_pos[0] + True > 1", "bool"),
    ("carrying_type == True", "cannot compare bool"),
    ("task.key_color < task.door_color", "cannot be ordered"),
    ("task.key_color == 3", "cannot compare"),
    ("task.key_color + 1 == 2", "needs a number"),
    ("agent_pos < goal_pos", "cannot be ordered"),
    ("agent_pos == 3", "cannot compare"),
    ("agent_pos[0]", "expected bool"),
    ("manhattan(agent_pos) <= 1", "takes 2 arguments"),
    ("manhattan(agent_pos, key_pos) <= 1", "takes positions"),
    ("manhattan(agent_pos, goal_pos, agent_pos) <= 1", "takes 2 arguments"),
    ("min(agent_pos[0]) > 1", "at least two"),
    ("abs(x=1) > 0", "keyword"),
    ("agent_pos[0] / 2 > 1", "operator / is not allowed"),
    ("agent_pos[0] ** 2 > 1", "operator ** is not allowed"),
    ("(agent_pos[0] > 1) & (agent_pos[1] > 1)", "use `and`"),
    ("carrying_type in [5, 6]", "not part of the language"),
    ("[5, 6] == [5, 6]", "list literals are not allowed"),
    ("carrying_type is None", "not part of the language"),
    ("carrying_type == None", "NoneType constants are not allowed"),
    ("'key' == 'key'", "str constants are not allowed"),
    ("missing(True)", "not to bool"),
    ("task == 1", "task` must be followed"),
    ("manhattan == 1", "function and must be called"),
    ("1 if carrying_type == KEY else agent_pos", "different types"),
    ("not " * 80 + "True", "nested deeper"),
    ("x" * 5000, "longer than"),
]


@pytest.mark.parametrize("text,words", INVALID)
def test_invalid_formulas_rejected_with_clear_message(text, words):
    with pytest.raises(FormulaError) as e:
        parse_formula(text, LR)
    msg = str(e.value)
    assert words.lower() in msg.lower(), msg


def test_error_reports_position_and_hint():
    with pytest.raises(FormulaError) as e:
        parse_formula("carrying_type == KEY and door_stat[task.room_color] == OPEN", LR)
    err = e.value
    assert err.pos == (1, 25)
    assert "door_state" in err.hint
    assert "^" in str(err)


def test_parser_never_evaluates(monkeypatch):
    import builtins

    def boom(*a, **k):
        raise AssertionError("eval/exec called")

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    parse_formula("door_state[task.room_color] == OPEN", LR)
    with pytest.raises(FormulaError):
        parse_formula("__import__('os').system('echo pwned')", LR)
