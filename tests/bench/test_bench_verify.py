"""experiments.bench.verify (verification time against horizon and grid size) and
experiments.bench.tree_compile (compile time against tree size) at tiny sizes on the CPU."""

from __future__ import annotations

import json

import pytest

from experiments.bench import tree_compile as tc
from experiments.bench import verify as bv


def test_a_verify_sweep_runs_each_point_in_its_own_process_and_writes_its_tables(tmp_path):
    bv.main(["tasks=doorkey", "horizons=6", "sizes=5", "size_horizon=8", "n_distinct=2", f"out={tmp_path}"])
    data = json.loads((tmp_path / "bench_verify.json").read_text())
    by_sweep = {r["sweep"]: r for r in data["rows"]}
    assert set(by_sweep) == {"horizon", "size"}
    h, n = by_sweep["horizon"], by_sweep["size"]
    assert (h["task_space"], h["size"], h["horizon"]) == ("doorkey", 16, 6)
    assert (n["task_space"], n["size"], n["horizon"]) == ("doorkey-5x5", 5, 8)
    for r in (h, n):
        assert r["status"] in ("verified", "failed") and len(r["checks"]) == 17
        assert r["worst_s"] == max(c["seconds"] for c in r["checks"]) and r["process_s"] > 0
    # DoorKey-16x16 cannot be solved in 6 steps from any reset: maximal reward fails there; 5x5 in 8 steps can
    assert {c["spec"]: c["verdict"] for c in h["checks"]}["maximal_reward"] == "fail"
    assert {c["spec"]: c["verdict"] for c in n["checks"]}["maximal_reward"] == "pass"
    md = (tmp_path / "bench_verify.md").read_text()
    assert "| size | doorkey-5x5 | 5 | 8 | 1 |" in md and data["meta"]["command"].startswith("python -m")


def test_a_verify_point_that_errors_is_recorded_not_raised():
    row = bv.run_point("doorkey", "doorkey-99x99", 6, 2, 5.0)
    assert row["status"] == "error" and "doorkey-99x99" in row["error"]


@pytest.mark.parametrize("k", [2, 7, 16])
def test_synthetic_specs_have_k_subtasks_and_2k_distinct_formulas(k):
    subs = tc.synthetic_subtasks(k)
    assert len(subs) == k
    texts = [s.completion for s in subs] + [s.proximity for s in subs]
    assert len(set(texts)) == 2 * k


def test_compile_benchmark_times_every_phase(tmp_path):
    tc.main(["ks=2,4", "repeats=1", "batch=4", f"out={tmp_path}"])
    data = json.loads((tmp_path / "bench_compile.json").read_text())
    rows = {r["k"]: r for r in data["rows"]}
    assert set(rows) == {2, 4}
    assert (rows[4]["leaves"], rows[4]["formulas"]) == (12, 8)  # 3 leaves and 2 formulas per subtask
    for r in rows.values():
        assert all(r[p] > 0 for p in tc.PHASES)
        assert r["total_s"] == pytest.approx(sum(r[p] for p in tc.PHASES))
    assert "| 4 | 12 | 8 |" in (tmp_path / "bench_compile.md").read_text()
