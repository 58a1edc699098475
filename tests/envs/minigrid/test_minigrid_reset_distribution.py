"""Reset parity: the JAX generators' layout distributions match Farama minigrid's.

Both sides' layouts are encoded with the same code (envs.minigrid.farama.encode_grid for Farama),
then summarised by the same features (door/key/goal/agent cells and directions, colours per door
cell, locked room). For every feature a chi-square test of homogeneity (two samples, N each) must
not reject at p < 1e-4; with about 40 features the chance of a false alarm is below 0.5%, and the
seeds are fixed, so the outcome is deterministic.
"""

import jax
import numpy as np
import pytest
from minigrid.envs.doorkey import DoorKeyEnv
from minigrid.envs.lockedroom import LockedRoomEnv
from scipy.stats import chi2_contingency

from envs.minigrid.constants import COLOR, DOOR, GOAL, KEY, LOCKED, STATE, TYPE
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.farama import encode_grid
from envs.minigrid.farama_dronesupplier import DroneSupplierEnv
from envs.minigrid.lockedroom import LockedRoom

P_MIN = 1e-4


def _cells(grid, where):
    ys, xs = np.nonzero(where)
    return [int(y) * grid.shape[1] + int(x) for y, x in zip(ys, xs)]


def features(grid, agent_pos, agent_dir):
    """Layout summary: dict feature -> hashable value."""
    t, c, s = grid[..., TYPE], grid[..., COLOR], grid[..., STATE]
    f = {"agent_cell": int(agent_pos[1]) * grid.shape[1] + int(agent_pos[0]), "agent_dir": int(agent_dir)}
    f["key_cell"] = tuple(_cells(grid, t == KEY))
    f["key_color"] = tuple(int(v) for v in c[t == KEY])
    f["goal_cell"] = tuple(_cells(grid, t == GOAL))
    f["locked_door_cell"] = tuple(_cells(grid, (t == DOOR) & (s == LOCKED)))
    doors = _cells(grid, t == DOOR)
    f["door_cells"] = tuple(doors)
    for k, cellidx in enumerate(doors):
        y, x = divmod(cellidx, grid.shape[1])
        f[f"door{k}_color"] = int(c[y, x])
    return f


def farama_features(make, n, seed0=0):
    env = make()
    out = []
    for i in range(n):
        env.reset(seed=seed0 + i)
        u = env.unwrapped
        out.append(features(encode_grid(u.grid), u.agent_pos, u.agent_dir))
    return out


def jax_features(env, n, seed=0):
    st = jax.jit(jax.vmap(env.generate))(jax.random.split(jax.random.key(seed), n))
    grids, pos, dirs = np.asarray(st.grid), np.asarray(st.agent_pos), np.asarray(st.agent_dir)
    return [features(grids[i], pos[i], dirs[i]) for i in range(n)]


def _per_region_door_cells(fs, regions):
    """DroneSupplier: split the door cell list into one feature per region rectangle."""
    out = []
    for f in fs:
        g = dict(f)
        for r, (x0, y0, x1, y1) in enumerate(regions):
            hit = [cidx for cidx in f["door_cells"] if x0 <= cidx % 24 < x1 and y0 <= cidx // 24 < y1]
            g[f"region{r}_door"] = tuple(hit)
        out.append(g)
    return out


def assert_same_distribution(fa, fj, skip=()):
    keys = [k for k in fa[0] if k not in skip]
    assert set(keys) <= set(fj[0]), (keys, list(fj[0]))
    for k in keys:
        va, vj = [f[k] for f in fa], [f[k] for f in fj]
        cats = sorted(set(va) | set(vj), key=repr)
        if len(cats) == 1:
            continue
        idx = {c: i for i, c in enumerate(cats)}
        table = np.zeros((2, len(cats)))
        for v in va:
            table[0, idx[v]] += 1
        for v in vj:
            table[1, idx[v]] += 1
        p = chi2_contingency(table)[1]
        assert p > P_MIN, f"feature {k}: chi-square p = {p:.2e} over {len(cats)} categories"


@pytest.mark.parametrize("size", [5, 8, 16])
def test_doorkey_reset_distribution(size, n=2000):
    fa = farama_features(lambda: DoorKeyEnv(size=size), n)
    fj = jax_features(DoorKey(size=size), n)
    # door cells fix split column and door row jointly; also compare both singly
    for f in fa + fj:
        (cidx,) = f["door_cells"]
        f["split"], f["door_row"] = cidx % size, cidx // size
    assert_same_distribution(fa, fj, skip=("door0_color",))


def test_lockedroom_reset_distribution(n=2000):
    fa = farama_features(LockedRoomEnv, n)
    fj = jax_features(LockedRoom(), n)
    assert_same_distribution(fa, fj)


def test_dronesupplier_reset_distribution(n=2000):
    env = DroneSupplier()
    rects = env.layout.door_rects
    fa = _per_region_door_cells(farama_features(DroneSupplierEnv, n), rects)
    fj = _per_region_door_cells(jax_features(env, n), rects)
    assert_same_distribution(fa, fj, skip=("door_cells",))


def test_the_test_detects_a_wrong_distribution():
    """A generator with the agent's direction fixed is rejected (the test can fail)."""
    fa = farama_features(lambda: DoorKeyEnv(size=8), 1000)
    fj = jax_features(DoorKey(size=8), 1000)
    for f in fj:
        f["agent_dir"] = 0
    with pytest.raises(AssertionError, match="agent_dir"):
        assert_same_distribution(fa, fj)


@pytest.mark.slow
def test_reset_distributions_large_samples():
    test_lockedroom_reset_distribution(n=20000)
    test_dronesupplier_reset_distribution(n=20000)
    test_doorkey_reset_distribution(16, n=20000)
