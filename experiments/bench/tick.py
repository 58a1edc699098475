"""Compiled-tick throughput: the k = 4 LockedRoom template (experiments/specs/lockedroom.yaml)
vmapped over 2^10 .. 2^16 trees.

    python -m experiments.bench.tick [out=results/bench_tick] [steps=200] [min_log2=10] [max_log2=16]

Two workloads per batch size, each a jit(vmap) over trees and a lax.scan over `steps` ticks:
- tick:        random label vectors in, the tick alone;
- label+tick:  random LockedRoom predicate values in, the 8 formulas evaluated, then the tick.
Compile time is reported separately. Writes bench_tick.json and bench_tick.md.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp

import envs  # noqa: F401  (registers lockedroom, the task space of the benchmarked spec)
from mrbt_jax.cli import key_values, parse_int, parse_path, run
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import REPO_ROOT, shipped_spec_path
from mrbt_jax.tree import build_template, compile_tree


def _timeit(fn, *args, repeats=3):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def make_workloads(mrbt, steps):
    def tick_only(key, n):
        def one(k):
            labels = jax.random.bernoulli(k, 0.5, (steps, mrbt.num_formulas))

            def step(state, lab):
                state, r, mask = mrbt.tick(state, lab)
                return state, r

            return jnp.sum(jax.lax.scan(step, mrbt.init(), labels)[1])

        return jax.vmap(one)(jax.random.split(key, n))

    def label_tick(key, n):
        def one(k):
            ks = jax.random.split(k, 4)
            small = lambda kk, shape: jax.random.randint(kk, (steps, *shape), -1, 19)  # noqa: E731
            preds = {
                "agent_pos": small(ks[0], (2,)), "front_pos": small(ks[0], (2,)) + 1,
                "agent_dir": jnp.zeros((steps,), jnp.int32),
                "carrying_type": jax.random.choice(ks[1], jnp.array([-1, 5]), (steps,)),
                "carrying_color": jax.random.randint(ks[1], (steps,), -1, 6),
                "key_pos": small(ks[2], (6, 2)), "door_pos": small(ks[3], (6, 2)),
                "door_state": jax.random.randint(ks[3], (steps, 6), -1, 3),
                "box_pos": jnp.full((steps, 6, 2), -1), "box_contains": jnp.full((steps, 6), -1),
                "goal_pos": small(ks[2], (2,)),
            }
            task = {"key_color": jnp.int32(2), "room_color": jnp.int32(4), "door_color": jnp.int32(2)}

            def step(state, p):
                state, r, mask = mrbt.tick(state, mrbt.label(p, task))
                return state, r

            return jnp.sum(jax.lax.scan(step, mrbt.init(), preds)[1])

        return jax.vmap(one)(jax.random.split(key, n))

    return {"tick": tick_only, "label+tick": label_tick}


def main(argv):
    opts = {"out": "results/bench_tick", "steps": "200", "min_log2": "10", "max_log2": "16"}
    opts.update(key_values(argv, opts))
    parse_path("out", opts["out"])
    steps = parse_int("steps", opts["steps"], minimum=1)
    min_log2, max_log2 = (parse_int(k, opts[k], minimum=0) for k in ("min_log2", "max_log2"))
    spec = load_spec(shipped_spec_path("lockedroom"))
    mrbt = compile_tree(build_template(spec.subtasks), spec.space)
    device = jax.devices()[0]
    rows = []
    for name, fn in make_workloads(mrbt, steps).items():
        for log2 in range(min_log2, max_log2 + 1):
            n = 2**log2
            f = jax.jit(fn, static_argnums=1)
            compile_s, run_s = _timeit(f, jax.random.PRNGKey(0), n)
            rate = n * steps / run_s
            rows.append({"workload": name, "trees": n, "steps": steps, "compile_plus_first_run_s": compile_s,
                         "run_s": run_s, "ticks_per_s": rate})
            print(f"{name:11s} trees=2^{log2:<2d} {rate:12.4g} ticks/s  (first call {compile_s:.2f} s)", flush=True)
    out = Path(opts["out"])
    out.mkdir(parents=True, exist_ok=True)
    meta = {"device": str(device), "platform": device.platform, "jax": jax.__version__,
            "python": platform.python_version(), "k": spec.k,
            "spec": str(shipped_spec_path("lockedroom").relative_to(REPO_ROOT)),
            "command": "python -m experiments.bench.tick " + " ".join(argv)}
    (out / "bench_tick.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    md = [f"# Compiled MRBT tick throughput ({meta['device']}, jax {meta['jax']})", "",
          f"k = {spec.k} LockedRoom template, {steps} ticks per tree per call, best of 3.", "",
          "| workload | trees | ticks/s | first call (s) |", "|---|---:|---:|---:|"]
    md += [f"| {r['workload']} | {r['trees']} | {r['ticks_per_s']:.3g} | {r['compile_plus_first_run_s']:.2f} |"
           for r in rows]
    (out / "bench_tick.md").write_text("\n".join(md) + "\n")
    print(f"wrote {out / 'bench_tick.json'} and {out / 'bench_tick.md'}")


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
