"""`reset_chunk=` of experiments.run: how many finished envs the auto-reset resets per pass. It only
changes the speed: runs with every setting must write the same metrics, and a resumed run keeps
its own setting unless the command gives another."""

import csv

import pytest
import yaml

from experiments.config import ConfigError, resolve_config
from experiments.run import main, prepare
from experiments.study import build_study
from tests.training.test_run_cli import TOY
from tests.training.toy_envs import corridor_spec


@pytest.mark.parametrize("text", ["0", "-3", "true", "1.5", "fast", "[2]", "''", "{a: 1}"])
def test_bad_reset_chunk_is_refused_naming_the_key(text):
    with pytest.raises(ConfigError, match=r"^reset_chunk must be 'auto', a positive int or null, got "):
        resolve_config(["config=lockedroom", f"reset_chunk={text}"])


@pytest.mark.parametrize("text, value", [("auto", "auto"), ("1", 1), ("64", 64), ("null", None), ("~", None)])
def test_reset_chunk_reaches_the_auto_reset(text, value):
    cfg = resolve_config(TOY + ["ablation=task", f"reset_chunk={text}"])  # task: no spec needed
    assert cfg["reset_chunk"] == value
    assert build_study(cfg, 1).env.reset_chunk == value
    assert resolve_config(TOY)["reset_chunk"] == "auto"


def test_every_reset_chunk_trains_the_same_curve_and_resume_keeps_it(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    base = TOY + [f"spec={spec}", "seeds=2", "total_steps=4096", "checkpoints=2", f"out={tmp_path}"]
    runs = {chunk: main(base + [f"reset_chunk={chunk}", f"name=chunk-{chunk}"]) for chunk in ("auto", "null")}
    metrics = {chunk: (run / "metrics.csv").read_text() for chunk, run in runs.items()}
    assert metrics["null"] == metrics["auto"]
    with open(runs["auto"] / "metrics.csv") as f:
        assert sum(float(r["episodes"]) for r in csv.DictReader(f)) > 0  # episodes ended: resets happened
    for chunk, run in runs.items():
        assert (run / "final_eval.json").read_text() == (runs["auto"] / "final_eval.json").read_text()
    # resume: the run's own reset_chunk unless the command gives one (it may: results do not change)
    cfg, _, _ = prepare([f"resume={runs['null']}", "progress=false"])
    assert cfg["reset_chunk"] is None
    cfg, _, _ = prepare([f"resume={runs['null']}", "progress=false", "reset_chunk=4"])
    assert cfg["reset_chunk"] == 4
    with pytest.raises(ConfigError, match="reset_chunk must be"):
        prepare([f"resume={runs['null']}", "reset_chunk=0"])
