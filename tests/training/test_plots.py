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
    assert np.isnan(strict[0, :4]).all()  # fewer than 8 ended episodes in all windows so far
    # window 4: its 2-window pool holds 6 episodes, so it reaches back to window 0 (8 episodes:
    # every env's first one, 3 of them successes)
    assert strict[0, 4] == 3 / 8
    np.testing.assert_allclose(strict[0, 5:], rates[0, 5:])
    assert first_reach(tmp_path / "m.csv", 0.8, smooth=2) == {"mrbt": 2048}  # the censored artefact
    assert first_reach(tmp_path / "m.csv", 0.8, smooth=2, min_episodes=8) == {"mrbt": 2048 * 7}
    assert first_reach(tmp_path / "m.csv", 0.95, smooth=2, min_episodes=8) == {"mrbt": None}


def test_pool_widens_until_it_holds_one_episode_per_env(tmp_path):
    # many envs, 2048-step windows: 2 ended episodes per window (1 success) except a time-out
    # burst of 30 failures every 20 windows; a plain 10-window pool never holds 32 episodes
    # outside the bursts, so it would be NaN there (an empty curve)
    windows = [(30, 0) if i % 20 == 19 else (2, 1) for i in range(60)]
    _write(tmp_path / "m.csv", windows)
    _, rates = load_curves(tmp_path / "m.csv", smooth=10, min_episodes=32)["mrbt"]
    r = rates[0]
    assert np.isnan(r[:15]).all()  # 30 episodes in windows 0-14
    assert r[15] == 16 / 32  # windows 0-15: 32 episodes, 16 successes
    assert r[19] == 9 / 48  # the burst window: its plain 10-window pool (windows 10-19) holds 48
    assert r[25] == 9 / 48  # windows 16-25 still hold the burst
    assert r[35] == 16 / 32  # windows 26-35 hold 20 episodes: the pool reaches back to window 20
    # every later window: the shortest pool of >= 10 windows holding >= 32 episodes, by a loop
    ep, su = np.array(windows, float).T
    for i in range(20, 60):
        k = 10
        while ep[i - k + 1:i + 1].sum() < 32:
            k += 1
        np.testing.assert_allclose(r[i], su[i - k + 1:i + 1].sum() / ep[i - k + 1:i + 1].sum())
    assert not np.isnan(r[15:]).any()
