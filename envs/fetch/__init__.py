"""MuJoCo Fetch task spaces PickAndPlace and PickAndPlace2 (discrete actions), on MJX and MuJoCo's C engine.

Importing this package registers the task spaces `pickandplace` and `pickandplace2`. Modules:
schema (predicates, task spaces), model (MJCF scene and state layout), core (engine-neutral
actions, sampling, observation, predicates, success), env (MJX environment), cengine (C-engine
batch for CPU tests and baselines), expert (scripted jittable policy), render (RGB frames, GIFs),
measure_grip_step (writes grip_step.json).
"""

import json as _json
import os as _os

from envs.fetch.schema import ACTIONS, PICKANDPLACE, PICKANDPLACE2  # noqa: F401  (registers the task spaces)

with open(_os.path.join(_os.path.dirname(__file__), "grip_step.json")) as _f:
    _GRIP = _json.load(_f)

#: measured grip displacement (m) per move action in a run of identical moves (commanded 0.025 m)
GRIP_STEP: float = _GRIP["grip_step"]
#: measured displacement of the first move from rest (m)
GRIP_FIRST_STEP: float = _GRIP["first_move_min"]


def make(name: str, stochastic: bool = False):
    """The MJX environment of a Fetch task space (pickandplace | pickandplace2)."""
    from envs.fetch.env import FetchEnv

    return FetchEnv(name, stochastic=stochastic)


def _register():
    from envs.registry import register_env

    for name in ("pickandplace", "pickandplace2"):
        register_env(name, lambda stochastic=False, _name=name: make(_name, stochastic=stochastic))


_register()
