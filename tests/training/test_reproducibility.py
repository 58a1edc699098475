"""reproducible=true: the deterministic GPU flags reach XLA before its backend starts, and run
folders say whether a run repeats bit for bit."""

import yaml

from experiments import reproducibility as rep
from experiments.config import ConfigError, resolve_config


def test_request_adds_the_flags_once_before_the_backend_starts(monkeypatch):
    monkeypatch.setattr(rep, "backend_started", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    rep.request(False)
    assert rep.os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/x"
    rep.request(True)
    rep.request(True)
    assert rep.os.environ["XLA_FLAGS"].split() == ["--xla_dump_to=/tmp/x", *rep.GPU_FLAGS]
    assert rep.bit_identical("gpu").startswith("expected: gpu with deterministic ops")


def test_request_after_a_gpu_backend_started_is_an_error(monkeypatch):
    import jax
    import pytest

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setattr(rep, "backend_started", lambda: True)
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    with pytest.raises(RuntimeError, match="xla_gpu_deterministic_ops=true"):
        rep.request(True)
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    rep.request(True)  # XLA:CPU is deterministic already: nothing to ask for
    assert "XLA_FLAGS" not in rep.os.environ


def test_run_folders_say_whether_runs_repeat(monkeypatch):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert rep.bit_identical("cpu").startswith("yes")
    assert rep.bit_identical("gpu").startswith("no: gpu") and "reproducible=true" in rep.bit_identical("gpu")


def test_reproducible_is_a_boolean_key():
    assert resolve_config(["config=lockedroom", "reproducible=true"])["reproducible"] is True
    assert resolve_config(["config=lockedroom"])["reproducible"] is False
    import pytest

    with pytest.raises(ConfigError, match="reproducible must be true or false"):
        resolve_config(["config=lockedroom", "reproducible=maybe"])


def test_a_run_records_bit_identical(tmp_path):
    from experiments.run import main
    from tests.training.toy_envs import corridor_spec

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    run = main(["env=tests.training.toy_envs:KeyCorridor", "progress=false", "eval_episodes=4", f"spec={spec}",
                "seeds=1", "total_steps=2048", "checkpoints=1", f"out={tmp_path}", "name=r", "reproducible=true"])
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["config"]["reproducible"] is True and saved["bit_identical"].startswith("yes")
    assert yaml.safe_load((run / "summary.json").read_text())["bit_identical"].startswith("yes")
