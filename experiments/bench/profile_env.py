"""Where the time of one batched MiniGrid step goes: component timings and a GPU kernel profile.

    python -m experiments.bench.profile_env out=DIR [env=lockedroom] [log2=16] [steps=64] [repeats=3]
        [stochastic=false] [parts=all|raw,observe,...] [trace=1]

Each part is a jitted `lax.scan` of `steps` steps over 2^log2 envs (random actions, best of
`repeats` timed calls after a compile call), reported as ns per env-step and steps/s:

- `apply`: the action rules and the stochastic drop only (`core.apply_action`, `stochastic_drop`);
  `apply_nodrop`: the action rules alone (what a deterministic env would pay without the drop);
- `observe`: the egocentric view only (the agent turns each step so the view changes);
  `observe_bits`: the same view with `visibility_bitwise` (shifts instead of the row table);
  `observe_fused`: the same view without the occlusion's fusion barriers (`materialise=False`);
- `success`: `fast_success` only; `predicates`: the labeling function only (it reads the object
  cells), `predicates_scan`: the same from every cell with the segment-min search,
  `predicates_dense`: from every cell with the dense search;
- `reset`: a fresh `env.reset` for every env on every step (the auto-reset's worst case);
- `raw`: `vmap(env.step)` without reset; `autoreset`: `AutoReset.batch_step` (the bench's `ours`);
- `mrbt`: the same with `MRBTWrapper(..., "mrbt")` (the bench's `ours+mrbt`).

With `trace=1` the `autoreset` and `mrbt` rollouts run once more under `jax.profiler.trace`
with a Perfetto trace; the device events are summed by name into `<out>/kernels-<part>.json`
(top kernels, their share of device time, launches per step), and the optimised HLO of each
is written as `<out>/hlo-<part>.txt.gz` so that fusion names can be looked up.
Writes `<out>/profile_env.json` and `<out>/profile_env.md`.
"""

from __future__ import annotations

import functools
import gzip
import json
import os
import time
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import jax
import jax.numpy as jnp

import envs
from envs.minigrid.constants import VIEW_SIZE
from envs.minigrid.core import apply_action, stochastic_drop
from envs.minigrid.observation import observe, visibility
from envs.minigrid.predicates import first_cells_dense, first_cells_segment, predicates, predicates_by_scan
from experiments.bench.env import device_description, spread_step_counts
from mrbt_jax.cli import UsageError, key_values, parse_bool, parse_choice, parse_int, parse_list, parse_path, run

PARTS = ("apply", "apply_nodrop", "observe", "observe_bits", "observe_fused", "success", "predicates",
         "predicates_scan", "predicates_dense", "reset", "raw", "autoreset", "mrbt")


def visibility_bitwise(see_through):
    """`observation.visibility` with each row's sideways closure computed by shifts (six
    spread steps) instead of a table lookup: elementwise integer work that a GPU fuses, where the
    table is a gather. Same result (tests/bench/test_profile_env.py)."""
    v, half = VIEW_SIZE, VIEW_SIZE // 2
    bits = (1 << jnp.arange(v, dtype=jnp.int32))
    t_rows = jnp.sum(see_through.astype(jnp.int32) * bits[:, None], axis=0)
    full = (1 << v) - 1
    seeds = jnp.int32(1 << half)
    rows = [None] * v
    for vy in range(v - 1, -1, -1):
        m = seeds
        for _ in range(v - 1):
            s = m & t_rows[vy]
            m = (m | (s << 1) | (s >> 1)) & full
        rows[vy] = m
        s = m & t_rows[vy]
        seeds = (s | (s << 1) | (s >> 1)) & full
    return (jnp.stack(rows)[None, :] & bits[:, None]) != 0


def _leaf_sum(tree):
    return sum(jnp.sum(x).astype(jnp.float32) for x in jax.tree_util.tree_leaves(tree))


def make_part(part: str, name: str, n: int, steps: int, stochastic: bool):
    """A jitted rollout(key) -> scalar for one part (its whole output feeds the scalar, so XLA
    keeps all of it)."""
    from mrbt_jax.autoreset import AutoReset
    from mrbt_jax.wrappers import MRBTWrapper

    base = envs.make(name, stochastic=stochastic)
    if part == "mrbt":
        from mrbt_jax.spec import load_spec
        from mrbt_jax.spec_files import spec_for_task_space

        env = AutoReset(MRBTWrapper(base, load_spec(spec_for_task_space(base.task_space.name)), "mrbt"))
    else:
        env = AutoReset(base)
    params = env.default_params
    inner = base.default_params

    def init(key):
        k0, k1 = jax.random.split(key)
        obs, states = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, n), params)
        return obs, spread_step_counts(states, k1, int(inner.max_steps))

    def body(carry, _):
        key, obs, states = carry
        key, k_act, k_step = jax.random.split(key, 3)
        actions = jax.random.randint(k_act, (n,), 0, base.num_actions)
        keys = jax.random.split(k_step, n)
        acc = jnp.float32(0)
        if part == "apply":
            def one(s, a, k):
                out = apply_action(s, a, base.boxes_pickable, write=False)  # as the env: both cells in one write
                new, dropped = stochastic_drop(out.state, a, jax.random.uniform(k), inner.drop_prob,
                                               pending=out.front_write)
                return new.replace(step_count=s.step_count + 1), out.reached_goal | dropped
            states, flag = jax.vmap(one)(states, actions, keys)
            acc = jnp.sum(flag).astype(jnp.float32)
        elif part == "apply_nodrop":
            def one(s, a):
                out = apply_action(s, a, base.boxes_pickable)
                return out.state.replace(step_count=s.step_count + 1), out.reached_goal
            states, flag = jax.vmap(one)(states, actions)
            acc = jnp.sum(flag).astype(jnp.float32)
        elif part in ("observe", "observe_bits", "observe_fused"):
            states = states.replace(agent_dir=(states.agent_dir + 1) % 4)
            vis = {"observe": visibility, "observe_bits": visibility_bitwise,
                   "observe_fused": functools.partial(visibility, materialise=False)}[part]
            obs = jax.vmap(lambda st: observe(st, vis))(states)
        elif part == "success":
            states = states.replace(agent_dir=(states.agent_dir + 1) % 4,
                                    agent_pos=states.agent_pos.at[:, 0].set(1 + (states.agent_pos[:, 0] % 3)))
            acc = jnp.sum(jax.vmap(base.fast_success)(states)).astype(jnp.float32)
        elif part.startswith("predicates"):
            states = states.replace(agent_dir=(states.agent_dir + 1) % 4,
                                    agent_pos=states.agent_pos.at[:, 0].set(1 + (states.agent_pos[:, 0] % 3)))
            if part == "predicates":
                acc = _leaf_sum(jax.vmap(predicates)(states))
            else:
                search = first_cells_dense if part == "predicates_dense" else first_cells_segment
                acc = _leaf_sum(jax.vmap(lambda st: predicates_by_scan(st, search))(states))
        elif part == "reset":
            obs, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
        else:
            step = jax.vmap(env.env.step, in_axes=(0, 0, 0, None)) if part == "raw" else env.batch_step
            obs, states, r, term, trunc, _ = step(keys, states, actions, params)
            acc = jnp.sum(r) + jnp.sum(term | trunc).astype(jnp.float32)
        return (key, obs, states), acc

    @jax.jit
    def rollout(key, obs, states):
        (_, obs, states), out = jax.lax.scan(body, (key, obs, states), None, length=steps)
        return jnp.sum(out) + _leaf_sum(obs) + _leaf_sum(states)

    return rollout, jax.jit(init)


def time_part(part, name, n, steps, repeats, stochastic):
    rollout, init = make_part(part, name, n, steps, stochastic)
    obs, states = init(jax.random.key(0))
    t0 = time.perf_counter()
    compiled = rollout.lower(jax.random.key(1), obs, states).compile()
    compile_s = time.perf_counter() - t0
    compiled(jax.random.key(1), obs, states).block_until_ready()
    best = float("inf")
    for i in range(repeats):
        t0 = time.perf_counter()
        compiled(jax.random.key(i + 2), obs, states).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    rec = {"part": part, "num_envs": n, "steps": steps, "seconds": best, "compile_s": compile_s,
           "ns_per_env_step": 1e9 * best / (n * steps), "steps_per_s": n * steps / best}
    return rec, compiled, (obs, states)


def kernel_table(trace_path: Path, steps: int, top: int = 40) -> dict:
    """Device events of a Perfetto/Chrome trace summed by name."""
    with gzip.open(trace_path, "rt") as f:
        trace = json.load(f)
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    pname = {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "process_name":
            pname[e["pid"]] = e.get("args", {}).get("name", "")
    device_pids = {p for p, nm in pname.items() if "/device:" in nm or "GPU" in nm.upper()}
    if not device_pids:  # CPU: the host's XLA thunks are the device work
        device_pids = set(pname)
    total = defaultdict(float)
    count = defaultdict(int)
    host_only = not any("/device:" in pname[p] or "GPU" in pname[p].upper() for p in device_pids)
    for e in events:
        if e.get("ph") == "X" and e.get("pid") in device_pids:
            if host_only and (e["name"].startswith("$") or e["name"].startswith("ThunkExecutor")):
                continue  # Python frames and the executor's wrappers around the thunks
            total[e["name"]] += float(e.get("dur", 0.0))
            count[e["name"]] += 1
    busy = sum(total.values())
    rows = sorted(total, key=total.get, reverse=True)
    return {"device_processes": sorted(pname[p] for p in device_pids),
            "device_busy_us": busy, "events": sum(count.values()),
            "events_per_step": sum(count.values()) / max(1, steps),
            "top": [{"name": k, "us": total[k], "share": total[k] / busy if busy else 0.0,
                     "count": count[k], "us_per_step": total[k] / max(1, steps)} for k in rows[:top]]}


def trace_kernels(call, compiled, log_dir: Path, hlo_path: Path, steps: int, top: int = 40):
    """Run `call()` (which must wait for its results) under `jax.profiler`, sum its device events
    by kernel name (`kernel_table`) and write `compiled`'s optimised HLO to `hlo_path`.
    Returns (table, what `call` returned)."""
    with jax.profiler.trace(str(log_dir), create_perfetto_trace=True):
        result = call()
    traces = sorted(log_dir.rglob("perfetto_trace.json.gz"))
    if not traces:
        return {"error": f"no perfetto_trace.json.gz under {log_dir}"}, result
    table = kernel_table(traces[-1], steps, top)
    with gzip.open(hlo_path, "wt") as f:
        f.write(compiled.as_text())
    return table, result


def trace_part(compiled, args, part, steps, out: Path) -> dict:
    return trace_kernels(lambda: compiled(jax.random.key(99), *args).block_until_ready(), compiled,
                         out / f"trace-{part}", out / f"hlo-{part}.txt.gz", steps)[0]


def to_markdown(res) -> str:
    dev = res["device"]
    lines = [f"# MiniGrid step profile: {res['env']}, 2^{res['log2']} envs ({dev['backend']}: {dev['device']}, "
             f"jax {dev['jax']})", "", f"Command: `{res['command']}`", "",
             "| part | ns / env-step | steps/s | compile s |", "|---|---|---|---|"]
    for r in res["parts"]:
        lines.append(f"| {r['part']} | {r['ns_per_env_step']:.2f} | {r['steps_per_s']:,.0f} | {r['compile_s']:.1f} |")
    for part, table in res.get("kernels", {}).items():
        if "top" not in table:
            lines += ["", f"{part}: {table}"]
            continue
        lines += ["", f"## Device kernels of `{part}` ({table['events_per_step']:.0f} device events per step, "
                  f"{table['device_busy_us'] / res['steps']:.0f} us busy per step)", "",
                  "| kernel | share | us / step | launches / step |", "|---|---|---|---|"]
        for k in table["top"][:25]:
            lines.append(f"| `{k['name'][:70]}` | {100 * k['share']:.1f} % | {k['us_per_step']:.1f} | "
                         f"{k['count'] / res['steps']:.1f} |")
    return "\n".join(lines) + "\n"


KEYS = ("out", "env", "log2", "steps", "repeats", "stochastic", "parts", "trace")


def main(argv=None):
    argv = list(os.sys.argv[1:] if argv is None else argv)
    a = key_values(argv, KEYS, required=("out",))
    parse_path("out", a["out"])
    args = SimpleNamespace(
        env=parse_choice("env", a.get("env", "lockedroom"), ("doorkey", "lockedroom", "dronesupplier")),
        log2=parse_int("log2", a.get("log2", "16"), minimum=0),
        steps=parse_int("steps", a.get("steps", "64"), minimum=1),
        repeats=parse_int("repeats", a.get("repeats", "3"), minimum=1),
        stochastic=parse_bool("stochastic", a.get("stochastic", "false")),
        trace=parse_bool("trace", a.get("trace", "0")), out=a["out"])
    parts_text = a.get("parts", "all")
    parts = list(PARTS) if parts_text == "all" else [parse_choice("parts", p, PARTS) for p in parse_list(parts_text)]
    if args.log2 > 24:
        raise UsageError(f"log2 must be in 0..24, got {args.log2}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n = 1 << args.log2
    command = "python -m experiments.bench.profile_env " + " ".join(argv)
    res = {"device": device_description(), "command": command, "env": args.env, "log2": args.log2,
           "steps": args.steps, "parts": [], "kernels": {}}
    for part in parts:
        rec, compiled, state = time_part(part, args.env, n, args.steps, args.repeats, args.stochastic)
        res["parts"].append(rec)
        print(f"{part}: {rec['ns_per_env_step']:.2f} ns/env-step, {rec['steps_per_s']:,.0f} steps/s "
              f"(compile {rec['compile_s']:.1f} s)", flush=True)
        if args.trace and part in ("autoreset", "mrbt"):
            res["kernels"][part] = trace_part(compiled, state, part, args.steps, out)
        (out / "profile_env.json").write_text(json.dumps(res, indent=2))
    (out / "profile_env.md").write_text(to_markdown(res))
    print(to_markdown(res))


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
