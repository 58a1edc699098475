"""Predicate schema and task spaces of the Fetch family (PickAndPlace, PickAndPlace2), declared once.

Units are metres, metres per second and the world frame of the MJCF scene (envs/fetch/assets):
x points away from the camera side of the table, z up, the table top is at z = 0.40 and spans
x 1.05-1.55, y 0.40-1.10. Velocities are physical (m/s), not the observation's dt-scaled values.
The target domain lists the targets a task space has: (green,) for PickAndPlace, (green, yellow)
for PickAndPlace2, so `target_pos[GREEN]` or `target_pos[task.target_color]` index it.
"""

from __future__ import annotations

from mrbt_jax.schema import Domain, Predicate, TaskSpace, make_schema, register_task_space

#: action order of the discrete Fetch action space (docs/reference.md)
ACTIONS = ("+x", "-x", "+y", "-y", "+z", "-z", "open", "close")
MOVE_ACTIONS = ACTIONS[:6]
OPEN, CLOSE = 6, 7

TARGET_COLORS = ("green", "yellow")

#: success tolerance per axis between block and mission target (m)
GOAL_TOLERANCE = 0.05


def fetch_schema(target_colors: tuple[str, ...]):
    # high: a block knocked off the table edge rolls past the workspace (seen: x 1.61)
    pos = dict(kind="float", low=0.0, high=3.0)
    preds = [
        Predicate("grip_pos", dims=(3,), doc="gripper grip point (between the fingertips), world frame (m); "
                  "the grip stays inside the workspace x 1.10-1.50, y 0.45-1.05, z 0.42-0.95", **pos),
        Predicate("grip_vel", "float", dims=(3,), doc="grip point linear velocity (m/s)"),
        Predicate("finger_width", "float", doc="gap between the two fingers (m): 0.10 fully open, 0.0 fully closed "
                  "on nothing, about 0.05 while closed on the block", low=0.0, high=0.1),
        Predicate("gripper_closed", "bool", doc="the persistent gripper command is 'close' (set by close, "
                  "cleared by open)"),
        Predicate("block_pos", dims=(3,), doc="block centre, world frame (m); the block is a 0.05 m cube resting "
                  "at z = 0.425 on the table", **pos),
        Predicate("block_vel", "float", dims=(3,), doc="block centre linear velocity (m/s)"),
        Predicate("block_held", "bool", doc="the gripper is closed and the block sits between the fingers: "
                  "gripper_closed, |block_pos - grip_pos| <= 0.02 on each axis and 0.04 <= finger_width <= 0.06"),
        Predicate("target_pos", dims=("target", 3), doc="position of each target (m); on the table (z = 0.425) or "
                  "up to 0.45 m above it", **pos),
    ]
    return make_schema(preds, [Domain("target", tuple(target_colors))])


def _goal(target: str) -> str:
    return " and ".join(f"abs(block_pos[{i}] - target_pos[{target}][{i}]) <= {GOAL_TOLERANCE}" for i in range(3))


_DESCRIPTION = (
    "A gripper above a table (MuJoCo, Fetch-like) must pick up a 0.05 m block and move it to {what}. "
    "Actions: +x/-x/+y/-y/+z/-z shift the gripper's mocap target by 0.025 m (the soft weld moves the grip "
    "about 0.015-0.017 m per action, see envs/fetch/grip_step.json), open/close set a persistent gripper "
    "command. Success when the block is within 0.05 m of the {which} target on each axis. 100 steps.")

PICKANDPLACE = register_task_space(TaskSpace(
    name="pickandplace",
    template="pick up and move the block to the target location",
    task_vars={},
    schema=fetch_schema(("green",)),
    actions=ACTIONS,
    goal=_goal("GREEN"),
    description=_DESCRIPTION.format(what="the green target", which="green"),
))

PICKANDPLACE2 = register_task_space(TaskSpace(
    name="pickandplace2",
    template="pick up and move the block to the {target_color} target location",
    task_vars={"target_color": "target"},
    schema=fetch_schema(TARGET_COLORS),
    actions=ACTIONS,
    goal=_goal("task.target_color"),
    description=_DESCRIPTION.format(what="one of two targets (green, yellow) named by the mission",
                                    which="mission's"),
))
