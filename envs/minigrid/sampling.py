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

from envs.minigrid.constants import EMPTY_CELL, WALL_CELL


def walled_grid(h, w) -> np.ndarray:
    """numpy uint8[H, W, 5]: empty cells inside a wall rectangle."""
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
