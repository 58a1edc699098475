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

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import CLOSED, COLOR, DOOR, EMPTY_CELL, GOAL_CELL, KEY, LOCKED, STATE, TYPE, WALL_CELL
from envs.minigrid.core import MiniGridState, object_cells
from envs.minigrid.env import MiniGridEnv
from envs.minigrid.sampling import set_cell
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
        super().__init__(stochastic=stochastic, max_steps=max_steps)

    def _interior_cell(self, key, room):
        """Uniform cell of a room's interior (minigrid's rand_pos bounds: x in [top+1, top+w-1),
        y in [top+1, top+h-1)). Every interior cell is free when it is drawn (the goal and the key
        lie in different rooms), so no rejection is needed."""
        top = jnp.asarray(self._tops)[room]
        kx, ky = jax.random.split(key)
        return jnp.stack([top[0] + 1 + jax.random.randint(kx, (), 0, self._room_w - 2),
                          top[1] + 1 + jax.random.randint(ky, (), 0, self._room_h - 2)]).astype(jnp.int32)

    def generate(self, key) -> MiniGridState:
        k_locked, k_goal, k_perm, k_room, k_key, k_agent, k_dir = jax.random.split(key, 7)
        locked = jax.random.randint(k_locked, (), 0, 6)
        goal_pos = self._interior_cell(k_goal, locked)
        colors = jax.random.permutation(k_perm, 6).astype(jnp.int32)  # colour of room i's door
        doors = jnp.asarray(self._doors)
        grid = jnp.asarray(self._base)
        door_cells = jnp.zeros((6, len(EMPTY_CELL)), jnp.uint8).at[:, TYPE].set(DOOR)
        door_cells = door_cells.at[:, COLOR].set(colors.astype(jnp.uint8))
        door_cells = door_cells.at[:, STATE].set(jnp.where(jnp.arange(6) == locked, LOCKED, CLOSED).astype(jnp.uint8))
        door_cells = door_cells.at[:, 3].set(EMPTY_CELL[3])
        grid = grid.at[doors[:, 1], doors[:, 0]].set(door_cells)
        grid = set_cell(grid, goal_pos, GOAL_CELL)
        k = jax.random.randint(k_room, (), 0, 5)
        key_room = k + (k >= locked)  # uniform among the other five rooms
        key_pos = self._interior_cell(k_key, key_room)
        key_cell = jnp.asarray(EMPTY_CELL).at[TYPE].set(KEY).at[COLOR].set(colors[locked].astype(jnp.uint8))
        grid = set_cell(grid, key_pos, key_cell)
        # the hallway's free cells are exactly x in (lwall, rwall), y in [1, size-2]: the doors sit in
        # the hallway walls, nothing is placed inside it
        ka, kb = jax.random.split(k_agent)
        agent_pos = jnp.stack([self._lwall + 1 + jax.random.randint(ka, (), 0, self._rwall - self._lwall - 1),
                               1 + jax.random.randint(kb, (), 0, SIZE - 2)]).astype(jnp.int32)
        agent_dir = jax.random.randint(k_dir, (), 0, 4).astype(jnp.int32)
        task_vars = jnp.stack([colors[locked], colors[key_room], colors[locked]]).astype(jnp.int32)
        return MiniGridState(grid=grid, agent_pos=agent_pos, agent_dir=agent_dir, carrying=jnp.asarray(EMPTY_CELL),
                             step_count=jnp.int32(0), task_vars=task_vars, mission=self.codec.encode_vars(task_vars),
                             objects=object_cells(grid, self.max_objects))
