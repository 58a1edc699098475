"""experiments.parallel: runs side by side on pinned cores, skipped when finished, resumed from
their checkpoints, stopped at a time limit; bad jobs files are one-line usage errors."""

import json
import os

import pytest
import yaml

from experiments.parallel import Job, main, parse_cores, prune, read_jobs, to_start
from mrbt_jax.cli import UsageError
from tests.training.toy_envs import corridor_spec

TOY = "env=tests.training.toy_envs:KeyCorridor eval_episodes=8 seeds=1 checkpoints=2"


def _jobs(tmp_path, lines):
    f = tmp_path / "jobs.txt"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.slow
def test_runs_finish_then_are_skipped_and_a_stopped_run_resumes(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    out = tmp_path / "res"
    jobs = _jobs(tmp_path, ["# two toy runs, one core each",
                            f"a {TOY} spec={spec} total_steps=4096 seed=0",
                            f"b {TOY} spec={spec} total_steps=4096 seed=1  # trailing comment"])
    cores = "1" if len(os.sched_getaffinity(0)) < 2 else "2"
    assert main([f"jobs={jobs}", f"out={out}", f"cores={cores}", "prune=latest"]) == 0
    for name, seed in (("a", 0), ("b", 1)):
        final = json.loads((out / name / "final_eval.json").read_text())
        assert final["per_run"][0]["seed"] == seed
        # pruned to the final policy: the one checkpoint left is the last update's
        ppo = yaml.safe_load((out / name / "config.yaml").read_text())["ppo"]
        steps = json.loads((out / name / "summary.json").read_text())["env_steps_per_run"]
        last = steps // (ppo["num_envs"] * ppo["num_steps"])
        assert [p.name for p in (out / name / "checkpoints").iterdir()] == [f"{last:08d}"]
        assert "run folder" in (out / "logs" / f"{name}.log").read_text()
    before = (out / "a" / "final_eval.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main([f"jobs={jobs}", f"out={out}", f"cores={cores}"]) == 0
    assert "done before" in capsys.readouterr().out
    assert (out / "a" / "final_eval.json").stat().st_mtime_ns == before

    # a run stopped by the time limit before its first checkpoint: status 3, then it starts anew
    slow = _jobs(tmp_path, [f"c {TOY} spec={spec} total_steps=4096"])
    assert main([f"jobs={slow}", f"out={out}", "cores=1", "time_limit=0.5"]) == 3
    assert "stopped" in capsys.readouterr().out
    assert main([f"jobs={slow}", f"out={out}", "cores=1"]) == 0
    assert (out / "c" / "final_eval.json").exists()

    # a run with a checkpoint and no final evaluation resumes from it
    (out / "c" / "final_eval.json").unlink()
    assert main([f"jobs={slow}", f"out={out}", "cores=1"]) == 0
    assert "resumed from" in (out / "logs" / "c.log").read_text()


def test_prune_latest_keeps_each_runs_newest_complete_checkpoint(tmp_path):
    def folder(name, steps, finished):
        run = tmp_path / name
        for step, complete in steps:
            (run / "checkpoints" / f"{step:08d}").mkdir(parents=True)
            if complete:
                (run / "checkpoints" / f"{step:08d}" / "metrics.npz").write_bytes(b"")
        if finished:
            (run / "final_eval.json").write_text("{}")
        return run

    def left(run):
        return sorted(p.name for p in (run / "checkpoints").iterdir())

    finished = folder("finished", [(5, True), (10, True)], True)
    prune(finished)
    assert left(finished) == ["00000010"]  # the final policy stays for evaluate / fetch_outcomes
    # a checkpoint cut off while being written (no metrics.npz) is not the one to resume from
    stopped = folder("stopped", [(5, True), (10, True), (15, False)], False)
    prune(stopped)
    assert left(stopped) == ["00000010"]
    unsaved = folder("unsaved", [(5, False)], False)
    prune(unsaved)
    assert left(unsaved) == []
    prune(tmp_path / "never_started")  # no folder: nothing to do


def test_finished_runs_are_skipped_and_the_time_limit_stops_the_rest(tmp_path, capsys):
    out = tmp_path / "res"
    (out / "done").mkdir(parents=True)
    (out / "done" / "final_eval.json").write_text("{}")
    jobs = _jobs(tmp_path, ["done config=lockedroom", f"slow {TOY} total_steps=4096"])
    assert main([f"jobs={jobs}", f"out={out}", "cores=1", "time_limit=0.5"]) == 3
    table = capsys.readouterr().out
    assert "done before" in table and "stopped" in table
    assert not (out / "slow" / "final_eval.json").exists()


def test_sigint_stops_the_runs_like_the_time_limit_and_restores_the_handler(tmp_path, capsys):
    import signal
    import threading

    before = signal.getsignal(signal.SIGINT)
    jobs = _jobs(tmp_path, [f"slow {TOY} total_steps=4096"])
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        assert main([f"jobs={jobs}", f"out={tmp_path / 'res'}", "cores=1"]) == 3
    finally:
        timer.cancel()
    table = capsys.readouterr().out
    assert "stopping on signal SIGINT" in table and "stopped" in table
    assert signal.getsignal(signal.SIGINT) is before


def test_a_failing_run_is_status_1(tmp_path):
    jobs = _jobs(tmp_path, ["bad env=no_such_env total_steps=4096"])
    assert main([f"jobs={jobs}", f"out={tmp_path / 'res'}", "cores=1"]) == 1
    assert "error:" in (tmp_path / "res" / "logs" / "bad.log").read_text()


@pytest.mark.parametrize("lines, message", [
    ([], "no runs in the file"),
    (["a config=lockedroom", "a config=doorkey"], r"jobs.txt:2: run name 'a' appears twice"),
    (["a/b config=lockedroom"], "letters, digits"),
    (["a config=lockedroom name=x"], r"jobs.txt:1: name= is set by experiments.parallel"),
    (["a config=lockedroom resume=results/x"], "resume= is set by"),
    (["a lockedroom"], r"'lockedroom' is not key=value"),
    (["a config='lockedroom"], "jobs.txt:1: No closing quotation"),
])
def test_bad_jobs_files(tmp_path, lines, message):
    with pytest.raises(UsageError, match=message):
        read_jobs(_jobs(tmp_path, lines))


def test_bad_arguments(tmp_path):
    jobs = _jobs(tmp_path, ["a config=lockedroom"])
    with pytest.raises(UsageError, match="no such file"):
        main([f"jobs={tmp_path / 'missing.txt'}"])
    for arg, message in (("time_limit=nan", "time_limit must be a finite number"),
                         ("time_limit=-1", "time_limit=-1"), ("prune=all", "prune"),
                         ("cores=0", "cores"), ("cores=100000", "usable cores"),
                         ("status_every=0", "status_every"), ("colors=2", "unknown key"),
                         ("accelerator_runs=0", "accelerator_runs"), ("cores_per_run=0", "cores_per_run"),
                         ("cores_per_run=100000", "more than the")):
        with pytest.raises(UsageError, match=message):
            main([f"jobs={jobs}", arg, f"out={tmp_path / 'res'}"])
    with pytest.raises(UsageError, match="out is empty; give the path to write to"):
        main([f"jobs={jobs}", "out="])  # would put the runs and logs/ into the working directory
    allowed = sorted(os.sched_getaffinity(0))
    assert parse_cores("all") == allowed and parse_cores("1") == allowed[:1]
    assert parse_cores(f"{allowed[0]}-{allowed[0]}") == [allowed[0]]
    with pytest.raises(UsageError, match="no usable core"):
        parse_cores("100000-100001")


def test_accelerator_marker_is_parsed(tmp_path):
    jobs = read_jobs(_jobs(tmp_path, ["g @accelerator config=pickandplace seeds=4", "c config=lockedroom"]))
    assert [(j.name, j.accelerator, j.args) for j in jobs] == [
        ("g", True, ["config=pickandplace", "seeds=4"]), ("c", False, ["config=lockedroom"])]


def test_scheduling_fills_free_cores_and_accelerator_slots_in_file_order():
    jobs = [Job("g1", [], True), Job("c1", []), Job("g2", [], True), Job("c2", []), Job("c3", [])]
    free = [4, 7]
    started = [(j.name, cores) for j, cores in to_start(jobs, free, slots=1)]
    assert started == [("g1", ()), ("c1", (4,)), ("c2", (7,))] and free == []
    for j in jobs[:2] + jobs[3:4]:
        j.state = "running"
    assert to_start(jobs, [], slots=1) == []  # g2 waits for g1's slot, c3 for a core
    jobs[0].state = "finished"
    assert [(j.name, c) for j, c in to_start(jobs, [4], slots=1)] == [("g2", ()), ("c3", (4,))]


def test_scheduling_gives_each_cpu_run_cores_per_run_cores():
    jobs = [Job("c1", []), Job("g1", [], True), Job("c2", []), Job("c3", [])]
    free = [1, 2, 3, 4, 5]
    started = [(j.name, cores) for j, cores in to_start(jobs, free, slots=1, per_run=2)]
    assert started == [("c1", (1, 2)), ("g1", ()), ("c2", (3, 4))] and free == [5]
    for j in jobs[:3]:
        j.state = "running"
    assert to_start(jobs, free, slots=1, per_run=2) == []  # c3 waits: one core free, two needed
    assert [(j.name, c) for j, c in to_start(jobs, free + [9], slots=1, per_run=2)] == [("c3", (5, 9))]


def test_shipped_study_files_are_valid_runs():
    """Every line of experiments/studies/*.jobs is a valid experiments.run config."""
    from pathlib import Path

    from experiments.config import resolve_config
    files = sorted((Path(__file__).resolve().parents[2] / "experiments" / "studies").glob("*.jobs"))
    assert files
    for f in files:
        for job in read_jobs(f):
            cfg = resolve_config(job.args)
            # names are the run ids of docs/results/runs.csv: <device>-<config>-<ablation>...
            device = "gpu" if job.accelerator else "cpu"
            assert job.name.startswith(f"{device}-{cfg['config']}-{cfg['ablation']}-"), job.name
            if device == "cpu":
                assert job.name.endswith(f"-seed{cfg['seed']}") and cfg["env_kwargs"]["engine"] == "c", job.name
                assert f"-{cfg['total_steps'] // 1_000_000}m-" in job.name, job.name
