"""Layout sampling helpers shared by the reset generators (all jittable).

The generators run inside every auto-reset step, where on a GPU at small batches each kernel costs
about as much as its work: so they draw all their integers in one `uniform_ints` call, take
permutations from a table instead of a sort, and write cells with selects instead of scatters
(XLA fuses selects and gathers into one kernel; each scatter or sort is a kernel of its own).
"""

from __future__ import annotations

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import EMPTY, TYPE, WALL_CELL


def sample_cell(key, allowed):
    """Uniform (x, y) int32[2] among the True cells of allowed bool[H, W] (must be non-empty).

    minigrid's place_obj draws uniformly in a rectangle and rejects occupied cells, which is the
    uniform distribution over the free cells of the rectangle: that is what this samples."""
    h, w = allowed.shape
    flat = allowed.reshape(-1).astype(jnp.int32)
    csum = jnp.cumsum(flat)
    r = jax.random.randint(key, (), 0, jnp.maximum(csum[-1], 1))  # rank of the chosen free cell
    idx = jnp.sum(csum <= r).astype(jnp.int32)  # position of the r-th (0-based) allowed cell
    return jnp.stack([idx % w, idx // w])


def free_cells(grid, agent_pos=None):
    free = grid[..., TYPE] == EMPTY
    if agent_pos is not None:
        h, w = grid.shape[:2]
        free = free & ~((jnp.arange(w)[None, :] == agent_pos[0]) & (jnp.arange(h)[:, None] == agent_pos[1]))
    return free


def rect_mask(h, w, x0, y0, x1, y1):
    """bool[H, W] of x0 <= x < x1, y0 <= y < y1 (bounds may be traced)."""
    xs, ys = jnp.arange(w)[None, :], jnp.arange(h)[:, None]
    return (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)


def walled_grid(h, w) -> np.ndarray:
    """numpy uint8[H, W, 5]: empty cells inside a wall rectangle."""
    from envs.minigrid.constants import EMPTY_CELL

    grid = np.broadcast_to(EMPTY_CELL, (h, w, len(EMPTY_CELL))).copy()
    grid[0, :] = grid[-1, :] = WALL_CELL
    grid[:, 0] = grid[:, -1] = WALL_CELL
    return grid


def uniform_ints(key, bounds) -> jax.Array:
    """int32[len(bounds)]: entry i uniform in [0, bounds[i]), the entries independent, from one
    draw. Bounds are ints >= 1 or traced int scalars (>= 1 by construction of the caller)."""
    if len(bounds) == 0:
        raise ValueError("uniform_ints needs at least one bound")
    for b in bounds:
        if isinstance(b, (int, np.integer)) and b < 1:
            raise ValueError(f"uniform_ints needs bounds >= 1, got {list(bounds)}")
    upper = jnp.stack([jnp.asarray(b, jnp.int32) for b in bounds])
    return jax.random.randint(key, upper.shape, 0, upper, dtype=jnp.int32)


@functools.lru_cache(maxsize=None)
def permutation_table(n: int) -> np.ndarray:
    """int32[n!, n]: every permutation of range(n), in lexicographic order."""
    return np.array(list(itertools.permutations(range(n))), np.int32).reshape(-1, n)


def permutation(index, n: int) -> jax.Array:
    """int32[n]: permutation number `index` (uniform in [0, n!) gives a uniform permutation)."""
    return jnp.asarray(permutation_table(n))[index]


def cell_mask(h: int, w: int, pos) -> jax.Array:
    """bool[H, W]: True at pos = (x, y) only (nowhere when pos is outside the grid)."""
    return (jnp.arange(w)[None, :] == pos[0]) & (jnp.arange(h)[:, None] == pos[1])


def set_cell(grid, pos, value):
    """grid with cell pos=(x, y) set to value (uint8[5]); unchanged when pos is outside."""
    h, w = grid.shape[:2]
    return jnp.where(cell_mask(h, w, pos)[..., None], jnp.asarray(value, jnp.uint8), grid)
