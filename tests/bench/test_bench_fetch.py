"""experiments.bench_fetch: argument checks (the MJX timing itself needs an accelerator to mean anything)."""

from __future__ import annotations

import pytest

from experiments import bench_fetch


@pytest.mark.parametrize("argv, message", [
    (["--engine", "c", "--trace", "/tmp/x"], "--trace is for --engine mjx"),
    (["--engine", "mjx", "--envs", "0"], "--envs needs positive integers"),
])
def test_bad_arguments_are_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        bench_fetch.main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err
