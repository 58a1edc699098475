"""On a tiny grid (DoorKey-5x5, H=10) Z3 verdicts equal exhaustive enumeration of every
trajectory of length H from every reset state, with Farama minigrid as the step function and
the plain-Python formula evaluator as the labeller (no Z3 in the oracle)."""

from __future__ import annotations

import functools
import itertools

import pytest
from minigrid.core.grid import Grid
from minigrid.core.world_object import Door, Goal, Key
from minigrid.envs import DoorKeyEnv

import envs
from mrbt_jax.logic import evaluate, parse_formula
from tests.verify import farama_ref as fr
from verify import minigrid_model as mm
from verify.properties import Checker, SubtaskFormulas

SIZE, H = 5, 10
SPACE = envs.task_space("doorkey")


class Oracle:
    """Explicit states (agent x, y, dir, key cell or None when carried, door state) of
    DoorKey-5x5 (split column 2, goal (3, 3)); successors computed by Farama's step."""

    def __init__(self):
        self.env = DoorKeyEnv(size=SIZE)
        self.env.reset(seed=0)

    def inits(self):
        for dy, ay, ky, d in itertools.product((1, 2), (1, 2, 3), (1, 2, 3), range(4)):
            if ky != ay:
                yield (1, ay, d, (1, ky), "locked", dy)

    def load(self, s):
        ax, ay, d, key, door, dy = s
        u = self.env.unwrapped
        g = Grid(SIZE, SIZE)
        g.wall_rect(0, 0, SIZE, SIZE)
        g.vert_wall(2, 0)
        g.set(2, dy, Door("yellow", is_open=door == "open", is_locked=door == "locked"))
        g.set(SIZE - 2, SIZE - 2, Goal())
        u.carrying = None
        if key is None:
            u.carrying = Key("yellow")
        else:
            g.set(*key, Key("yellow"))
        u.grid, u.agent_pos, u.agent_dir, u.step_count = g, (ax, ay), d, 0
        return u

    def read(self, dy):
        u = self.env.unwrapped
        key = None if u.carrying is not None else next((x, y) for x, y, o in fr.cells(self.env) if o.type == "key")
        return (int(u.agent_pos[0]), int(u.agent_pos[1]), int(u.agent_dir), key,
                fr.door_state_name(u.grid.get(2, dy)), dy)

    @functools.lru_cache(maxsize=None)
    def succ(self, s):
        out = []
        for a in range(7):
            self.load(s)
            self.env.step(a)
            out.append(self.read(s[5]))
        return tuple(out)

    @functools.lru_cache(maxsize=None)
    def preds(self, s):
        self.load(s)
        return fr.farama_predicates(self.env)

    def goal(self, s):
        return (s[0], s[1]) == (SIZE - 2, SIZE - 2)

    def next_states(self, s):
        return (s,) if self.goal(s) else self.succ(s)  # the episode ends at the goal


ORACLE = Oracle()


_LABELS: dict = {}


def label(f, s):
    k = (f.source, s)
    if k not in _LABELS:
        _LABELS[k] = bool(evaluate(f, ORACLE.preds(s), {}))
    return _LABELS[k]


def paths_exist(init, ok_state, ok_edge, accept):
    """Is there a trajectory s_0..s_{H-1} from init with ok_state on every state, ok_edge on every
    step and accept(s_{H-1})?"""
    if not ok_state(init):
        return False
    frontier = {init}
    for _ in range(H - 1):
        frontier = {n for s in frontier for n in ORACLE.next_states(s) if ok_state(n) and ok_edge(s, n)}
    return any(accept(s) for s in frontier)


def oracle_verdicts(subs):
    inits = list(ORACLE.inits())
    out = {}
    for i, st in enumerate(subs):
        psi, phi = st.completion, st.proximity
        bad = any(paths_exist(s0, lambda s: not label(psi, s), lambda a, b: True, ORACLE.goal) for s0 in inits)
        out[("completion_correctness", i)] = "fail" if bad else "pass"
        out[("completion_nontriviality", i)] = sum(
            paths_exist(s0, lambda s: not label(psi, s), lambda a, b: True, lambda s: True) for s0 in inits)
        out[("proximity_nontriviality", i)] = sum(
            paths_exist(s0, lambda s: not label(phi, s), lambda a, b: True, lambda s: True) for s0 in inits)
        # proximity correctness: a reachable step (within H-1 steps) switches psi on with phi off
        viol = False
        for s0 in inits:
            frontier = {s0}
            for _ in range(H - 1):
                nxt = set()
                for s in frontier:
                    for n in ORACLE.next_states(s):
                        if not label(psi, s) and label(psi, n) and not label(phi, s):
                            viol = True
                        nxt.add(n)
                frontier = nxt
        out[("proximity_correctness", i)] = "fail" if viol else "pass"
    persist = lambda a, b: all(not label(st.completion, a) or label(st.completion, b) for st in subs)  # noqa: E731
    out[("maximal_reward", None)] = sum(paths_exist(s0, lambda s: True, persist, ORACLE.goal) for s0 in inits)
    return out


SHIPPED = [("carrying_type == KEY or door_state[YELLOW] != LOCKED", "adjacent(agent_pos, key_pos[YELLOW])"),
           ("door_state[YELLOW] == OPEN or missing(door_state[YELLOW])", "adjacent(agent_pos, door_pos[YELLOW])"),
           ("missing(goal_pos)", "adjacent(agent_pos, goal_pos)")]

CASES = {
    "shipped": SHIPPED,
    "door open without occlusion": [SHIPPED[0], ("door_state[YELLOW] == OPEN", SHIPPED[1][1]), SHIPPED[2]],
    "constant true": [("True", "True"), SHIPPED[1]],
    "too tight proximity": [(SHIPPED[0][0], "agent_pos == key_pos[YELLOW]"), SHIPPED[2]],
    "door closed (wrong completion)": [("door_state[YELLOW] == CLOSED", "front_pos == door_pos[YELLOW]")],
    "carrying the key": [("carrying_type == KEY", "manhattan(agent_pos, key_pos[YELLOW]) <= 1"), SHIPPED[2]],
    "door open or key": [("carrying_type == KEY or door_state[YELLOW] == OPEN", SHIPPED[0][1])],
}


SLOW = {"carrying the key", "door open or key", "door closed (wrong completion)", "too tight proximity",
        "constant true"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in CASES])
def test_z3_verdicts_equal_exhaustive_enumeration(case):
    subs = [SubtaskFormulas(f"s{i}", parse_formula(c, SPACE), parse_formula(p, SPACE))
            for i, (c, p) in enumerate(CASES[case])]
    want = oracle_verdicts(subs)
    n_inits = len(list(ORACLE.inits()))
    m = mm.DoorKeyModel(size=SIZE, horizon=H)
    step = mm.DoorKeyModel(size=SIZE, horizon=2, free_start=True)
    # N larger than the number of reset states: the existential checks then count exactly
    ch = Checker(m, subs, n_distinct=n_inits + 1, step_model=step)
    for (spec, i), expected in want.items():
        r = ch.run(spec, i, timeout_s=60)
        if isinstance(expected, int):  # a count of distinct reset states
            assert r.verdict == "fail" and r.solutions == expected, (case, spec, i, r.solutions, expected)
            # ... and with N at most that count the check passes
            if expected:
                ch2 = Checker(m, subs, n_distinct=expected, step_model=step)
                assert ch2.run(spec, i, 60).verdict == "pass"
        else:
            assert r.verdict == expected, (case, spec, i, r.verdict, expected, r.detail)


def test_known_bad_cases_are_bad_in_the_oracle():
    """The oracle itself separates the cases (so the comparison above is not vacuous)."""
    v = {case: oracle_verdicts([SubtaskFormulas(f"s{i}", parse_formula(c, SPACE), parse_formula(p, SPACE))
                                for i, (c, p) in enumerate(CASES[case])]) for case in CASES}
    assert v["shipped"][("maximal_reward", None)] > 0
    assert v["door open without occlusion"][("maximal_reward", None)] == 0
    assert v["constant true"][("completion_nontriviality", 0)] == 0
    assert v["too tight proximity"][("proximity_correctness", 0)] == "fail"
    assert v["door closed (wrong completion)"][("completion_correctness", 0)] == "fail"
    assert v["shipped"][("completion_correctness", 0)] == "pass"
