"""Compile time of an MRBT against its size: k = 2 .. 16 subtasks on DoorKey (issue 32, target 5).

    python -m experiments.bench.tree_compile [ks=2,3,4,5,6,7,8,9,10,11,12,13,14,15,16] [repeats=3]
        [batch=1024] [out=results/bench_compile]
    python -m experiments.bench.tree_compile plot=results/bench_compile/bench_compile.json

For each k, a synthetic spec of k subtasks on the doorkey task space (`synthetic_subtasks`: 2k
distinct formulas over DoorKey's predicates, so nothing is shared by formula deduplication) goes
through the same path training uses, timed in parts:
- build:       mrbt_jax.tree build_template + compile_tree (Python: parsing, type checking, tables);
- tick:        jax.jit(tick) lowered and compiled (XLA), then its first call;
- label+tick:  jax.jit(vmap(label + tick)) over `batch` DoorKey predicate states (a reset of
               envs.make("doorkey") per env), lowered and compiled, then its first call; this is
               the program an MRBT step adds to an environment step.
Each repeat builds a new tree object and new jitted functions, so nothing comes from JAX's
in-memory caches (the persistent compilation cache is not enabled by this process). The median
and range over repeats is reported. Writes bench_compile.json, bench_compile.md and (with
matplotlib) bench_compile.png into `out`.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

from experiments.bench.outputs import median, write_outputs
from mrbt_jax.cli import key_values, parse_int, parse_int_list, parse_path, run

OPTS = {"ks": ",".join(str(k) for k in range(2, 17)), "repeats": "3", "batch": "1024",
        "out": "results/bench_compile", "plot": ""}
#: the phases timed per k, in the order they run
PHASES = ("build_s", "tick_compile_s", "tick_first_call_s", "label_tick_compile_s", "label_tick_first_call_s")


def synthetic_subtasks(k: int):
    """k DoorKey subtasks, every completion and proximity formula distinct: a route of waypoints
    (the agent at column 1 + i % 14, row 1 + i // 14), each proximity its neighbourhood, with the
    shipped spec's key, door and goal subtasks mixed in every fourth position so that the formulas
    read the same predicates a real spec does."""
    from mrbt_jax.spec import SubtaskSpec

    nav = ("left", "right", "forward")
    real = [("carrying_type == KEY or door_state[YELLOW] != LOCKED", "adjacent(agent_pos, key_pos[YELLOW])",
             ("left", "right", "pickup")),
            ("door_state[YELLOW] == OPEN or missing(door_state[YELLOW])", "adjacent(agent_pos, door_pos[YELLOW])",
             ("left", "right", "toggle")),
            ("missing(goal_pos)", "adjacent(agent_pos, goal_pos)", ("left", "right", "forward"))]
    out = []
    for i in range(k):
        if i % 4 == 3 and i // 4 < len(real):
            comp, prox, inter = real[i // 4]
        else:
            x, y = 1 + i % 14, 1 + i // 14
            comp = f"agent_pos[0] == {x} and agent_pos[1] == {y}"
            prox = f"manhattan(agent_pos, goal_pos) <= {30 - i} and abs(agent_pos[0] - {x}) <= 1"
            inter = ("left", "right", "forward")
        out.append(SubtaskSpec(name=f"s{i}", completion=comp, proximity=prox, navigate_mask=nav,
                               interact_mask=inter))
    return tuple(out)


def measure(k: int, batch: int, preds, task) -> dict:
    import jax

    import envs
    from mrbt_jax.tree import build_template, compile_tree

    space = envs.task_space("doorkey")
    t0 = time.perf_counter()
    mrbt = compile_tree(build_template(synthetic_subtasks(k)), space)
    row = {"k": k, "leaves": mrbt.num_leaves, "formulas": mrbt.num_formulas,
           "build_s": time.perf_counter() - t0}
    state0 = mrbt.init()
    labels0 = jax.numpy.zeros((mrbt.num_formulas,), bool)

    def timed(name, fn, *args):
        t = time.perf_counter()
        compiled = jax.jit(fn).lower(*args).compile()
        row[f"{name}_compile_s"] = time.perf_counter() - t
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        row[f"{name}_first_call_s"] = time.perf_counter() - t

    timed("tick", lambda s, lab: mrbt.tick(s, lab), state0, labels0)
    states = jax.numpy.broadcast_to(state0, (batch, *state0.shape))

    def label_tick(s, p, tv):
        return jax.vmap(lambda s1, p1, t1: mrbt.tick(s1, mrbt.label(p1, t1)))(s, p, tv)

    timed("label_tick", label_tick, states, preds, task)
    row["total_s"] = sum(row[p] for p in PHASES)
    return row


def summary(data: dict) -> list[dict]:
    out = []
    for k in sorted({r["k"] for r in data["rows"]}):
        rs = [r for r in data["rows"] if r["k"] == k]
        s = {"k": k, "leaves": rs[0]["leaves"], "formulas": rs[0]["formulas"], "runs": len(rs)}
        for p in (*PHASES, "total_s"):
            vals = [r[p] for r in rs]
            s[p] = {"median": median(vals), "min": min(vals), "max": max(vals)}
        out.append(s)
    return out


def markdown(data: dict) -> str:
    m = data["meta"]
    md = [f"# MRBT compile time against tree size ({m['device']}, jax {m['jax']}, {m['cpus']} CPUs)", "",
          f"`{m['command']}`; median [min, max] of {m['repeats']} repeats, seconds; label+tick vmapped over "
          f"{m['batch']} envs.", "",
          "| k | leaves | formulas | build | tick compile | tick 1st call | label+tick compile | label+tick 1st call "
          "| total |", "|---:|---:|---:|---|---|---|---|---|---|"]
    for s in summary(data):
        cells = [f"{s[p]['median']:.3f} [{s[p]['min']:.3f}, {s[p]['max']:.3f}]" for p in (*PHASES, "total_s")]
        md.append(f"| {s['k']} | {s['leaves']} | {s['formulas']} | " + " | ".join(cells) + " |")
    return "\n".join(md) + "\n"


def plot(data: dict, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    rows = summary(data)
    ks = [r["k"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    labels = {"build_s": "build_template + compile_tree", "tick_compile_s": "jit(tick) compile",
              "label_tick_compile_s": f"jit(vmap(label+tick)) compile, {data['meta']['batch']} envs",
              "total_s": "total (incl. first calls)"}
    for p, lab in labels.items():
        med = [r[p]["median"] for r in rows]
        ax.plot(ks, med, "o-", label=lab)
        ax.fill_between(ks, [r[p]["min"] for r in rows], [r[p]["max"] for r in rows], alpha=0.2)
    ax.set_xlabel("subtasks k (3k leaves, 2k formulas)")
    ax.set_ylabel("seconds")
    ax.set_xticks(ks)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"MRBT compile time, {data['meta']['device']} ({data['meta']['cpus']} CPUs)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def write(data: dict, out: Path) -> None:
    write_outputs(data, out, "bench_compile", markdown, plot)


def main(argv):
    opts = {**OPTS, **key_values(argv, OPTS)}
    parse_path("out", opts["out"])
    if opts["plot"]:
        path = Path(opts["plot"])
        write(json.loads(path.read_text()), path.parent)
        return 0
    ks = parse_int_list("ks", opts["ks"], minimum=1)
    repeats = parse_int("repeats", opts["repeats"], minimum=1)
    batch = parse_int("batch", opts["batch"], minimum=1)
    import jax

    import envs

    env = envs.make("doorkey")
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    env_states = jax.vmap(lambda kk: env.reset(kk)[1])(keys)
    preds = jax.vmap(env.predicates)(env_states)
    task = jax.vmap(env.task)(env_states)
    rows = []
    for rep in range(repeats):
        for k in (ks if rep % 2 == 0 else ks[::-1]):  # alternate the order: a load change biases no end
            row = {"repeat": rep, **measure(k, batch, preds, task)}
            rows.append(row)
            print(f"k={k:2d} build {row['build_s']:.3f} s, tick compile {row['tick_compile_s']:.3f} s, "
                  f"label+tick compile {row['label_tick_compile_s']:.3f} s, total {row['total_s']:.3f} s", flush=True)
    device = jax.devices()[0]
    try:
        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    meta = {"device": str(device), "platform": device.platform, "jax": jax.__version__, "cpus": os.cpu_count(),
            "python": platform.python_version(), "repeats": repeats, "batch": batch, "load_after": load,
            "command": "python -m experiments.bench.tree_compile " + " ".join(argv)}
    write({"meta": meta, "rows": rows}, Path(opts["out"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
