"""MuJoCo Fetch task spaces PickAndPlace and PickAndPlace2 (discrete actions), on MJX and MuJoCo's C engine.

Importing this package registers the task spaces `pickandplace` and `pickandplace2`. Modules:
schema (predicates, task spaces), model (MJCF scene and state layout), core (engine-neutral
actions, sampling, observation, predicates, success), env (MJX environment), hostenv (C engine
from inside jit, for CPU training), cengine (C-engine batch for CPU tests and baselines), expert
(scripted jittable policy), render (RGB frames, GIFs), measure_grip_step (writes grip_step.json).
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


ENGINES = ("auto", "mjx", "c")


def resolve_engine(engine: str) -> str:
    """"auto": MJX where JAX has an accelerator, the C engine on a CPU (where MJX runs about
    1,000x slower than the C engine for this scene)."""
    if engine not in ENGINES:
        raise ValueError(f"engine={engine!r}: expected one of {', '.join(ENGINES)}")
    if engine != "auto":
        return engine
    import jax

    return "c" if jax.default_backend() == "cpu" else "mjx"


def make(name: str, *, stochastic: bool = False, engine: str = "auto", goal_obs: bool = False):
    """The environment of a Fetch task space (pickandplace | pickandplace2): on MJX (`engine="mjx"`,
    for accelerators), on MuJoCo's C engine through a host callback (`engine="c"`, for CPUs), or
    whichever suits the default JAX backend (`engine="auto"`).
    `goal_obs=True` appends the mission target's position to the observation (3 values; a
    deviation from the paper's layout, for PickAndPlace2's mission-conditioning study)."""
    if not isinstance(goal_obs, bool):
        raise ValueError(f"goal_obs={goal_obs!r}: expected true or false")
    engine = resolve_engine(engine)
    if engine == "mjx":
        from envs.fetch.env import FetchEnv

        return FetchEnv(name, stochastic=stochastic, goal_obs=goal_obs)
    if engine == "c":
        from envs.fetch.hostenv import HostFetchEnv

        return HostFetchEnv(name, stochastic=stochastic, goal_obs=goal_obs)
    raise AssertionError(engine)


def _register():
    from envs.registry import register_env

    for name in ("pickandplace", "pickandplace2"):
        register_env(name, lambda stochastic=False, engine="auto", goal_obs=False, _name=name:
                     make(_name, stochastic=stochastic, engine=engine, goal_obs=goal_obs))


_register()
