"""Seed comparisons (experiments.compare_seeds) on hand-made run folders, against hand-computed
pools and a Welch test computed from its textbook formula with a numerically integrated t density."""

import csv
import json
import math

import numpy as np
import pytest

from experiments.compare_seeds import main, run_stats, welch

FIELDS = ["ablation", "seed", "window", "env_steps", "episodes", "successes", "entropy"]


def _rows(windows, ablation="mrbt", seed=0, step=1000):
    """windows: (episodes, successes, entropy) per window of `step` env steps."""
    return [{"ablation": ablation, "seed": seed, "window": i, "env_steps": step * (i + 1),
             "episodes": e, "successes": s, "entropy": h} for i, (e, s, h) in enumerate(windows)]


def _folder(path, runs, finals=None, outcomes=None):
    path.mkdir()
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        for rows in runs:
            w.writerows(rows)
    if finals is not None:
        (path / "final_eval.json").write_text(json.dumps({"per_run": [
            {"ablation": a, "seed": s, "success_rate": v} for (a, s), v in finals.items()]}))
    if outcomes is not None:
        (path / "fetch_outcomes.json").write_text(json.dumps({"runs": [
            {"ablation": a, "seed": s, "all": {"success": v, "held": h}} for (a, s), (v, h) in outcomes.items()]}))
    return path


WINDOWS = [(0, 0, 2.0), (2, 0, 1.5), (4, 1, 0.4), (0, 0, 0.9), (3, 3, 1.0), (1, 0, 1.1), (5, 4, 1.2), (5, 5, 1.3)]


def test_pools_parts_and_last_windows_by_hand():
    st = run_stats([{k: str(v) for k, v in r.items()} for r in _rows(WINDOWS)], parts=4, last=3)
    # parts of 2,000 steps: windows (1,2) 0/2, (3,4) 1/4, (5,6) 3/4, (7,8) 9/10
    assert st["parts"] == pytest.approx([0.0, 0.25, 0.75, 0.9])
    assert st["last_part"] == pytest.approx(0.9)
    assert st["last_windows"] == pytest.approx((0 + 4 + 5) / (1 + 5 + 5))
    assert (st["min_entropy"], st["min_entropy_step"]) == (pytest.approx(0.4), 3000)
    assert st["first_success_step"] == 3000 and st["successful_windows"] == 4 and st["env_steps"] == 8000
    # a part without ended episodes has no rate, rather than a rate of 0
    st = run_stats([{k: str(v) for k, v in r.items()} for r in _rows([(0, 0, 1.0)] * 2 + WINDOWS[2:])], 4, 5)
    assert st["parts"][0] is None


def _t_sf_by_integration(t, df):
    """P(T > t) for Student's t, from its density integrated on a fine grid."""
    c = math.gamma((df + 1) / 2) / (math.sqrt(df * math.pi) * math.gamma(df / 2))
    x = np.linspace(0.0, abs(t), 400_001)
    y = c * (1 + x**2 / df) ** (-(df + 1) / 2)
    return 0.5 - float(np.sum((y[1:] + y[:-1]) * np.diff(x)) / 2)


def test_welch_matches_the_textbook_formula():
    x, y = [0.24, 0.25, 0.15, 0.16], [0.05, 0.12, 0.00, 0.13]
    vx, vy = np.var(x, ddof=1) / 4, np.var(y, ddof=1) / 4
    t = (np.mean(x) - np.mean(y)) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx**2 / 3 + vy**2 / 3)
    w = welch(x, y)
    assert w["t"] == pytest.approx(t) and w["df"] == pytest.approx(df)
    assert w["p"] == pytest.approx(2 * _t_sf_by_integration(t, df), abs=1e-6)
    assert welch(y, x)["t"] == pytest.approx(-t) and welch(y, x)["p"] == pytest.approx(w["p"])
    assert welch([0.1], y)["p"] is None and "2 seeds" in welch([0.1], y)["why"]
    assert welch([0.1, 0.1], [0.2, 0.2])["why"] == "no variance in either group"


def test_main_groups_runs_of_several_folders_and_ablations(tmp_path, capsys):
    one = _folder(tmp_path / "one", [_rows(WINDOWS, "mrbt", 0), _rows(WINDOWS[::-1], "rbt", 0)],
                  finals={("mrbt", 0): 0.5, ("rbt", 0): 0.1},
                  outcomes={("mrbt", 0): (0.4, 0.9), ("rbt", 0): (0.2, 0.5)})
    two = _folder(tmp_path / "two", [_rows(WINDOWS[:4] + WINDOWS[:4], "mrbt", 1), _rows(WINDOWS, "rbt", 1)],
                  finals={("mrbt", 1): 0.3, ("rbt", 1): 0.0})  # no fetch_outcomes.json: outcomes absent, not 0
    out = tmp_path / "cmp.json"
    res = main([f"a={one},{two}", "ablation_a=mrbt", f"b={one},{two}", "ablation_b=rbt", "last=2", f"out={out}"])
    assert [(r["ablation"], r["seed"]) for r in res["runs_a"]] == [("mrbt", 0), ("mrbt", 1)]
    assert [(r["ablation"], r["seed"]) for r in res["runs_b"]] == [("rbt", 0), ("rbt", 1)]
    assert res["a"]["final"] == {"mean": pytest.approx(0.4), "std": pytest.approx(0.1), "n": 2}
    assert res["a"]["outcome_success"]["n"] == 1 and res["runs_a"][1]["outcome_success"] is None
    # mrbt seed 1's last two windows are (4, 1) and (0, 0): 1/4; seed 0's (5, 4), (5, 5): 9/10
    assert [r["last_windows"] for r in res["runs_a"]] == pytest.approx([0.9, 0.25])
    assert res["welch_a_minus_b"]["final"]["t"] == pytest.approx(welch([0.5, 0.3], [0.1, 0.0])["t"])
    assert res["welch_a_minus_b"]["outcome_success"]["p"] is None
    assert json.loads(out.read_text())["a"]["final"]["mean"] == pytest.approx(0.4)
    printed = capsys.readouterr().out
    assert "Welch t = " in printed and str(two) in printed


@pytest.mark.parametrize("argv, message", [
    (["a=x", "b=y", "seeds=4"], "unknown key 'seeds'; valid keys: a, b, ablation_a"),
    (["a=x"], "missing b=; valid keys"),
    (["a=x", "b=y", "parts=0"], "parts must be a positive int"),
    (["a=x", "b=y", "last=five"], "last must be a positive int"),
    (["a", "b=y"], "is not key=value"),
])
def test_bad_arguments_are_named(argv, message):
    with pytest.raises(SystemExit, match=message):
        main(argv)


def test_bad_folders_are_named(tmp_path):
    with pytest.raises(SystemExit, match="no metrics.csv"):
        main([f"a={tmp_path}", f"b={tmp_path}"])
    _folder(tmp_path / "empty", [])
    with pytest.raises(SystemExit, match="has no training windows"):
        main([f"a={tmp_path / 'empty'}", f"b={tmp_path / 'empty'}"])
    f = _folder(tmp_path / "f", [_rows(WINDOWS, "mrbt", 0)])
    with pytest.raises(SystemExit, match=r"no runs of ablation 'rbt' \(it has mrbt\)"):
        main([f"a={f}", f"b={f}", "ablation_b=rbt"])


def test_outcomes_labelled_with_another_seed_are_matched_in_order_and_said(tmp_path, capsys):
    # folders trained before seed labels followed `seed=`: metrics say seed 0, fetch_outcomes seed 1
    f = _folder(tmp_path / "old", [_rows(WINDOWS, "mrbt", 0)], finals={("mrbt", 0): 0.2},
                outcomes={("mrbt", 1): (0.3, 0.8)})
    res = main([f"a={f}", f"b={f}"])
    assert res["runs_a"][0]["outcome_success"] == pytest.approx(0.3)
    assert "matched in order" in capsys.readouterr().out
    g = _folder(tmp_path / "other", [_rows(WINDOWS, "mrbt", 0)], outcomes={("rbt", 0): (0.3, 0.8)})
    res = main([f"a={g}", f"b={g}"])
    assert res["runs_a"][0]["outcome_success"] is None
    assert "has no entry for some runs" in capsys.readouterr().out
