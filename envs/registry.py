"""`envs.make(name, stochastic=False, **kw)`: the environment constructors by task-space name.

Options are keyword-only: `make("doorkey", 5)` would otherwise bind 5 to `stochastic` and build a
stochastic 16x16 DoorKey.

A plain dict of constructors; other families add their entries (e.g. the Fetch package adds
'pickandplace' and 'pickandplace2' with `register_env`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np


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


def make(name: str, *args, stochastic: bool = False, **kw):
    """Build the environment of task space `name`; unknown names and arguments raise clearly."""
    if args:
        raise TypeError(f"envs.make({name!r}, {', '.join(map(repr, args))}): options are keyword-only, "
                        f"e.g. envs.make({name!r}, stochastic=True, max_steps=100)")
    if not isinstance(stochastic, (bool, np.bool_)):  # "maybe" or 5 is no setting, not True
        raise TypeError(f"envs.make({name!r}): stochastic must be True or False, got {stochastic!r}")
    if name not in ENVS:
        raise KeyError(f"unknown environment {name!r}; known: {', '.join(sorted(ENVS))}")
    try:
        return ENVS[name](stochastic=stochastic, **kw)
    except TypeError as e:
        raise TypeError(f"envs.make({name!r}): {e}") from None
