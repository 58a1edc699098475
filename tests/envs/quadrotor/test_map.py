"""The 3-D DroneSupplier map: its obstacle volumes are the grid's wall cells, one for one."""

from types import SimpleNamespace

import numpy as np
import pytest

from envs.minigrid.constants import BOX, TYPE
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.dronesupplier_layout import load_layout
from envs.quadrotor.world import (
    CELL_SIZE,
    DRONE_RADIUS,
    MapMismatch,
    check_against_grid,
    dir_of_yaw,
    grid_walls,
    world_from_layout,
    yaw_of_dir,
)


def test_walls_equal_the_grid():
    world = world_from_layout()
    env = DroneSupplier()
    # the grid every episode starts from (a reset adds doors and the key, never walls; the grid
    # states of a deployed episode are checked in test_deploy.py)
    state = SimpleNamespace(grid=env._base)
    walls = grid_walls(state.grid)
    # outer wall 4 * 24 - 4 = 92 cells, plus the 19 obstacle cells of which (1, 23) and (2, 23) lie on it
    assert len(world.walls) == len(walls) == 92 + 19 - 2
    assert world.walls == walls
    check_against_grid(world, state.grid)
    boxes = world.obstacle_boxes()
    assert boxes.shape == (len(walls), 6)
    for (x, y), b in zip(world.walls, boxes):  # each volume sits on its cell, covering the flight altitude
        assert np.allclose(b[:2], [(x + 0.5) * CELL_SIZE, -(y + 0.5) * CELL_SIZE])
        assert np.allclose(b[3:5], CELL_SIZE / 2)
        assert b[2] - b[5] <= 0.0 and b[2] + b[5] >= world.altitude + 1.0
        assert tuple(world.cell_of(b[:3])) == (x, y)
    # boxes are interaction regions, free of volumes (doors: test_deploy.py, on reset grids)
    grid = np.asarray(state.grid)
    for x, y in load_layout().box_cells:
        assert grid[y, x, TYPE] == BOX and (x, y) not in set(world.walls)


def test_mismatch_and_geometry():
    world = world_from_layout()
    grid = np.asarray(DroneSupplier()._base).copy()  # the grid every episode starts from
    grid[5, 5] = grid[0, 0]  # one more wall in the grid
    with pytest.raises(MapMismatch):
        check_against_grid(world, grid)
    c = world.cell_center(12, 12)
    assert not world.collides(c)
    wall = world.cell_center(18, 6)
    assert world.collides(wall)
    # touching a wall's face from the neighbouring cell centre needs half a cell minus the radius
    assert not world.collides(world.cell_center(17, 6) + [CELL_SIZE / 2 - DRONE_RADIUS - 0.01, 0, 0])
    assert world.collides(world.cell_center(17, 6) + [CELL_SIZE / 2 - DRONE_RADIUS + 0.01, 0, 0])
    assert list(dir_of_yaw(yaw_of_dir(np.arange(4)) + 0.3)) == [0, 1, 2, 3]
    # the neighbourhood test equals the test against every volume, on random positions inside the map
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform([0.0, -world.extent, 0.0], [world.extent, 0.0, 8.0], (20000, 3)),
                          rng.uniform([2.0, -world.extent + 2.0, 4.0], [world.extent - 2.0, -2.0, 6.0], (20000, 3))])
    assert np.array_equal(world.collides(pts), world.collides_exact(pts))
