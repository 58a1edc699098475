"""The egocentric 7x7x3 view, exactly as minigrid's `gen_obs` with see_through_walls=False.

View cell (vx, vy) (image index [vx, vy], agent at (3, 6) looking towards vy = 0) is the world
cell agent_pos + f * (6 - vy) + r * (vx - 3), with f the facing vector and r = (-f_y, f_x) the
agent's right. Cells outside the grid read as grey walls (minigrid's `Grid.slice`).

Occlusion reproduces `Grid.process_vis`: rows are processed from the agent's row (vy = 6) to the
far row; within a row, visibility spreads sideways from visible cells that can be seen through
(the opaque cell itself becomes visible, nothing beyond it); each visible see-through cell then
makes its three neighbours in the next row visible. Walls and closed/locked doors are opaque.
Invisible cells encode as zeros; the agent's own cell shows the carried object (or EMPTY).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import DIR_TO_VEC, DOOR, OPEN, STATE, TYPE, VIEW_SIZE, WALL, WALL_CELL
from envs.minigrid.core import MiniGridState

_V = VIEW_SIZE
_HALF = VIEW_SIZE // 2


def view_coords(agent_pos, agent_dir):
    """World (x, y) of every view cell, each int32[7, 7] indexed [vx, vy]."""
    f = jnp.asarray(DIR_TO_VEC)[agent_dir]
    r = jnp.stack([-f[1], f[0]])
    vx = jnp.arange(_V)[:, None]
    vy = jnp.arange(_V)[None, :]
    ahead = (_V - 1) - vy
    side = vx - _HALF
    wx = agent_pos[0] + f[0] * ahead + r[0] * side
    wy = agent_pos[1] + f[1] * ahead + r[1] * side
    return wx, wy


def view_cells(grid, agent_pos, agent_dir):
    """uint8[7, 7, 3] (type, colour, state) of the view cells before occlusion."""
    h, w = grid.shape[:2]
    wx, wy = view_coords(agent_pos, agent_dir)
    inside = (wx >= 0) & (wx < w) & (wy >= 0) & (wy < h)
    cells = grid[jnp.clip(wy, 0, h - 1), jnp.clip(wx, 0, w - 1), :3]
    return jnp.where(inside[..., None], cells, jnp.asarray(WALL_CELL[:3]))


def _row_closure_table(n: int = _V) -> np.ndarray:
    """uint8[2^n, 2^n]: [see-through bits, seed bits] -> visible bits of one view row.

    Visibility spreads sideways from every visible see-through cell to both neighbours until
    nothing changes (an opaque cell is reached but not passed). Rows are n <= 8 bits wide."""
    full = (1 << n) - 1
    t = np.arange(1 << n, dtype=np.int64)[:, None]
    m = np.broadcast_to(np.arange(1 << n, dtype=np.int64)[None, :], (1 << n, 1 << n)).copy()
    for _ in range(n - 1):
        s = m & t
        m = (m | (s << 1) | (s >> 1)) & full
    return m.astype(np.uint8)


_ROW_TABLE = _row_closure_table()
_BITS = (1 << np.arange(_V)).astype(np.int32)


def _materialise(x):
    # A fusion barrier on accelerators only: XLA:CPU does not re-derive the rows per output
    # element, and there the barrier only cost (observe alone 1.3-1.7x slower on the 2-core VM).
    return jax.lax.platform_dependent(x, cpu=lambda y: y, default=jax.lax.optimization_barrier)


def visibility(see_through, materialise: bool = True):
    """process_vis: bool[7, 7] ([vx, vy]) of see-through cells -> bool[7, 7] visible mask.

    Rows are 7-bit masks (bit vx); each row's sideways closure is one table lookup, then the
    visible see-through cells light their three neighbours in the next row. `materialise=False`
    drops the fusion barriers (same values; kept to measure what they save)."""
    barrier = _materialise if materialise else (lambda x: x)
    table = jnp.asarray(_ROW_TABLE)
    bits = jnp.asarray(_BITS)
    t_rows = jnp.sum(see_through.astype(jnp.int32) * bits[:, None], axis=0)  # int32[7], one per vy
    # The barriers make XLA:GPU materialise the 7 row words (twice 28 bytes per env). Without
    # them the whole chain below is fused into the kernel that writes the image, and every one of
    # its 147 output bytes re-derives the rows it depends on, each from 7 gathered cells: on an
    # H100 at 2^16 envs that one kernel took 85 % of a LockedRoom step (docs/performance.md).
    t_rows = barrier(t_rows)
    full = (1 << _V) - 1
    seeds = jnp.int32(1 << _HALF)
    rows = [None] * _V
    for vy in range(_V - 1, -1, -1):
        m = table[t_rows[vy], seeds].astype(jnp.int32)
        rows[vy] = m
        s = m & t_rows[vy]
        seeds = (s | (s << 1) | (s >> 1)) & full
    m = barrier(jnp.stack(rows))  # [vy]
    return ((m[None, :] & bits[:, None]) != 0)


def see_through(cells):
    t = cells[..., TYPE]
    return ~((t == WALL) | ((t == DOOR) & (cells[..., STATE] != OPEN)))


def observation_image(state: MiniGridState, visibility_fn=visibility):
    """`visibility_fn` is swappable for benchmarks of other occlusion implementations."""
    cells = view_cells(state.grid, state.agent_pos, state.agent_dir)
    vis = visibility_fn(see_through(cells))
    image = jnp.where(vis[..., None], cells, jnp.uint8(0))
    return image.at[_HALF, _V - 1].set(state.carrying[:3])


def observe(state: MiniGridState, visibility_fn=visibility) -> dict:
    return {
        "image": observation_image(state, visibility_fn),
        "direction": jnp.asarray(state.agent_dir, jnp.int32),
        "mission": state.mission,
    }

