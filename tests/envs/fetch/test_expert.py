"""The scripted expert solves both Fetch task spaces (C engine, 200 episodes each, deterministic)."""

import numpy as np
import pytest

from envs.fetch.expert import run_expert_cengine


@pytest.mark.parametrize("name", ["pickandplace", "pickandplace2"])
def test_expert_success_at_least_95_percent(name):
    result = run_expert_cengine(name, 200, seed=11)
    rate = result["success"].mean()
    assert rate >= 0.95, f"{name}: expert success {rate:.3f}"
    assert np.all(result["steps"][result["success"]] <= 100)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pickandplace", "pickandplace2"])
def test_expert_success_large_and_stochastic(name):
    det = run_expert_cengine(name, 1000, seed=12)
    assert det["success"].mean() >= 0.95
    stoch = run_expert_cengine(name, 1000, seed=13, stochastic=True)
    # the reactive expert re-grasps a dropped block; the stochastic variant costs it some episodes
    assert stoch["success"].mean() >= 0.8
