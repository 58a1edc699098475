"""The labelling view: `predicates(state)` producing exactly `minigrid_schema(size)`.

"-1" (SENTINEL) marks a missing object (not in the grid: carried, inside a box, never placed) or
an occluded one: the paper's occlusion is the agent standing on the object's cell (an open door,
the goal), which hides it from the egocentric view. If several objects of one type and colour
exist, the first in row-major order is reported.

One pass over the grid: every visible key/door/box cell gets a slot id (type, colour) and a
segment-min finds the first cell of each slot (cheaper than one masked scan per slot).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.minigrid.constants import BOX, COLOR, CONTENT_TYPE, DOOR, EMPTY, GOAL, KEY, STATE, TYPE
from envs.minigrid.core import MiniGridState, front_pos
from envs.minigrid.schema import COLORS

_NC = len(COLORS)
_TRACKED = (KEY, DOOR, BOX)  # slot block k holds type _TRACKED[k]
_NSLOTS = len(_TRACKED) * _NC


def predicates(state: MiniGridState) -> dict:
    grid = state.grid
    h, w = grid.shape[:2]
    n = h * w
    flat = grid.reshape(n, -1)
    types, colors = flat[:, TYPE].astype(jnp.int32), flat[:, COLOR].astype(jnp.int32)
    cell_idx = jnp.arange(n, dtype=jnp.int32)
    agent_idx = state.agent_pos[1] * w + state.agent_pos[0]
    visible = cell_idx != agent_idx  # the agent's cell is occluded
    block = jnp.full((n,), -1, jnp.int32)
    for k, t in enumerate(_TRACKED):
        block = jnp.where(types == t, k, block)
    slot = jnp.where((block >= 0) & visible, block * _NC + colors, _NSLOTS)
    first = jax.ops.segment_min(cell_idx, slot, num_segments=_NSLOTS + 1, indices_are_sorted=False)[:_NSLOTS]
    found = (first >= 0) & (first < n)  # segment_min of an empty segment is the dtype's max
    first = jnp.where(found, first, 0)
    pos = jnp.where(found[:, None], jnp.stack([first % w, first // w], axis=-1), -1).reshape(len(_TRACKED), _NC, 2)
    found = found.reshape(len(_TRACKED), _NC)
    first = first.reshape(len(_TRACKED), _NC)
    door_state = jnp.where(found[1], flat[first[1], STATE].astype(jnp.int32), -1)
    content = flat[first[2], CONTENT_TYPE].astype(jnp.int32)
    box_contains = jnp.where(found[2] & (content != EMPTY), content, -1)
    goal_idx = jnp.min(jnp.where((types == GOAL) & visible, cell_idx, n))
    goal_pos = jnp.where(goal_idx < n, jnp.stack([goal_idx % w, goal_idx // w]), -1)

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
