"""experiments.bench.fetch: argument checks (the MJX timing itself needs an accelerator to mean anything)."""

from __future__ import annotations

import pytest

from experiments.bench import fetch as bench_fetch
from mrbt_jax.cli import run


@pytest.mark.parametrize("argv, message", [
    (["engine=c", "trace=/tmp/x"], "trace is for engine=mjx"),
    (["engine=mjx", "envs=0"], "envs must be a comma list of ints >= 1, got '0'"),
    (["engine=warp"], "engine='warp'; valid: mjx, c, host"),
    (["engine=c", "threads=2"], "threads is for engine=host"),
    (["engine=host", "threads=0"], "threads must be a comma list of ints >= 1, got '0'"),
    (["--engine", "c"], "argument '--engine' is not key=value; valid keys: engine"),
])
def test_bad_arguments_are_errors(argv, message, capsys):
    assert run(bench_fetch.main, argv) == 2
    assert message in capsys.readouterr().err


def test_host_engine_times_the_physics_callback_per_thread_count():
    records = bench_fetch.main(["engine=host", "envs=3", "threads=1,2", "steps=2", "repeats=1"])
    assert [(r["num_envs"], r["threads"]) for r in records] == [(3, 1), (3, 2)]
    assert all(r["env_steps_per_s"] > 0 and r["engine"] == "host" for r in records)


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
