"""The labelling view: `predicates(state)` producing exactly `minigrid_schema(size)`.

"-1" (SENTINEL) marks a missing object (not in the grid: carried, inside a box, never placed) or
an occluded one: the paper's occlusion is the agent standing on the object's cell (an open door,
the goal), which hides it from the egocentric view. If several objects of one type and colour
exist, the first in row-major order is reported.

The object cells (`MiniGridState.objects`, K of them) are all that is read: every visible one gets
a slot id (type, colour; the goal one more slot) and the first cell of each slot is a masked min
over [slots, K]. `predicates_by_scan` computes the same from the whole grid (every cell gets a
slot, a segment-min finds the first of each: a scatter over H*W cells), the reference the object
index is tested against and the form measured before it (docs/performance.md); its dense
alternative `first_cells_dense` measured slower than the scatter on both machines.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.minigrid.constants import BOX, COLOR, CONTENT_TYPE, DOOR, EMPTY, GOAL, KEY, STATE, TYPE
from envs.minigrid.core import OBJECT_TYPES, MiniGridState, front_pos
from envs.minigrid.schema import COLORS

_NC = len(COLORS)
_TRACKED = (KEY, DOOR, BOX)  # slot block k holds type _TRACKED[k]
assert set(OBJECT_TYPES) == {*_TRACKED, GOAL}  # the object index holds exactly the labelled cells
_NSLOTS = len(_TRACKED) * _NC
_GOAL_SLOT = _NSLOTS  # the goal's slot, after the tracked objects'
_NUM_SLOTS = _NSLOTS + 1
_NO_SLOT = _NUM_SLOTS  # cells that are nothing tracked, or occluded


def cell_slots(types, colors, visible):
    """int32[cells]: the slot of each cell (tracked type and colour, the goal, or _NO_SLOT)."""
    block = jnp.full(types.shape, -1, jnp.int32)
    for k, t in enumerate(_TRACKED):
        block = jnp.where(types == t, k, block)
    slot = jnp.where(block >= 0, block * _NC + colors, jnp.where(types == GOAL, _GOAL_SLOT, _NO_SLOT))
    return jnp.where(visible, slot, _NO_SLOT)


def first_cells_segment(slot):
    """int32[_NUM_SLOTS]: the first (row-major) cell of each slot, len(slot) where it has none.

    _NO_SLOT lies outside the segment range, so those cells (walls, floor: nearly all of them)
    are dropped by the scatter's bounds check instead of all updating one extra segment: on a GPU
    that segment was one address per env taking ~340 atomic min updates per step, the largest
    kernel of an MRBT step (docs/performance.md)."""
    n = slot.shape[0]
    first = jax.ops.segment_min(jnp.arange(n, dtype=jnp.int32), slot, num_segments=_NUM_SLOTS,
                                indices_are_sorted=False, mode=jax.lax.GatherScatterMode.FILL_OR_DROP)
    return jnp.minimum(first, n)  # segment_min of an empty segment is the dtype's max


def first_cells_dense(slot):
    """`first_cells_segment` as a masked min over [slots, cells]: no scatter."""
    n = slot.shape[0]
    hit = slot[None, :] == jnp.arange(_NUM_SLOTS, dtype=jnp.int32)[:, None]
    return jnp.min(jnp.where(hit, jnp.arange(n, dtype=jnp.int32)[None, :], n), axis=1)


def first_cells_of_objects(state: MiniGridState) -> jax.Array:
    """`first_cells_segment` of the grid's slots, read from the object cells only."""
    grid = state.grid
    h, w = grid.shape[:2]
    n = h * w
    cells = state.objects
    at = grid.reshape(n, -1)[jnp.maximum(cells, 0)]
    agent_idx = state.agent_pos[1] * w + state.agent_pos[0]
    slot = cell_slots(at[:, TYPE].astype(jnp.int32), at[:, COLOR].astype(jnp.int32),
                      (cells >= 0) & (cells != agent_idx))  # the agent's cell is occluded
    hit = slot[None, :] == jnp.arange(_NUM_SLOTS, dtype=jnp.int32)[:, None]
    return jnp.min(jnp.where(hit, cells[None, :], n), axis=1, initial=n)


def predicates(state: MiniGridState) -> dict:
    return _labels(state, first_cells_of_objects(state))


def predicates_by_scan(state: MiniGridState, first_cells_fn=first_cells_segment) -> dict:
    """`predicates` from a pass over every cell (`objects` unused); `first_cells_fn` is swappable
    for benchmarks and tests of the two searches."""
    grid = state.grid
    h, w = grid.shape[:2]
    n = h * w
    flat = grid.reshape(n, -1)
    types, colors = flat[:, TYPE].astype(jnp.int32), flat[:, COLOR].astype(jnp.int32)
    agent_idx = state.agent_pos[1] * w + state.agent_pos[0]
    visible = jnp.arange(n, dtype=jnp.int32) != agent_idx  # the agent's cell is occluded
    return _labels(state, first_cells_fn(cell_slots(types, colors, visible)))


def _labels(state: MiniGridState, first_all) -> dict:
    """The schema's predicates from the first cell of each slot (H*W where a slot has none)."""
    grid = state.grid
    h, w = grid.shape[:2]
    n = h * w
    flat = grid.reshape(n, -1)
    found_all = first_all < n
    first_all = jnp.where(found_all, first_all, 0)
    pos_all = jnp.where(found_all[:, None], jnp.stack([first_all % w, first_all // w], axis=-1), -1)
    pos = pos_all[:_NSLOTS].reshape(len(_TRACKED), _NC, 2)
    found = found_all[:_NSLOTS].reshape(len(_TRACKED), _NC)
    first = first_all[:_NSLOTS].reshape(len(_TRACKED), _NC)
    door_state = jnp.where(found[1], flat[first[1], STATE].astype(jnp.int32), -1)
    content = flat[first[2], CONTENT_TYPE].astype(jnp.int32)
    box_contains = jnp.where(found[2] & (content != EMPTY), content, -1)
    goal_pos = pos_all[_GOAL_SLOT]

    carrying = state.carrying.astype(jnp.int32)
    holding = carrying[TYPE] != EMPTY
    return {
        "agent_pos": state.agent_pos.astype(jnp.int32),
        "agent_dir": jnp.asarray(state.agent_dir, jnp.int32),
        "front_pos": front_pos(state.agent_pos, state.agent_dir).astype(jnp.int32),
        "carrying_type": jnp.where(holding, carrying[TYPE], -1),
        "carrying_color": jnp.where(holding, carrying[COLOR], -1),
        "key_pos": pos[0],
        "door_pos": pos[1],
        "door_state": door_state,
        "box_pos": pos[2],
        "box_contains": box_contains,
        "goal_pos": goal_pos.astype(jnp.int32),
    }
