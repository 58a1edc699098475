"""Fetch environment throughput: actions (each 20 physics substeps) per second vs parallel envs.

    python -m experiments.bench.fetch engine=mjx envs=1,64,512,4096,16384 out=results/bench_fetch_mjx.json
    python -m experiments.bench.fetch engine=c envs=1,16,64,256 out=results/bench_fetch_c.json
        [task_space=pickandplace|pickandplace2] [steps=100] [repeats=3] [trace=DIR (mjx only)]

engine mjx: jit(vmap(env.step)) under lax.scan for `steps` actions, random actions, on JAX's
default device (the GPU where there is one). engine c: MuJoCo's C engine, one MjData per env,
one thread, the same core (envs/fetch/cengine.py), random actions. Compilation and a warm-up are
excluded. Episodes are not reset (the step does not auto-reset; physics keeps running after
success), which does not change the cost of a step. Writes a JSON list of records.
"""

from __future__ import annotations

import json
import os
import platform
import time
from types import SimpleNamespace

import jax
import numpy as np

from envs.fetch.core import N_SUBSTEPS
from mrbt_jax.cli import UsageError, key_values, parse_choice, parse_int, parse_int_list, run


def bench_mjx(name: str, n: int, steps: int, repeats: int, trace: str | None = None) -> dict:
    from envs.fetch.env import FetchEnv

    env = FetchEnv(name)
    params = env.default_params

    @jax.jit
    def rollout(key, state):
        def body(carry, _):
            key, state = carry
            key, k_a, k_s = jax.random.split(key, 3)
            actions = jax.random.randint(k_a, (n,), 0, env.num_actions)
            _, state, reward, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_s, n), state, actions, params)
            return (key, state), reward.sum()

        (key, state), rewards = jax.lax.scan(body, (key, state), None, length=steps)
        return key, state, rewards.sum()

    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    _, state = reset(jax.random.split(jax.random.PRNGKey(0), n), params)
    t0 = time.perf_counter()
    key, state, r = rollout(jax.random.PRNGKey(1), state)
    jax.block_until_ready(r)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        key, state, r = rollout(key, state)
        jax.block_until_ready(r)
        times.append(time.perf_counter() - t0)
    best = min(times)
    rec = {"engine": "mjx", "task_space": name, "num_envs": n, "steps": steps, "seconds": best,
           "env_steps_per_s": n * steps / best, "physics_steps_per_s": N_SUBSTEPS * n * steps / best,
           "first_call_s_incl_compile": compile_s, "device": str(jax.devices()[0]),
           "device_kind": jax.devices()[0].device_kind,
           "xla_flags": os.environ.get("XLA_FLAGS", "")}
    if trace:  # device kernels of one more rollout, summed by name (where the step's time goes)
        from pathlib import Path

        from experiments.bench.profile_env import trace_kernels

        out = Path(trace) / f"{name}-{n}"
        compiled = rollout.lower(key, state).compile()
        rec["kernels"], _ = trace_kernels(lambda: jax.block_until_ready(compiled(key, state)), compiled,
                                          out / "trace", out / "hlo.txt.gz", steps * N_SUBSTEPS)
        rec["kernels"]["per"] = "physics substep"
    return rec


def bench_c(name: str, n: int, steps: int, repeats: int) -> dict:
    from envs.fetch.cengine import CEngineBatch

    batch = CEngineBatch(name, n)
    rng = np.random.default_rng(0)
    _, state = batch.reset(jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    for _ in range(3):  # compile the jitted core and warm up
        key, k = jax.random.split(key)
        _, state, *_ = batch.step(k, state, rng.integers(0, 8, n))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            key, k = jax.random.split(key)
            _, state, *_ = batch.step(k, state, rng.integers(0, 8, n))
        jax.block_until_ready(state.physics.qpos)
        times.append(time.perf_counter() - t0)
    best = min(times)
    # the physics alone (no JAX core), for comparison
    import mujoco

    datas = batch.datas
    t0 = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            mujoco.mj_step(batch.model, d, nstep=N_SUBSTEPS)
    physics_only = time.perf_counter() - t0
    return {"engine": "c", "task_space": name, "num_envs": n, "steps": steps, "seconds": best,
            "env_steps_per_s": n * steps / best, "physics_steps_per_s": N_SUBSTEPS * n * steps / best,
            "physics_only_env_steps_per_s": n * steps / physics_only, "threads": 1,
            "cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count()}


KEYS = ("engine", "task_space", "envs", "steps", "repeats", "out", "trace")


def main(argv=None):
    a = key_values(os.sys.argv[1:] if argv is None else argv, KEYS, required=("engine",))
    args = SimpleNamespace(
        engine=parse_choice("engine", a["engine"], ("mjx", "c")),
        task_space=parse_choice("task_space", a.get("task_space", "pickandplace2"), ("pickandplace", "pickandplace2")),
        steps=parse_int("steps", a.get("steps", "100"), minimum=1),
        repeats=parse_int("repeats", a.get("repeats", "3"), minimum=1),
        out=a.get("out"), trace=a.get("trace"))
    sizes = parse_int_list("envs", a.get("envs", "1,64,512,4096"), minimum=1)
    if not sizes:
        raise UsageError("envs needs positive integers")
    if args.trace and args.engine != "mjx":
        raise UsageError("trace is for engine=mjx")
    records = []
    for n in sizes:
        if args.engine == "mjx":
            rec = bench_mjx(args.task_space, n, args.steps, args.repeats, args.trace)
        else:
            rec = bench_c(args.task_space, n, args.steps, args.repeats)
        rec.update(jax_version=jax.__version__, python=platform.python_version())
        records.append(rec)
        print(json.dumps({k: v for k, v in rec.items() if k != "kernels"}), flush=True)
        if args.out:
            os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
            with open(args.out, "w") as f:
                json.dump(records, f, indent=2)
    return records


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
