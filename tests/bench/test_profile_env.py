"""experiments.bench.profile_env: the trace summary against a hand-made trace, and a tiny CPU run."""

from __future__ import annotations

import gzip
import json

import pytest

from experiments.bench import profile_env


def _write_trace(path, events):
    with gzip.open(path, "wt") as f:
        json.dump({"traceEvents": events}, f)


def test_kernel_table_sums_device_events_by_name(tmp_path):
    meta = [{"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/host:CPU"}},
            {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/device:GPU:0"}}]
    events = meta + [
        {"ph": "X", "pid": 2, "name": "loop_fusion", "dur": 30.0},
        {"ph": "X", "pid": 2, "name": "loop_fusion", "dur": 10.0},
        {"ph": "X", "pid": 2, "name": "scatter", "dur": 60.0},
        {"ph": "X", "pid": 1, "name": "host_work", "dur": 1000.0},  # host events are not device time
    ]
    p = tmp_path / "t.json.gz"
    _write_trace(p, events)
    table = profile_env.kernel_table(p, steps=2)
    assert table["device_busy_us"] == 100.0
    assert table["events"] == 3 and table["events_per_step"] == 1.5
    assert [k["name"] for k in table["top"]] == ["scatter", "loop_fusion"]
    top = {k["name"]: k for k in table["top"]}
    assert top["loop_fusion"]["count"] == 2 and top["loop_fusion"]["us_per_step"] == 20.0
    assert abs(top["scatter"]["share"] - 0.6) < 1e-12


def test_kernel_table_on_a_host_only_trace_skips_python_frames(tmp_path):
    meta = [{"ph": "M", "name": "process_name", "pid": 7, "args": {"name": "/host:CPU"}}]
    events = meta + [{"ph": "X", "pid": 7, "name": "$profiler.py:1 trace", "dur": 500.0},
                     {"ph": "X", "pid": 7, "name": "ThunkExecutor::Execute", "dur": 400.0},
                     {"ph": "X", "pid": 7, "name": "gather_fusion", "dur": 5.0}]
    p = tmp_path / "t.json.gz"
    _write_trace(p, events)
    table = profile_env.kernel_table(p, steps=1)
    assert [k["name"] for k in table["top"]] == ["gather_fusion"]


@pytest.mark.slow  # 28 s on 2 cores: a whole tiny profile; the trace summaries above run by default
def test_profile_parts_run_and_report(tmp_path):
    profile_env.main(["env=doorkey", "log2=2", "steps=2", "repeats=1",
                      "parts=apply_nodrop,observe_bits,observe_fused,predicates_dense,mrbt", f"out={tmp_path}"])
    res = json.loads((tmp_path / "profile_env.json").read_text())
    assert [r["part"] for r in res["parts"]] == ["apply_nodrop", "observe_bits", "observe_fused",
                                                 "predicates_dense", "mrbt"]
    for r in res["parts"]:
        assert r["num_envs"] == 4 and r["steps"] == 2 and r["seconds"] > 0
        assert abs(r["steps_per_s"] * r["seconds"] - 8) < 1e-6
    assert "| mrbt |" in (tmp_path / "profile_env.md").read_text()


def test_visibility_bitwise_equals_the_table_version():
    import jax
    import numpy as np

    from envs.minigrid.observation import visibility

    rng = np.random.default_rng(0)
    masks = jax.numpy.asarray(rng.random((4096, 7, 7)) < 0.7)
    a = jax.jit(jax.vmap(visibility))(masks)
    b = jax.jit(jax.vmap(profile_env.visibility_bitwise))(masks)
    assert bool((a == b).all())
