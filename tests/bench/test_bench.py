"""Smoke tests of experiments.bench at tiny sizes (2^4 envs, 8 steps) on the CPU.

The XLand-MiniGrid / NAVIX rows must either run or be reported as missing with the package's
name; the PPO training suite is marked slow (its compile dominates).
"""

from __future__ import annotations

import importlib.util
import json

import pytest

from experiments.bench import suite as bench

TINY = ["device=cpu", "log2s=4", "steps=8", "min_steps=8", "repeats=1", "tasks=lockedroom"]


def _load(out):
    result = json.loads((out / "bench.json").read_text())
    md = (out / "bench.md").read_text()
    return result, md


def test_options_are_validated():
    with pytest.raises(SystemExit, match="valid"):
        bench.parse_opts(["suite=fast"])
    with pytest.raises(SystemExit, match="unknown key 'max_log'; valid keys: suite"):
        bench.parse_opts(["max_log=3"])
    with pytest.raises(SystemExit, match="unknown"):
        bench.parse_opts(["workloads=ours,gymnax"])
    with pytest.raises(SystemExit, match=r"workloads: empty; valid: ours"):
        bench.parse_opts(["workloads="])
    with pytest.raises(SystemExit, match="train_dtypes: unknown"):
        bench.parse_opts(["train_dtypes=float32,float16"])
    with pytest.raises(SystemExit, match=r"train_convs: unknown \['fft'\]; valid: im2col, shifted, direct, rowcat"):
        bench.parse_opts(["train_convs=im2col,fft"])
    with pytest.raises(SystemExit, match="train_convs: empty; valid: im2col, shifted, direct, rowcat"):
        bench.parse_opts(["train_convs="])
    with pytest.raises(SystemExit, match="train_trace must be"):
        bench.parse_opts(["train_trace=yes"])
    with pytest.raises(SystemExit, match="train_phases must be true or false, got 'maybe'"):
        bench.parse_opts(["train_phases=maybe"])
    with pytest.raises(SystemExit, match="train_mission_vocab must be a positive int, got '0'"):
        bench.parse_opts(["train_mission_vocab=0"])
    with pytest.raises(SystemExit, match="train_mission_vocab must be a positive int, got 'all'"):
        bench.parse_opts(["train_mission_vocab=all"])
    with pytest.raises(SystemExit, match="train_task='foo'; valid: doorkey, lockedroom"):
        bench.parse_opts(["train_task=foo"])
    with pytest.raises(SystemExit, match="out is empty; give the path to write to"):
        bench.parse_opts(["out="])
    for key in ("autoreset", "python"):
        with pytest.raises(SystemExit, match=f"{key} must be true or false, got 'maybe'"):
            bench.parse_opts([f"{key}=maybe"])
    assert bench.parse_opts(["autoreset=no", "python=yes"])["autoreset"] == "no"
    with pytest.raises(SystemExit, match="vector_workers must be a positive int, got 'many'"):
        bench.parse_opts(["vector_workers=many"])
    with pytest.raises(SystemExit, match="train_log2s: empty"):
        bench.parse_opts(["suite=train", "train_log2s="])
    assert bench.parse_opts(["suite=env", "train_log2s="])["train_log2s"] == ""  # not read by the env suite
    with pytest.raises(SystemExit, match=r"train_budget_s must be >= 0 \(0: no budget\), got '-5'"):
        bench.parse_opts(["train_budget_s=-5"])
    with pytest.raises(SystemExit, match="unroll must be a positive int"):
        bench.parse_opts(["unroll=0"])
    with pytest.raises(SystemExit, match="log2s must be a comma list of ints"):
        bench.parse_opts(["log2s=8,x"])
    opts = bench.parse_opts(["min_log2=8", "max_log2=13", "log2_step=2"])
    assert bench.batch_log2s(opts) == [8, 10, 12, 13]
    assert bench.batch_log2s(bench.parse_opts(["log2s=16,8,13"])) == [8, 13, 16]
    assert bench.rollout_steps(2**20, bench.parse_opts([])) == 32  # 2^25 steps per call
    assert bench.rollout_steps(2**8, bench.parse_opts([])) == 256
    assert bench.rollout_steps(2**30, bench.parse_opts([])) == 16


def test_env_suite_paper_stack_and_peers(tmp_path):
    """One tiny run: the paper's stack in Python, ours+mrbt, and the peers (or their skip notes)."""
    out = tmp_path / "b"
    bench.main(["suite=env", f"out={out}", "workloads=ours+mrbt,xminigrid,navix", "python_steps=30",
                "z3_steps=20", "vector_workers=2", "vector_steps=5", *TINY], log=lambda *_: None)
    result, md = _load(out)
    rows = {r["workload"]: r for r in result["rows"]}
    r = rows["ours+mrbt"]
    assert r["status"] == "ok" and r["envs"] == 16 and r["steps"] == 8
    assert r["steps_per_s"] == pytest.approx(16 * 8 / r["run_s"])
    assert r["compile_s"] > 0 and r["program_bytes"]["argument"] > 0
    assert result["meta"]["workloads"]["ours+mrbt/lockedroom"]["k"] == 4
    for peer in ("xminigrid", "navix"):
        if importlib.util.find_spec(peer) is None:
            assert rows[peer]["status"] == "missing" and peer in rows[peer]["why"]
            assert any(peer in n for n in result["notes"])
        else:
            assert rows[peer]["status"] == "ok", rows[peer]
    py = {r["workload"]: r for r in result["rows"] if r["suite"] == "python"}
    assert set(py) == set(bench.PYTHON_WORKLOADS)
    assert all(r["status"] == "ok" and r["steps_per_s"] > 0 for r in py.values())
    assert py["farama-vec+mrbt"]["envs"] == 2 and py["farama-vec+mrbt"]["steps"] == 10
    assert py["farama+mrbt"]["steps"] == 30 and py["farama+mrbt+z3"]["steps"] == 20
    assert "## lockedroom: env steps/s" in md and "| ours+mrbt |" in md
    assert "x one Farama env + Python MRBT." in md and "x one Farama env + Python MRBT with Z3 labels." in md
    assert not (out / "bench.partial.json").exists()
    # re-rendering from the JSON alone reproduces the report
    (out / "bench.md").unlink()
    bench.main([f"plot={out / 'bench.json'}"], log=lambda *_: None)
    assert (out / "bench.md").read_text() == md


def test_xla_flags_are_recorded(tmp_path, monkeypatch):
    """Compiler flags change throughput, so a result names the XLA_FLAGS it ran under (and says
    nothing about flags when there were none)."""
    # read when the run starts; this process's backend is already up, so the flag is only recorded
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    out = tmp_path / "flags"
    bench.main(["suite=env", f"out={out}", "workloads=ours", "python=0", *TINY], log=lambda *_: None)
    result, md = _load(out)
    assert result["meta"]["xla_flags"] == "--xla_cpu_enable_fast_math=false"
    assert "XLA_FLAGS: `--xla_cpu_enable_fast_math=false`" in md
    without = {**result, "meta": {**result["meta"], "xla_flags": ""}}
    assert "XLA_FLAGS" not in bench.render_markdown(without)


def test_unroll_reaches_the_rollout_scan():
    """The option is not dropped on the way: the traced rollout's scan carries unroll=4."""
    import jax

    rollout = bench.make_rollout("ours", "doorkey", 16, 8, autoreset=True, unroll=4)
    start = jax.eval_shape(rollout.init, jax.random.PRNGKey(0))
    jaxpr = jax.make_jaxpr(rollout.run)(start, jax.random.PRNGKey(1))
    scans = [e for e in jaxpr.jaxpr.eqns if e.primitive.name == "scan"]
    assert [e.params["unroll"] for e in scans] == [4]


@pytest.mark.slow  # two rollout compiles (about 20-40 s on 2 cores)
def test_unrolled_rollout_steps_the_same_envs():
    """unroll=K changes only how the scan's loop is cut: the same 8 steps, the same rewards and
    states as unroll=1 (the checksum is the reward sum; the carry is compared leaf by leaf)."""
    import jax
    import numpy as np

    out = {}
    for unroll in (1, 4):
        rollout = bench.make_rollout("ours", "doorkey", 16, 8, autoreset=True, unroll=unroll)
        start = rollout.init(jax.random.PRNGKey(3))
        carry, reward_sum = jax.jit(rollout.run)(start, jax.random.PRNGKey(4))
        out[unroll] = (float(reward_sum), jax.tree_util.tree_leaves(carry))
    start_leaves = jax.tree_util.tree_leaves(start)
    assert any(not np.array_equal(a, b) for a, b in zip(start_leaves, out[1][1]))  # the envs moved
    assert out[1][0] == out[4][0]
    for a, b in zip(out[1][1], out[4][1]):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_train_suite_refuses_a_mission_table_without_a_row_per_word(tmp_path):
    """LockedRoom's missions use 19 words (counted in test_train_suite_times_the_rollout_alone)."""
    with pytest.raises(SystemExit, match="train_mission_vocab=18 is fewer rows than lockedroom's 19 mission words"):
        bench.main(["suite=train", "device=cpu", f"out={tmp_path / 'v'}", "train_log2s=4",
                    "train_mission_vocab=18"], log=lambda *_: None)


@pytest.mark.slow
def test_train_suite(tmp_path):
    out = tmp_path / "t"
    bench.main(["suite=train", "device=cpu", f"out={out}", "train_log2s=4", "train_updates=1",
                "train_trace=1", "train_dtypes=float32,bfloat16", "train_convs=im2col,shifted",
                "train_mission_vocab=64"], log=lambda *_: None)
    result, md = _load(out)
    row, row_shifted, row16, row16_shifted = result["rows"]
    assert {r["mission_vocab"] for r in result["rows"]} == {64}  # the network's default table, as asked
    assert [(r["compute_dtype"], r["conv"]) for r in result["rows"]] == [
        ("float32", "im2col"), ("float32", "shifted"), ("bfloat16", "im2col"), ("bfloat16", "shifted")]
    assert row16["status"] == "ok" and row16["steps"] == 16 * 64
    assert row_shifted["status"] == row16_shifted["status"] == "ok"
    assert "| lockedroom | 16 | bfloat16 | im2col | 1 |" in md and "| lockedroom | 16 | float32 | shifted | 1 |" in md
    assert row["status"] == "ok" and row["steps"] == 16 * 64
    assert row["steps_per_s"] == pytest.approx(row["steps"] / row["run_s"])
    # the traced call's kernel table: device time summed by name, also written beside the trace
    kernels = row["kernels"]
    assert kernels["device_busy_us"] > 0 and kernels["top"]
    assert sum(k["us"] for k in kernels["top"]) <= kernels["device_busy_us"] * (1 + 1e-9)
    written = json.loads((out / "trace-ppo-2e4-float32-im2col" / "kernels.json").read_text())
    assert written["device_busy_us"] == pytest.approx(kernels["device_busy_us"])
    assert "Full PPO training with MRBT" in md


@pytest.mark.slow
def test_train_suite_times_the_rollout_alone(tmp_path):
    out = tmp_path / "p"
    bench.main(["suite=train", "device=cpu", f"out={out}", "train_log2s=4", "train_updates=2", "repeats=3",
                "train_phases=1"], log=lambda *_: None)
    result, md = _load(out)
    (row,) = result["rows"]
    assert row["status"] == "ok"
    assert row["rollout_env_steps"] == 16 * 64  # 2^4 envs x the fast preset's 64 steps per update
    # the mission table sized as experiments.run sizes it: LockedRoom's words, "<pad>", "," and the six
    # colours beside the template's get, the, key, from, room, unlock, door, and, go, to, goal
    assert row["mission_vocab"] == 1 + 1 + 6 + 11
    assert len(row["rollout_s_all"]) == 3 and row["rollout_s"] == min(row["rollout_s_all"]) > 0
    assert row["rollout_share"] == pytest.approx(row["rollout_s"] / (row["run_s"] / 2))
    assert f"the rollout alone {row['rollout_s']:.3f} s per update" in md


def test_plot_names_a_missing_or_foreign_file(tmp_path):
    with pytest.raises(SystemExit, match="plot: no such file"):
        bench.main([f"plot={tmp_path / 'none.json'}"], log=lambda *_: None)
    (tmp_path / "broken.json").write_text("{rows")
    with pytest.raises(SystemExit, match="is not JSON"):
        bench.main([f"plot={tmp_path / 'broken.json'}"], log=lambda *_: None)
    (tmp_path / "other.json").write_text('{"runs": []}')
    with pytest.raises(SystemExit, match=r"is not a bench.json \(no \"meta\" and \"rows\" list\)"):
        bench.main([f"plot={tmp_path / 'other.json'}"], log=lambda *_: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.json", "other.json"]  # nothing written
