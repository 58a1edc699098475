"""Fetch environment throughput: actions (each 20 physics substeps) per second vs parallel envs.

    python -m experiments.bench.fetch engine=mjx envs=1,64,512,4096,16384 out=results/bench_fetch_mjx.json
    python -m experiments.bench.fetch engine=c envs=1,16,64,256 out=results/bench_fetch_c.json
    taskset -c 0-3 python -m experiments.bench.fetch engine=host envs=32 threads=1,2,3,4
        [task_space=pickandplace|pickandplace2] [steps=100] [repeats=3] [trace=DIR (mjx only)]

engine mjx: jit(vmap(env.step)) under lax.scan for `steps` actions, random actions, on JAX's
default device (the GPU where there is one). engine c: MuJoCo's C engine, one MjData per env,
one thread, the same core (envs/fetch/cengine.py), random actions. Compilation and a warm-up are
excluded. engine host: the physics callback of training on the C engine alone
(envs/fetch/hostenv.py `host_substeps`: 20 substeps for every env of a batch) on `threads` threads
each, from the block at rest under a jittered grip; its result does not depend on the thread
count. Episodes are not reset (the step does not auto-reset; physics keeps running after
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
from mrbt_jax.cli import UsageError, key_values, parse_choice, parse_int, parse_int_list, parse_path, run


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


def bench_host(name: str, n: int, steps: int, repeats: int, threads: int) -> dict:
    from envs.fetch import core as C
    from envs.fetch import model as M
    from envs.fetch.hostenv import host_substeps

    rng = np.random.default_rng(0)
    rest = np.array([1.30, 0.80, C.BLOCK_REST_Z, 1, 0, 0, 0, 0, 0, 0, 0.05, 0.05], np.float32)
    qpos = np.tile(rest, (n, 1))
    qvel, warm = np.zeros((n, M.NV), np.float32), np.zeros((n, M.NV), np.float32)
    mocap = (np.tile(M.GRIP_HOME, (n, M.NMOCAP, 1)) + rng.normal(0, 0.03, (n, M.NMOCAP, 3))).astype(np.float32)
    ctrl = np.full((n, M.NU), C.FINGER_CLOSED_CTRL, np.float32)
    host_substeps(qpos, qvel, warm, mocap, ctrl, threads=threads)  # warm-up (the thread pool)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            host_substeps(qpos, qvel, warm, mocap, ctrl, threads=threads)
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {"engine": "host", "task_space": name, "num_envs": n, "steps": steps, "seconds": best,
            "env_steps_per_s": n * steps / best, "threads": threads, "cores": len(os.sched_getaffinity(0)),
            "cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count()}


KEYS = ("engine", "task_space", "envs", "steps", "repeats", "out", "trace", "threads")


def main(argv=None):
    a = key_values(os.sys.argv[1:] if argv is None else argv, KEYS, required=("engine",))
    args = SimpleNamespace(
        engine=parse_choice("engine", a["engine"], ("mjx", "c", "host")),
        task_space=parse_choice("task_space", a.get("task_space", "pickandplace2"), ("pickandplace", "pickandplace2")),
        steps=parse_int("steps", a.get("steps", "100"), minimum=1),
        repeats=parse_int("repeats", a.get("repeats", "3"), minimum=1),
        out=parse_path("out", a["out"]) if "out" in a else None,
        trace=parse_path("trace", a["trace"]) if "trace" in a else None)
    sizes = parse_int_list("envs", a.get("envs", "1,64,512,4096"), minimum=1)
    if not sizes:
        raise UsageError("envs needs positive integers")
    if args.trace and args.engine != "mjx":
        raise UsageError("trace is for engine=mjx")
    if "threads" in a and args.engine != "host":
        raise UsageError("threads is for engine=host")
    thread_counts = parse_int_list("threads", a.get("threads", "1"), minimum=1)
    if not thread_counts:
        raise UsageError("threads needs positive integers")
    records = []
    for n, threads in [(n, t) for n in sizes for t in (thread_counts if args.engine == "host" else [1])]:
        if args.engine == "mjx":
            rec = bench_mjx(args.task_space, n, args.steps, args.repeats, args.trace)
        elif args.engine == "host":
            rec = bench_host(args.task_space, n, args.steps, args.repeats, threads)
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
