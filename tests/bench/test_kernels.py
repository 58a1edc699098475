"""experiments.bench.kernels: the kernel count of a hand-written HLO module (every counting rule
once, the total worked out by hand), of a compiled scan whose scatter must be traced back to this
file's line, and the command line."""

import collections
import inspect
import json

import jax
import jax.numpy as jnp
import pytest

from experiments.bench.kernels import count_kernels, kernels_per_step, main, parse_hlo, scan_body
from mrbt_jax.cli import UsageError

HLO = """HloModule test, entry_computation_layout={(f32[4]{0})->f32[4]{0}}

%fused_a (p: f32[4]) -> f32[4] {
  %p = f32[4]{0} parameter(0)
  ROOT %n = f32[4]{0} negate(%p)
}

%branch_small (b: f32[4]) -> f32[4] {
  %b = f32[4]{0} parameter(0)
  ROOT %f1 = f32[4]{0} fusion(%b), kind=kLoop, calls=%fused_a
}

%branch_big (c: f32[4]) -> f32[4] {
  %c = f32[4]{0} parameter(0)
  %f2 = f32[4]{0} fusion(%c), kind=kLoop, calls=%fused_a
  %f3 = f32[4]{0} fusion(%f2), kind=kInput, calls=%fused_a
  ROOT %cp = f32[4]{0} copy(%f3)
}

%inner_body (t: (s32[], f32[4])) -> (s32[], f32[4]) {
  %t = (s32[], f32[4]{0}) parameter(0)
  %i = s32[] get-tuple-element(%t), index=0
  %x = f32[4]{0} get-tuple-element(%t), index=1
  %y = f32[4]{0} fusion(%x), kind=kLoop, calls=%fused_a, metadata={op_name="jit(f)/while/body/sin"}
  ROOT %r = (s32[], f32[4]{0}) tuple(%i, %y)
}

%inner_cond (t: (s32[], f32[4])) -> pred[] {
  %t = (s32[], f32[4]{0}) parameter(0)
  %i = s32[] get-tuple-element(%t), index=0
  %k = s32[] constant(3)
  ROOT %lt = pred[] compare(%i, %k), direction=LT
}

%body (t: (s32[], f32[4])) -> (s32[], f32[4]) {
  %t = (s32[], f32[4]{0}) parameter(0)
  %i = s32[] get-tuple-element(%t), index=0
  %x = f32[4]{0} get-tuple-element(%t), index=1
  %bc = f32[2,2]{1,0} bitcast(%x)
  %s = f32[4]{0} fusion(%x), kind=kInput, calls=%fused_a, metadata={op_name="jit(f)/while/body/scatter"}
  %cond = f32[4]{0} conditional(%i, %s, %s), branch_computations={%branch_small, %branch_big}
  %w = (s32[], f32[4]{0}) while(%t), condition=%inner_cond, body=%inner_body
  %big = (s32[], f32[4]{0}) tuple(%i, %cond)
  ROOT %r = (s32[], f32[4]{0}) tuple(%i, %cond)
}

%cond (t: (s32[], f32[4])) -> pred[] {
  %t = (s32[], f32[4]{0}) parameter(0)
  %i = s32[] get-tuple-element(%t), index=0
  %k = s32[] constant(10)
  ROOT %lt = pred[] compare(%i, %k), direction=LT
}

ENTRY %main (a: f32[4]) -> f32[4] {
  %a = f32[4]{0} parameter(0)
  %z = s32[] constant(0)
  %t0 = (s32[], f32[4]{0}) tuple(%z, %a)
  %w = (s32[], f32[4]{0}) while(%t0), condition=%cond, body=%body
  ROOT %out = f32[4]{0} get-tuple-element(%w), index=1
}
"""


def test_the_counting_rules_on_a_hand_written_module():
    comps, entry = parse_hlo(HLO)
    assert entry == "main"
    assert scan_body(comps, entry) == "body"
    inventory = collections.Counter()
    # body: the scatter fusion 1; the conditional 1 + its larger branch (2 fusions + 1 copy) = 4;
    # the nested while 1 + its body (1 fusion) + its condition (1 compare) = 3; bitcast, tuples,
    # element reads and parameters nothing: 1 + 4 + 3 = 8
    assert count_kernels(comps, "body", inventory) == 8
    ops = collections.Counter()
    for (op, jax_op, _), n in inventory.items():
        ops[(op, jax_op)] += n
    assert ops[("fusion/kInput", "scatter")] == 1 and ops[("copy", "")] == 1
    assert ops[("fusion/kLoop", "sin")] == 1 and ops[("compare", "")] == 1
    assert sum(inventory.values()) == 8 - 2  # the conditional and the nested while are not kernels of a line


def test_a_module_without_a_loop_or_entry_is_refused():
    with pytest.raises(ValueError, match="no ENTRY"):
        parse_hlo("HloModule x\n")
    comps, entry = parse_hlo("ENTRY %main (a: f32[]) -> f32[] {\n  ROOT %a = f32[] parameter(0)\n}\n")
    with pytest.raises(ValueError, match="no while loop"):
        scan_body(comps, entry)


def test_a_compiled_scan_counts_its_scatter_at_this_files_line():
    def step(x, i):
        y = x.at[i % 7].set(jnp.sin(x[0]))  # the scatter
        return y * 2.0, jnp.sum(y)

    line = inspect.getsourcelines(step)[1] + 1
    f = jax.jit(lambda x: jax.lax.scan(step, x, jnp.arange(1000)))  # long enough not to be unrolled
    count, inventory = kernels_per_step(f.lower(jnp.ones(16)).compile().as_text())
    assert count >= 1
    sources = {src for (_, _, src) in inventory}
    assert any(src.startswith(f"test_kernels.py:{line}") for src in sources), sources


def test_the_command_writes_counts_and_refuses_bad_keys(tmp_path):
    main([f"out={tmp_path}", "tasks=doorkey", "log2s=3", "workloads=ours", "steps=2", "repeats=1"])
    res = json.loads((tmp_path / "kernels.json").read_text())
    (row,) = res["rows"]
    assert row["task"] == "doorkey" and row["envs"] == 8 and row["kernels_per_step"] > 0
    assert sum(k["count"] for k in row["kernels"]) <= row["kernels_per_step"]
    assert "| doorkey | ours | 8 |" in (tmp_path / "kernels.md").read_text()
    with pytest.raises(UsageError, match="workloads"):
        main([f"out={tmp_path}", "workloads=gymnax"])
    with pytest.raises(UsageError, match="log2s"):
        main([f"out={tmp_path}", "log2s=30"])
