"""Pooled success curves and the first-reach step, on hand-made metrics (experiments.plots)."""

import csv

import numpy as np

from experiments.plots import first_reach, load_curves

FIELDS = ["ablation", "seed", "window", "env_steps", "episodes", "successes"]


def _write(path, windows):
    """windows: list of (episodes, successes) for one seed of ablation "mrbt", 2048 steps each."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        for i, (ep, su) in enumerate(windows):
            w.writerow({"ablation": "mrbt", "seed": 0, "window": i, "env_steps": 2048 * (i + 1),
                        "episodes": ep, "successes": su})


def test_pools_need_min_episodes_so_censored_early_successes_do_not_count(tmp_path):
    # 8 envs that all started together: a few quick successes end early, the other episodes
    # all time out together in window 4; afterwards 8 episodes end per window, 7 of them successes
    windows = [(1, 1), (1, 1), (0, 0), (1, 1), (5, 0)] + [(8, 7)] * 6
    _write(tmp_path / "m.csv", windows)
    steps, rates = load_curves(tmp_path / "m.csv", smooth=2)["mrbt"]
    # pooled pairs by hand: (1/1), (2/2), (1/1), (1/1), (1/6), (7/13), (14/16), ...
    np.testing.assert_allclose(rates[0], [1, 1, 1, 1, 1 / 6, 7 / 13, 14 / 16, 14 / 16, 14 / 16, 14 / 16, 14 / 16])
    _, strict = load_curves(tmp_path / "m.csv", smooth=2, min_episodes=8)["mrbt"]
    assert np.isnan(strict[0, :5]).all()  # fewer than 8 ended episodes in those pools
    np.testing.assert_allclose(strict[0, 5:], rates[0, 5:])
    assert first_reach(tmp_path / "m.csv", 0.8, smooth=2) == {"mrbt": 2048}  # the censored artefact
    assert first_reach(tmp_path / "m.csv", 0.8, smooth=2, min_episodes=8) == {"mrbt": 2048 * 7}
    assert first_reach(tmp_path / "m.csv", 0.95, smooth=2, min_episodes=8) == {"mrbt": None}
