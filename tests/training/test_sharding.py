"""Multi-device training (mrbt_jax.sharding): on 4 XLA:CPU devices, the sharded training step gives
the unsharded result on the same global batch (float tolerance), and the CLI's devices=/mesh= runs
give the one-device curves. The device count must be set before JAX starts, so the comparisons run
in a subprocess (tests/training/sharded_check.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mrbt_jax.sharding import MeshError, parse_layout

ROOT = Path(__file__).resolve().parents[2]


def _check(*args) -> dict:
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "tests.training.sharded_check", *map(str, args)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    out = json.loads(line[len("RESULT "):])
    assert out["devices"] == 4
    return out


def test_layouts():
    assert parse_layout("auto", 4, num_runs=8, num_envs=32) == {"runs": 4, "data": 1}
    assert parse_layout(None, 4, num_runs=2, num_envs=32) == {"runs": 2, "data": 2}
    assert parse_layout("auto", 8, num_runs=1, num_envs=32) == {"runs": 1, "data": 8}
    assert parse_layout("data", 4, num_runs=3, num_envs=32) == {"runs": 1, "data": 4}
    assert parse_layout("runs=2,data=4", 8, num_runs=4, num_envs=32) == {"runs": 2, "data": 4}
    with pytest.raises(MeshError, match="has 6 devices, but devices=4"):
        parse_layout("runs=2,data=3", 4, num_runs=4, num_envs=32)
    with pytest.raises(MeshError, match="3 runs .* do not split over runs=2"):
        parse_layout("runs=2,data=1", 2, num_runs=3, num_envs=32)
    with pytest.raises(MeshError, match="num_envs=6 does not split over data=4"):
        parse_layout("data", 4, num_runs=1, num_envs=6)
    with pytest.raises(MeshError, match="expected auto, runs, data or runs=R,data=D"):
        parse_layout("model=4", 4, num_runs=1, num_envs=8)


def _assert_matches(result: dict):
    assert result["trained_episodes"] > 50  # the comparison covers real training, not an idle run
    for layout, r in result.items():
        if not isinstance(r, dict):
            continue
        assert r["placed"]["devices"] == 4, layout
        # the env axis really is split: each device holds a quarter of the (runs, envs) grid
        assert r["placed"]["shard_shape"][0] * r["placed"]["shard_shape"][1] * 4 == 4 * 8, layout
        assert r["episodes_equal"] and r["successes_equal"], layout
        assert r["params_max_abs_diff"] < 1e-5 * max(1.0, result["params_scale"]), layout
        assert r["v_loss_max_rel_diff"] < 1e-4, layout


def test_sharded_training_equals_unsharded():
    _assert_matches(_check("trainer", "runs=2,data=2")["trainer"])


@pytest.mark.slow
def test_sharded_training_equals_unsharded_every_layout():
    _assert_matches(_check("trainer", "data", "runs")["trainer"])


@pytest.mark.slow
def test_cli_devices_option_gives_the_one_device_curves(tmp_path):
    out = _check("cli", tmp_path)["cli"]
    assert out["rows"] > 0
    assert out["exact_columns_equal"] and out["resumed_exact_columns_equal"]
    assert out["pg_loss_max_abs_diff"] < 1e-4
    assert "4 devices" in out["placement"] and "runs=2 data=2" in out["placement"]


@pytest.mark.slow
def test_scaling_benchmark_runs_both_axes(tmp_path):
    out = _check("bench", tmp_path)["bench"]
    # weak scaling: n devices carry n x the runs (runs axis) or n x the envs of one run (data axis)
    assert out["rows"] == [["runs", 1, 2, 32], ["runs", 2, 4, 32], ["runs", 4, 8, 32],
                           ["data", 1, 2, 32], ["data", 2, 2, 64], ["data", 4, 2, 128]]
    assert out["skipped"] == [8]
    assert "| data | 4 | 2 | 128 |" in out["md"]
