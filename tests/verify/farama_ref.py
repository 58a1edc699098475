"""Test helpers: Farama minigrid (the reference) <-> the symbolic models' variables.

Nothing here uses the Z3 encoding to compute expected values: states and predicates are read
off Farama's grid directly, as the schema documents them.
"""

from __future__ import annotations

import numpy as np
import z3
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Box, Door, Goal, Key, Wall
from minigrid.minigrid_env import MiniGridEnv

from envs.minigrid import schema as mg
from verify import minigrid_model as mm

SENT = -1
DOOR_STATE = {"open": 0, "closed": 1, "locked": 2}


def door_state_name(d: Door) -> str:
    return "open" if d.is_open else ("locked" if d.is_locked else "closed")


def cells(env):
    g = env.unwrapped.grid
    for y in range(g.height):
        for x in range(g.width):
            o = g.get(x, y)
            if o is not None:
                yield x, y, o


def farama_predicates(env) -> dict:
    """The schema's labelling view computed from a Farama env (row-major first match)."""
    u = env.unwrapped
    ax, ay = (int(v) for v in u.agent_pos)
    nc = len(mg.COLORS)
    out = {
        "agent_pos": [ax, ay], "agent_dir": int(u.agent_dir),
        "front_pos": [ax + mm.DIR_VEC[u.agent_dir][0], ay + mm.DIR_VEC[u.agent_dir][1]],
        "carrying_type": mg.OBJECT_TYPES.index(u.carrying.type) if u.carrying else SENT,
        "carrying_color": mg.COLORS.index(u.carrying.color) if u.carrying else SENT,
        "key_pos": [[SENT, SENT] for _ in range(nc)], "door_pos": [[SENT, SENT] for _ in range(nc)],
        "door_state": [SENT] * nc, "box_pos": [[SENT, SENT] for _ in range(nc)], "box_contains": [SENT] * nc,
        "goal_pos": [SENT, SENT],
    }
    seen = set()
    for x, y, o in cells(env):
        if (x, y) == (ax, ay):
            continue  # occluded
        c = mg.COLORS.index(o.color)
        if (o.type, c) in seen:
            continue
        seen.add((o.type, c))
        if o.type == "key":
            out["key_pos"][c] = [x, y]
        elif o.type == "door":
            out["door_pos"][c] = [x, y]
            out["door_state"][c] = DOOR_STATE[door_state_name(o)]
        elif o.type == "box":
            out["box_pos"][c] = [x, y]
            out["box_contains"][c] = mg.OBJECT_TYPES.index(o.contains.type) if o.contains is not None else SENT
        elif o.type == "goal" and out["goal_pos"] == [SENT, SENT]:
            out["goal_pos"] = [x, y]
    return out


# -- Farama env -> model variables --------------------------------------------------------------

def door_slots(m: mm.MiniGridModel, env) -> list:
    """(x, y, Door) in the model's slot order (doors never move)."""
    u = env.unwrapped
    doors = [(x, y, o) for x, y, o in cells(env) if o.type == "door"]
    if isinstance(m, mm.DoorKeyModel):
        return [doors[0]]
    if isinstance(m, mm.LockedRoomModel):
        _, _, rooms = m.room_geometry()
        by_pos = {(x, y): (x, y, o) for x, y, o in doors}
        return [by_pos[(r[0], r[1])] for r in rooms]
    if isinstance(m, mm.DroneSupplierModel):
        where = {id(o): (x, y, o) for x, y, o in doors}
        return [where[id(d)] for d in u.doors]
    raise TypeError(type(m))


def farama_state(m: mm.MiniGridModel, env, slots) -> dict:
    """Concrete state in the format of verify.counterexample's decoded `state`."""
    u = env.unwrapped
    st = {"agent_pos": [int(u.agent_pos[0]), int(u.agent_pos[1])], "agent_dir": int(u.agent_dir),
          "doors": [{"pos": [x, y], "color": d.color, "state": door_state_name(d)} for x, y, d in slots]}
    key = None
    if u.carrying is not None and u.carrying.type == "key":
        key = {"pos": None, "color": u.carrying.color, "carried": True, "in_box": False}
    for x, y, o in cells(env):
        if o.type == "key":
            key = {"pos": [x, y], "color": o.color, "carried": False, "in_box": False}
        if o.type == "box" and o.contains is not None and o.contains.type == "key":
            key = {"pos": [x, y], "color": o.contains.color, "carried": False, "in_box": True}
    if key is not None:
        st["key"] = key
    if m.boxes:
        present = {(x, y) for x, y, o in cells(env) if o.type == "box"}
        st["boxes"] = [{"pos": [b.x, b.y], "color": mg.COLORS[b.color], "present": (b.x, b.y) in present}
                       for b in m.boxes]
    goals = [(x, y) for x, y, o in cells(env) if o.type == "goal"]
    if goals:
        st["goal"] = list(goals[0])
    return st


def pin_state(m: mm.MiniGridModel, t: int, st: dict) -> list:
    s = m.states[t]
    bv = mm.bv
    c = [s.ax == bv(st["agent_pos"][0]), s.ay == bv(st["agent_pos"][1]), s.dir == bv(st["agent_dir"], 2)]
    for j, d in enumerate(st["doors"]):
        c.append(s.door[j] == bv(DOOR_STATE[d["state"]], 2))
    for b, box in enumerate(st.get("boxes", [])):
        c.append(s.box[b] == box["present"])
    k = st.get("key")
    if k is not None:
        c += [s.carried == k["carried"], s.inbox == k["in_box"]]
        if not k["carried"]:
            c += [s.kx == bv(k["pos"][0]), s.ky == bv(k["pos"][1])]
    return c


def pin_static(m: mm.MiniGridModel, env, slots) -> list:
    """Reset parameters of the model equal to the Farama episode's."""
    u = env.unwrapped
    bv = mm.bv
    c = []
    for j, (x, y, d) in enumerate(slots):
        md = m.doors[j]
        c += [md.x == bv(x), md.y == bv(y), md.color == bv(mg.COLORS.index(d.color))]
    st = farama_state(m, env, slots)
    if isinstance(m, mm.DoorKeyModel):
        c.append(m.split == bv(slots[0][0]))
    if isinstance(m, mm.LockedRoomModel):
        locked = next(r for r, (_, _, d) in enumerate(slots) if d.is_locked)
        _, _, rooms = m.room_geometry()
        kx, ky = st["key"]["pos"]
        key_room = next(r for r, g in enumerate(rooms) if g[2] <= kx <= g[3] and g[4] <= ky <= g[5])
        c += [m.locked_room == bv(locked), m.key_room == bv(key_room)]
    if isinstance(m, mm.DroneSupplierModel):
        c.append(m.key_box == bv(int(u.mission_region)))
    if m.goal is not None and "goal" in st:
        c += [m.goal[0] == bv(st["goal"][0]), m.goal[1] == bv(st["goal"][1])]
    if m.key_color is not None and "key" in st:
        c.append(m.key_color == bv(mg.COLORS.index(st["key"]["color"])))
    return c


def pin_task(m: mm.MiniGridModel, env) -> list:
    """Task variables from the mission string's colour words, in template order."""
    words = [w.strip(",.") for w in env.unwrapped.mission.split()]
    colours = [w for w in words if w in mg.COLORS]
    names = list(m.space.task_vars)
    if isinstance(m, mm.LockedRoomModel):  # "get the {key} key from the {room} room, unlock the {door} door"
        order = ["key_color", "room_color", "door_color"]
    else:  # "open the {box} box, pick up the {key} key, then open the {door} door"
        order = ["box_color", "key_color", "door_color"]
    if not names:
        return []
    return [m.task_vars[n] == mm.bv(mg.COLORS.index(c)) for n, c in zip(order, colours)]


# -- decoded state -> Farama env ------------------------------------------------------------------

class ReplayEnv(MiniGridEnv):
    """A Farama env whose reset reproduces a decoded initial state exactly."""

    def __init__(self, traj: dict, box_cls=Box):
        self.traj, self.box_cls = traj, box_cls
        super().__init__(mission_space=MissionSpace(mission_func=lambda: "replay"), grid_size=traj["size"],
                         max_steps=10_000)

    def _gen_grid(self, width, height):
        st = self.traj["steps"][0]["state"]
        self.grid = Grid(width, height)
        for x, y in self.traj["walls"]:
            self.grid.set(x, y, Wall())
        if "goal" in st:
            self.grid.set(*st["goal"], Goal())
        self.doors = []
        for d in st["doors"]:
            door = Door(d["color"], is_open=d["state"] == "open", is_locked=d["state"] == "locked")
            self.grid.set(*d["pos"], door)
            door.cur_pos = tuple(d["pos"])
            self.doors.append(door)
        key = st.get("key")
        for b in st.get("boxes", []):
            if b["present"]:
                contains = Key(key["color"]) if key and key["in_box"] and key["pos"] == b["pos"] else None
                self.grid.set(*b["pos"], self.box_cls(b["color"], contains=contains))
        if key and not key["in_box"] and not key["carried"]:
            self.grid.set(*key["pos"], Key(key["color"]))
        self.agent_pos = tuple(st["agent_pos"])
        self.agent_dir = st["agent_dir"]
        self.mission = "replay"


def same_state(a: dict, b: dict) -> list[str]:
    """Differences between two decoded states (key position ignored while carried)."""
    diffs = []
    for k in ("agent_pos", "agent_dir"):
        if a[k] != b[k]:
            diffs.append(f"{k}: {a[k]} != {b[k]}")
    for j, (da, db) in enumerate(zip(a["doors"], b["doors"])):
        if da != db:
            diffs.append(f"door {j}: {da} != {db}")
    ka, kb = a.get("key"), b.get("key")
    if ka and kb:
        for f in ("carried", "in_box", "color"):
            if ka[f] != kb[f]:
                diffs.append(f"key {f}: {ka[f]} != {kb[f]}")
        if not ka["carried"] and ka["pos"] != kb["pos"]:
            diffs.append(f"key pos: {ka['pos']} != {kb['pos']}")
    for j, (ba, bb) in enumerate(zip(a.get("boxes", []), b.get("boxes", []))):
        if ba["present"] != bb["present"]:
            diffs.append(f"box {j}: {ba} != {bb}")
    return diffs


def random_actions(rng: np.random.Generator, n: int) -> list[int]:
    # more forward moves and interactions than uniform, so short episodes touch objects
    p = np.array([0.17, 0.17, 0.34, 0.1, 0.06, 0.13, 0.03])
    return [int(a) for a in rng.choice(7, size=n, p=p / p.sum())]


def solve(constraints, timeout_ms: int = 60_000):
    s = z3.SolverFor("QF_FD")
    s.set("timeout", timeout_ms)
    s.add(constraints)
    return s, s.check()
