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


def _written(objects, index, cell_type):
    """`objects` after cell `index` was overwritten by a cell of `cell_type`."""
    cleared = jnp.where(objects == index, -1, objects)
    # the cell left the grid or was rewritten in place: either way it now takes the first free
    # entry iff it holds an object. One exists: an object appears only where one left (pickup then
    # drop, a box replaced by its contents), so the count never exceeds the generator's.
    free = jnp.argmax(cleared < 0)
    return jnp.where(is_object(cell_type), cleared.at[free].set(index), cleared)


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


def apply_action(state: MiniGridState, action, boxes_pickable: bool) -> ActionOutcome:
    """minigrid's action rules, without step counting, reward or termination."""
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
    grid = grid.at[fy, fx].set(new_cell)
    objects = _written(state.objects, fy * w + fx, new_cell[TYPE])

    new_state = state.replace(grid=grid, agent_pos=new_pos, agent_dir=new_dir, carrying=new_carrying,
                              objects=objects)
    return ActionOutcome(
        state=new_state, front_cell=c, front_pos=fwd,
        reached_goal=is_forward & (ctype == GOAL),
        entered_lava=is_forward & (ctype == LAVA),
        toggled_door=toggled_door,
        door_state_after=jnp.where(toggled_door, toggled_state, door_state),
    )


#: neighbour order of the stochastic drop (east, south, west, north)
def stochastic_drop(state: MiniGridState, action, draw, drop_prob) -> tuple[MiniGridState, jax.Array]:
    """The original's stochastic rule (docs/reference.md "MiniGrid"): after a step in which the
    agent carries an object and the action was not toggle, with probability `drop_prob`
    (draw < drop_prob, draw ~ U[0,1)) the object is dropped into the first empty neighbouring
    cell in east, south, west, north order; if no neighbour is empty the object stays carried.
    Returns (state, dropped)."""
    grid = state.grid
    h, w = grid.shape[:2]
    nbrs = state.agent_pos[None, :] + jnp.asarray(DIR_TO_VEC)  # [4, 2] in E, S, W, N order
    nx = jnp.clip(nbrs[:, 0], 0, w - 1)
    ny = jnp.clip(nbrs[:, 1], 0, h - 1)
    free = grid[ny, nx, TYPE] == EMPTY
    first = jnp.argmax(free)
    eligible = (state.carrying[TYPE] != EMPTY) & (jnp.asarray(action) != TOGGLE)
    dropped = eligible & (draw < drop_prob) & jnp.any(free)
    x, y = nx[first], ny[first]
    new_cell = jnp.where(dropped, state.carrying, grid[y, x])
    grid = grid.at[y, x].set(new_cell)
    objects = _written(state.objects, y * w + x, new_cell[TYPE])
    carrying = jnp.where(dropped, jnp.asarray(EMPTY_CELL), state.carrying)
    return state.replace(grid=grid, carrying=carrying, objects=objects), dropped
