"""experiments.run_outputs: the summary and the plot come from the metrics in memory, and agree
with what experiments.plots reads back from the metrics.csv written from the same arrays."""

import numpy as np

from experiments import plots
from experiments.run_outputs import LOSS_KEYS, final_eval, last_success, window_counts, write_metrics_csv

LABELS = [("rbt", 3), ("rbt", 4), ("mrbt", 3), ("mrbt", 4)]
WINDOW = 2048


def _metrics(updates=6, windows=2, seed=0):
    rng = np.random.default_rng(seed)
    episodes = rng.integers(0, 9, (len(LABELS), updates, windows))
    successes = rng.binomial(episodes, np.linspace(0.1, 0.95, updates)[None, :, None])
    m = {"episodes": episodes, "successes": successes,
         "return_sum": successes * 1.5, "length_sum": episodes * 40.0}
    m.update({k: rng.normal(size=(len(LABELS), updates)) for k in LOSS_KEYS})
    return m


def _plain(counts):
    return {a: {s: dict(ws) for s, ws in seeds.items()} for a, seeds in counts.items()}


def test_the_counts_in_memory_are_the_counts_metrics_csv_holds(tmp_path):
    m = _metrics()
    write_metrics_csv(tmp_path / "metrics.csv", LABELS, m, WINDOW)
    in_memory = window_counts(LABELS, m, WINDOW)
    assert _plain(plots.read_window_counts(tmp_path / "metrics.csv")) == in_memory
    assert in_memory["mrbt"][4][11] == (12 * WINDOW, int(m["episodes"][3, 5, 1]), int(m["successes"][3, 5, 1]))
    from_csv = plots.first_reach(tmp_path / "metrics.csv", 0.5, smooth=3, min_episodes=4)
    assert plots.first_reach_in(plots.curves_from_counts(in_memory, smooth=3, min_episodes=4), 0.5) == from_csv
    assert set(from_csv) == {"rbt", "mrbt"}


def test_last_success_and_final_eval_by_hand():
    m = {"episodes": np.array([[[2, 2]], [[0, 4]]]), "successes": np.array([[[1, 2]], [[0, 1]]])}
    labels = [("mrbt", 0), ("mrbt", 1)]
    assert last_success(m, labels, ["mrbt"], last_windows=2) == {"mrbt": (3 / 4 + 1 / 4) / 2}
    ev = {"success_rate": np.array([0.5, 1.0]), "unfinished": np.array([1, 0]), "mean_length": np.array([9.0, 7.0])}
    out = final_eval(ev, labels, ["mrbt"], episodes=2, greedy=False)
    assert out["per_ablation"]["mrbt"] == {"mean": 0.75, "std": 0.25, "seeds": 2}
    assert out["per_run"][0] == {"ablation": "mrbt", "seed": 0, "success_rate": 0.5, "unfinished": 1,
                                 "mean_length": 9.0}
