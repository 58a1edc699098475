"""experiments.report on a hand-made run folder: its rows, statistics computed by hand, the
rounding rule, seed labels of old folders, add= idempotence, tables, figures and bad input."""

from __future__ import annotations

import csv
import gzip
import json
import shutil

import pytest
import yaml

from experiments import report

# (episodes, successes, entropy) per 1,000-step window; the last quarter is windows 7 and 8
WINDOWS = {0: [(0, 0, 2.0), (2, 0, 1.5), (4, 1, 0.4), (0, 0, 0.9), (3, 3, 1.0), (1, 0, 1.1), (5, 4, 1.2), (5, 5, 1.3)],
           1: [(1, 0, 2.0), (2, 1, 1.9), (2, 2, 1.8), (2, 2, 1.7), (2, 2, 1.6), (2, 2, 1.5), (4, 3, 1.4), (4, 4, 0.3)]}
# float32 values of 78/100 and 79/100, as final_eval.json stores them
FINALS = {0: 0.7799999713897705, 1: 0.7900000214576721}


def make_run_folder(path, seed_labels=(0, 1), config_seed=0, ablation="mrbt"):
    path.mkdir(parents=True)
    cfg = {"config": "lockedroom", "env": "lockedroom", "stochastic": False, "env_kwargs": {}, "spec": None,
           "ablation": ablation, "total_steps": 2000000, "seeds": len(seed_labels), "seed": config_seed,
           "preset": "fast", "ppo": {"norm_adv": True}, "eval_episodes": 100}
    ppo = {"total_steps": 2000000, "num_envs": 2, "num_steps": 500, "minibatch_size": 512, "update_epochs": 4,
           "norm_adv": True, "window": 1000}
    (path / "config.yaml").write_text(yaml.safe_dump({"config": cfg, "seeds": len(seed_labels),
                                                      "device": "gpu (NVIDIA H100 80GB HBM3)", "ppo": ppo,
                                                      "spec": "experiments/specs/lockedroom.yaml"}))
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["ablation", "seed", "window", "env_steps", "episodes", "successes", "success_rate",
                    "mean_return", "mean_length", "entropy"])
        for slot, label in enumerate(seed_labels):
            for i, (e, s, h) in enumerate(WINDOWS[slot]):
                w.writerow([ablation, label, i, 1000 * (i + 1), e, s, s / e if e else "", 0.5 if e else "", 10, h])
    (path / "final_eval.json").write_text(json.dumps({"episodes_per_run": 100, "greedy": False, "per_run": [
        {"ablation": ablation, "seed": label, "success_rate": FINALS[slot], "unfinished": 0, "mean_length": 50.0}
        for slot, label in enumerate(seed_labels)]}))
    (path / "summary.json").write_text(json.dumps({"device": "gpu (NVIDIA H100 80GB HBM3)", "num_runs": 2,
                                                   "compile_s": 1.0, "train_s": 2.0, "wall_s": 4.0,
                                                   "env_steps_per_s": 8000.0}))
    return path


def rows_of(data):
    with open(data / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_rounding_is_half_away_from_zero_on_exact_values():
    assert report.rounded(0.785) == "0.79"  # float 0.785 is 0.78499999...: the shortest repr is what is meant
    assert report.rounded(0.125) == "0.13" and report.rounded(-0.125) == "-0.13"
    assert report.rounded(report.exact_rate(0.7975000023841858, 10000)) == "0.80"
    assert report.rounded(None) == "-"


def test_converted_rows_match_hand_computed_statistics(tmp_path):
    report.add_runs(tmp_path / "data", [make_run_folder(tmp_path / "run-a")], None)
    rows = rows_of(tmp_path / "data")
    assert [(r["run_id"], r["ablation"], r["seed"]) for r in rows] == [("run-a", "mrbt", "0"), ("run-a", "mrbt", "1")]
    seed0, seed1 = rows
    assert (seed0["final_eval_success"], seed1["final_eval_success"]) == ("0.78", "0.79")
    assert seed0["final_eval_episodes"] == "100" and seed0["env_steps"] == "8000"
    # last quarter = windows at 7,000 and 8,000 steps: (4 + 5) / (5 + 5); (3 + 4) / (4 + 4)
    assert float(seed0["last_quarter_success"]) == pytest.approx(0.9)
    assert float(seed1["last_quarter_success"]) == pytest.approx(7 / 8)
    # last 5 windows: seed 0 (0 + 3 + 0 + 4 + 5) / (0 + 3 + 1 + 5 + 5)
    assert float(seed0["last5_windows_success"]) == pytest.approx(12 / 14)
    assert (seed0["min_entropy"], seed0["min_entropy_steps"]) == ("0.4", "3000")
    assert seed0["device"] == "H100" and seed0["engine"] == "minigrid" and seed0["ppo_overrides"] == ""
    assert (seed0["num_envs"], seed0["num_steps"], seed0["spec"]) == ("2", "500", "lockedroom")
    assert seed0["runs_in_program"] == "2" and seed0["wall_s"] == "4"
    with gzip.open(tmp_path / "data" / "curves.csv.gz", "rt") as f:
        curve = [c for c in csv.DictReader(f) if c["seed"] == "0"]
    assert [int(c["successes"]) for c in curve] == [s for _, s, _ in WINDOWS[0]]  # 8 windows: nothing thinned


def test_curves_are_thinned_by_pooling_windows():
    rows = [{"env_steps": 10 * (i + 1), "episodes": 2, "successes": i % 2, "mean_return": 1.0, "entropy": 1.0}
            for i in range(10)]
    points = report.thinned_curve(rows, max_points=4)  # 3 windows per point
    assert [p["env_steps"] for p in points] == [30, 60, 90, 100]
    assert [(p["episodes"], p["successes"]) for p in points] == [(6, 1), (6, 2), (6, 1), (2, 1)]


def test_old_folders_get_the_prng_seed_not_the_slot(tmp_path):
    # before 381d8f1 a seed=1 seeds=1 run trained PRNG seed 1 and labelled it 0
    folder = make_run_folder(tmp_path / "run-old", seed_labels=(0,), config_seed=1)
    rows, curves = report.read_run_folder(folder)
    assert [r["seed"] for r in rows] == [1] and {c["seed"] for c in curves} == {1}
    # a folder that labels the PRNG seed keeps it
    rows, _ = report.read_run_folder(make_run_folder(tmp_path / "run-new", seed_labels=(1,), config_seed=1))
    assert [r["seed"] for r in rows] == [1]


def test_add_is_idempotent_and_replaces_a_runs_rows(tmp_path):
    data = tmp_path / "data"
    a, b = make_run_folder(tmp_path / "run-a"), make_run_folder(tmp_path / "run-b", ablation="rbt")
    report.add_runs(data, [a, b], None)
    first = ((data / "runs.csv").read_bytes(), (data / "curves.csv.gz").read_bytes())
    report.add_runs(data, [a], None)
    assert ((data / "runs.csv").read_bytes(), (data / "curves.csv.gz").read_bytes()) == first
    # a run folder trained again (one seed now) replaces all of its rows

    shutil.rmtree(a)
    make_run_folder(a, seed_labels=(0,))
    report.add_runs(data, [a], None)
    assert [(r["run_id"], r["seed"]) for r in rows_of(data)] == [("run-a", "0"), ("run-b", "0"), ("run-b", "1")]


def test_tables_and_figures_come_from_the_two_files(tmp_path):
    data = tmp_path / "data"
    report.add_runs(data, [make_run_folder(tmp_path / "run-a")], None)
    # mean of 0.78 and 0.79 is 0.785: half away from zero gives 0.79 (round() on the float gives 0.78)
    assert "| MRBT | 0.79 | 0.78-0.79 | 2 | 0.78, 0.79 | 0.89 |" in report.headline_table(rows_of(data))
    report.main([f"data={data}", f"figures={tmp_path / 'fig'}", f"tables={tmp_path / 't.md'}"])
    assert all((tmp_path / "fig" / n).stat().st_size > 0 for n in ("minigrid.png", "fetch_cengine.png", "finals.png"))
    assert "| LockedRoom |" in (tmp_path / "t.md").read_text()


def test_readme_seed_counts_are_per_ablation_and_dynamics(tmp_path):
    data = tmp_path / "data"
    report.add_runs(data, [make_run_folder(tmp_path / "run-a"), make_run_folder(tmp_path / "run-b", ablation="rbt")],
                    None)
    rows = rows_of(data)
    line = lambda rs: next(x for x in report.readme_table(rs).splitlines() if x.startswith("| LockedRoom |"))  # noqa: E731
    # two seeds each of RBT and MRBT, deterministic only: one count per ablation
    assert line(rows).split(" | ")[3:6] == ["0.79 / -", "0.79 / -", "0/0/2/2"]
    # one stochastic MRBT seed beside them: the counts are given per dynamics, deterministic first
    stochastic = dict(rows[0], run_id="run-c", stochastic="true", config="lockedroom_stochastic")
    assert line(rows + [stochastic]).split(" | ")[3:6] == ["0.79 / -", "0.79 / 0.78", "0/0/2/2 / 0/0/0/1"]


def error_line(capsys, argv) -> str:
    with pytest.raises(SystemExit) as e:
        report.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    return err


def test_bad_input_is_a_one_line_error(tmp_path, capsys):
    assert error_line(capsys, []).startswith("usage: python -m experiments.report")
    assert error_line(capsys, ["colour=red"]) == ("error: unknown key 'colour'; valid keys: "
                                                   "add, command, data, docs, figures, tables")
    missing = tmp_path / "nope"
    assert error_line(capsys, [f"add={missing}", f"data={tmp_path}"]) == f"error: {missing}: no such folder"
    (tmp_path / "empty").mkdir()
    msg = error_line(capsys, [f"add={tmp_path / 'empty'}", f"data={tmp_path}"])
    assert msg.startswith(f"error: {tmp_path / 'empty'}: not a run folder of experiments.run (no config.yaml")
    assert error_line(capsys, ["figures=x", f"data={tmp_path / 'none'}"]).startswith(
        f"error: {tmp_path / 'none' / 'runs.csv'}: no runs")
    assert not (tmp_path / "runs.csv").exists()  # nothing written by a failed add=


def test_docs_blocks_are_refilled_in_place(tmp_path):
    data = tmp_path / "data"
    report.add_runs(data, [make_run_folder(tmp_path / "run-a")], None)
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- report:headline -->\nold table\n<!-- /report:headline -->\nend\n")
    report.main([f"data={data}", f"docs={page}"])
    text = page.read_text()
    assert text.startswith("intro\n<!-- report:headline -->\n| task space |") and text.endswith(
        "<!-- /report:headline -->\nend\n") and "old table" not in text
    report.main([f"data={data}", f"docs={page}"])
    assert page.read_text() == text


def test_ordering_verdicts_follow_welchs_one_sided_test():
    from scipy.stats import ttest_ind

    from experiments.report import ordering_verdict

    better, worse = [0.9, 0.8, 0.85, 0.95], [0.1, 0.3, 0.15, 0.05]
    verdict, p = ordering_verdict(better, worse, ">")
    assert verdict == "holds"
    assert p == pytest.approx(ttest_ind(better, worse, equal_var=False, alternative="greater").pvalue)
    assert ordering_verdict(worse, better, ">")[0] == "fails"
    # ">=" fails only when the other side is significantly above
    assert ordering_verdict(worse, better, ">=")[0] == "fails"
    close = [0.86, 0.9, 0.8, 0.97]
    verdict, p = ordering_verdict(close, better, ">=")
    assert verdict == "holds"
    assert p == pytest.approx(ttest_ind(better, close, equal_var=False, alternative="greater").pvalue)
    assert ordering_verdict([0.5], worse, ">") == ("too few seeds", None)
    # no variance on either side: the means decide
    assert ordering_verdict([0.5, 0.5], [0.0, 0.0], ">") == ("holds", 0.0)
    assert ordering_verdict([0.0, 0.0], [0.0, 0.0], ">") == ("fails", 1.0)
