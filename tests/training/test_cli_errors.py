"""Bad input to the command-line tools ends in one "error: ..." line (SystemExit), never in a
traceback from deep inside JAX, and nothing is trained or written first. A bad command line (a
key, a value) is a usage error and a bad input file or folder an input error: exit status 2 for
both (mrbt_jax.cli), leaving status 1 to work that failed."""

from __future__ import annotations

import pytest

from experiments import evaluate
from experiments import run as run_cli
from mrbt_jax.cli import UsageError
from verify import run as verify_cli
from verify import stochastic_search


def _exit_message(fn, argv) -> str:
    with pytest.raises(SystemExit) as e:
        fn(argv)
    assert isinstance(e.value, UsageError), f"{type(e.value).__name__}: {e.value.code!r}"  # InputError is one
    assert e.value.code == 2
    return str(e.value)


@pytest.mark.parametrize("argv, message", [
    (["ppo.lr=x"], "lr must be a number (got 'x')"),
    (["ppo.num_envs=2.5"], "num_envs must be an int"),
    (["ppo.gamma=2"], "gamma must be in [0, 1]"),
    (["env_kwargs.foo=1"], "env_kwargs.foo: env lockedroom has no such option"),
    (["env_kwargs.goal_obs=true"], "env_kwargs.goal_obs: env lockedroom has no such option"),  # Fetch only
    (["env_kwargs.engine=c"], "env_kwargs.engine: env lockedroom has no such option"),
    (["ppo.mission_encoding=words"], "mission_encoding must be one of auto, onehot, embedding"),
    (["spec=/nonexistent/spec.yaml"], "spec: file not found: /nonexistent/spec.yaml"),
])
def test_run_rejects_bad_values(tmp_path, argv, message):
    msg = _exit_message(run_cli.main, ["config=lockedroom", f"out={tmp_path}", "progress=false", *argv])
    assert msg.startswith("error: ") and message in msg
    assert not any(tmp_path.iterdir())  # no run folder was started


@pytest.mark.parametrize("argv, message", [
    (["env_kwargs.engine=warp"], "env_kwargs.engine='warp': expected one of auto, mjx, c"),
    (["env_kwargs.goal_obs=2"], "env_kwargs.goal_obs=2: expected true or false"),
])
def test_run_names_the_env_option_a_fetch_env_rejects(tmp_path, argv, message):
    msg = _exit_message(run_cli.main, ["config=pickandplace", f"out={tmp_path}", "progress=false", *argv])
    assert msg.startswith("error: ") and message in msg, msg
    assert not any(tmp_path.iterdir())


def test_run_rejects_a_malformed_spec_file(tmp_path):
    bad = tmp_path / "spec.yaml"
    bad.write_text("- just\n- a list\n")
    msg = _exit_message(run_cli.main, ["config=lockedroom", f"spec={bad}", f"out={tmp_path / 'runs'}"])
    assert "expected a mapping at the top level" in msg
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("tool, argv, message", [
    (evaluate.main, ["run=/nonexistent/run"], "not a run folder of experiments.run (no config.yaml)"),
    (evaluate.main, ["run=.", "episodes=0"], "episodes must be a positive int, got '0'"),
    (evaluate.main, ["run=.", "greedy=maybe"], "greedy must be true or false, got 'maybe'"),
    (evaluate.main, ["run=.", "gif_run=-1"], "gif_run must be an int >= 0"),
    (evaluate.main, ["run=.", "masks=some"], "masks='some'; valid: run, mrbt, none"),
    (verify_cli.main, ["env=lockedroom"], "unknown key 'env'; valid keys: config, spec"),
    (verify_cli.main, ["config=lockedroom", "horizon=abc"], "horizon must be an int, got 'abc'"),
    (verify_cli.main, ["config=lockedroom", "timeout_s=soon"], "timeout_s must be a number, got 'soon'"),
    (stochastic_search.main, ["env=nosuch"], "unknown environment 'nosuch'"),
    (stochastic_search.main, ["env=doorkey", "seeds=x"], "seeds must be a comma list of ints"),
    (stochastic_search.main, ["env=doorkey", "ablation=foo"], "ablation='foo'; valid: task, procedure, rbt, mrbt"),
    (stochastic_search.main, ["env=lockedroom", "spec=/nonexistent.yaml"], "spec: file not found"),
], ids=lambda x: x.__module__ if callable(x) else None)
def test_tools_reject_bad_values(tool, argv, message):
    assert message in _exit_message(tool, argv)


def test_verify_rejects_a_malformed_spec_file(tmp_path):
    bad = tmp_path / "spec.yaml"
    bad.write_text("task_space: [unclosed\n")
    assert _exit_message(verify_cli.main, [f"spec={bad}"]).startswith("error: ")
