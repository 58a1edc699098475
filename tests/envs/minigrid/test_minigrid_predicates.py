"""predicates(state), task(state) and info["success"] against values read off Farama's objects."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mg_helpers import expert_action
from minigrid.core.constants import COLOR_TO_IDX, DIR_TO_VEC, OBJECT_TO_IDX
from minigrid.envs.doorkey import DoorKeyEnv
from minigrid.envs.lockedroom import LockedRoomEnv

from envs.minigrid.constants import KEY, LOCKED
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.farama import encode_grid, encode_object, state_from_farama
from envs.minigrid.farama_dronesupplier import DroneSupplierEnv
from envs.minigrid.lockedroom import LockedRoom
from envs.minigrid.predicates import (
    _NO_SLOT,
    _NUM_SLOTS,
    first_cells_dense,
    first_cells_segment,
    predicates_by_scan,
)


def farama_predicates(u):
    """The schema's predicates computed from a Farama env's objects (independent of our grid code)."""
    ax, ay = (int(v) for v in u.agent_pos)
    out = {
        "agent_pos": [ax, ay], "agent_dir": int(u.agent_dir),
        "front_pos": [ax + int(DIR_TO_VEC[u.agent_dir][0]), ay + int(DIR_TO_VEC[u.agent_dir][1])],
        "carrying_type": OBJECT_TO_IDX[u.carrying.type] if u.carrying else -1,
        "carrying_color": COLOR_TO_IDX[u.carrying.color] if u.carrying else -1,
        "key_pos": [[-1, -1] for _ in range(6)], "door_pos": [[-1, -1] for _ in range(6)],
        "door_state": [-1] * 6, "box_pos": [[-1, -1] for _ in range(6)], "box_contains": [-1] * 6,
        "goal_pos": [-1, -1],
    }
    seen = set()
    for y in range(u.height):
        for x in range(u.width):
            o = u.grid.get(x, y)
            if o is None or (x, y) == (ax, ay):
                continue
            c = COLOR_TO_IDX[o.color]
            if (o.type, c) in seen:
                continue
            seen.add((o.type, c))
            if o.type == "key":
                out["key_pos"][c] = [x, y]
            elif o.type == "door":
                out["door_pos"][c] = [x, y]
                out["door_state"][c] = 0 if o.is_open else (2 if o.is_locked else 1)
            elif o.type == "box":
                out["box_pos"][c] = [x, y]
                out["box_contains"][c] = OBJECT_TO_IDX[o.contains.type] if o.contains is not None else -1
            elif o.type == "goal" and out["goal_pos"] == [-1, -1]:
                out["goal_pos"] = [x, y]
    return out


CASES = {
    "doorkey8": (lambda: DoorKey(size=8), lambda: DoorKeyEnv(size=8, max_steps=640)),
    "lockedroom": (LockedRoom, LockedRoomEnv),
    "dronesupplier": (DroneSupplier, DroneSupplierEnv),
}


# env.predicates reads the object index; the grid scans (segment-min, dense) are its alternatives
SEARCHES = {"objects": None, "segment": first_cells_segment, "dense": first_cells_dense}


@pytest.mark.parametrize("search", list(SEARCHES))
@pytest.mark.parametrize("name", list(CASES))
def test_predicates_match_farama_objects_along_episodes(name, search):
    make_env, make_farama = CASES[name]
    env = make_env()
    states, wants = [], []
    rng = np.random.default_rng(5)
    on_door = 0
    for seed in range(4):
        fenv = make_farama()
        fenv.reset(seed=seed)
        u = fenv.unwrapped
        for _ in range(150):
            states.append(state_from_farama(env, fenv))
            here = u.grid.get(*u.agent_pos)
            on_door += here is not None and here.type == "door"
            wants.append(farama_predicates(u))
            a = int(rng.integers(7)) if rng.random() < 0.3 else expert_action(
                encode_grid(u.grid), u.agent_pos, u.agent_dir, encode_object(u.carrying))
            _, _, term, trunc, _ = fenv.step(a)
            if term or trunc:
                break
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *states)
    fn = env.predicates if SEARCHES[search] is None else (lambda st: predicates_by_scan(st, SEARCHES[search]))
    got = jax.tree.map(np.asarray, jax.jit(jax.vmap(fn))(batch))
    schema = env.task_space.schema
    assert set(got) == {p.name for p in schema.predicates}
    for p in schema.predicates:
        g = got[p.name]
        assert g.shape[1:] == schema.shape(p), p.name
        assert g.dtype == np.int32, p.name
        valid = g != -1 if p.sentinel else np.ones_like(g, bool)
        if not p.sentinel:
            assert np.all(g != -1) or p.low is not None and p.low <= -1, p.name
        if p.low is not None:
            assert np.all(g[valid] >= p.low), p.name
        if p.high is not None:
            assert np.all(g[valid] <= p.high), p.name
        want = np.array([w[p.name] for w in wants])
        bad = np.nonzero(np.any((g != want).reshape(len(want), -1), axis=1))[0]
        assert len(bad) == 0, f"{p.name} differs at sample {bad[0]}: {g[bad[0]]} vs {want[bad[0]]}"
    # the occluded case was exercised: the agent stood on an open door at some point
    assert on_door > 0 or name == "dronesupplier"  # its doors stand free: nobody walks through


def test_first_cell_searches_agree_with_a_loop():
    rng = np.random.default_rng(0)
    # few slots per grid, as in the task spaces, and many (duplicates, every slot present)
    slots = np.concatenate([np.where(rng.random((300, 361)) < 0.03, rng.integers(0, _NUM_SLOTS, (300, 361)), _NO_SLOT),
                            rng.integers(0, _NUM_SLOTS + 1, (100, 361))]).astype(np.int32)
    want = np.full((len(slots), _NUM_SLOTS), 361)
    for i, row in enumerate(slots):
        for c in range(360, -1, -1):
            if row[c] < _NUM_SLOTS:
                want[i, row[c]] = c
    for fn in (first_cells_segment, first_cells_dense):
        np.testing.assert_array_equal(np.asarray(jax.jit(jax.vmap(fn))(jnp.asarray(slots))), want)


def test_occlusion_on_open_door_and_goal():
    env = DoorKey(size=5)
    fenv = DoorKeyEnv(size=5)
    fenv.reset(seed=0)
    u = fenv.unwrapped
    door = next((x, y) for y in range(5) for x in range(5) if u.grid.get(x, y) and u.grid.get(x, y).type == "door")
    u.grid.get(*door).is_open = True
    u.grid.get(*door).is_locked = False
    u.agent_pos = door
    p = env.predicates(state_from_farama(env, fenv))
    assert p["door_pos"][4].tolist() == [-1, -1] and int(p["door_state"][4]) == -1
    u.agent_pos = (3, 3)  # the goal of DoorKey-5x5
    p = env.predicates(state_from_farama(env, fenv))
    assert p["goal_pos"].tolist() == [-1, -1]
    assert bool(env.success(state_from_farama(env, fenv)))


def test_task_variables_describe_the_layout():
    lr = LockedRoom()
    st = jax.jit(jax.vmap(lr.generate))(jax.random.split(jax.random.key(0), 200))
    preds = jax.tree.map(np.asarray, jax.jit(jax.vmap(lr.predicates))(st))
    task = jax.tree.map(np.asarray, jax.vmap(lr.task)(st))
    for i in range(200):
        kc, rc, dc = (int(task[k][i]) for k in ("key_color", "room_color", "door_color"))
        assert kc == dc and kc != rc
        assert int(preds["door_state"][i, dc]) == LOCKED
        kx, ky = (int(v) for v in preds["key_pos"][i, kc])
        rx, ry = (int(v) for v in preds["door_pos"][i, rc])
        assert (kx < 7) == (rx == 7) and abs(ky - ry) <= 3  # the key is inside the room behind door rc
    ds = DroneSupplier()
    st = jax.jit(jax.vmap(ds.generate))(jax.random.split(jax.random.key(1), 200))
    preds = jax.tree.map(np.asarray, jax.jit(jax.vmap(ds.predicates))(st))
    task = jax.tree.map(np.asarray, jax.vmap(ds.task)(st))
    for i in range(200):
        bc, kc, dc = (int(task[k][i]) for k in ("box_color", "key_color", "door_color"))
        assert kc == dc
        assert int(preds["box_contains"][i, bc]) == KEY
        assert int(preds["door_state"][i, dc]) == LOCKED
        assert sum(int(v) == LOCKED for v in preds["door_state"][i]) == 1
        assert all(int(preds["box_contains"][i, c]) == -1 for c in range(6) if c != bc)


def test_mission_tokens_decode_to_farama_text():
    env = LockedRoom()
    for seed in range(10):
        fenv = LockedRoomEnv()
        fenv.reset(seed=seed)
        s = state_from_farama(env, fenv)
        assert env.codec.decode(s.mission) == fenv.unwrapped.mission
    env = DroneSupplier()
    fenv = DroneSupplierEnv()
    fenv.reset(seed=3)
    assert env.codec.decode(state_from_farama(env, fenv).mission) == fenv.unwrapped.mission
