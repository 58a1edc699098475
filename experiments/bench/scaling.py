"""Multi-device scaling of PPO training (mrbt_jax.sharding): env steps/s on 1, 2, 4, 8 devices.

    python -m experiments.bench.scaling config=lockedroom out=results/bench_scaling
    python -m experiments.bench.scaling config=lockedroom devices=1,2,4,8 axes=runs,data updates=8

Weak scaling on both mesh axes, each device keeping the one-device work:
- runs: `seeds` x n runs (ablation mrbt), mesh runs=n;
- data: one run group with ppo.num_envs x n environments, mesh data=n (gradients all-reduced).
Efficiency = steps/s on n devices / (n x steps/s on 1). Compile time is reported apart; the
timed call is the second call of the compiled chunk. On the CPU,
XLA_FLAGS=--xla_force_host_platform_device_count=N makes N devices (a smoke test of the code path:
virtual CPU devices share the same cores, so their "scaling" says nothing about GPUs).
Writes scaling.json and scaling.md to out=.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jax

from experiments.config import ConfigError, resolve_config
from experiments.study import build_study
from mrbt_jax.cli import (
    UsageError,
    key_value_pairs,
    parse_choice,
    parse_int,
    parse_int_list,
    parse_list,
    parse_path,
    run,
)

OPTIONS = {"config": "lockedroom", "devices": "1,2,4,8", "axes": "runs,data", "updates": 8, "seeds": 4,
           "out": "results/bench_scaling"}


def parse(argv: list[str]) -> tuple[dict, list[str]]:
    """This benchmark's own options, and the remaining `key=value` arguments for experiments.run
    (checked there, with its own list of valid keys)."""
    opts, rest = dict(OPTIONS), []
    for key, value in key_value_pairs(argv):
        if key not in OPTIONS:
            rest.append(f"{key}={value}")
        elif isinstance(OPTIONS[key], int):
            opts[key] = parse_int(key, value, minimum=1)
        else:
            opts[key] = value
    parse_int_list("devices", opts["devices"], minimum=1)
    parse_path("out", opts["out"])
    for axis in parse_list(opts["axes"]):
        parse_choice("axes", axis, ("runs", "data"))
    return opts, rest


def measure(opts: dict, extra: list[str], n: int, axis: str) -> dict:
    from experiments.config import ppo_config

    base = resolve_config([f"config={opts['config']}", "ablation=mrbt", "progress=false"] + extra)
    args = [f"config={opts['config']}", "ablation=mrbt", "progress=false", f"devices={n}",
            f"mesh={axis}" if n > 1 else "mesh=auto"] + extra
    seeds = opts["seeds"] * (n if axis == "runs" else 1)
    if axis == "data":
        args.append(f"ppo.num_envs={ppo_config(base).num_envs * n}")
    cfg = resolve_config(args)
    study = build_study(cfg, seeds)
    rs = study.place(study.init_fn()(study.keys(), study.params))
    t0 = time.perf_counter()
    run = study.run_fn(opts["updates"]).lower(rs, study.params).compile()
    compile_s = time.perf_counter() - t0
    rs, _ = run(rs, study.params)  # warm-up call
    jax.block_until_ready(rs)
    t0 = time.perf_counter()
    rs, m = run(rs, study.params)
    jax.block_until_ready((rs, m))
    dt = time.perf_counter() - t0
    steps = opts["updates"] * study.ppo_cfg.steps_per_update * study.num_runs
    return {"devices": n, "axis": axis, "runs": study.num_runs, "num_envs": study.ppo_cfg.num_envs,
            "env_steps": steps, "seconds": round(dt, 4), "steps_per_s": round(steps / dt, 1),
            "compile_s": round(compile_s, 2)}


def main(argv: list[str] | None = None) -> dict:
    opts, extra = parse(sys.argv[1:] if argv is None else argv)
    counts = parse_int_list("devices", opts["devices"], minimum=1)
    available = len(jax.devices())
    skipped = [n for n in counts if n > available]
    counts = [n for n in counts if n <= available]
    if skipped:
        print(f"skipping devices={skipped}: only {available} {jax.default_backend()} device(s)", file=sys.stderr)
    rows = []
    for axis in parse_list(opts["axes"]):
        for n in counts:
            try:
                row = measure(opts, extra, n, axis)
            except ConfigError as e:  # an experiments.run key or value
                raise UsageError(str(e)) from None
            one = next((r for r in rows if r["axis"] == axis and r["devices"] == 1), row)
            row["efficiency"] = round(row["steps_per_s"] / (n * one["steps_per_s"]), 3)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    result = {"device_kind": jax.devices()[0].device_kind, "backend": jax.default_backend(),
              "jax": jax.__version__, "options": opts, "extra": extra, "skipped_devices": skipped, "rows": rows}
    out = Path(opts["out"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(json.dumps(result, indent=2))
    lines = [f"Scaling on {result['device_kind']} ({result['backend']}, jax {result['jax']}), config "
             f"{opts['config']}, {opts['updates']} updates per timed call", "",
             "| axis | devices | runs | envs/run | env steps/s | efficiency | compile s |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['axis']} | {r['devices']} | {r['runs']} | {r['num_envs']} | {r['steps_per_s']:,.0f} | "
              f"{r['efficiency']:.2f} | {r['compile_s']} |" for r in rows]
    (out / "scaling.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
