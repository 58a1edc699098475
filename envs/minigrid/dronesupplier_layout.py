"""DroneSupplier's fixed layout, read from the shipped drone_supplier.json (obstacles, boxes, agent
start; docs/reference.md "DroneSupplier") and turned into integer rectangles once, for both the JAX
env and the Farama reference."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

from envs.minigrid.schema import COLORS

#: the layout file that ships with the package
LAYOUT_PATH = Path(__file__).with_name("drone_supplier.json")


@dataclasses.dataclass(frozen=True)
class DroneSupplierLayout:
    size: int
    obstacles: tuple[tuple[int, int], ...]           # wall cells (x, y)
    box_cells: tuple[tuple[int, int], ...]           # box of region i (colour COLORS[box_colors[i]])
    box_colors: tuple[int, ...]
    door_rects: tuple[tuple[int, int, int, int], ...]  # region i: x0, y0, x1, y1 (exclusive ends)
    agent_pos: tuple[int, int]
    agent_dir: int
    max_steps: int


def _door_rect(row, col, size, rows, cols):
    """The door rectangle of a region: top = (int(col*cw)+2, int(row*ch)+2), size = (cw-2, ch-2)
    with cw = (size-2)/cols, ch = (size-2)/rows. minigrid's place_obj draws
    np_random.integers(top, top + size), and numpy truncates the float upper bound, so the
    exclusive end is floor(top + size)."""
    cw, ch = (size - 2) / cols, (size - 2) / rows
    x0, y0 = int(col * cw) + 2, int(row * ch) + 2
    return x0, y0, math.floor(x0 + cw - 2), math.floor(y0 + ch - 2)


@functools.lru_cache(maxsize=None)
def load_layout(path: str | None = None) -> DroneSupplierLayout:
    p = Path(path) if path else LAYOUT_PATH
    d = json.loads(p.read_text())
    size = int(d["size"])
    rows, cols = int(d["regions"]["rows"]), int(d["regions"]["cols"])
    boxes = sorted(d["boxes"], key=lambda b: b["region"])
    if [b["region"] for b in boxes] != list(range(rows * cols)):
        raise ValueError(f"{p}: expected one box per region 0..{rows * cols - 1}")
    rects = tuple(_door_rect(r // cols, r % cols, size, rows, cols) for r in range(rows * cols))
    return DroneSupplierLayout(
        size=size,
        obstacles=tuple((int(x), int(y)) for x, y in d["obstacle_cells_xy"]),
        box_cells=tuple((int(b["cell_xy"][0]), int(b["cell_xy"][1])) for b in boxes),
        box_colors=tuple(COLORS.index(b["colour"]) for b in boxes),
        door_rects=rects,
        agent_pos=tuple(int(v) for v in d["agent_start"]["cell_xy"]),
        agent_dir=int(d["agent_start"]["direction"]),
        max_steps=int(d["max_steps"]),
    )
