"""Symbolic model == the pure-JAX MiniGrid environments (envs.make): random JAX trajectories
satisfy the model step by step with equal predicates, and Z3 witnesses replay identically."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import z3

import envs
from envs.minigrid.constants import BOX, COLOR, CONTENT_TYPE, DOOR, EMPTY, EMPTY_CELL, GOAL, KEY, STATE, TYPE
from envs.minigrid.core import MiniGridState
from envs.minigrid.farama import encode_grid, object_cells_of
from envs.minigrid.schema import COLORS, DOOR_STATES
from tests.verify import farama_ref as fr
from tests.verify.test_model_parity import WITNESS_QUERIES
from verify import counterexample as cx
from verify import minigrid_model as mm


def as_lists(preds: dict) -> dict:
    return {k: np.asarray(v).tolist() for k, v in preds.items()}


def jax_doors(m: mm.MiniGridModel, grid: np.ndarray):
    """(x, y) of the door of each model slot."""
    cells = [(int(x), int(y)) for y, x in zip(*np.nonzero(grid[..., TYPE] == DOOR))]
    if isinstance(m, mm.DoorKeyModel):
        return cells[:1]
    if isinstance(m, mm.LockedRoomModel):
        return [(g[0], g[1]) for g in m.room_geometry()[2]]
    rects = m.door_rects()
    return [next(c for c in cells if x0 <= c[0] <= x1 and y0 <= c[1] <= y1) for x0, x1, y0, y1 in rects]


def jax_state_dict(m: mm.MiniGridModel, st: MiniGridState, doors) -> dict:
    g = np.asarray(st.grid)
    out = {"agent_pos": [int(v) for v in np.asarray(st.agent_pos)], "agent_dir": int(st.agent_dir),
           "doors": [{"pos": [x, y], "color": COLORS[g[y, x, COLOR]], "state": DOOR_STATES[g[y, x, STATE]]}
                     for x, y in doors]}
    carrying = np.asarray(st.carrying)
    keys = list(zip(*np.nonzero(g[..., TYPE] == KEY)))
    in_box = list(zip(*np.nonzero((g[..., TYPE] == BOX) & (g[..., CONTENT_TYPE] == KEY))))
    if carrying[TYPE] == KEY:
        out["key"] = {"pos": None, "color": COLORS[carrying[COLOR]], "carried": True, "in_box": False}
    elif keys:
        y, x = keys[0]
        out["key"] = {"pos": [int(x), int(y)], "color": COLORS[g[y, x, COLOR]], "carried": False, "in_box": False}
    elif in_box:
        y, x = in_box[0]
        out["key"] = {"pos": [int(x), int(y)], "color": COLORS[g[y, x, 4]], "carried": False, "in_box": True}
    if m.boxes:
        out["boxes"] = [{"pos": [b.x, b.y], "color": COLORS[b.color], "present": bool(g[b.y, b.x, TYPE] == BOX)}
                        for b in m.boxes]
    goals = list(zip(*np.nonzero(g[..., TYPE] == GOAL)))
    if goals:
        out["goal"] = [int(goals[0][1]), int(goals[0][0])]
    return out


def jax_static(m: mm.MiniGridModel, env, st0: MiniGridState, d0: dict) -> list:
    bv = mm.bv
    c = []
    for j, d in enumerate(d0["doors"]):
        c += [m.doors[j].x == bv(d["pos"][0]), m.doors[j].y == bv(d["pos"][1]),
              m.doors[j].color == bv(COLORS.index(d["color"]))]
    if isinstance(m, mm.DoorKeyModel):
        c.append(m.split == bv(d0["doors"][0]["pos"][0]))
    if isinstance(m, mm.LockedRoomModel):
        rooms = m.room_geometry()[2]
        kx, ky = d0["key"]["pos"]
        c += [m.locked_room == bv(next(j for j, d in enumerate(d0["doors"]) if d["state"] == "locked")),
              m.key_room == bv(next(r for r, g in enumerate(rooms) if g[2] <= kx <= g[3] and g[4] <= ky <= g[5]))]
    if isinstance(m, mm.DroneSupplierModel):
        c.append(m.key_box == bv(next(b for b, box in enumerate(m.boxes)
                                      if box.x == d0["key"]["pos"][0] and box.y == d0["key"]["pos"][1])))
    if "goal" in d0:
        c += [m.goal[0] == bv(d0["goal"][0]), m.goal[1] == bv(d0["goal"][1])]
    c.append(m.key_color == bv(COLORS.index(d0["key"]["color"])))
    task = env.task(st0)
    c += [m.task_vars[v] == bv(int(task[v])) for v in m.task_vars]
    return c


@pytest.mark.parametrize("name,seeds", [("doorkey", range(1)),
                                        pytest.param("doorkey", range(1, 4), marks=pytest.mark.slow),
                                        pytest.param("lockedroom", range(2), marks=pytest.mark.slow),
                                        pytest.param("dronesupplier", range(2), marks=pytest.mark.slow)])
def test_random_jax_trajectories_satisfy_model(name, seeds):
    env = envs.make(name)
    params = env.default_params
    step = jax.jit(env.step)
    H = 25
    for seed in seeds:
        key = jax.random.PRNGKey(seed)
        _, st = env.reset(key, params)
        m = mm.make_model(name, horizon=H)
        doors = jax_doors(m, np.asarray(st.grid))
        actions = fr.random_actions(np.random.default_rng(seed), H - 1)
        states, preds = [jax_state_dict(m, st, doors)], [as_lists(env.predicates(st))]
        done = False
        st0 = st
        for t, a in enumerate(actions):
            if not done:
                _, st, _, term, _, info = step(jax.random.PRNGKey(1000 + t), st, jnp.int32(a), params)
                done = bool(term)
            states.append(jax_state_dict(m, st, doors))
            preds.append(as_lists(env.predicates(st)))
        base = list(m.constraints) + jax_static(m, env, st0, states[0]) + fr.pin_state(m, 0, states[0])
        base += [m.actions[t] == mm.bv(a, 3) for t, a in enumerate(actions)]
        pins = [c for t in range(1, H) for c in fr.pin_state(m, t, states[t])]
        s, r = fr.solve(base + pins)
        assert r == z3.sat, f"{name} seed {seed}: the JAX trajectory violates the model"
        for t in range(H):
            assert cx.decode_predicates(m, s.model(), t) == preds[t], f"{name} seed {seed} step {t}"
        _, r2 = fr.solve(base + [z3.Not(z3.And(pins))])
        assert r2 == z3.unsat


@pytest.mark.parametrize("name", ["doorkey", "lockedroom", pytest.param("dronesupplier", marks=pytest.mark.slow)])
def test_z3_witnesses_replay_in_jax(name):
    env = envs.make(name)
    params = env.default_params
    m = mm.make_model(name, horizon=25)
    s, r = fr.solve(list(m.constraints) + WITNESS_QUERIES["goal"](m), timeout_ms=120_000)
    assert r == z3.sat
    traj = cx.decode_trajectory(m, s.model())
    box_cls = None
    if name == "dronesupplier":
        from envs.minigrid.farama_dronesupplier import FixedBox as box_cls
    farama = fr.ReplayEnv(traj, box_cls=box_cls) if box_cls else fr.ReplayEnv(traj)
    farama.reset(seed=0)
    u = farama.unwrapped
    task_vars = jnp.asarray([COLORS.index(traj["task"][v]) for v in env.task_space.task_vars], jnp.int32)
    st = MiniGridState(grid=jnp.asarray(encode_grid(u.grid)), agent_pos=jnp.asarray(u.agent_pos, jnp.int32),
                       agent_dir=jnp.int32(u.agent_dir), carrying=jnp.zeros(5, jnp.uint8).at[TYPE].set(EMPTY),
                       step_count=jnp.int32(0), task_vars=task_vars, mission=env.codec.encode_vars(task_vars),
                       objects=jnp.asarray(object_cells_of(encode_grid(u.grid), EMPTY_CELL, env.max_objects)))
    step = jax.jit(env.step)
    for t, row in enumerate(traj["steps"]):
        assert as_lists(env.predicates(st)) == row["predicates"], f"{name} step {t}"
        if row["state"]["done"]:
            break
        _, st, _, term, _, info = step(jax.random.PRNGKey(t), st, jnp.int32(envs.minigrid.schema.ACTIONS.index(
            row["action"])), params)
        assert bool(info["success"]) == traj["steps"][t + 1]["goal"]
