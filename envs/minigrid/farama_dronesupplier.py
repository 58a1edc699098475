"""DroneSupplier as a Farama `MiniGridEnv` subclass: the reference implementation the JAX env is
checked against, registered with gymnasium as "MiniGrid-DroneSupplier-v0".

Layout (data/drone_supplier.json): 24x24 walled grid, obstacle walls, six boxes that cannot be
picked up (box of region i has colour i), agent at (12, 12) facing east. Reset: the mission
region is uniform among the six; door colours are a uniform permutation over the regions (the
mission door's colour uniform among the six, the others the remaining colours at random); each
region's door is placed uniformly on a free cell of its rectangle; the mission region's door is
locked and its box holds the key of the door's colour. Success (terminated, reward
1 - 0.9 t/T) when a toggle leaves the locked mission door open.
"""

from __future__ import annotations

import gymnasium as gym
from minigrid.core.constants import COLOR_NAMES
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Box, Door, Key, Wall
from minigrid.minigrid_env import MiniGridEnv

from envs.minigrid.dronesupplier_layout import load_layout
from envs.minigrid.schema import COLORS

ENV_ID = "MiniGrid-DroneSupplier-v0"


class FixedBox(Box):
    """A box that cannot be picked up (DroneSupplier's supply boxes)."""

    def can_pickup(self):
        return False


class DroneSupplierEnv(MiniGridEnv):
    def __init__(self, max_steps: int | None = None, **kwargs):
        self.layout = load_layout()
        mission_space = MissionSpace(mission_func=self._gen_mission, ordered_placeholders=[COLOR_NAMES] * 3)
        super().__init__(mission_space=mission_space, grid_size=self.layout.size,
                         max_steps=self.layout.max_steps if max_steps is None else max_steps, **kwargs)

    @staticmethod
    def _gen_mission(box_color: str, key_color: str, door_color: str):
        return f"open the {box_color} box, pick up the {key_color} key, then open the {door_color} door"

    def _gen_grid(self, width, height):
        lay = self.layout
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        for x, y in lay.obstacles:
            self.grid.set(x, y, Wall())
        boxes = []
        for (x, y), c in zip(lay.box_cells, lay.box_colors):
            box = FixedBox(COLORS[c])
            self.put_obj(box, x, y)
            boxes.append(box)
        self.agent_pos = lay.agent_pos
        self.agent_dir = lay.agent_dir

        self.mission_region = int(self._rand_int(0, len(boxes)))
        door_color = self._rand_elem(COLOR_NAMES)
        remaining = sorted(set(COLOR_NAMES) - {door_color})
        colors = []
        for region in range(len(boxes)):
            if region == self.mission_region:
                colors.append(door_color)
            else:
                c = self._rand_elem(remaining)
                remaining.remove(c)
                colors.append(c)
        self.doors = []
        for region, (x0, y0, x1, y1) in enumerate(lay.door_rects):
            door = Door(colors[region], is_locked=region == self.mission_region)
            self.place_obj(door, top=(x0, y0), size=(x1 - x0, y1 - y0))
            self.doors.append(door)
        mission_box = boxes[self.mission_region]
        mission_box.contains = Key(door_color)
        self.mission_door = self.doors[self.mission_region]
        self.mission = self._gen_mission(mission_box.color, door_color, door_color)

    def step(self, action):
        fwd_cell = self.grid.get(*self.front_pos)
        obs, reward, terminated, truncated, info = super().step(action)
        if action == self.actions.toggle and fwd_cell is self.mission_door and self.mission_door.is_open:
            terminated = True
            reward = self._reward()
        return obs, reward, terminated, truncated, info


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="envs.minigrid.farama_dronesupplier:DroneSupplierEnv")


register()
