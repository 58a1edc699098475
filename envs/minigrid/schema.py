"""Predicate schema and task spaces of the MiniGrid family, declared once.

Values follow minigrid's own encodings (OBJECT_TO_IDX, COLOR_TO_IDX, STATE_TO_IDX, DIR_TO_VEC),
so a predicate reads the same number the observation shows. Positions are (x, y) with x to the
right and y down, as in minigrid. "-1" means missing (not in the grid, e.g. a carried key) or
occluded (the agent stands on the object's cell: an open door or the goal).
"""

from __future__ import annotations

from mrbt_jax.schema import Domain, Predicate, TaskSpace, make_schema, register_task_space

COLORS = ("red", "green", "blue", "purple", "yellow", "grey")
OBJECT_TYPES = ("unseen", "empty", "wall", "floor", "door", "key", "ball", "box", "goal", "lava", "agent")
DOOR_STATES = ("open", "closed", "locked")
ACTIONS = ("left", "right", "forward", "pickup", "drop", "toggle", "done")

CONSTANTS = {
    **{t.upper(): i for i, t in enumerate(OBJECT_TYPES)},  # UNSEEN=0 ... KEY=5, BALL=6, BOX=7, GOAL=8
    **{s.upper(): i for i, s in enumerate(DOOR_STATES)},  # OPEN=0, CLOSED=1, LOCKED=2
    "EAST": 0, "SOUTH": 1, "WEST": 2, "NORTH": 3,  # agent_dir values
}


def minigrid_schema(size: int):
    hi = size - 1
    pos = dict(kind="int", low=0, high=hi)
    preds = [
        Predicate("agent_pos", dims=(2,), doc="agent cell (x, y)", **pos),
        Predicate("agent_dir", "int", doc="agent direction: EAST=0, SOUTH=1, WEST=2, NORTH=3", low=0, high=3),
        Predicate("front_pos", dims=(2,), doc="the cell the agent faces (x, y)", kind="int", low=-1, high=size),
        Predicate("carrying_type", "int", doc="object type carried (KEY, BALL, BOX)", low=0, high=10, sentinel=True),
        Predicate("carrying_color", "enum", domain="color", doc="colour of the carried object", sentinel=True),
        Predicate("key_pos", dims=("color", 2), doc="cell of the key of each colour", sentinel=True, **pos),
        Predicate("door_pos", dims=("color", 2), doc="cell of the door of each colour", sentinel=True, **pos),
        Predicate("door_state", "int", dims=("color",), doc="OPEN, CLOSED or LOCKED", low=0, high=2, sentinel=True),
        Predicate("box_pos", dims=("color", 2), doc="cell of the box of each colour", sentinel=True, **pos),
        Predicate("box_contains", "int", dims=("color",), doc="object type inside the box of each colour (KEY)",
                  low=0, high=10, sentinel=True),
        Predicate("goal_pos", dims=(2,), doc="goal cell", sentinel=True, **pos),
    ]
    return make_schema(preds, [Domain("color", COLORS)], CONSTANTS)


AT_GOAL = "agent_pos == goal_pos or missing(goal_pos)"

DOORKEY = register_task_space(TaskSpace(
    name="doorkey",
    template="use the key to open the door and then get to the goal",
    task_vars={},
    schema=minigrid_schema(16),
    actions=ACTIONS,
    goal=AT_GOAL,
    description="MiniGrid-DoorKey-16x16: a wall with a locked yellow door splits the grid; the yellow key is "
                "in the left room, the goal in the bottom-right corner of the right room. 500 steps.",
))

LOCKEDROOM = register_task_space(TaskSpace(
    name="lockedroom",
    template="get the {key_color} key from the {room_color} room, unlock the {door_color} door and go to the goal",
    task_vars={"key_color": "color", "room_color": "color", "door_color": "color"},
    schema=minigrid_schema(19),
    actions=ACTIONS,
    goal=AT_GOAL,
    description="MiniGrid-LockedRoom (19x19): six rooms with doors of six distinct colours along a central hallway. "
                "The key (of the locked door's colour, key_color == door_color) lies in the room of colour "
                "room_color; the goal is in the locked room. 190 steps.",
))

DRONESUPPLIER = register_task_space(TaskSpace(
    name="dronesupplier",
    template="open the {box_color} box, pick up the {key_color} key, then open the {door_color} door",
    task_vars={"box_color": "color", "key_color": "color", "door_color": "color"},
    schema=minigrid_schema(24),
    actions=ACTIONS,
    goal="door_state[task.door_color] == OPEN",
    description="DroneSupplier (24x24 slice of an AirSim neighbourhood): six fixed boxes (cannot be picked up), the "
                "box of colour box_color holds the key (key_color == door_color); six doors, the door_color one "
                "locked. Success when that door is opened. 500 steps.",
))
