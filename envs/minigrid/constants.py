"""Integer encodings shared by every MiniGrid module (minigrid's own OBJECT/COLOR/STATE indices).

A grid cell is five uint8 channels: (type, colour, state, content type, content colour). The
first three are exactly minigrid's `WorldObj.encode()`, so the observation is a plain gather;
the last two hold what a box contains (type EMPTY when it holds nothing).
"""

from __future__ import annotations

import numpy as np

from envs.minigrid.schema import ACTIONS, COLORS, DOOR_STATES, OBJECT_TYPES

UNSEEN, EMPTY, WALL, FLOOR, DOOR, KEY, BALL, BOX, GOAL, LAVA, AGENT = range(len(OBJECT_TYPES))
RED, GREEN, BLUE, PURPLE, YELLOW, GREY = range(len(COLORS))
OPEN, CLOSED, LOCKED = range(len(DOOR_STATES))
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(len(ACTIONS))
EAST, SOUTH, WEST, NORTH = range(4)
NUM_ACTIONS = len(ACTIONS)

CHANNELS = 5
#: channel indices of a cell
TYPE, COLOR, STATE, CONTENT_TYPE, CONTENT_COLOR = range(CHANNELS)

#: direction index -> (dx, dy), minigrid's DIR_TO_VEC
DIR_TO_VEC = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int32)

VIEW_SIZE = 7  # agent_view_size of every task space here


def cell(obj_type: int, color: int = 0, state: int = 0, content_type: int = EMPTY, content_color: int = 0):
    """One cell as a uint8[5] numpy array."""
    return np.array([obj_type, color, state, content_type, content_color], dtype=np.uint8)


EMPTY_CELL = cell(EMPTY)
WALL_CELL = cell(WALL, GREY)  # minigrid's Wall() is grey; out-of-grid cells read as this wall
GOAL_CELL = cell(GOAL, GREEN)  # minigrid's Goal() is green

#: RGB of each colour index (minigrid's COLORS table)
COLOR_RGB = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [112, 39, 195], [255, 255, 0], [100, 100, 100]],
                     dtype=np.uint8)
