"""Step parity with Farama minigrid: Farama episodes (Farama's own generator, many seeds) imported
into the JAX state and replayed action by action; every step must give the identical observation
image, direction, agent position, carried object, reward (1e-6), terminated and truncated."""

import numpy as np
import pytest
from minigrid.envs.doorkey import DoorKeyEnv
from minigrid.envs.lockedroom import LockedRoomEnv

from envs.minigrid.doorkey import DoorKey
from envs.minigrid.lockedroom import LockedRoom
from mg_helpers import run_parity


def _coverage(fars):
    acts = np.concatenate([f["action"] for f in fars])
    return {
        "steps": len(acts),
        "successes": sum(bool(f["terminated"][-1]) for f in fars),
        "truncations": sum(bool(f["truncated"][-1]) for f in fars),
        "pickups_held": sum(int(np.sum(np.diff(f["carrying"][:, 0].astype(int)) != 0)) for f in fars),
    }


@pytest.mark.parametrize("size,n", [(5, 40), (6, 30), (8, 20), (16, 12)])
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


@pytest.mark.slow
@pytest.mark.parametrize("size,n", [(5, 300), (6, 300), (8, 200), (16, 100)])
def test_doorkey_step_parity_sweep(size, n):
    env = DoorKey(size=size)
    for eps in (0.1, 0.5, 1.0):
        run_parity(env, lambda: DoorKeyEnv(size=size, max_steps=env.max_steps), range(1000, 1000 + n), eps=eps)


@pytest.mark.slow
def test_lockedroom_step_parity_sweep():
    env = LockedRoom()
    for eps in (0.1, 0.5, 1.0):
        run_parity(env, LockedRoomEnv, range(1000, 1300), eps=eps)
