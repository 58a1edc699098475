"""The object index (`MiniGridState.objects`) against the grid it indexes: after every reset and
every step (pickups, drops, toggles, stochastic drops) it must hold exactly the grid's key, door,
box and goal cells, and the labelling read from it must equal the labelling of a full grid scan."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mg_helpers import expert_action

from envs.minigrid.constants import DROP, EMPTY, EMPTY_CELL, KEY, PICKUP, TOGGLE, TYPE, YELLOW, cell
from envs.minigrid.core import OBJECT_TYPES, object_cells, reindexed
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.farama import object_cells_of
from envs.minigrid.lockedroom import LockedRoom
from envs.minigrid.predicates import predicates, predicates_by_scan
from mrbt_jax.autoreset import AutoReset

ENVS = {
    "doorkey5": lambda: DoorKey(size=5, stochastic=True),
    "doorkey16": lambda: DoorKey(size=16, stochastic=True),
    "lockedroom": lambda: LockedRoom(stochastic=True),
    "dronesupplier": lambda: DroneSupplier(stochastic=True),
}


def _grid_objects(grid):
    """The object cells of each grid, by numpy over every cell (independent of object_cells)."""
    types = np.asarray(grid)[..., TYPE].reshape(grid.shape[0], -1)
    return [set(np.flatnonzero(np.isin(t, OBJECT_TYPES)).tolist()) for t in types]


def _index_sets(objects):
    objects = np.asarray(objects)
    sets = [set(row[row >= 0].tolist()) for row in objects]
    # no cell twice
    assert all(len(s) == int((row >= 0).sum()) for s, row in zip(sets, objects))
    return sets


@pytest.mark.parametrize("name", list(ENVS))
def test_resets_index_every_object_within_max_objects(name):
    env = ENVS[name]()
    obs, st = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.key(0), 512),
                                                              env.default_params)
    assert st.objects.shape == (512, env.max_objects) and st.objects.dtype == jnp.int32
    want = _grid_objects(st.grid)
    assert _index_sets(st.objects) == want
    assert max(len(w) for w in want) <= env.max_objects


@pytest.mark.parametrize("name", ["doorkey5", "lockedroom", "dronesupplier"])
def test_index_and_labelling_follow_the_grid_along_random_episodes(name):
    env = ENVS[name]()
    step = AutoReset(env)
    params = env.default_params
    n, steps = 64, 300

    # random actions, half of them pickup / drop / toggle, so objects move, vanish and reappear
    def body(carry, key):
        st = carry
        k_kind, k_act, k_any, k_step = jax.random.split(key, 4)
        manip = jnp.asarray([PICKUP, DROP, TOGGLE])[jax.random.randint(k_act, (n,), 0, 3)]
        action = jnp.where(jax.random.bernoulli(k_kind, 0.5, (n,)), manip, jax.random.randint(k_any, (n,), 0, 7))
        _, st2, _, _, _, info = step.batch_step(jax.random.split(k_step, n), st, action, params)
        same = jax.tree.map(lambda a, b: jnp.all(a == b), jax.vmap(predicates)(st2),
                            jax.vmap(predicates_by_scan)(st2))
        count = jnp.sum(st2.objects >= 0, axis=1)
        return st2, (st2.objects, st2.grid[..., TYPE], same, count, info["key_dropped"])

    @jax.jit
    def roll(key):
        _, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)
        return jax.lax.scan(body, st, jax.random.split(jax.random.fold_in(key, 1), steps))[1]

    objects, types, same, count, dropped = roll(jax.random.key(3))
    for pred, ok in same.items():
        assert bool(jnp.all(ok)), f"{pred}: object-index labelling differs from the grid scan"
    types = np.asarray(types)
    for t in range(0, steps, 7):  # the index equals the grid's object cells
        got = _index_sets(objects[t])
        want = [set(np.flatnonzero(np.isin(row.reshape(-1), OBJECT_TYPES)).tolist()) for row in types[t]]
        assert got == want, f"step {t}"
    # the rollout exercised what changes the index: objects left the grid and came back (a random
    # agent rarely gets through LockedRoom's doors to its key: the expert test below does)
    count = np.asarray(count)
    if name != "lockedroom":
        assert (np.diff(count, axis=0) < 0).any() and (np.diff(count, axis=0) > 0).any()
    if name.startswith("doorkey"):
        assert bool(np.asarray(dropped).any())  # the stochastic drop wrote a cell


@pytest.mark.parametrize("name", ["lockedroom", "dronesupplier"])
def test_index_follows_expert_episodes(name):
    """Shortest-path episodes with some random actions: keys picked up, carried, dropped by the
    stochastic rule, doors unlocked and walked through (the occluded case)."""
    env = ENVS[name]()
    step, reset = jax.jit(env.step), jax.jit(env.reset)
    same = jax.jit(lambda st: jax.tree.map(lambda a, b: jnp.all(a == b), predicates(st), predicates_by_scan(st)))
    rng = np.random.default_rng(0)
    counts = set()
    for episode in range(3):
        _, st = reset(jax.random.key(episode), env.default_params)
        for t in range(250):
            a = int(rng.integers(7)) if rng.random() < 0.2 else expert_action(
                np.asarray(st.grid), np.asarray(st.agent_pos), int(st.agent_dir), np.asarray(st.carrying))
            _, st, _, term, trunc, _ = step(jax.random.key(1000 * episode + t), st, jnp.int32(a), env.default_params)
            assert all(bool(v) for v in same(st).values()), f"episode {episode} step {t}"
            assert _index_sets(st.objects[None]) == _grid_objects(st.grid[None]), f"episode {episode} step {t}"
            counts.add(int((st.objects >= 0).sum()))
            if term or trunc:
                break
    assert len(counts) > 1  # a key left the grid at least once


def test_object_cells_pads_with_minus_one_and_reindexed_follows_an_edited_grid():
    env = DoorKey(size=6)
    _, st = env.reset(jax.random.key(0), env.default_params)
    grid = np.asarray(st.grid).copy()
    assert sorted(np.asarray(object_cells(st.grid, 5)).tolist())[:2] == [-1, -1]
    # move the key by hand to another free cell
    ky, kx = np.argwhere(grid[..., TYPE] == KEY)[0]
    fy, fx = [(y, x) for y, x in np.argwhere(grid[..., TYPE] == EMPTY)
              if (x, y) != tuple(np.asarray(st.agent_pos))][0]
    grid[ky, kx], grid[fy, fx] = EMPTY_CELL, cell(KEY, YELLOW)
    edited = reindexed(st.replace(grid=jnp.asarray(grid)))
    assert _index_sets(edited.objects[None]) == _grid_objects(jnp.asarray(grid)[None])
    got, want = jax.jit(predicates)(edited), jax.jit(predicates_by_scan)(edited)
    for k, v in got.items():
        np.testing.assert_array_equal(np.asarray(v), np.asarray(want[k]), err_msg=k)


def test_a_host_state_with_more_objects_than_max_objects_is_refused():
    grid = np.stack([EMPTY_CELL] * 9).reshape(3, 3, -1).copy()
    grid[0, 0] = grid[0, 1] = cell(KEY, YELLOW)
    cells = object_cells_of(grid, EMPTY_CELL, 3)
    assert cells.tolist() == [0, 1, -1]
    with pytest.raises(ValueError, match=r"2 keys/doors/boxes/goals and 1 carried, more than the env's max_objects=2"):
        object_cells_of(grid, cell(KEY, YELLOW), 2)
    assert object_cells_of(grid, cell(KEY, YELLOW), 2, grow=True).tolist() == [0, 1, -1]
