"""DroneSupplier as a JAX env (reference: envs.minigrid.farama_dronesupplier.DroneSupplierEnv,
whose docstring states the layout and reset distribution this generator reproduces)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import (
    BOX,
    CLOSED,
    COLOR,
    CONTENT_COLOR,
    CONTENT_TYPE,
    DOOR,
    EMPTY_CELL,
    KEY,
    LOCKED,
    STATE,
    TYPE,
    WALL_CELL,
    cell,
)
from envs.minigrid.core import MiniGridState
from envs.minigrid.dronesupplier_layout import load_layout
from envs.minigrid.env import MiniGridEnv
from envs.minigrid.sampling import free_cells, permutation, sample_cell, set_cell, uniform_ints, walled_grid
from envs.minigrid.schema import DRONESUPPLIER


class DroneSupplier(MiniGridEnv):
    task_space = DRONESUPPLIER
    boxes_pickable = False
    max_objects = 12  # six doors, six boxes (a toggled box becomes its key), no goal
    success_rule = "mission_door"

    def __init__(self, *, stochastic: bool = False, max_steps: int | None = None):
        lay = self.layout = load_layout()
        self.width = self.height = lay.size
        self.max_steps = lay.max_steps
        base = walled_grid(lay.size, lay.size)
        for x, y in lay.obstacles:
            base[y, x] = WALL_CELL
        for (x, y), c in zip(lay.box_cells, lay.box_colors):
            base[y, x] = cell(BOX, c)
        self._base = base
        self._boxes = np.array(lay.box_cells, np.int32)
        self._box_colors = np.array(lay.box_colors, np.int32)
        self._box_index = (self._boxes[:, 1] * lay.size + self._boxes[:, 0]).astype(np.int32)
        super().__init__(stochastic=stochastic, max_steps=max_steps)

    def generate(self, key) -> MiniGridState:
        lay = self.layout
        n = len(lay.door_rects)
        k_choice, k_doors = jax.random.split(key)
        region, perm = uniform_ints(k_choice, (n, 720))
        colors = permutation(perm, 6)  # door colour of each region
        agent_pos = jnp.asarray(lay.agent_pos, jnp.int32)
        grid = jnp.asarray(self._base)
        free = free_cells(grid, agent_pos)
        door_cells = []
        for i, (x0, y0, x1, y1) in enumerate(lay.door_rects):  # disjoint rectangles: order does not matter
            # sample inside the (static) rectangle only, then shift to grid coordinates
            local = sample_cell(jax.random.fold_in(k_doors, i), free[y0:y1, x0:x1])
            pos = local + jnp.array([x0, y0], jnp.int32)
            door = jnp.asarray(EMPTY_CELL).at[TYPE].set(DOOR).at[COLOR].set(colors[i].astype(jnp.uint8))
            door = door.at[STATE].set(jnp.where(region == i, LOCKED, CLOSED).astype(jnp.uint8))
            grid = set_cell(grid, pos, door)
            door_cells.append(pos[1] * lay.size + pos[0])
        box = jnp.asarray(self._boxes)[region]
        box_cell = grid[box[1], box[0]].at[CONTENT_TYPE].set(jnp.uint8(KEY))
        grid = set_cell(grid, box, box_cell.at[CONTENT_COLOR].set(colors[region].astype(jnp.uint8)))
        task_vars = jnp.stack([jnp.asarray(self._box_colors)[region], colors[region], colors[region]]).astype(jnp.int32)
        objects = jnp.concatenate([jnp.stack(door_cells), jnp.asarray(self._box_index)])
        return MiniGridState(grid=grid, agent_pos=agent_pos, agent_dir=jnp.int32(lay.agent_dir),
                             carrying=jnp.asarray(EMPTY_CELL), step_count=jnp.int32(0), task_vars=task_vars,
                             mission=self.codec.encode_vars(task_vars), objects=objects.astype(jnp.int32))
