"""Every action applied to every kind of front cell (carrying or not): Z3 produces such a
trajectory and Farama replays it identically (the rules the random trajectories rarely reach)."""

from __future__ import annotations

import pytest
import z3

from tests.verify import farama_ref as fr
from tests.verify.test_model_parity import replay_in_farama
from verify import minigrid_model as mm


def front_is(m: mm.MiniGridModel, t: int, kind: str):
    """Bool: at step t the cell in front of the agent is of `kind`."""
    s = m.states[t]
    fx, fy = m.front(s)
    # written from the state variables directly (not the model's cell_has), so a wrong cell rule
    # in the model cannot also hide the query
    key_f = z3.And(z3.Not(s.carried), z3.Not(s.inbox), s.kx == fx, s.ky == fy)
    doors_f = [z3.And(d.x == fx, d.y == fy) for d in m.doors]
    boxes_f = [z3.And(s.box[b], mm.bv(bx.x) == fx, mm.bv(bx.y) == fy) for b, bx in enumerate(m.boxes)]
    goal_f = z3.And(m.goal[0] == fx, m.goal[1] == fy) if m.goal is not None else z3.BoolVal(False)
    wall_f = m.walls(fx, fy)
    door_any = z3.Or(doors_f) if doors_f else z3.BoolVal(False)
    door_in = lambda st: z3.Or([z3.And(df, s.door[j] == mm.bv(st, 2)) for j, df in enumerate(doors_f)] or [False])  # noqa: E731
    box_any = z3.Or(boxes_f) if boxes_f else z3.BoolVal(False)
    return {
        "wall": wall_f, "goal": goal_f, "key": key_f, "box": box_any,
        "open door": door_in(mm.OPEN), "closed door": door_in(mm.CLOSED), "locked door": door_in(mm.LOCKED),
        "empty": z3.And(z3.Not(wall_f), z3.Not(goal_f), z3.Not(key_f), z3.Not(box_any), z3.Not(door_any)),
    }[kind]


EVENT_KINDS = ("wall", "goal", "key", "open door", "closed door", "locked door", "empty")


@pytest.mark.parametrize("action", [mm.FORWARD, mm.PICKUP, mm.DROP, mm.TOGGLE] +
                         [pytest.param(a, marks=pytest.mark.slow) for a in (mm.LEFT, mm.RIGHT, mm.DONE)])
def test_every_action_on_every_front_cell_replays_in_farama(action):
    """Z3 trajectories that apply `action` to each kind of front cell, carrying or not, replay
    identically in Farama (DoorKey 6x6 covers walls, goal, key, all door states)."""
    for kind in EVENT_KINDS:
        for carrying in (False, True):
            if kind == "key" and carrying:
                continue  # the only key cannot be both carried and in front
            # facing the goal empty-handed needs pickup, unlock, drop and the walk: a longer horizon
            m = mm.DoorKeyModel(size=6, horizon=16 if (kind, carrying) == ("goal", False) else 10)
            t = m.H - 2
            s = m.states[t]
            q = [m.actions[t] == mm.bv(action, 3), front_is(m, t, kind), s.carried == carrying, z3.Not(s.done)]
            solver, r = fr.solve(list(m.constraints) + q, timeout_ms=60_000)
            assert r == z3.sat, (action, kind, carrying)
            replay_in_farama(m, solver.model())


@pytest.mark.parametrize("action", [mm.TOGGLE, pytest.param(mm.FORWARD, marks=pytest.mark.slow),
                                    pytest.param(mm.PICKUP, marks=pytest.mark.slow),
                                    pytest.param(mm.DROP, marks=pytest.mark.slow)])
def test_box_interactions_replay_in_farama(action):
    for key_box in (True, False):
        m = mm.make_model("dronesupplier", horizon=8)
        t = m.H - 2
        s = m.states[t]
        fx, fy = m.front(s)
        hits = [z3.And(s.box[b], mm.bv(bx.x) == fx, mm.bv(bx.y) == fy, (m.key_box == mm.bv(b)) == key_box)
                for b, bx in enumerate(m.boxes)]
        solver, r = fr.solve(list(m.constraints) + [m.actions[t] == mm.bv(action, 3), z3.Or(hits)], 120_000)
        assert r == z3.sat
        replay_in_farama(m, solver.model())
