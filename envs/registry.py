"""`envs.make(name, stochastic=False, **kw)`: the environment constructors by task-space name.

A plain dict of constructors; other families add their entries (e.g. the Fetch package adds
'pickandplace' and 'pickandplace2' with `register_env`).
"""

from __future__ import annotations

from typing import Callable


def _doorkey(stochastic=False, **kw):
    from envs.minigrid.doorkey import DoorKey

    return DoorKey(stochastic=stochastic, **kw)


def _lockedroom(stochastic=False, **kw):
    from envs.minigrid.lockedroom import LockedRoom

    return LockedRoom(stochastic=stochastic, **kw)


def _dronesupplier(stochastic=False, **kw):
    from envs.minigrid.dronesupplier import DroneSupplier

    return DroneSupplier(stochastic=stochastic, **kw)


#: name -> constructor(stochastic=False, **kw)
ENVS: dict[str, Callable] = {
    "doorkey": _doorkey,          # kw: size (5..16, default 16), max_steps
    "lockedroom": _lockedroom,    # kw: max_steps
    "dronesupplier": _dronesupplier,  # kw: max_steps
}


def register_env(name: str, constructor: Callable) -> None:
    ENVS[name] = constructor


def make(name: str, stochastic: bool = False, **kw):
    """Build the environment of task space `name`; unknown names and arguments raise clearly."""
    if name not in ENVS:
        raise KeyError(f"unknown environment {name!r}; known: {', '.join(sorted(ENVS))}")
    try:
        return ENVS[name](stochastic=stochastic, **kw)
    except TypeError as e:
        raise TypeError(f"envs.make({name!r}): {e}") from None
