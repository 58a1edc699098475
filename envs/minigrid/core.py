"""Grid core: the state pytree and minigrid's rules for the seven actions, as pure JAX functions.

The rules follow `minigrid.MiniGridEnv.step` and `minigrid.core.world_object`:
- forward moves onto empty cells, the goal, floor, lava and open doors; it never moves into
  walls, keys, balls, boxes or closed/locked doors;
- pickup takes a key, ball or (where allowed) box from the cell in front, if the hands are empty;
- drop puts the carried object on the cell in front if that cell is empty;
- toggle on a locked door opens it only with the key of its colour (the key is kept); on an
  unlocked door it flips open/closed; on a box it replaces the box by its contents;
- left/right rotate; done does nothing.
Everything is branch-free (`jnp.where`) so it jit-compiles once and vmaps.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from flax import struct

from envs.minigrid.constants import (
    BALL,
    BOX,
    CLOSED,
    COLOR,
    CONTENT_COLOR,
    CONTENT_TYPE,
    DIR_TO_VEC,
    DOOR,
    DROP,
    EMPTY,
    EMPTY_CELL,
    FLOOR,
    FORWARD,
    GOAL,
    KEY,
    LAVA,
    LEFT,
    LOCKED,
    OPEN,
    PICKUP,
    RIGHT,
    STATE,
    TOGGLE,
    TYPE,
)


@struct.dataclass
class MiniGridState:
    grid: jax.Array        # uint8[H, W, 5], indexed [y, x]: (type, colour, state, content type, content colour)
    agent_pos: jax.Array   # int32[2], (x, y)
    agent_dir: jax.Array   # int32, EAST=0, SOUTH=1, WEST=2, NORTH=3
    carrying: jax.Array    # uint8[5], a cell; type EMPTY when empty-handed
    step_count: jax.Array  # int32, steps taken in this episode
    task_vars: jax.Array   # int32[V], the task variables in the task space's declared order
    mission: jax.Array     # int32[L], mission word ids
    # int32[K]: the row-major indices of the cells holding a key, door, box or goal, in no order,
    # -1 in the unused entries. The labelling reads only these cells (O(K) instead of O(H*W) per
    # step); the rules below keep it equal to `object_cells(grid, K)` (a cell changes only where
    # an action or the stochastic drop writes it). A grid edited by hand needs `reindexed(state)`.
    objects: jax.Array


@struct.dataclass
class MiniGridParams:
    max_steps: jax.Array | int    # truncation horizon
    drop_prob: jax.Array | float  # stochastic key drop probability (0 = deterministic)


@struct.dataclass
class ActionOutcome:
    """What one action did; the env turns it into reward and termination."""

    state: MiniGridState
    front_cell: jax.Array      # uint8[5], the faced cell before the action
    front_pos: jax.Array       # int32[2]
    reached_goal: jax.Array    # bool: moved forward onto a goal
    entered_lava: jax.Array    # bool
    toggled_door: jax.Array    # bool: toggle applied to a door
    door_state_after: jax.Array  # int32: the faced door's state after the action
    front_write: "CellWrite"   # the faced cell's new value (in `state.grid` unless apply_action(write=False))


@struct.dataclass
class CellWrite:
    """One cell's new value: pos int32[2] (x, y), inside the grid; cell uint8[5]."""

    pos: jax.Array
    cell: jax.Array


def read_cell(grid, y, x, pending: "CellWrite | None" = None):
    """grid[y, x] as it reads once `pending` is written (y, x may be arrays of one shape)."""
    value = grid[y, x]
    if pending is None:
        return value
    hit = (y == pending.pos[1]) & (x == pending.pos[0])
    return jnp.where(hit[..., None], pending.cell, value)


def write_cells(grid, writes):
    """grid with the CellWrites applied in order (a later one wins on the same cell), as one
    scatter: each scatter is a kernel of its own on a GPU, so the step writes its cells together."""
    cells = [w.cell for w in writes]
    for i in range(len(writes)):  # equal values where two writes meet, so the scatter's order cannot matter
        for later in writes[i + 1:]:
            same = (writes[i].pos[0] == later.pos[0]) & (writes[i].pos[1] == later.pos[1])
            cells[i] = jnp.where(same, later.cell, cells[i])
    xs = jnp.stack([w.pos[0] for w in writes])
    ys = jnp.stack([w.pos[1] for w in writes])
    return grid.at[ys, xs].set(jnp.stack(cells).astype(grid.dtype))


#: the cell types the labelling reports, hence the cells `MiniGridState.objects` indexes
OBJECT_TYPES = (KEY, DOOR, BOX, GOAL)


def is_object(cell_type):
    return functools.reduce(jnp.logical_or, [cell_type == t for t in OBJECT_TYPES])


def object_cells(grid, capacity: int):
    """int32[capacity]: the row-major indices of `grid`'s object cells, then -1. A grid with more
    objects than `capacity` loses the last ones: each env's `max_objects` bounds what its
    generator places (tests/envs/minigrid/test_minigrid_objects.py), and objects are never created."""
    flat = is_object(grid[..., TYPE].reshape(-1))
    return jnp.nonzero(flat, size=capacity, fill_value=-1)[0].astype(jnp.int32)


def reindexed(state: "MiniGridState") -> "MiniGridState":
    """`state` with `objects` rebuilt from its grid (after editing the grid directly)."""
    return state.replace(objects=object_cells(state.grid, state.objects.shape[0]))


def _first_true(mask):
    """bool[K]: True at the first True entry of mask bool[K] only. Unrolled over the (static, small)
    K so that it fuses with what surrounds it; an argmax is a reduction, a kernel of its own on a GPU."""
    before = jnp.zeros_like(mask[0])
    first = []
    for i in range(mask.shape[0]):
        first.append(mask[i] & ~before)
        before = before | mask[i]
    return jnp.stack(first)


def _first_index(mask):
    """int32: the index of mask bool[K]'s first True entry, 0 when none (argmax's answer), unrolled
    as `_first_true`."""
    index = jnp.int32(0)
    for i in range(mask.shape[0] - 1, -1, -1):
        index = jnp.where(mask[i], jnp.int32(i), index)
    return index


def _written(objects, index, cell_type):
    """`objects` after cell `index` was overwritten by a cell of `cell_type`."""
    cleared = jnp.where(objects == index, -1, objects)
    # the cell left the grid or was rewritten in place: either way it now takes the first free
    # entry iff it holds an object. One exists: an object appears only where one left (pickup then
    # drop, a box replaced by its contents), so the count never exceeds the generator's.
    return jnp.where(is_object(cell_type) & _first_true(cleared < 0), index, cleared)


def front_pos(agent_pos, agent_dir):
    return agent_pos + jnp.asarray(DIR_TO_VEC)[agent_dir]


def can_overlap(c):
    t = c[TYPE]
    return (t == EMPTY) | (t == GOAL) | (t == FLOOR) | (t == LAVA) | ((t == DOOR) & (c[STATE] == OPEN))


def can_pickup(c, boxes_pickable: bool):
    t = c[TYPE]
    ok = (t == KEY) | (t == BALL)
    if boxes_pickable:  # static env property (DroneSupplier's boxes are fixed)
        ok = ok | (t == BOX)
    return ok


def apply_action(state: MiniGridState, action, boxes_pickable: bool, write: bool = True) -> ActionOutcome:
    """minigrid's action rules, without step counting, reward or termination. With write=False the
    faced cell's new value is left out of `state.grid` (everything else is updated) and only
    returned as `front_write`, for `stochastic_drop(pending=...)` to write both cells at once."""
    action = jnp.asarray(action, jnp.int32)
    grid = state.grid
    h, w = grid.shape[:2]
    fwd = front_pos(state.agent_pos, state.agent_dir)
    fx = jnp.clip(fwd[0], 0, w - 1)
    fy = jnp.clip(fwd[1], 0, h - 1)
    c = grid[fy, fx]
    ctype = c[TYPE]
    empty_handed = state.carrying[TYPE] == EMPTY

    d = state.agent_dir
    new_dir = jnp.where(action == LEFT, (d + 3) % 4, jnp.where(action == RIGHT, (d + 1) % 4, d))

    is_forward = action == FORWARD
    moved = is_forward & can_overlap(c)
    new_pos = jnp.where(moved, fwd, state.agent_pos)

    picked = (action == PICKUP) & can_pickup(c, boxes_pickable) & empty_handed
    dropped = (action == DROP) & (ctype == EMPTY) & ~empty_handed
    toggle = action == TOGGLE
    is_door = ctype == DOOR
    door_state = c[STATE].astype(jnp.int32)
    has_key = (state.carrying[TYPE] == KEY) & (state.carrying[COLOR] == c[COLOR])
    toggled_state = jnp.where(door_state == LOCKED, jnp.where(has_key, OPEN, LOCKED),
                              jnp.where(door_state == OPEN, CLOSED, OPEN))
    toggled_door = toggle & is_door
    opened_box = toggle & (ctype == BOX)

    empty = jnp.asarray(EMPTY_CELL)
    door_cell = c.at[STATE].set(toggled_state.astype(jnp.uint8))
    box_contents = jnp.stack([c[CONTENT_TYPE], c[CONTENT_COLOR], jnp.uint8(0), jnp.uint8(EMPTY), jnp.uint8(0)])
    new_cell = jnp.where(picked, empty,
                         jnp.where(dropped, state.carrying,
                                   jnp.where(toggled_door, door_cell,
                                             jnp.where(opened_box, box_contents, c))))
    new_carrying = jnp.where(picked, c, jnp.where(dropped, empty, state.carrying))
    front_write = CellWrite(pos=jnp.stack([fx, fy]), cell=new_cell)
    if write:
        grid = write_cells(grid, [front_write])
    objects = _written(state.objects, fy * w + fx, new_cell[TYPE])

    new_state = state.replace(grid=grid, agent_pos=new_pos, agent_dir=new_dir, carrying=new_carrying,
                              objects=objects)
    return ActionOutcome(
        state=new_state, front_cell=c, front_pos=fwd,
        reached_goal=is_forward & (ctype == GOAL),
        entered_lava=is_forward & (ctype == LAVA),
        toggled_door=toggled_door,
        door_state_after=jnp.where(toggled_door, toggled_state, door_state),
        front_write=front_write,
    )


def stochastic_drop(state: MiniGridState, action, draw, drop_prob,
                    pending: CellWrite | None = None) -> tuple[MiniGridState, jax.Array]:
    """The original's stochastic rule (docs/reference.md "MiniGrid"): after a step in which the
    agent carries an object and the action was not toggle, with probability `drop_prob`
    (draw < drop_prob, draw ~ U[0,1)) the object is dropped into the first empty neighbouring
    cell in east, south, west, north order; if no neighbour is empty the object stays carried.
    `pending`: a write not yet in state.grid (`apply_action(write=False)`'s front_write); the
    rule reads the grid as if it were written, and the returned grid has both. Returns (state, dropped)."""
    grid = state.grid
    h, w = grid.shape[:2]
    nbrs = state.agent_pos[None, :] + jnp.asarray(DIR_TO_VEC)  # [4, 2] in E, S, W, N order
    nx = jnp.clip(nbrs[:, 0], 0, w - 1)
    ny = jnp.clip(nbrs[:, 1], 0, h - 1)
    free = read_cell(grid, ny, nx, pending)[:, TYPE] == EMPTY
    first = _first_index(free)
    eligible = (state.carrying[TYPE] != EMPTY) & (jnp.asarray(action) != TOGGLE)
    dropped = eligible & (draw < drop_prob) & (free[0] | free[1] | free[2] | free[3])
    x, y = nx[first], ny[first]
    new_cell = jnp.where(dropped, state.carrying, read_cell(grid, y, x, pending))
    drop_write = CellWrite(pos=jnp.stack([x, y]), cell=new_cell)
    grid = write_cells(grid, [drop_write] if pending is None else [pending, drop_write])
    objects = _written(state.objects, y * w + x, new_cell[TYPE])
    carrying = jnp.where(dropped, jnp.asarray(EMPTY_CELL), state.carrying)
    return state.replace(grid=grid, carrying=carrying, objects=objects), dropped
