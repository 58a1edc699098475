"""Throughput benchmark: ours against the paper's stack and the fastest JAX grid libraries.

    python -m experiments.bench [suite=env|train|all] [device=cpu|gpu] [out=results/bench]
        [min_log2=8] [max_log2=20] [log2_step=2] [log2s=8,13,16] [tasks=doorkey,lockedroom]
        [workloads=ours,ours+mrbt,xminigrid,navix] [steps=256] [target_steps=33554432] [unroll=1]
        [repeats=3] [autoreset=1] [order=asc|desc] [budget_s=0] [python=1] [python_steps=3000]
        [z3_steps=1000] [vector_workers=auto] [vector_steps=400] [train_log2s=10,12,14] [train_updates=4]
        [train_budget_s=0] [train_trace=0] [train_phases=0] [train_dtypes=float32] [train_convs=im2col]
        [train_mission_vocab=auto]
    python -m experiments.bench plot=results/bench/bench.json   # redraw bench.md / bench.png from it

Suites (random uniform actions everywhere; rollouts are jit(vmap(step)) inside lax.scan):
- env, JAX workloads at 2^min_log2 .. 2^max_log2 parallel envs (or the explicit log2s list):
  `ours` (envs.make(task), egocentric 7x7 obs), `ours+mrbt` (+ predicates, labelling and the
  MRBT tick through MRBTWrapper, reward and action mask), `xminigrid`, `navix` (lazily imported,
  skipped with a message when missing). Each rollout runs T = clamp(target_steps / n, 16, steps)
  steps per call; the carry keeps each library's observation so nothing is dead-code eliminated.
  unroll=K puts K steps into each iteration of the rollout's scan, for every workload alike (on a
  GPU each iteration ends with a device-to-host read of the loop's condition).
- env, Python workloads (python=1): the paper's stack, Farama minigrid stepped in Python with and
  without the Python MRBT (one env, then gymnasium AsyncVectorEnv over one process per core), and
  `farama+mrbt+z3`: one env whose MRBT formulas are each decided by a fresh Z3 solver per step,
  as the authors' code labels (z3_steps steps; still cheaper than theirs, which labels every
  predicate each step where our lazy tick reads only the ticked leaves' formulas).
- train: full masked PPO (mrbt_jax.ppo, `fast` preset losses: 64 steps per env, 4 minibatches,
  4 epochs) with MRBT on LockedRoom at 2^train_log2s envs, `train_updates` updates per call; the
  mission table has a row per word of the task's vocabulary, as `experiments.run` sizes it
  (train_mission_vocab=auto), or train_mission_vocab rows, at least that many (64: the network's
  default table, `ppo.mission_vocab` unset outside experiments.run).

Compile time (lower + compile) is reported apart from run time (best of `repeats` calls after a
first call); XLA's memory analysis of each program and, where the backend reports it, the
device's peak bytes in use so far. budget_s > 0 stops starting new JAX measurements once that
many seconds have passed (the rest is listed as skipped); train_budget_s likewise for training;
order=desc measures the largest batch first, so a budget cut drops the smallest sizes.
train_trace=1 runs each training size once more under `jax.profiler`: its device time by kernel
(`us_per_step` there is per update) goes into the row and `out/trace-ppo-2e<log2>-<dtype>-<conv>/kernels.json`.
train_phases=1 also times the rollout alone (`num_steps` steps of every env under the policy, the
trajectory returned, best of `repeats` calls): `rollout_s` per update and `rollout_share` of an
update's run time, the rest being GAE and the minibatch gradients.
train_dtypes=float32,bfloat16 measures each size with each network computation dtype;
train_convs=im2col,shifted with each form of the network's 2x2 convolutions (`ppo.conv`).
Writes bench.json, bench.md and (with matplotlib) bench.png into `out`.
"""

from __future__ import annotations

import gc
import json
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

from mrbt_jax.cli import (
    UsageError,
    key_values,
    parse_bool,
    parse_choice,
    parse_float,
    parse_int,
    parse_int_list,
    parse_path,
)

WORKLOADS = ("ours", "ours+mrbt", "xminigrid", "navix")
TASKS = ("doorkey", "lockedroom")
PYTHON_WORKLOADS = ("farama", "farama+mrbt", "farama+mrbt+z3", "farama-vec", "farama-vec+mrbt")

OPTS = {
    "suite": "all", "device": "cpu", "out": "results/bench", "min_log2": "8", "max_log2": "20",
    "log2_step": "2", "log2s": "", "tasks": ",".join(TASKS), "workloads": ",".join(WORKLOADS),
    "steps": "256", "target_steps": str(2**25), "min_steps": "16", "unroll": "1", "repeats": "3", "autoreset": "1",
    "order": "asc", "budget_s": "0", "python": "1", "python_steps": "3000", "z3_steps": "1000",
    "vector_workers": "auto",
    "vector_steps": "400",
    "train_task": "lockedroom", "train_log2s": "10,12,14", "train_updates": "4", "train_budget_s": "0",
    "train_trace": "0", "train_phases": "0", "train_dtypes": "float32", "train_convs": "im2col",
    "train_mission_vocab": "auto", "plot": "",
}



class BenchError(SystemExit):
    pass


# -- options ------------------------------------------------------------------------------------

def parse_opts(argv):
    """The options as strings (the suites read them so), each checked with mrbt_jax.cli."""
    opts = {**OPTS, **key_values(argv, OPTS)}
    parse_choice("suite", opts["suite"], ("env", "train", "all"))
    parse_choice("order", opts["order"], ("asc", "desc"))
    parse_choice("device", opts["device"], ("cpu", "gpu"))
    parse_choice("train_task", opts["train_task"], TASKS)
    parse_path("out", opts["out"])
    from mrbt_jax.networks import COMPUTE_DTYPES, CONV_FORMS

    for name, valid in (("tasks", TASKS), ("workloads", WORKLOADS), ("train_dtypes", COMPUTE_DTYPES),
                        ("train_convs", CONV_FORMS)):
        if not _list(opts[name]):  # an empty list would measure nothing
            raise UsageError(f"{name}: empty; valid: {', '.join(valid)}")
        bad = [x for x in _list(opts[name]) if x not in valid]
        if bad:
            raise UsageError(f"{name}: unknown {bad}; valid: {', '.join(valid)}")
    for k in ("min_log2", "max_log2", "log2_step", "steps", "target_steps", "min_steps", "unroll", "repeats",
              "python_steps", "z3_steps", "vector_steps", "train_updates", "train_trace"):
        parse_int(k, opts[k], minimum=0 if k in ("min_log2", "train_trace") else 1)
    for k in ("train_phases", "autoreset", "python"):
        parse_bool(k, opts[k])
    if opts["vector_workers"] != "auto":
        parse_int("vector_workers", opts["vector_workers"], minimum=1)
    for k in ("log2s", "train_log2s"):
        parse_int_list(k, opts[k], minimum=0)
    if opts["suite"] in ("train", "all") and not _list(opts["train_log2s"]):  # log2s= empty means the range
        raise UsageError("train_log2s: empty; give the training batch sizes as powers of two, e.g. train_log2s=10,12")
    for k in ("budget_s", "train_budget_s"):
        if parse_float(k, opts[k]) < 0:
            raise UsageError(f"{k} must be >= 0 (0: no budget), got {opts[k]!r}")
    if opts["train_mission_vocab"] != "auto":
        parse_int("train_mission_vocab", opts["train_mission_vocab"], minimum=1)
    return opts


def mission_table_rows(opts, base_env) -> int | None:
    """The training suite's mission table: the task's vocabulary, as experiments.run sizes it, for
    train_mission_vocab=auto, else that many rows, which must hold every word of the task."""
    from experiments.study import mission_vocab_of

    words = mission_vocab_of(base_env)
    if opts["train_mission_vocab"] == "auto":
        return words
    rows = int(opts["train_mission_vocab"])
    if words is not None and rows < words:
        raise UsageError(f"train_mission_vocab={rows} is fewer rows than {opts['train_task']}'s {words} mission words")
    return rows


def _list(text):
    return [x.strip() for x in str(text).split(",") if x.strip()]


def batch_log2s(opts):
    if opts["log2s"]:
        return sorted({int(x) for x in _list(opts["log2s"])})
    lo, hi, step = int(opts["min_log2"]), int(opts["max_log2"]), int(opts["log2_step"])
    if lo > hi:
        raise BenchError(f"min_log2={lo} > max_log2={hi}")
    out = list(range(lo, hi + 1, step))
    return out if out[-1] == hi else out + [hi]


def ordered(log2s, opts):
    return sorted(log2s, reverse=opts["order"] == "desc")


def rollout_steps(n, opts):
    """Steps per call: about target_steps env steps, within [min_steps, steps]."""
    return int(min(int(opts["steps"]), max(int(opts["min_steps"]), int(opts["target_steps"]) // n)))


# -- our environments and specs -----------------------------------------------------------------

def make_base_env(task):
    import envs

    make = getattr(envs, "make", None)
    if make is None:
        try:
            from envs.registry import make
        except ImportError:
            make = None
    if make is not None:
        return make(task)
    if task == "doorkey":  # until envs.registry lands
        from envs.minigrid.doorkey import DoorKey

        return DoorKey(size=16)
    from envs.minigrid.lockedroom import LockedRoom

    return LockedRoom()


def spec_for(task):
    """(spec, where it came from): the shipped experiments/specs/<task>.yaml."""
    import envs  # noqa: F401  (registers the task space the spec names)
    from mrbt_jax.spec import load_spec
    from mrbt_jax.spec_files import REPO_ROOT, shipped_spec_path

    path = shipped_spec_path(task)
    return load_spec(path), str(path.relative_to(REPO_ROOT))


def spec_mapping(spec):
    return spec.to_dict()


def make_ours(task, n, steps, mrbt, autoreset=True, unroll=1):
    import jax

    from experiments.bench.baselines.jax_peers import Rollout, random_scan
    from experiments.bench.env import spread_step_counts
    from mrbt_jax.autoreset import AUTO_RESET_ALL_MAX_ENVS_GPU, AutoReset, batch_step_of
    from mrbt_jax.wrappers import MRBTWrapper

    env = make_base_env(task)
    meta = {"library": "mrbt-jax", "env_id": f"envs.make({task!r})", "observation": "egocentric 7x7x3 + mission"}
    if mrbt:
        spec, where = spec_for(task)
        env = MRBTWrapper(env, spec, "mrbt")
        meta.update(spec=where, k=spec.k, observation=meta["observation"] + " + action_mask")
    if autoreset:
        env = AutoReset(env)
    meta["autoreset"] = ("AutoReset.batch_step (reset_chunk='auto': on a GPU every env reset every step up to "
                         f"{AUTO_RESET_ALL_MAX_ENVS_GPU} envs, else the finished envs compacted), initial step "
                         "counts spread over [0, max_steps)") if autoreset else "off"
    params = env.default_params

    max_steps = int(params.max_steps)

    def init(key):
        k_reset, k_spread = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, n), params)
        if autoreset:  # episodes end at the steady-state rate from the first step
            state = spread_step_counts(state, k_spread, max_steps)
        return obs, state

    def step_all(carry, actions, key):
        _, state = carry
        # AutoReset.batch_step: the same results as the vmapped step, in the mode faster for n here
        obs, state, reward, _, _, _ = batch_step_of(env)(jax.random.split(key, n), state, actions, params)
        return (obs, state), reward

    return Rollout(init, random_scan(step_all, env.num_actions, n, steps, unroll), meta)


def make_rollout(workload, task, n, steps, autoreset, unroll=1):
    from experiments.bench.baselines import jax_peers

    if workload == "ours":
        return make_ours(task, n, steps, mrbt=False, autoreset=autoreset, unroll=unroll)
    if workload == "ours+mrbt":
        return make_ours(task, n, steps, mrbt=True, autoreset=autoreset, unroll=unroll)
    if workload == "xminigrid":
        return jax_peers.make_xminigrid(task, n, steps, autoreset, unroll)
    return jax_peers.make_navix(task, n, steps, autoreset, unroll)


# -- measurement --------------------------------------------------------------------------------

def _is_oom(e):
    text = str(e)
    return "RESOURCE_EXHAUSTED" in text or "out of memory" in text.lower() or isinstance(e, MemoryError)


def device_peak_bytes():
    import jax

    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001 - backends without stats raise or return None
        return None
    if not stats:
        return None
    return stats.get("peak_bytes_in_use")


def program_bytes(compiled):
    """XLA's static memory analysis of a compiled program (arguments, outputs, temporaries)."""
    try:
        m = compiled.memory_analysis()
    except Exception:  # noqa: BLE001
        return None
    if m is None:
        return None
    return {k: int(getattr(m, f"{k}_size_in_bytes")) for k in ("argument", "output", "temp", "alias")
            if hasattr(m, f"{k}_size_in_bytes")}


def time_call(compiled, carry, key, repeats):
    import jax

    t0 = time.perf_counter()
    carry, checksum = compiled(carry, key)
    jax.block_until_ready(checksum)
    first = time.perf_counter() - t0
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        carry, checksum = compiled(carry, jax.random.fold_in(key, i + 1))
        jax.block_until_ready((carry, checksum))
        times.append(time.perf_counter() - t0)
    return carry, first, times, float(checksum)


def compile_rollout(rollout):
    """(carry, compiled run, init compile s, run compile s): init compiled and called, run (its
    carry donated) compiled, as every bench row times it."""
    import jax

    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    init = jax.jit(rollout.init).lower(key).compile()
    init_compile_s = time.perf_counter() - t0
    carry = init(key)
    jax.block_until_ready(carry)
    run = jax.jit(rollout.run, donate_argnums=0)
    t0 = time.perf_counter()
    compiled = run.lower(carry, key).compile()
    return carry, compiled, init_compile_s, time.perf_counter() - t0


def measure_rollout(rollout, n, steps, repeats):
    """Compile init and run separately, then time `repeats` calls of run. Returns a row dict."""
    import jax

    carry, compiled, init_compile_s, compile_s = compile_rollout(rollout)
    carry, first_s, times, checksum = time_call(compiled, carry, jax.random.PRNGKey(1), repeats)
    del carry
    run_s = min(times)
    return {"envs": n, "steps": steps, "compile_s": compile_s, "init_compile_s": init_compile_s,
            "first_call_s": first_s, "run_s": run_s, "run_s_all": times, "steps_per_s": n * steps / run_s,
            "reward_sum": checksum,
            "program_bytes": program_bytes(compiled), "device_peak_bytes": device_peak_bytes()}


class Clock:
    def __init__(self, budget_s):
        self.t0, self.budget = time.perf_counter(), float(budget_s)

    def over(self):
        return self.budget > 0 and time.perf_counter() - self.t0 > self.budget


def env_suite(opts, log, checkpoint=lambda rows: None):
    rows, notes = [], []
    tasks, workloads = _list(opts["tasks"]), _list(opts["workloads"])
    autoreset = parse_bool("autoreset", opts["autoreset"])
    repeats = int(opts["repeats"])
    unroll = int(opts["unroll"])
    clock = Clock(opts["budget_s"])
    dead: dict[tuple, str] = {}  # (workload, task) -> why no larger batch is tried
    metas = {}
    # sizes outside, so a budget cut drops the same sizes for every workload (the largest with
    # order=asc, the smallest with order=desc)
    for log2 in ordered(batch_log2s(opts), opts):
        n = 2**log2
        steps = rollout_steps(n, opts)
        for task in tasks:
            for w in workloads:
                base = {"suite": "env", "workload": w, "task": task, "envs": n, "steps": steps, "unroll": unroll}
                if (w, task) in dead:
                    rows.append({**base, "status": "skipped", "why": dead[(w, task)]})
                    continue
                if clock.over():
                    rows.append({**base, "status": "skipped", "why": f"budget_s={opts['budget_s']} used up"})
                    continue
                try:
                    rollout = make_rollout(w, task, n, steps, autoreset, unroll)
                    metas[(w, task)] = rollout.meta
                    row = {**base, **measure_rollout(rollout, n, steps, repeats), "status": "ok"}
                except ImportError as e:  # a peer library that is not installed
                    dead[(w, task)] = str(e)
                    notes.append(str(e))
                    log(f"  {w} {task}: {e}")
                    rows.append({**base, "status": "missing", "why": str(e)})
                    continue
                except Exception as e:  # noqa: BLE001 - one broken workload must not lose the run
                    oom = _is_oom(e)
                    why = f"{type(e).__name__}: {str(e).splitlines()[0][:300] if str(e) else ''}"
                    if not oom:
                        dead[(w, task)] = f"failed at 2^{log2} envs ({why})"
                    elif opts["order"] == "asc":  # larger batches would not fit either
                        dead[(w, task)] = f"out of memory at 2^{log2} envs"
                    rows.append({**base, "status": "oom" if oom else "error", "why": why})
                    log(f"  {w} {task} 2^{log2}: {'out of memory' if oom else 'ERROR ' + why}")
                    checkpoint(rows)
                    gc.collect()
                    continue
                rows.append(row)
                checkpoint(rows)
                log(f"  {task:10s} {w:10s} 2^{log2:<2d} T={steps:<4d} {row['steps_per_s']:11.4g} steps/s"
                    f"  compile {row['compile_s']:6.2f} s  run {row['run_s']:.3f} s")
                gc.collect()
    meta = {f"{w}/{t}": m for (w, t), m in metas.items()}
    return rows, sorted(set(notes)), meta


def python_suite(opts, log):
    from experiments.bench.baselines import farama

    rows, notes = [], []
    tasks, steps = _list(opts["tasks"]), int(opts["python_steps"])
    workers = farama.default_workers() if opts["vector_workers"] == "auto" else int(opts["vector_workers"])
    try:
        _, placed = farama.load_minigrid()
    except ImportError as e:
        msg = f"Farama minigrid skipped: {e}"
        log("  " + msg)
        return [], [msg], {}
    if placed:
        notes.append(f"Farama minigrid imported with placeholder modules for {', '.join(placed)} (renderer only)")
    for task in tasks:
        spec, where = spec_for(task)
        data = spec_mapping(spec)
        for w in PYTHON_WORKLOADS:
            with_mrbt = "+mrbt" in w
            try:
                if w.startswith("farama-vec"):
                    r = farama.run_vector(task, workers, int(opts["vector_steps"]), data if with_mrbt else None)
                elif w.endswith("+z3"):
                    r = farama.run_single(task, int(opts["z3_steps"]), data, z3=True)
                else:
                    r = farama.run_single(task, steps, data if with_mrbt else None)
            except Exception as e:  # noqa: BLE001
                why = f"{type(e).__name__}: {e}"
                rows.append({"suite": "python", "workload": w, "task": task, "status": "error", "why": why,
                             "envs": workers if "vec" in w else 1, "steps": 0, "steps_per_s": None})
                log(f"  {task:10s} {w:16s} ERROR {why}")
                continue
            row = {"suite": "python", "workload": w, "task": task, "status": "ok",
                   "envs": r.get("num_envs", 1), **r, "spec": where if with_mrbt else None}
            rows.append(row)
            log(f"  {task:10s} {w:16s} envs={row['envs']:<3d} {row['steps_per_s']:11.4g} steps/s")
    meta = {"farama_ids": dict(farama.FARAMA_IDS), "vector_workers": workers, "minigrid": _dist_version("minigrid"),
            "gymnasium": _dist_version("gymnasium")}
    return rows, notes, meta


def train_suite(opts, log, checkpoint=lambda rows: None):
    import jax

    from mrbt_jax import ppo
    from mrbt_jax.autoreset import AutoReset
    from mrbt_jax.wrappers import MRBTWrapper

    task = opts["train_task"]
    spec, where = spec_for(task)
    base_env = make_base_env(task)
    env = AutoReset(MRBTWrapper(base_env, spec, "mrbt"))
    vocab = mission_table_rows(opts, base_env)
    vocab_override = {} if vocab is None else {"mission_vocab": vocab}
    params = env.default_params
    updates = int(opts["train_updates"])
    clock = Clock(opts["train_budget_s"])
    rows = []
    sizes = [(log2, dt, conv) for log2 in ordered({int(x) for x in _list(opts["train_log2s"])}, opts)
             for dt in _list(opts["train_dtypes"]) for conv in _list(opts["train_convs"])]
    for log2, dtype, conv in sizes:
        n = 2**log2
        base = {"suite": "train", "workload": "ppo+mrbt", "task": task, "envs": n, "compute_dtype": dtype,
                "conv": conv}
        if clock.over():
            rows.append({**base, "status": "skipped", "why": f"train_budget_s={opts['train_budget_s']} used up"})
            continue
        num_steps = ppo.PRESETS["fast"]["num_steps"]
        per_update = n * num_steps
        fast = ppo.PRESETS["fast"]
        minibatches = fast["num_envs"] * fast["num_steps"] // fast["minibatch_size"]  # 4, as the preset
        cfg = ppo.make_config("fast", total_steps=per_update * updates, num_envs=n,
                              minibatch_size=per_update // minibatches, window=per_update, compute_dtype=dtype,
                              conv=conv, **vocab_override)
        try:
            trainer = ppo.make_trainer(cfg, env)
            key = jax.random.PRNGKey(0)
            t0 = time.perf_counter()
            init = jax.jit(trainer.init).lower(key, params).compile()
            init_compile_s = time.perf_counter() - t0
            rs = init(key, params)
            run = jax.jit(lambda r, p: trainer.run(r, p, updates), donate_argnums=0)
            t0 = time.perf_counter()
            compiled = run.lower(rs, params).compile()
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            rs, metrics = compiled(rs, params)
            jax.block_until_ready(metrics)
            first_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            rs, metrics = compiled(rs, params)
            jax.block_until_ready((rs, metrics))
            run_s = time.perf_counter() - t0
            episodes = int(metrics["episodes"].sum())
            success = int(metrics["successes"].sum())
            phases = time_rollout(trainer, rs, params, int(opts["repeats"])) if parse_bool(
                "train_phases", opts["train_phases"]) else None
            kernels = None
            if int(opts["train_trace"]):
                trace_dir = Path(opts["out"]) / f"trace-ppo-2e{log2}-{dtype}-{conv}"
                kernels, rs = trace_train_call(compiled, rs, params, trace_dir, updates)
            del rs
        except Exception as e:  # noqa: BLE001 - keep what was measured
            oom = _is_oom(e)
            why = f"{type(e).__name__}: {str(e).splitlines()[0][:300] if str(e) else ''}"
            rows.append({**base, "status": "oom" if oom else "error", "why": why})
            log(f"  ppo 2^{log2}: {'out of memory' if oom else 'ERROR ' + why}")
            checkpoint(rows)
            gc.collect()
            if not oom or opts["order"] == "asc":
                break
            continue
        steps = updates * per_update
        row = {**base, "status": "ok", "num_steps": num_steps, "minibatch_size": cfg.minibatch_size,
               "update_epochs": cfg.update_epochs, "mission_vocab": cfg.mission_vocab, "updates": updates,
               "steps": steps, "compile_s": compile_s,
               "init_compile_s": init_compile_s, "first_call_s": first_s, "run_s": run_s,
               "steps_per_s": steps / run_s, "episodes_in_timed_call": episodes, "successes_in_timed_call": success,
               "program_bytes": program_bytes(compiled), "device_peak_bytes": device_peak_bytes(), "spec": where}
        if phases is not None:
            row.update(phases, rollout_share=phases["rollout_s"] / (run_s / updates))
        if kernels is not None:
            row["kernels"] = kernels
        rows.append(row)
        checkpoint(rows)
        log(f"  ppo+mrbt {task} envs=2^{log2:<2d} {dtype:8s} {conv:7s} {row['steps_per_s']:11.4g} env steps/s"
            f"  compile {compile_s:6.2f} s  run {run_s:.2f} s ({updates} updates)")
        if phases is not None:
            log(f"    the rollout alone {phases['rollout_s']:.3f} s per update, "
                f"{100 * row['rollout_share']:.0f} % of one")
        gc.collect()
    return rows, [], {"preset": "fast (num_envs, minibatch_size = 1/4 of a rollout, window overridden)"}


def time_rollout(trainer, rs, params, repeats: int) -> dict:
    """The PPO run's rollout alone, compiled as its own program that returns the trajectory (so
    nothing the update would read is dropped): best of `repeats` calls after a first, and the env
    steps one call makes."""
    import jax

    rollout = jax.jit(trainer.rollout).lower(rs, params).compile()
    rs2, traj = jax.block_until_ready(rollout(rs, params))
    env_steps = int(traj.done.size)
    times = []
    for _ in range(repeats):
        del traj  # a trajectory is gigabytes at large batches: hold one at a time
        t0 = time.perf_counter()
        rs2, traj = rollout(rs2, params)
        jax.block_until_ready((rs2, traj))
        times.append(time.perf_counter() - t0)
    return {"rollout_s": min(times), "rollout_s_all": times, "rollout_env_steps": env_steps}


def trace_train_call(compiled, rs, params, out: Path, updates: int):
    """One more call of the compiled PPO run under `jax.profiler`: device time summed by kernel
    name (top 25, per update) into `out/kernels.json`, the optimised HLO beside it."""
    import jax

    from experiments.bench.profile_env import trace_kernels

    table, rs = trace_kernels(lambda: jax.block_until_ready(compiled(rs, params))[0], compiled, out,
                              out / "hlo.txt.gz", updates, top=25)
    if "error" in table:
        return table, rs
    (out / "kernels.json").write_text(json.dumps(table, indent=1))
    return {k: table[k] for k in ("device_busy_us", "events", "events_per_step")} | {"top": table["top"][:12]}, rs


# -- reports ------------------------------------------------------------------------------------

def _dist_version(name):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _fmt(x, digits=3):
    return "-" if x is None else f"{x:.{digits}g}"


def _program_total(b):
    if not b:
        return None
    return b.get("argument", 0) + b.get("output", 0) + b.get("temp", 0) - b.get("alias", 0)


def _mib(b):
    return "-" if b is None else f"{b / 2**20:.0f}"


def render_markdown(result) -> str:
    meta, rows = result["meta"], result["rows"]
    md = [f"# Throughput benchmark ({meta['device_kind']}, jax {meta['jax']}, Python {meta['python']})", "",
          f"Command: `{meta['command']}`  ",
          *([f"XLA_FLAGS: `{meta['xla_flags']}`  "] if meta.get("xla_flags") else []),
          f"Date: {meta['date']}; autoreset: {meta['autoreset']}; "
          f"random uniform actions; steps/s = envs x T / best run time.", ""]
    env_rows = [r for r in rows if r["suite"] == "env"]
    for task in sorted({r["task"] for r in env_rows}):
        rs = [r for r in env_rows if r["task"] == task]
        sizes = sorted({r["envs"] for r in rs})
        workloads = [w for w in WORKLOADS if any(r["workload"] == w for r in rs)]
        cell = {(r["workload"], r["envs"]): r for r in rs}

        def show(r, key, f=_fmt):
            if r is None:
                return ""
            return f(r.get(key)) if r["status"] == "ok" else r["status"]

        head = ["| workload | " + " | ".join(f"2^{int(math.log2(s))}" for s in sizes) + " |",
                "|---|" + "---:|" * len(sizes)]
        md += [f"## {task}: env steps/s", "", *head]
        md += [f"| {w} | " + " | ".join(show(cell.get((w, s)), "steps_per_s") for s in sizes) + " |" for w in workloads]
        def compile_cell(r):
            return f"{r['compile_s']:.1f} / {r['steps']}" if r is not None and r["status"] == "ok" else show(r, "x")

        md += ["", "Compile time (s) / steps per call T:", "", *head]
        md += [f"| {w} | " + " | ".join(compile_cell(cell.get((w, s))) for s in sizes) + " |" for w in workloads]
        md += ["", "XLA program memory, arguments + outputs + temporaries, donated buffers once (MiB):", "", *head]

        def prog(r):
            if r is None or r["status"] != "ok" or not r.get("program_bytes"):
                return show(r, "x") if r is not None and r["status"] != "ok" else "-"
            return _mib(_program_total(r["program_bytes"]))

        md += [f"| {w} | " + " | ".join(prog(cell.get((w, s))) for s in sizes) + " |" for w in workloads]
        peaks = [r.get("device_peak_bytes") for r in rs if r["status"] == "ok" and r.get("device_peak_bytes")]
        if peaks:
            md += ["", f"Device peak bytes in use (whole process, so far) at the end: {_mib(max(peaks))} MiB."]
        ratios = []
        for s in sizes:
            ours = cell.get(("ours+mrbt", s))
            peers = [cell.get((p, s)) for p in ("xminigrid", "navix")]
            peers = [p for p in peers if p is not None and p["status"] == "ok"]
            if ours is not None and ours["status"] == "ok" and peers:
                best = max(peers, key=lambda p: p["steps_per_s"])
                ratio = ours["steps_per_s"] / best["steps_per_s"]
                ratios.append(f"2^{int(math.log2(s))}: {ratio:.2f}x ({best['workload']})")
        if ratios:
            md += ["", "ours+mrbt / fastest peer at the same batch: " + "; ".join(ratios) + "."]
        md.append("")
    py_rows = [r for r in rows if r["suite"] == "python"]
    if py_rows:
        md += ["## The paper's stack: Farama minigrid in Python", "",
               "| task | workload | envs (processes) | steps/s | steps timed |", "|---|---|---:|---:|---:|"]
        md += [f"| {r['task']} | {r['workload']} | {r['envs']} | "
               f"{_fmt(r['steps_per_s']) if r['status'] == 'ok' else r['status']} | {r['steps']} |" for r in py_rows]
        for task in sorted({r["task"] for r in py_rows}):
            ours = [r for r in env_rows if r["task"] == task and r["workload"] == "ours+mrbt" and r["status"] == "ok"]
            if not ours:
                continue
            best = max(ours, key=lambda r: r["steps_per_s"])
            for w, what in (("farama+mrbt", "one Farama env + Python MRBT"),
                            ("farama+mrbt+z3", "one Farama env + Python MRBT with Z3 labels")):
                paper = [r for r in py_rows if r["task"] == task and r["workload"] == w and r["status"] == "ok"]
                if paper:
                    md.append(f"\n{task}: best ours+mrbt ({_fmt(best['steps_per_s'])} steps/s at "
                              f"{best['envs']} envs) = {best['steps_per_s'] / paper[0]['steps_per_s']:.3g}x {what}.")
        md.append("")
    tr = [r for r in rows if r["suite"] == "train"]
    if tr:
        md += ["## Full PPO training with MRBT", "",
               "| task | envs | network dtype | conv | updates/call | env steps/s | compile (s) | run (s) "
               "| program MiB |",
               "|---|---:|---|---|---:|---:|---:|---:|---:|"]
        for r in tr:
            # JSONs from before the options
            dt, conv = r.get("compute_dtype", "float32"), r.get("conv", "im2col")
            if r["status"] != "ok":
                md.append(f"| {r['task']} | {r['envs']} | {dt} | {conv} | | {r['status']} | | | |")
                continue
            tot = _program_total(r.get("program_bytes"))
            md.append(f"| {r['task']} | {r['envs']} | {dt} | {conv} | {r['updates']} | {_fmt(r['steps_per_s'])} | "
                      f"{r['compile_s']:.1f} | {r['run_s']:.2f} | {_mib(tot)} |")
        shares = [r for r in tr if r.get("rollout_share") is not None]
        if shares:
            md.append("")
            md += [f"{r['task']} 2^{int(math.log2(r['envs']))} {r.get('compute_dtype', 'float32')} "
                   f"{r.get('conv', 'im2col')}: the rollout alone {r['rollout_s']:.3f} s per update, "
                   f"{100 * r['rollout_share']:.0f} % of an update (the rest: GAE and the minibatch gradients)  "
                   for r in shares]
        md.append("")
    if result.get("notes"):
        md += ["## Notes", ""] + [f"- {n}" for n in result["notes"]] + [""]
    return "\n".join(md)


def render_plot(result, path) -> str | None:
    """bench.png: steps/s against envs, one panel per task. Returns a note if it cannot."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return ("matplotlib is not installed: no bench.png; redraw it elsewhere with "
                f"`python -m experiments.bench plot={path.parent / 'bench.json'}`")
    env_rows = [r for r in result["rows"] if r["suite"] == "env" and r["status"] == "ok"]
    py_rows = [r for r in result["rows"] if r["suite"] == "python"]
    tr_rows = [r for r in result["rows"] if r["suite"] == "train" and r["status"] == "ok"]
    tasks = sorted({r["task"] for r in env_rows} | {r["task"] for r in py_rows} | {r["task"] for r in tr_rows})
    if not tasks:
        return "nothing to plot"
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.5 * len(tasks), 4.8), squeeze=False)
    styles = {"ours": "o-", "ours+mrbt": "s-", "xminigrid": "^--", "navix": "v--"}
    for ax, task in zip(axes[0], tasks):
        for w in WORKLOADS:
            rs = sorted((r for r in env_rows if r["task"] == task and r["workload"] == w), key=lambda r: r["envs"])
            if rs:
                ax.plot([r["envs"] for r in rs], [r["steps_per_s"] for r in rs], styles[w], label=w)
        for r in py_rows:
            if r["task"] == task and r["workload"].endswith("+mrbt") and r["status"] == "ok":
                ax.axhline(r["steps_per_s"], ls=":", lw=1, color="grey" if "vec" in r["workload"] else "black")
                ax.annotate(f"{r['workload']} ({r['envs']})", (1, r["steps_per_s"]), xycoords=("axes fraction", "data"),
                            ha="right", va="bottom", fontsize=7)
        rs = sorted((r for r in tr_rows if r["task"] == task), key=lambda r: r["envs"])
        if rs:
            ax.plot([r["envs"] for r in rs], [r["steps_per_s"] for r in rs], "D-", color="purple",
                    label="PPO+MRBT (train)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("parallel environments")
        ax.set_ylabel("env steps / s")
        ax.set_title(f"{task} ({result['meta']['device_kind']})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return None


def write_reports(result, out: Path, log, stem="bench", write_json=True):
    """<stem>.json (unless redrawing from it), <stem>.md and, with matplotlib, <stem>.png."""
    out.mkdir(parents=True, exist_ok=True)
    note = render_plot(result, out / f"{stem}.png")
    if note and write_json and note not in result["notes"]:
        result["notes"].append(note)
    written = []
    if write_json:
        (out / f"{stem}.json").write_text(json.dumps(result, indent=2, default=str))
        written.append(out / f"{stem}.json")
    (out / f"{stem}.md").write_text(render_markdown(result))
    written += [out / f"{stem}.md"] + ([] if note else [out / f"{stem}.png"])
    log("wrote " + ", ".join(map(str, written)) + (f" ({note})" if note else ""))


# -- main ---------------------------------------------------------------------------------------

def read_bench_json(path: Path) -> dict:
    """A bench.json to redraw (plot=): the file must exist and hold a run's "meta" and "rows"."""
    if not path.is_file():
        raise UsageError(f"plot: no such file {str(path)!r}")
    try:
        result = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"plot: {str(path)!r} is not JSON ({e})") from None
    if not isinstance(result, dict) or not isinstance(result.get("rows"), list) or "meta" not in result:
        raise UsageError(f"plot: {str(path)!r} is not a bench.json (no \"meta\" and \"rows\" list)")
    return result


def main(argv=None, log=print):
    argv = list(sys.argv[1:] if argv is None else argv)
    opts = parse_opts(argv)
    if opts["plot"]:
        path = Path(opts["plot"])
        result = read_bench_json(path)
        write_reports(result, path.parent, log, stem=path.stem, write_json=False)
        return result
    if opts["device"] == "cpu":
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax

    if opts["device"] == "cpu":
        jax.config.update("jax_platforms", "cpu")
    dev = jax.devices()[0]
    if opts["device"] == "gpu" and dev.platform != "gpu":
        raise BenchError(f"device=gpu but JAX's first device is {dev} (platform {dev.platform})")
    warnings.filterwarnings("ignore", message=".*donated buffers were not usable.*")
    warnings.filterwarnings("ignore", message=".*Some donated buffers were not usable.*")
    t_start = time.perf_counter()
    meta = {"device": str(dev), "device_kind": getattr(dev, "device_kind", dev.platform), "platform": dev.platform,
            "jax": jax.__version__, "python": platform.python_version(), "cpu_count": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "command": "python -m experiments.bench " + " ".join(argv), "options": opts,
            # compiler flags change the numbers (for example command buffers around while loops)
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "autoreset": parse_bool("autoreset", opts["autoreset"])}
    result = {"meta": meta, "rows": [], "notes": []}
    out = Path(opts["out"])
    out.mkdir(parents=True, exist_ok=True)

    def checkpointer(done_rows):
        # partial results survive a timeout: bench.partial.json after every measurement
        def write(rows):
            snap = {**result, "rows": done_rows + rows}
            (out / "bench.partial.json").write_text(json.dumps(snap, indent=2, default=str))
        return write

    if opts["suite"] in ("env", "all"):
        if parse_bool("python", opts["python"]):
            log("paper's stack (Farama minigrid in Python):")
            rows, notes, m = python_suite(opts, log)
            result["rows"] += rows
            result["notes"] += notes
            meta["python_suite"] = m
        log("JAX env rollouts:")
        rows, notes, m = env_suite(opts, log, checkpointer(list(result["rows"])))
        result["rows"] += rows
        result["notes"] += notes
        meta["workloads"] = m
    if opts["suite"] in ("train", "all"):
        log("PPO training:")
        rows, notes, m = train_suite(opts, log, checkpointer(list(result["rows"])))
        result["rows"] += rows
        result["notes"] += notes
        meta["train"] = m
    meta["placeholders"] = __import__("experiments.bench.baselines.placeholders", fromlist=["x"]).placeholders_in_use()
    meta["total_s"] = time.perf_counter() - t_start
    write_reports(result, out, log)
    (out / "bench.partial.json").unlink(missing_ok=True)
    log(f"total {meta['total_s']:.0f} s")
    return result

