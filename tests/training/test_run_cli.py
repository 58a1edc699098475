"""experiments.run: config errors, and a run resumed from its checkpoint continues the same curve."""

import shutil

import pytest

from experiments.config import ConfigError, resolve_config
from experiments.run import chunk_size, main

TOY = ["env=tests.training.toy_envs:KeyCorridor", "progress=false", "eval_episodes=16"]


def test_unknown_keys_list_valid_keys():
    with pytest.raises(ConfigError, match=r"unknown key 'ppo.learning_rate'.*valid keys: .*ppo\.lr"):
        resolve_config(["config=lockedroom", "ppo.learning_rate=1"])
    with pytest.raises(ConfigError, match=r"unknown key 'sedes'.*valid keys: .*seeds"):
        resolve_config(["config=lockedroom", "sedes=2"])
    with pytest.raises(ConfigError, match="known configs: .*lockedroom_stochastic"):
        resolve_config(["config=lockedroomm"])
    with pytest.raises(ConfigError, match="valid: task, procedure, rbt, mrbt, all"):
        resolve_config(["config=lockedroom", "ablation=mbrt"])
    with pytest.raises(ConfigError, match="not key=value"):
        resolve_config(["lockedroom"])


def test_configs_have_the_paper_budgets():
    budgets = {"doorkey": 1_000_000, "lockedroom": 2_000_000, "dronesupplier": 2_000_000,
               "pickandplace": 5_000_000, "pickandplace2": 5_000_000}
    for env, steps in budgets.items():
        for suffix, stoch in (("", False), ("_stochastic", True)):
            cfg = resolve_config([f"config={env}{suffix}"])
            assert (cfg["env"], cfg["stochastic"], cfg["total_steps"], cfg["gpu_seeds"]) == (env, stoch, steps, 4)
    cfg = resolve_config(["config=lockedroom", "ablation=all", "ppo.lr=1e-3", "seeds=3"])
    assert (cfg["ablation"], cfg["ppo"]["lr"], cfg["seeds"]) == ("all", 1e-3, 3)


def test_chunk_size():
    assert chunk_size(976, 16) == 61
    assert 976 % chunk_size(976, 16) == 0
    assert chunk_size(7, 16) == 1


@pytest.mark.slow
def test_resume_continues_bit_identically(tmp_path):
    spec = tmp_path / "spec.yaml"
    import yaml

    from tests.training.toy_envs import corridor_spec
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    args = TOY + [f"spec={spec}", "ablation=all", "seeds=1", "total_steps=8192", "checkpoints=2",
                  f"out={tmp_path}", "name=full"]
    full = main(args)
    part = tmp_path / "part"
    shutil.copytree(full, part)
    shutil.rmtree(part / "checkpoints" / "00000004")  # as if killed after the first chunk
    (part / "metrics.csv").unlink()
    resumed = main([f"resume={part}", "progress=false"])
    assert (resumed / "metrics.csv").read_text() == (full / "metrics.csv").read_text()
    assert (resumed / "final_eval.json").read_text() == (full / "final_eval.json").read_text()


def test_output_files_name_the_prng_seed(tmp_path):
    """seed=s seeds=n labels its runs s..s+n-1 (the PRNG seeds), so run folders of separate seeds
    join; each label's training key is the key of that seed."""
    import csv
    import json

    import jax

    from experiments.study import build_study

    spec = tmp_path / "spec.yaml"
    import yaml

    from tests.training.toy_envs import corridor_spec
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    cfg = resolve_config(TOY + [f"spec={spec}", "ablation=all", "seed=5"])
    study = build_study(cfg, 2)
    labels = study.run_labels()
    assert labels == [(a, s) for a in ("task", "procedure", "rbt", "mrbt") for s in (5, 6)]
    keys = jax.random.key_data(study.keys())
    for i, (_, s) in enumerate(labels):
        assert (keys[i] == jax.random.key_data(jax.random.key(s))).all()

    run = main(TOY + [f"spec={spec}", "seed=5", "seeds=2", "total_steps=4096", "checkpoints=1",
                      f"out={tmp_path}", "name=s5", "logger=tensorboard"])
    from tests.training.test_loggers import assert_tensorboard_matches_metrics_csv

    assert_tensorboard_matches_metrics_csv(run, ("mrbt",))  # TensorBoard's scalars are metrics.csv's
    with open(run / "metrics.csv") as f:
        assert {(r["ablation"], r["seed"]) for r in csv.DictReader(f)} == {("mrbt", "5"), ("mrbt", "6")}
    final = json.loads((run / "final_eval.json").read_text())
    assert [r["seed"] for r in final["per_run"]] == [5, 6]
    # the summary, computed from the metrics in memory, says what metrics.csv says
    from experiments.plots import first_reach, run_num_envs

    summary = json.loads((run / "summary.json").read_text())
    reach = {a: None if v is None else v["env_steps"] for a, v in summary["reach_80pct"].items()}
    assert reach == first_reach(run / "metrics.csv", 0.8, smooth=10, min_episodes=run_num_envs(run))


def test_summary_times_the_whole_run_across_resumes(tmp_path):
    """A resumed run's summary.json counts the seconds and steps of every command that made it,
    from the timings each checkpoint keeps; a resume from a checkpoint without them says so."""
    import json

    import yaml

    from experiments.report import program_columns
    from tests.training.toy_envs import corridor_spec
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    full = main(TOY + [f"spec={spec}", "seeds=1", "total_steps=4096", "checkpoints=2",
                       f"out={tmp_path}", "name=full"])
    first = json.loads((full / "checkpoints" / "00000001" / "timings.json").read_text())
    assert first["commands"] == 1 and first["steps_trained"] == 2048 and first["train_s"] > 0
    part = tmp_path / "part"
    shutil.copytree(full, part)
    shutil.rmtree(part / "checkpoints" / "00000002")  # as if killed after the first chunk
    summary = json.loads((main([f"resume={part}", "progress=false"]) / "summary.json").read_text())
    assert summary["commands"] == 2 and summary["timings_complete"] is True
    assert summary["train_s"] > round(first["train_s"], 2) and summary["wall_s"] > first["wall_s"]
    assert summary["env_steps_per_s"] is not None

    (part / "checkpoints" / "00000001" / "timings.json").unlink()  # a checkpoint of older code
    shutil.rmtree(part / "checkpoints" / "00000002")
    summary = json.loads((main([f"resume={part}", "progress=false"]) / "summary.json").read_text())
    assert summary["commands"] == 1 and summary["timings_complete"] is False
    columns = program_columns(summary)
    assert columns["train_s"] is None and columns["wall_s"] is None and columns["compile_s"] is None
    assert columns["env_steps_per_s"] == summary["env_steps_per_s"]
