"""DroneSupplier as a JAX env (reference: envs.minigrid.farama_dronesupplier.DroneSupplierEnv,
whose docstring states the layout and reset distribution this generator reproduces)."""

from __future__ import annotations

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
from envs.minigrid.sampling import permutation, set_cell, uniform_ints, walled_grid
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
        # each region's door goes to a uniform free cell of its (static, disjoint) rectangle, and the
        # base grid and agent start are fixed: so the candidate cells are a static table per region
        free = (base[..., TYPE] == EMPTY_CELL[TYPE])
        free[lay.agent_pos[1], lay.agent_pos[0]] = False
        cells = []
        for i, (x0, y0, x1, y1) in enumerate(lay.door_rects):
            ys, xs = np.nonzero(free[y0:y1, x0:x1])
            if len(xs) == 0:
                raise ValueError(f"DroneSupplier layout: region {i}'s door rectangle {(x0, y0, x1, y1)} "
                                 "has no free cell")
            cells.append(np.stack([xs + x0, ys + y0], axis=1))
        self._door_counts = np.array([len(c) for c in cells], np.int32)
        self._door_cells = np.zeros((len(cells), int(self._door_counts.max()), 2), np.int32)
        for i, c in enumerate(cells):
            self._door_cells[i, :len(c)] = c
        super().__init__(stochastic=stochastic, max_steps=max_steps)

    def generate(self, key) -> MiniGridState:
        lay = self.layout
        n = len(lay.door_rects)
        # one draw (envs/minigrid/sampling.py says why): the locked region, the colours'
        # permutation, and each region's door cell among its rectangle's free cells
        draw = uniform_ints(key, (n, 720, *self._door_counts.tolist()))
        region, colors = draw[0], permutation(draw[1], 6)  # colors: door colour of each region
        doors = jnp.asarray(self._door_cells)[jnp.arange(n), draw[2:]]  # [n, 2] (x, y)
        grid = jnp.asarray(self._base)
        for i in range(n):  # disjoint rectangles: order does not matter
            door = jnp.asarray(EMPTY_CELL).at[TYPE].set(DOOR).at[COLOR].set(colors[i].astype(jnp.uint8))
            door = door.at[STATE].set(jnp.where(region == i, LOCKED, CLOSED).astype(jnp.uint8))
            grid = set_cell(grid, doors[i], door)
        box = jnp.asarray(self._boxes)[region]
        box_cell = grid[box[1], box[0]].at[CONTENT_TYPE].set(jnp.uint8(KEY))
        grid = set_cell(grid, box, box_cell.at[CONTENT_COLOR].set(colors[region].astype(jnp.uint8)))
        task_vars = jnp.stack([jnp.asarray(self._box_colors)[region], colors[region], colors[region]]).astype(jnp.int32)
        objects = jnp.concatenate([doors[:, 1] * lay.size + doors[:, 0], jnp.asarray(self._box_index)])
        return MiniGridState(grid=grid, agent_pos=jnp.asarray(lay.agent_pos, jnp.int32),
                             agent_dir=jnp.int32(lay.agent_dir), carrying=jnp.asarray(EMPTY_CELL),
                             step_count=jnp.int32(0), task_vars=task_vars, mission=self.codec.encode_vars(task_vars),
                             objects=objects.astype(jnp.int32))
