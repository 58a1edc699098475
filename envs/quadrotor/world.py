"""The DroneSupplier map in 3-D, built from the same layout data as envs/minigrid DroneSupplier.

Grid coordinates are MiniGrid's (x to the right, y down, (0, 0) top-left); the world frame is
right-handed with z up: cell (x, y) has its centre at
    X = (x + 0.5) * CELL_SIZE,  Y = -(y + 0.5) * CELL_SIZE,  Z = ALTITUDE,
so grid east (+x) is world +X and grid south (+y) is world -Y. Grid direction d (0 east,
1 south, 2 west, 3 north) is yaw -d * pi / 2; the direction of a yaw is the nearest quadrant.

Every wall cell of the grid (the outer wall and the layout's obstacle cells, which
drone_supplier.json describes as a 5 m altitude slice of an AirSim neighbourhood voxel map)
becomes an obstacle volume: a CELL_SIZE x CELL_SIZE column from the ground to OBSTACLE_TOP, so it
fills the flight altitude. Boxes, keys and doors are not physical: they are regions (their cell's
footprint) where the grid interaction happens; the drone flies only where the grid lets it move,
so it never enters a closed door's or a box's cell. A collision is the drone's bounding sphere
(DRONE_RADIUS: arm plus propeller radius) touching an obstacle volume, or the drone below
MIN_ALTITUDE.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from envs.minigrid.dronesupplier_layout import DroneSupplierLayout, load_layout

#: side of one grid cell in metres: about 3 drone spans (0.68 m tip to tip), so a drone at a cell
#: centre has 0.65 m of clearance to a neighbouring wall volume
CELL_SIZE = 2.0
#: flight altitude (m), the altitude of the layout's voxel slice
ALTITUDE = 5.0
#: top of the obstacle volumes (m)
OBSTACLE_TOP = 10.0
#: the drone's bounding sphere (m): arm 0.2275 + propeller radius 0.1143, rounded up
DRONE_RADIUS = 0.35
MIN_ALTITUDE = 0.3


class MapMismatch(ValueError):
    """The 3-D map and a grid disagree about the wall cells."""


@dataclasses.dataclass(frozen=True)
class World:
    size: int                            # cells per side
    walls: tuple[tuple[int, int], ...]   # wall cells (x, y), sorted
    box_cells: tuple[tuple[int, int], ...]
    door_rects: tuple[tuple[int, int, int, int], ...]  # region i: x0, y0, x1, y1 (exclusive), where door i may stand
    start_cell: tuple[int, int]
    start_dir: int
    cell_size: float = CELL_SIZE
    altitude: float = ALTITUDE

    @property
    def extent(self) -> float:
        return self.size * self.cell_size

    def obstacle_boxes(self) -> np.ndarray:
        """float[n, 6]: centre (x, y, z) and half sizes of each wall's volume, in `walls` order."""
        h = self.cell_size / 2
        return np.array([[*self.cell_center(x, y)[:2], OBSTACLE_TOP / 2, h, h, OBSTACLE_TOP / 2]
                         for x, y in self.walls], np.float64).reshape(-1, 6)

    def obstacle_aabbs(self) -> np.ndarray:
        """float[n, 2, 3]: (min corner, max corner) of each obstacle volume (cached; read-only)."""
        cached = self.__dict__.get("_aabbs")
        if cached is None:
            b = self.obstacle_boxes()
            cached = np.stack([b[:, :3] - b[:, 3:], b[:, :3] + b[:, 3:]], axis=1)
            cached.setflags(write=False)
            object.__setattr__(self, "_aabbs", cached)
        return cached

    def cell_center(self, x, y) -> np.ndarray:
        return np.array([(x + 0.5) * self.cell_size, -(y + 0.5) * self.cell_size, self.altitude])

    def cell_of(self, pos) -> np.ndarray:
        """int[..., 2] grid cell (x, y) of world positions float[..., >=2] (clipped to the grid)."""
        pos = np.asarray(pos)
        x = np.floor(pos[..., 0] / self.cell_size).astype(np.int32)
        y = np.floor(-pos[..., 1] / self.cell_size).astype(np.int32)
        return np.clip(np.stack([x, y], axis=-1), 0, self.size - 1)

    def region_box(self, x, y) -> np.ndarray:
        """float[2, 3]: the footprint of cell (x, y) from the ground to OBSTACLE_TOP (an interaction region)."""
        c = self.cell_center(x, y)
        h = self.cell_size / 2
        return np.array([[c[0] - h, c[1] - h, 0.0], [c[0] + h, c[1] + h, OBSTACLE_TOP]])

    def wall_mask(self) -> np.ndarray:
        """bool[size + 2, size + 2]: wall cells indexed [y + 1, x + 1] (a false border around the grid; cached)."""
        cached = self.__dict__.get("_wall_mask")
        if cached is None:
            cached = np.zeros((self.size + 2, self.size + 2), bool)
            for x, y in self.walls:
                cached[y + 1, x + 1] = True
            cached.setflags(write=False)
            object.__setattr__(self, "_wall_mask", cached)
        return cached

    def collides(self, pos) -> np.ndarray:
        """bool[...]: the drone's bounding sphere at world positions float[..., 3] touches an
        obstacle volume, or the drone is below MIN_ALTITUDE. Since DRONE_RADIUS < CELL_SIZE / 2,
        only the walls of the drone's cell and its 8 neighbours can be touched; outside the grid
        counts as a collision."""
        pos = np.asarray(pos, np.float64)
        flat = pos.reshape(-1, 3)
        c = self.cell_size
        gx = np.floor(flat[:, 0] / c).astype(np.int64)
        gy = np.floor(-flat[:, 1] / c).astype(np.int64)
        outside = (gx < 0) | (gy < 0) | (gx >= self.size) | (gy >= self.size)
        gx, gy = np.clip(gx, 0, self.size - 1), np.clip(gy, 0, self.size - 1)
        mask = self.wall_mask()
        hit = outside | (flat[:, 2] < MIN_ALTITUDE)
        in_z = flat[:, 2] < OBSTACLE_TOP + DRONE_RADIUS
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                x, y = gx + dx, gy + dy
                wall = mask[y + 1, x + 1]
                # nearest point of cell (x, y)'s footprint: X in [x c, (x + 1) c], Y in [-(y + 1) c, -y c]
                nx = np.clip(flat[:, 0], x * c, (x + 1) * c)
                ny = np.clip(flat[:, 1], -(y + 1) * c, -y * c)
                d2 = (flat[:, 0] - nx) ** 2 + (flat[:, 1] - ny) ** 2
                hit |= wall & in_z & (d2 < DRONE_RADIUS ** 2)
        return hit.reshape(pos.shape[:-1])

    def collides_exact(self, pos) -> np.ndarray:
        """`collides` against every obstacle volume's box (slow; tests hold the two together)."""
        pos = np.asarray(pos, np.float64)
        aabbs = self.obstacle_aabbs()
        lo, hi = aabbs[:, 0], aabbs[:, 1]  # [n, 3]
        p = pos[..., None, :]
        nearest = np.clip(p, lo, hi)
        d2 = np.sum((p - nearest) ** 2, axis=-1)
        return np.any(d2 < DRONE_RADIUS ** 2, axis=-1) | (pos[..., 2] < MIN_ALTITUDE)


def yaw_of_dir(d) -> np.ndarray:
    return -np.asarray(d, np.float64) * (math.pi / 2)


def dir_of_yaw(yaw) -> np.ndarray:
    return np.mod(np.rint(-np.asarray(yaw) / (math.pi / 2)), 4).astype(np.int32)


def world_from_layout(layout: DroneSupplierLayout | None = None, cell_size: float = CELL_SIZE) -> World:
    """The 3-D map of a DroneSupplier layout (default: the one envs.minigrid DroneSupplier loads).
    Wall cells: the outer wall of the size x size grid (minigrid's walled grid) plus the layout's
    obstacle cells."""
    lay = load_layout() if layout is None else layout
    n = lay.size
    border = {(x, y) for x in range(n) for y in range(n) if x in (0, n - 1) or y in (0, n - 1)}
    walls = tuple(sorted(border | set(lay.obstacles)))
    return World(size=n, walls=walls, box_cells=lay.box_cells, door_rects=lay.door_rects,
                 start_cell=lay.agent_pos, start_dir=lay.agent_dir, cell_size=cell_size)


def grid_walls(grid) -> tuple[tuple[int, int], ...]:
    """Wall cells (x, y), sorted, of a MiniGrid grid uint8[H, W, 5] (indexed [y, x])."""
    from envs.minigrid.constants import TYPE, WALL

    ys, xs = np.nonzero(np.asarray(grid)[..., TYPE] == WALL)
    return tuple(sorted(zip(xs.tolist(), ys.tolist())))


def check_against_grid(world: World, grid) -> None:
    """Raise MapMismatch unless the map's obstacle volumes are exactly the grid's wall cells."""
    g = np.asarray(grid)
    if g.shape[0] != world.size or g.shape[1] != world.size:
        raise MapMismatch(f"map is {world.size}x{world.size} cells, grid is {g.shape[1]}x{g.shape[0]}")
    gw = set(grid_walls(g))
    mw = set(world.walls)
    if gw != mw:
        extra, missing = sorted(mw - gw), sorted(gw - mw)
        raise MapMismatch(f"map and grid disagree on {len(extra) + len(missing)} wall cells "
                          f"(map only: {extra[:5]}, grid only: {missing[:5]})")
