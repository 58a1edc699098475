"""The stochastic variant: drop frequency with the env's own random draws, and the rule's details."""

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import EMPTY, KEY, LEFT, TOGGLE, TYPE, YELLOW, cell
from envs.minigrid.core import reindexed
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.env import DROP_PROB


def _carrying_states(env, n, seed=0):
    st = jax.jit(jax.vmap(env.generate))(jax.random.split(jax.random.key(seed), n))
    return st.replace(carrying=jnp.broadcast_to(jnp.asarray(cell(KEY, YELLOW)), st.carrying.shape))


def test_drop_frequency_is_005():
    """40,000 independent eligible steps (carrying, not toggle, a free neighbour exists): the drop
    frequency must be 0.05 within 0.006 (about 5.5 standard errors of 0.0011)."""
    env = DoorKey(size=8, stochastic=True)
    n = 40000
    st = _carrying_states(env, n)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None, None)))
    _, new, _, _, _, info = step(jax.random.split(jax.random.key(1), n), st, LEFT, env.default_params)
    dropped = np.asarray(info["key_dropped"])
    assert np.all(np.asarray(new.carrying[:, TYPE])[dropped] == EMPTY)
    grid, pos = np.asarray(st.grid), np.asarray(st.agent_pos)
    has_free = np.array([any(g[y + dy, x + dx, TYPE] == EMPTY for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)))
                         for (x, y), g in zip(pos, grid)])
    assert not np.any(dropped[~has_free]) and has_free.sum() > 35000
    freq = dropped[has_free].mean()
    assert abs(freq - DROP_PROB) < 0.006, freq


def test_no_drop_on_toggle_or_when_deterministic():
    n = 2000
    env = DoorKey(size=8, stochastic=True)
    st = _carrying_states(env, n)
    step = jax.jit(jax.vmap(env.step_with_draw, in_axes=(0, None, None, None)))
    _, _, _, _, _, info = step(st, TOGGLE, env.default_params, 0.0)  # draw 0 < p would drop, toggle forbids
    assert not np.any(np.asarray(info["key_dropped"]))
    det = DoorKey(size=8)
    _, _, _, _, _, info = step(st, LEFT, det.default_params, 0.0)  # params of the deterministic env: p = 0
    assert not np.any(np.asarray(info["key_dropped"]))
    _, new, _, _, _, info = step(st, LEFT, env.default_params, 0.0)
    grid, pos = np.asarray(st.grid), np.asarray(st.agent_pos)
    has_free = [any(grid[y + dy, x + dx, TYPE] == EMPTY for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)))
                for (x, y), grid in zip(pos, grid)]
    assert 0 < sum(has_free) and np.array_equal(np.asarray(info["key_dropped"]), np.array(has_free))


def test_drop_goes_to_first_free_neighbour_east_south_west_north():
    env = DoorKey(size=6, stochastic=True)
    st = _carrying_states(env, 1)
    st = jax.tree.map(lambda x: x[0], st)
    # clear the interior, agent in the middle at (2, 2)
    grid = np.asarray(st.grid).copy()
    grid[1:5, 1:5] = cell(EMPTY)
    st = st.replace(agent_pos=jnp.array([2, 2], jnp.int32))
    wall = cell(2, 5)
    step = jax.jit(env.step_with_draw)
    for blocked, expect in [((), (3, 2)), (((3, 2),), (2, 3)), (((3, 2), (2, 3)), (1, 2)),
                            (((3, 2), (2, 3), (1, 2)), (2, 1)), (((3, 2), (2, 3), (1, 2), (2, 1)), None)]:
        g = grid.copy()
        for x, y in blocked:
            g[y, x] = wall
        s = reindexed(st.replace(grid=jnp.asarray(g)))
        _, new, _, _, _, info = step(s, LEFT, env.default_params, 0.01)
        if expect is None:
            assert not bool(info["key_dropped"]) and int(new.carrying[TYPE]) == KEY
        else:
            assert bool(info["key_dropped"]) and int(new.grid[expect[1], expect[0], TYPE]) == KEY
