"""LockedRoom (minigrid's LockedRoomEnv, 19x19): six rooms left and right of a central hallway,
doors of six distinct colours; one room is locked and holds the goal, the key of its colour lies
in another room.

Generator (same distribution as minigrid's `_gen_grid`): locked room uniform among the six; goal
uniform in its interior; door colours a uniform permutation over the rooms (minigrid draws each
room's colour uniformly from the colours left); key room uniform among the other five, key
uniform in its interior; agent uniform on the hallway's free cells, direction uniform.
Task variables: key_color = door_color = the locked room's colour, room_color = the key room's.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import CLOSED, COLOR, DOOR, EMPTY_CELL, GOAL_CELL, KEY, LOCKED, TYPE, WALL_CELL
from envs.minigrid.core import MiniGridState
from envs.minigrid.env import MiniGridEnv
from envs.minigrid.sampling import permutation, set_cell, uniform_ints
from envs.minigrid.schema import LOCKEDROOM

SIZE = 19


def room_layout(size: int = SIZE):
    """(base grid without doors/goal/key, room tops int[6, 2], door cells int[6, 2], hallway x range).
    Rooms in minigrid's order: left/right for each of the three bands, top to bottom."""
    grid = np.broadcast_to(EMPTY_CELL, (size, size, len(EMPTY_CELL))).copy()
    grid[0, :] = grid[-1, :] = WALL_CELL
    grid[:, 0] = grid[:, -1] = WALL_CELL
    lwall, rwall = size // 2 - 2, size // 2 + 2
    grid[:, lwall] = grid[:, rwall] = WALL_CELL
    tops, doors = [], []
    for n in range(3):
        j = n * (size // 3)
        grid[j, :lwall] = WALL_CELL
        grid[j, rwall:] = WALL_CELL
        tops += [(0, j), (rwall, j)]
        doors += [(lwall, j + 3), (rwall, j + 3)]
    return grid, np.array(tops, np.int32), np.array(doors, np.int32), (lwall, rwall)


class LockedRoom(MiniGridEnv):
    task_space = LOCKEDROOM
    max_objects = 8  # six doors, the key, the goal
    width = height = SIZE
    max_steps = 10 * SIZE  # minigrid's default, the paper's 190

    def __init__(self, *, stochastic: bool = False, max_steps: int | None = None):
        self._base, self._tops, self._doors, (self._lwall, self._rwall) = room_layout(SIZE)
        # interior of a room of size (lwall + 1, size // 3 + 1): minigrid's rand_pos bounds
        self._room_w, self._room_h = self._lwall + 1, SIZE // 3 + 1
        self._door_room = np.full((SIZE, SIZE), -1, np.int32)
        self._door_room[self._doors[:, 1], self._doors[:, 0]] = np.arange(6)
        self._door_index = (self._doors[:, 1] * SIZE + self._doors[:, 0]).astype(np.int32)  # the objects' first six
        super().__init__(stochastic=stochastic, max_steps=max_steps)

    def generate(self, key) -> MiniGridState:
        # every choice from one draw (envs/minigrid/sampling.py says why): the locked room, the
        # goal's offset in it, the door colours' permutation, the key room among the other five,
        # the key's offset in it, the agent's hallway cell and its direction
        room_x, room_y, hall_x = self._room_w - 2, self._room_h - 2, self._rwall - self._lwall - 1
        (locked, goal_dx, goal_dy, perm, k, key_dx, key_dy, agent_dx, agent_dy, agent_dir) = uniform_ints(
            key, (6, room_x, room_y, 720, 5, room_x, room_y, hall_x, SIZE - 2, 4))
        tops = jnp.asarray(self._tops)
        # minigrid's rand_pos bounds for a room's interior: x in [top+1, top+w-1), y in [top+1, top+h-1);
        # the goal and the key lie in different rooms, so every interior cell is free when drawn
        goal_pos = tops[locked] + 1 + jnp.stack([goal_dx, goal_dy])
        key_room = k + (k >= locked)  # uniform among the other five rooms
        key_pos = tops[key_room] + 1 + jnp.stack([key_dx, key_dy])
        colors = permutation(perm, 6)  # colour of room i's door (minigrid: each drawn from those left)
        room = jnp.asarray(self._door_room)  # [y, x] -> the room whose door it is, -1 elsewhere
        r = jnp.maximum(room, 0)
        door = jnp.stack([jnp.full_like(r, DOOR), colors[r], jnp.where(r == locked, LOCKED, CLOSED),
                          jnp.full_like(r, EMPTY_CELL[3]), jnp.zeros_like(r)], axis=-1).astype(jnp.uint8)
        grid = jnp.where((room >= 0)[..., None], door, jnp.asarray(self._base))
        grid = set_cell(grid, goal_pos, GOAL_CELL)
        key_cell = jnp.asarray(EMPTY_CELL).at[TYPE].set(KEY).at[COLOR].set(colors[locked].astype(jnp.uint8))
        grid = set_cell(grid, key_pos, key_cell)
        # the hallway's free cells are exactly x in (lwall, rwall), y in [1, size-2]: the doors sit in
        # the hallway walls, nothing is placed inside it
        agent_pos = jnp.stack([self._lwall + 1 + agent_dx, 1 + agent_dy])
        task_vars = jnp.stack([colors[locked], colors[key_room], colors[locked]])
        objects = jnp.concatenate([jnp.asarray(self._door_index), jnp.stack([goal_pos[1] * SIZE + goal_pos[0],
                                                                             key_pos[1] * SIZE + key_pos[0]])])
        return MiniGridState(grid=grid, agent_pos=agent_pos, agent_dir=agent_dir, carrying=jnp.asarray(EMPTY_CELL),
                             step_count=jnp.int32(0), task_vars=task_vars, mission=self.codec.encode_vars(task_vars),
                             objects=objects.astype(jnp.int32))
