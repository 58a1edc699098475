"""XLand-MiniGrid and NAVIX rollouts with random actions, in the shape experiments.bench times.

Each `make_*` returns a `Rollout`: `init(key) -> carry` builds `n` envs (vmapped reset),
`run(carry, key) -> (carry, reward_sum)` is `T` steps of `vmap(step)` inside `lax.scan` with
uniform random actions drawn from `key`. The carry holds each library's full timestep
(observation included), so no part of a step can be dead-code eliminated.

Both libraries are imported lazily: `PeerMissing` (an ImportError) names the missing package.
- XLand-MiniGrid (`xminigrid`): 'MiniGrid-DoorKey-16x16', 'MiniGrid-LockedRoom'; its default
  7x7 see-through view; `GymAutoResetWrapper` when autoreset is on.
- NAVIX (`navix`): 'Navix-DoorKey-Random-16x16-v0' (random layouts, as minigrid's DoorKey),
  'Navix-LockedRoom-v0'; its default observation; its built-in autoreset unless disabled.
  NAVIX imports wandb, distrax, rlax and matplotlib (agents, plots) at import time: placeholders
  stand in for whichever is missing (experiments/bench/baselines/placeholders.py).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp

from experiments.bench.baselines.placeholders import import_with_placeholders

XMINIGRID_IDS = {"doorkey": "MiniGrid-DoorKey-16x16", "lockedroom": "MiniGrid-LockedRoom"}
NAVIX_IDS = {"doorkey": "Navix-DoorKey-Random-16x16-v0", "lockedroom": "Navix-LockedRoom-v0"}
NAVIX_PLACEHOLDERS = ("wandb", "wandb.util", "distrax", "rlax", "matplotlib", "matplotlib.pyplot", "PIL", "PIL.Image")


class PeerMissing(ImportError):
    pass


@dataclasses.dataclass(frozen=True)
class Rollout:
    init: Callable  # key -> carry
    run: Callable  # (carry, key) -> (carry, reward_sum)
    meta: dict[str, Any]


def _version(dist: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "unknown"


def random_scan(step_all, num_actions: int, n: int, steps: int, unroll: int = 1):
    """run(carry, key): `steps` steps of step_all(carry, actions, step_key) -> (carry, reward[n]),
    with uniform random actions; every library draws its actions the same way. `unroll` steps
    go into one iteration of the scan's loop (lax.scan's `unroll`), the same for every library."""

    def run(carry, key):
        def body(c, t):
            k_act, k_step = jax.random.split(jax.random.fold_in(key, t))
            actions = jax.random.randint(k_act, (n,), 0, num_actions)
            c, reward = step_all(c, actions, k_step)
            return c, jnp.sum(reward)

        carry, rewards = jax.lax.scan(body, carry, jnp.arange(steps), unroll=unroll)
        return carry, jnp.sum(rewards)

    return run


def load_xminigrid():
    try:
        xm, _ = import_with_placeholders("xminigrid", ["pygame"])
    except ImportError as e:
        raise PeerMissing(f"XLand-MiniGrid skipped: `xminigrid` is not installed ({e}); "
                          "pip install xminigrid==0.9.3") from None
    return xm


def load_navix():
    try:
        nx, placed = import_with_placeholders("navix", NAVIX_PLACEHOLDERS)
    except ImportError as e:
        raise PeerMissing(f"NAVIX skipped: `navix` is not installed ({e}); pip install navix==4.0.0 "
                          "(Python >= 3.12)") from None
    return nx, placed


def make_xminigrid(task: str, n: int, steps: int, autoreset: bool = True, unroll: int = 1) -> Rollout:
    xm = load_xminigrid()
    from xminigrid.wrappers import GymAutoResetWrapper

    env, params = xm.make(XMINIGRID_IDS[task])
    if autoreset:
        env = GymAutoResetWrapper(env)
    num_actions = env.num_actions(params)

    def init(key):
        return jax.vmap(env.reset, in_axes=(None, 0))(params, jax.random.split(key, n))

    def step_all(ts, actions, _key):  # the library keeps its own keys in the state
        ts = jax.vmap(env.step, in_axes=(None, 0, 0))(params, ts, actions)
        return ts, ts.reward

    meta = {"library": "xminigrid", "version": _version("xminigrid"), "env_id": XMINIGRID_IDS[task],
            "observation": f"{int(params.view_size)}x{int(params.view_size)} see-through view",
            "autoreset": "GymAutoResetWrapper" if autoreset else "off"}
    return Rollout(init, random_scan(step_all, num_actions, n, steps, unroll), meta)


def make_navix(task: str, n: int, steps: int, autoreset: bool = True, unroll: int = 1) -> Rollout:
    nx, placed = load_navix()
    env = nx.make(NAVIX_IDS[task], disable_autoreset=not autoreset)
    num_actions = len(env.action_set)

    def init(key):
        return jax.vmap(env.reset)(jax.random.split(key, n))

    def step_all(ts, actions, _key):  # the library keeps its own keys in the state
        ts = jax.vmap(env.step)(ts, actions)
        return ts, ts.reward

    meta = {"library": "navix", "version": _version("navix"), "env_id": NAVIX_IDS[task],
            "observation": "default (" + getattr(env.observation_fn, "__name__", "symbolic") + ")",
            "autoreset": "built-in" if autoreset else "off", "placeholders": placed}
    return Rollout(init, random_scan(step_all, num_actions, n, steps, unroll), meta)
