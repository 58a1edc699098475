"""Layout sampling helpers shared by the reset generators (all jittable)."""

from __future__ import annotations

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


def set_cell(grid, pos, value):
    """grid with cell pos=(x, y) set to value (uint8[5])."""
    return grid.at[pos[1], pos[0]].set(jnp.asarray(value, jnp.uint8))
