"""experiments.bench.fetch: argument checks (the MJX timing itself needs an accelerator to mean anything)."""

from __future__ import annotations

import pytest

from experiments.bench import fetch as bench_fetch
from mrbt_jax.cli import run


@pytest.mark.parametrize("argv, message", [
    (["engine=c", "trace=/tmp/x"], "trace is for engine=mjx"),
    (["engine=mjx", "envs=0"], "envs must be a comma list of ints >= 1, got '0'"),
    (["engine=warp"], "engine='warp'; valid: mjx, c"),
    (["--engine", "c"], "argument '--engine' is not key=value; valid keys: engine"),
])
def test_bad_arguments_are_errors(argv, message, capsys):
    assert run(bench_fetch.main, argv) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow  # one MJX rollout compiled twice on the CPU: about 50 s
def test_trace_adds_a_kernel_table_per_substep(tmp_path, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    (rec,) = bench_fetch.main(["engine=mjx", "envs=2", "steps=2", "repeats=1", f"trace={tmp_path / 'tr'}",
                               f"out={tmp_path / 'b.json'}"])
    assert rec["xla_flags"] == "--xla_cpu_enable_fast_math=false"
    table = rec["kernels"]
    assert table["per"] == "physics substep"
    assert table["events"] > 0 and table["events_per_step"] == table["events"] / (2 * bench_fetch.N_SUBSTEPS)
    assert table["top"] and table["device_busy_us"] > 0
    assert (tmp_path / "tr" / "pickandplace2-2" / "hlo.txt.gz").stat().st_size > 0
