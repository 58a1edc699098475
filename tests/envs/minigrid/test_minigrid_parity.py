"""Step parity with Farama minigrid: Farama episodes (Farama's own generator, many seeds) imported
into the JAX state and replayed action by action; every step must give the identical observation
image, direction, agent position, carried object, reward (1e-6), terminated and truncated."""

import numpy as np
import pytest
from mg_helpers import run_parity
from minigrid.envs.doorkey import DoorKeyEnv
from minigrid.envs.lockedroom import LockedRoomEnv

from envs.minigrid.doorkey import DoorKey
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.farama import StochasticKeyDrop
from envs.minigrid.farama_dronesupplier import DroneSupplierEnv
from envs.minigrid.lockedroom import LockedRoom


def _coverage(fars):
    acts = np.concatenate([f["action"] for f in fars])
    return {
        "steps": len(acts),
        "successes": sum(bool(f["terminated"][-1]) for f in fars),
        "truncations": sum(bool(f["truncated"][-1]) for f in fars),
        "pickups_held": sum(int(np.sum(np.diff(f["carrying"][:, 0].astype(int)) != 0)) for f in fars),
    }


@pytest.mark.parametrize("size,n", [(5, 40), (16, 12)])
def test_doorkey_step_parity(size, n):
    env = DoorKey(size=size)
    fars, jxs = run_parity(env, lambda: DoorKeyEnv(size=size, max_steps=env.max_steps), range(n))
    cov = _coverage(fars)
    assert cov["successes"] > 0 and cov["truncations"] > 0 and cov["pickups_held"] > 0, cov
    # the task goal formula holds exactly when the episode ends at the goal
    for f, j in zip(fars, jxs):
        k = len(f["action"])
        np.testing.assert_array_equal(j["success"][:k], f["terminated"])


def test_lockedroom_step_parity():
    env = LockedRoom()
    fars, jxs = run_parity(env, LockedRoomEnv, range(30))
    cov = _coverage(fars)
    assert cov["successes"] > 0 and cov["truncations"] > 0 and cov["pickups_held"] > 0, cov
    for f, j in zip(fars, jxs):
        k = len(f["action"])
        np.testing.assert_array_equal(j["success"][:k], f["terminated"])


def test_dronesupplier_step_parity():
    env = DroneSupplier()
    fars, jxs = run_parity(env, DroneSupplierEnv, range(12))
    cov = _coverage(fars)
    assert cov["successes"] > 0 and cov["truncations"] > 0 and cov["pickups_held"] > 0, cov
    for f, j in zip(fars, jxs):
        k = len(f["action"])
        np.testing.assert_array_equal(j["success"][:k], f["terminated"])


def _uniform_draws(seed, horizon):
    return np.random.default_rng(seed + 31337).random(horizon)


@pytest.mark.parametrize("name", ["doorkey5", "lockedroom", "dronesupplier"])
def test_stochastic_step_parity_with_injected_draws(name):
    """Both implementations drop the carried object by the same rule given the same draws."""
    if name == "doorkey5":
        env, make, n = DoorKey(size=5, stochastic=True), lambda: DoorKeyEnv(size=5, max_steps=250), 30
    elif name == "lockedroom":
        env, make, n = LockedRoom(stochastic=True), LockedRoomEnv, 20
    else:
        env, make, n = DroneSupplier(stochastic=True), DroneSupplierEnv, 8
    fars, _ = run_parity(env, lambda: StochasticKeyDrop(make()), range(n), eps=(0.1, 0.3), draws_fn=_uniform_draws)
    assert sum(int(f["dropped"].sum()) for f in fars) > 0


@pytest.mark.slow
def test_dronesupplier_step_parity_sweep():
    run_parity(DroneSupplier(), DroneSupplierEnv, range(1000, 1100))


@pytest.mark.slow
def test_stochastic_step_parity_sweep():
    env = LockedRoom(stochastic=True)
    run_parity(env, lambda: StochasticKeyDrop(LockedRoomEnv()), range(2000, 2200), draws_fn=_uniform_draws)
    env = DroneSupplier(stochastic=True)
    run_parity(env, lambda: StochasticKeyDrop(DroneSupplierEnv()), range(2000, 2060), draws_fn=_uniform_draws)


@pytest.mark.slow
@pytest.mark.parametrize("size,n", [(5, 200), (6, 200), (7, 150), (8, 150), (12, 80), (16, 60)])
def test_doorkey_step_parity_sweep(size, n):
    env = DoorKey(size=size)
    run_parity(env, lambda: DoorKeyEnv(size=size, max_steps=env.max_steps), range(1000, 1000 + n))


@pytest.mark.slow
def test_lockedroom_step_parity_sweep():
    run_parity(LockedRoom(), LockedRoomEnv, range(1000, 1300))
