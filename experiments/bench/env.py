"""Environment throughput: steps/s of the JAX MiniGrid envs vs number of parallel envs (2^a..2^b),
with Farama minigrid measured in the same run as the baseline.

    python -m experiments.bench.env out=results/bench_env [envs=doorkey,lockedroom,dronesupplier]
        [min_log2=8] [max_log2=16] [log2_step=1] [total_steps=2097152] [repeats=3] [farama_seconds=5]
        [stochastic=false] [mrbt=false] [autoreset=chunked|plain|plain,chunked] [reset_chunk=auto|N]
        [steps=N] [desync=1|0] [farama=1|0]

Each JAX measurement runs `total_steps / num_envs` steps (at least 8; `steps` fixes it) of a
jitted lax.scan over a batched step with uniformly random actions and same-step autoreset (a
finished env is reset in the step it ends, `mrbt_jax.autoreset.AutoReset`), after one
compile-and-warm-up call; the best of `repeats` timings is reported.

- `autoreset=plain`: `jax.vmap(AutoReset.step)`, which computes a fresh reset for every env on
  every step and selects it where the episode ended; `chunked`: `AutoReset.batch_step`, which
  resets only the finished envs, `reset_chunk` at a time (bit-identical results). Several
  modes in one run give their ratio to the first; per size they are compiled first, then timed
  interleaved, so load drifts on a shared machine hit them alike.
- `mrbt=true`: wrap the env in `MRBTWrapper(env, experiments/specs/<env>.yaml, "mrbt")`, so every
  step also labels the state and ticks the MRBT (env + labels + tick).
- `desync=1` (default): the initial step counts are spread uniformly over [0, max_steps), so
  episodes end at the steady-state rate from the first step instead of all at once after
  max_steps (random actions almost always run to the time limit); the amortised cost of both
  modes is the same either way, but short timed calls would otherwise see no reset at all.
Farama is one process stepping one env with random actions (reset on episode end).
Writes <out>/bench_env.json and <out>/bench_env.md.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

import envs
from mrbt_jax.cli import (
    UsageError,
    key_values,
    parse_bool,
    parse_choice,
    parse_float,
    parse_int,
    parse_list,
    parse_path,
    run,
)

FARAMA = {
    "doorkey": lambda: __import__("minigrid.envs.doorkey", fromlist=["x"]).DoorKeyEnv(size=16, max_steps=500),
    "lockedroom": lambda: __import__("minigrid.envs.lockedroom", fromlist=["x"]).LockedRoomEnv(),
    "dronesupplier": lambda: __import__("envs.minigrid.farama_dronesupplier", fromlist=["x"]).DroneSupplierEnv(),
}


def wrap(name, env, mrbt: bool, mode: str, reset_chunk):
    from mrbt_jax.autoreset import AutoReset
    from mrbt_jax.wrappers import MRBTWrapper

    if mrbt:
        from mrbt_jax.spec import load_spec
        from mrbt_jax.spec_files import spec_for_task_space

        env = MRBTWrapper(env, load_spec(spec_for_task_space(env.task_space.name)), "mrbt")
    return AutoReset(env, reset_chunk=None if mode == "plain" else reset_chunk)


def spread_step_counts(states, key, max_steps: int):
    """Batched env states with step counts uniform over [0, max_steps): episodes then end at the
    steady-state rate from the first step (random actions almost always run to the time limit), so
    a short timed call of an auto-reset that resets only finished envs still sees resets."""
    n = jax.tree_util.tree_leaves(states)[0].shape[0]
    counts = jax.random.randint(key, (n,), 0, max_steps)
    if hasattr(states, "env_state"):  # MRBTWrapper
        return states.replace(env_state=states.env_state.replace(step_count=counts))
    return states.replace(step_count=counts)


def make_rollout(env, num_envs: int, steps: int, mode: str = "chunked", desync: bool = True):
    """env: an AutoReset; mode "plain" vmaps its per-env step, "chunked" uses its batch_step."""
    params = env.default_params
    v_reset = jax.vmap(env.reset, in_axes=(0, None))
    v_step = jax.vmap(env.step, in_axes=(0, 0, 0, None)) if mode == "plain" else env.batch_step
    max_steps = int(params.max_steps)

    def body(carry, _):
        key, obs, states = carry
        key, k_act, k_step = jax.random.split(key, 3)
        actions = jax.random.randint(k_act, (num_envs,), 0, env.num_actions)
        obs, states, r, term, trunc, info = v_step(jax.random.split(k_step, num_envs), states, actions, params)
        # the whole observation stays in the carry (a policy would read all of it), so XLA cannot
        # drop any of it as dead code
        return (key, obs, states), jnp.sum(r).astype(jnp.float32)

    @jax.jit
    def rollout(key):
        k0, k1, key = jax.random.split(key, 3)
        obs, states = v_reset(jax.random.split(k0, num_envs), params)
        if desync:
            states = spread_step_counts(states, k1, max_steps)
        (_, obs, states), out = jax.lax.scan(body, (key, obs, states), None, length=steps)
        return jnp.sum(out) + sum(jnp.sum(x).astype(jnp.float32) for x in jax.tree_util.tree_leaves(obs))

    return rollout


def time_jax(env, num_envs, steps, repeats, mode="chunked", desync=True):
    return time_modes({mode: env}, num_envs, steps, repeats, desync)[mode]


def time_modes(envs_by_mode: dict, num_envs, steps, repeats, desync=True):
    """Compile every mode's rollout, then time them interleaved (mode A, mode B, A, B, ...), so
    that load drifts on a shared machine hit all modes alike; best of `repeats` per mode."""
    fns, out = {}, {}
    for mode, env in envs_by_mode.items():
        fns[mode] = make_rollout(env, num_envs, steps, mode, desync)
        t0 = time.perf_counter()
        fns[mode](jax.random.key(0)).block_until_ready()
        out[mode] = {"num_envs": num_envs, "steps_per_call": steps, "mode": mode, "seconds": float("inf"),
                     "compile_and_first_call_s": time.perf_counter() - t0}
    for i in range(repeats):
        for mode, fn in fns.items():
            t0 = time.perf_counter()
            fn(jax.random.key(i + 1)).block_until_ready()
            out[mode]["seconds"] = min(out[mode]["seconds"], time.perf_counter() - t0)
    for r in out.values():  # the reset of the initial batch is inside the timed call: count steps only
        r["steps_per_s"] = num_envs * steps / r["seconds"]
    return out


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
             f"Command: `{res['command']}`  ", f"Load average at start / end: {res.get('loadavg')}", "",
             f"Workload: {'env + labels + MRBT tick' if res.get('mrbt') else 'env'}, AutoReset modes "
             f"{', '.join(res['modes'])} (reset_chunk={res.get('reset_chunk')}), desync={res.get('desync')}", ""]
    if res["farama"]:
        lines += ["Farama minigrid baseline (one process, one env, random actions): " +
                  ", ".join(f"{k} {v['steps_per_s']:,.0f} steps/s" for k, v in res["farama"].items()), ""]
    modes = res["modes"]
    for name, rows in res["jax"].items():
        header = f"| {name}: parallel envs | " + " | ".join(f"{m} steps/s" for m in modes)
        header += "".join(f" | {m} / {modes[0]}" for m in modes[1:]) + " |"
        lines += [header, "|" + "---|" * (1 + 2 * len(modes) - 1)]
        for s in sorted({r["num_envs"] for r in rows}):
            by = {r["mode"]: r for r in rows if r["num_envs"] == s}
            row = [f"{s:,}"] + [f"{by[m]['steps_per_s']:,.0f}" if m in by else "-" for m in modes]
            for m in modes[1:]:
                ok = m in by and modes[0] in by
                row.append(f"{by[m]['steps_per_s'] / by[modes[0]]['steps_per_s']:.2f}x" if ok else "-")
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


KEYS = ("out", "envs", "min_log2", "max_log2", "log2_step", "total_steps", "repeats", "farama_seconds",
        "stochastic", "mrbt", "autoreset", "reset_chunk", "steps", "desync", "farama")


def parse_args(argv: list[str]) -> SimpleNamespace:
    a = key_values(argv, KEYS, required=("out",))
    parse_path("out", a["out"])
    args = SimpleNamespace(
        out=a["out"], min_log2=parse_int("min_log2", a.get("min_log2", "8"), minimum=0),
        max_log2=parse_int("max_log2", a.get("max_log2", "16"), minimum=0),
        log2_step=parse_int("log2_step", a.get("log2_step", "1"), minimum=1),
        total_steps=parse_int("total_steps", a.get("total_steps", str(1 << 21)), minimum=1),
        repeats=parse_int("repeats", a.get("repeats", "3"), minimum=1),
        farama_seconds=parse_float("farama_seconds", a.get("farama_seconds", "5")),
        stochastic=parse_bool("stochastic", a.get("stochastic", "false")),
        mrbt=parse_bool("mrbt", a.get("mrbt", "false")),
        steps=parse_int("steps", a.get("steps", "0"), minimum=0),
        desync=parse_bool("desync", a.get("desync", "1")), farama=parse_bool("farama", a.get("farama", "1")))
    args.modes = [parse_choice("autoreset", m, ("plain", "chunked")) for m in parse_list(a.get("autoreset", "chunked"))]
    if not args.modes:
        raise UsageError("autoreset must list plain and/or chunked")
    chunk = a.get("reset_chunk", "auto")
    args.reset_chunk = chunk if chunk == "auto" else parse_int("reset_chunk", chunk, minimum=1)
    args.names = [parse_choice("envs", n, tuple(FARAMA)) for n in parse_list(a.get("envs", ",".join(FARAMA)))]
    if not args.min_log2 <= args.max_log2 <= 24:
        raise UsageError("need 0 <= min_log2 <= max_log2 <= 24")
    return args


def main(argv=None):
    argv = list(os.sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    modes, reset_chunk, names = args.modes, args.reset_chunk, args.names
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python -m experiments.bench.env " + " ".join(argv)
    res = {"device": device_description(), "command": command, "stochastic": args.stochastic,
           "mrbt": args.mrbt, "modes": modes, "reset_chunk": reset_chunk, "desync": bool(args.desync),
           "loadavg": [list(os.getloadavg())], "farama": {}, "jax": {}}
    for name in names:
        if args.farama:
            res["farama"][name] = time_farama(name, args.farama_seconds, args.stochastic)
            print(f"farama {name}: {res['farama'][name]['steps_per_s']:,.0f} steps/s", flush=True)
        base = envs.make(name, stochastic=args.stochastic)
        res["jax"][name] = []
        for k in range(args.min_log2, args.max_log2 + 1, max(1, args.log2_step)):
            n = 1 << k
            steps = args.steps if args.steps > 0 else max(8, args.total_steps // n)
            timed = time_modes({m: wrap(name, base, args.mrbt, m, reset_chunk) for m in modes}, n, steps,
                               args.repeats, bool(args.desync))
            for mode, r in timed.items():
                res["jax"][name].append(r)
                print(f"jax {name} {mode} n={n}: {r['steps_per_s']:,.0f} steps/s "
                      f"(compile {r['compile_and_first_call_s']:.1f} s)", flush=True)
            (out / "bench_env.json").write_text(json.dumps(res, indent=2))
    res["loadavg"].append(list(os.getloadavg()))
    (out / "bench_env.json").write_text(json.dumps(res, indent=2))
    (out / "bench_env.md").write_text(to_markdown(res))
    print(to_markdown(res))


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
