"""The Z3 backend agrees with the plain-Python evaluator (mrbt_jax.logic.evaluate) node by node."""

from __future__ import annotations

import numpy as np
import pytest
import z3

import envs
from mrbt_jax.logic import evaluate, parse_formula
from verify.z3_backend import Z3BackendError, encode, formula_width, value_range

FORMULAS = [
    "door_state[task.room_color] == OPEN or missing(door_state[task.room_color])",
    "manhattan(agent_pos, door_pos[task.room_color]) <= 1 or missing(door_pos[task.room_color])",
    "adjacent(agent_pos, key_pos[task.key_color])",
    "chebyshev(agent_pos, goal_pos) <= 2",
    "key_pos[carrying_color] == -1",
    "key_pos[carrying_color][0] == -1 and carrying_type == -1 or carrying_color != -1",
    "agent_pos == goal_pos or missing(goal_pos)",
    "agent_pos != front_pos",
    "abs(agent_pos[0] - goal_pos[0]) + abs(agent_pos[1] - goal_pos[1]) * 2 > 3",
    "min(agent_pos[0], agent_pos[1], 4) < max(goal_pos[0], -goal_pos[1])",
    "(agent_pos[0] if carrying_type == KEY else agent_pos[1]) >= 7",
    "not (door_state[RED] == LOCKED) and door_state[task.door_color] != CLOSED",
    "agent_pos[0] * agent_pos[1] - 3 * front_pos[0] == 12",
    "agent_dir == EAST and front_pos[0] == agent_pos[0] + 1",
    "manhattan(agent_pos, goal_pos) * 3 <= 4",
    "agent_pos[0] + 1 > goal_pos[1]",
    "(1 if missing(goal_pos) else 2) < agent_pos[0]",
    "carrying_color == task.key_color",
    "box_contains[task.key_color] == KEY",
]


class Concrete:
    """A 'symbolic' state whose predicate values are constants."""

    def __init__(self, preds, task, width=6):
        self.preds, self.t, self.w = preds, task, width

    def _lift(self, v):
        if isinstance(v, np.ndarray):
            return [self._lift(x) for x in v]
        return z3.BitVecVal(int(v), self.w)

    def pred(self, name):
        return self._lift(self.preds[name])

    def task(self, name):
        return z3.BitVecVal(int(self.t[name]), self.w)


def random_preds(rng, space):
    out = {}
    for p in space.schema.predicates:
        shape = space.schema.shape(p)
        if p.kind == "enum":
            lo, hi = 0, len(space.schema.domain(p.domain).values) - 1
        else:
            lo, hi = int(p.low), int(p.high)
        vals = rng.integers(lo, hi + 1, size=shape)
        if p.sentinel:
            vals = np.where(rng.random(shape) < 0.3, -1, vals)
        if "pos" in p.name and shape:  # positions are missing as a whole
            if len(shape) == 2:
                vals[(vals == -1).any(axis=1)] = -1
            elif (vals == -1).any():
                vals[:] = -1
        out[p.name] = vals if shape else int(vals)
    return out


@pytest.mark.parametrize("text", FORMULAS)
def test_z3_matches_python_evaluator(text):
    space = envs.task_space("lockedroom")
    f = parse_formula(text, space)
    rng = np.random.default_rng(abs(hash(text)) % 2**32)
    for _ in range(60):
        preds = random_preds(rng, space)
        task = {v: int(rng.integers(0, 6)) for v in space.task_vars}
        want = bool(evaluate(f, preds, task))
        got = z3.simplify(encode(f, Concrete(preds, task), space))
        assert z3.is_true(got) == want and (z3.is_true(got) or z3.is_false(got)), (text, preds, task)


def test_width_covers_intermediate_values():
    space = envs.task_space("dronesupplier")
    f = parse_formula("agent_pos[0] * agent_pos[1] * goal_pos[0] > 10000", space)
    lo, hi = value_range(f.expr.a, space)
    assert hi == 23 ** 3
    w = formula_width(f, space)
    assert 2 ** (w - 1) > 23 ** 3
    # exact: 23*23*23 = 12167 > 10000 is true with no wrap-around
    preds = random_preds(np.random.default_rng(0), space)
    preds["agent_pos"] = np.array([23, 23])
    preds["goal_pos"] = np.array([23, 23])
    assert z3.is_true(z3.simplify(encode(f, Concrete(preds, {v: 0 for v in space.task_vars}), space)))


def test_symbolic_solution_satisfies_python_evaluator():
    """A Z3 model of an encoded formula over free predicate variables evaluates True in Python."""
    space = envs.task_space("lockedroom")
    f = parse_formula("manhattan(agent_pos, door_pos[task.room_color]) == 3 and door_state[task.room_color] == OPEN"
                      " and agent_pos[0] > 10", space)

    class Free:
        def __init__(self):
            self.vars = {}

        def pred(self, name):
            p = space.schema.predicate(name)
            shape = space.schema.shape(p)

            def mk(prefix, dims):
                if not dims:
                    v = z3.BitVec(prefix, 6)
                    self.vars[prefix] = v
                    return v
                return [mk(f"{prefix}_{i}", dims[1:]) for i in range(dims[0])]

            return mk(name, list(shape))

        def task(self, name):
            v = z3.BitVec("task_" + name, 6)
            self.vars["task_" + name] = v
            return v

    st = Free()
    s = z3.Solver()
    s.add(encode(f, st, space))
    ranges = []
    for k, v in st.vars.items():
        ranges.append(z3.And(v >= -1, v <= 18) if not k.startswith("task_") else z3.And(v >= 0, v <= 5))
    s.add(ranges)
    assert s.check() == z3.sat
    mdl = s.model()

    def val(name, shape):
        arr = np.zeros(shape, int)
        for idx in np.ndindex(*shape):
            key = name + "".join(f"_{i}" for i in idx)
            arr[idx] = mdl.eval(st.vars[key], model_completion=True).as_signed_long() if key in st.vars else 0
        return arr

    preds = {}
    for p in space.schema.predicates:
        shape = space.schema.shape(p)
        preds[p.name] = val(p.name, shape) if shape else (
            mdl.eval(st.vars[p.name], model_completion=True).as_signed_long() if p.name in st.vars else 0)
    task = {v: mdl.eval(st.vars["task_" + v], model_completion=True).as_signed_long() if "task_" + v in st.vars else 0
            for v in space.task_vars}
    assert evaluate(f, preds, task) is True


def test_unbounded_predicates_are_refused():
    from mrbt_jax.schema import Predicate, TaskSpace, make_schema

    schema = make_schema([Predicate("x", "int")], [])
    space = TaskSpace("t", "t", {}, schema, ("a",), "x > 0")
    f = parse_formula("x > 0", space)
    with pytest.raises(Z3BackendError, match="no declared range"):
        formula_width(f, space)
