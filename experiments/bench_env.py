"""Environment throughput: steps/s of the JAX MiniGrid envs vs number of parallel envs (2^a..2^b),
with Farama minigrid measured in the same run as the baseline.

    python -m experiments.bench_env --out results/bench_env [--envs doorkey,lockedroom,dronesupplier]
        [--min-log2 8] [--max-log2 16] [--log2-step 1] [--total-steps 2097152] [--repeats 3] [--farama-seconds 5]
        [--stochastic]

Each JAX measurement runs `total_steps / num_envs` steps (at least 8) of a jitted lax.scan over a
vmapped step with uniformly random actions and same-step autoreset (a finished env is reset in the
step it ends), after one compile-and-warm-up call; the best of `repeats` timings is reported.
Farama is one process stepping one env with random actions (reset on episode end).
Writes <out>/bench_env.json and <out>/bench_env.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs

FARAMA = {
    "doorkey": lambda: __import__("minigrid.envs.doorkey", fromlist=["x"]).DoorKeyEnv(size=16, max_steps=500),
    "lockedroom": lambda: __import__("minigrid.envs.lockedroom", fromlist=["x"]).LockedRoomEnv(),
    "dronesupplier": lambda: __import__("envs.minigrid.farama_dronesupplier", fromlist=["x"]).DroneSupplierEnv(),
}


def make_rollout(env, num_envs: int, steps: int):
    params = env.default_params
    v_reset = jax.vmap(env.reset, in_axes=(0, None))
    v_step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(carry, _):
        key, states = carry
        key, k_act, k_step, k_reset = jax.random.split(key, 4)
        actions = jax.random.randint(k_act, (num_envs,), 0, env.num_actions)
        obs, new, r, term, trunc, info = v_step(jax.random.split(k_step, num_envs), states, actions, params)
        _, fresh = v_reset(jax.random.split(k_reset, num_envs), params)
        done = term | trunc
        states = jax.tree.map(lambda a, b: jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b), fresh, new)
        # consume the observation so it is not dead code
        return (key, states), (jnp.sum(obs["image"][:, 3, 5, 0]) + jnp.sum(r)).astype(jnp.float32)

    @jax.jit
    def rollout(key):
        k0, key = jax.random.split(key)
        _, states = v_reset(jax.random.split(k0, num_envs), params)
        (_, states), out = jax.lax.scan(body, (key, states), None, length=steps)
        return jnp.sum(out)

    return rollout


def time_jax(env, num_envs, steps, repeats):
    fn = make_rollout(env, num_envs, steps)
    t0 = time.perf_counter()
    fn(jax.random.key(0)).block_until_ready()
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for i in range(repeats):
        t0 = time.perf_counter()
        fn(jax.random.key(i + 1)).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    # the reset of the initial batch is inside the timed call: count steps only
    return {"num_envs": num_envs, "steps_per_call": steps, "seconds": best,
            "steps_per_s": num_envs * steps / best, "compile_and_first_call_s": compile_s}


def time_farama(name, seconds, stochastic=False):
    fenv = FARAMA[name]()
    if stochastic:
        from envs.minigrid.farama import StochasticKeyDrop

        fenv = StochasticKeyDrop(fenv)
    rng = np.random.default_rng(0)
    fenv.reset(seed=0)
    n, episodes = 0, 0
    t0 = time.perf_counter()
    while True:
        for _ in range(256):
            _, _, term, trunc, _ = fenv.step(int(rng.integers(0, 7)))
            n += 1
            if term or trunc:
                episodes += 1
                fenv.reset(seed=int(rng.integers(1 << 30)))
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return {"steps": n, "episodes": episodes, "seconds": dt, "steps_per_s": n / dt}


def device_description():
    d = jax.devices()[0]
    return {"backend": jax.default_backend(), "device": getattr(d, "device_kind", str(d)),
            "num_devices": jax.device_count(), "jax": jax.__version__, "python": platform.python_version(),
            "cpu_count": os.cpu_count(), "host": platform.node()}


def to_markdown(res) -> str:
    dev = res["device"]
    lines = [f"# MiniGrid env throughput ({dev['backend']}: {dev['device']}, jax {dev['jax']})", "",
             f"Command: `{res['command']}`", "",
             "Farama minigrid baseline (one process, one env, random actions): " +
             ", ".join(f"{k} {v['steps_per_s']:,.0f} steps/s" for k, v in res["farama"].items()), ""]
    names = list(res["jax"])
    header = "| parallel envs | " + " | ".join(f"{n} steps/s (x Farama)" for n in names) + " |"
    lines += [header, "|" + "---|" * (len(names) + 1)]
    sizes = sorted({r["num_envs"] for rs in res["jax"].values() for r in rs})
    for s in sizes:
        row = [f"{s:,}"]
        for n in names:
            r = next((r for r in res["jax"][n] if r["num_envs"] == s), None)
            if r is None:
                row.append("-")
            else:
                base = res["farama"].get(n, {}).get("steps_per_s")
                row.append(f"{r['steps_per_s']:,.0f}" + (f" ({r['steps_per_s'] / base:,.0f}x)" if base else ""))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="results folder (created)")
    ap.add_argument("--envs", default="doorkey,lockedroom,dronesupplier")
    ap.add_argument("--min-log2", type=int, default=8)
    ap.add_argument("--max-log2", type=int, default=16)
    ap.add_argument("--log2-step", type=int, default=1, help="stride between the measured powers of two")
    ap.add_argument("--total-steps", type=int, default=1 << 21, help="env steps per timed call (split over envs)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--farama-seconds", type=float, default=5.0)
    ap.add_argument("--stochastic", action="store_true")
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.envs.split(",") if n.strip()]
    for n in names:
        if n not in FARAMA:
            ap.error(f"unknown env {n!r}; choose from {', '.join(FARAMA)}")
    if not 0 <= args.min_log2 <= args.max_log2 <= 24:
        ap.error("need 0 <= --min-log2 <= --max-log2 <= 24")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m experiments.bench_env " + " ".join(argv if argv is not None else os.sys.argv[1:])
    res = {"device": device_description(), "command": command,
           "stochastic": args.stochastic, "farama": {}, "jax": {}}
    for name in names:
        res["farama"][name] = time_farama(name, args.farama_seconds, args.stochastic)
        print(f"farama {name}: {res['farama'][name]['steps_per_s']:,.0f} steps/s", flush=True)
        env = envs.make(name, stochastic=args.stochastic)
        res["jax"][name] = []
        for k in range(args.min_log2, args.max_log2 + 1, max(1, args.log2_step)):
            n = 1 << k
            steps = max(8, args.total_steps // n)
            r = time_jax(env, n, steps, args.repeats)
            res["jax"][name].append(r)
            print(f"jax {name} n={n}: {r['steps_per_s']:,.0f} steps/s (compile {r['compile_and_first_call_s']:.1f} s)",
                  flush=True)
            (out / "bench_env.json").write_text(json.dumps(res, indent=2))
    (out / "bench_env.json").write_text(json.dumps(res, indent=2))
    (out / "bench_env.md").write_text(to_markdown(res))
    print(to_markdown(res))


if __name__ == "__main__":
    main()
