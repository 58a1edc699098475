"""Verification time against horizon and grid size.

    python -m experiments.bench.verify [tasks=doorkey,lockedroom,dronesupplier,pickandplace,pickandplace2]
        [horizons=10,15,20,25,30] [sizes=5,6,7,8,9,10,11,12,13,14,15,16] [size_horizon=25]
        [n_distinct=10] [timeout_s=60] [repeats=1] [out=results/bench_verify]
    python -m experiments.bench.verify plot=results/bench_verify/bench_verify.json   # redraw the figure

Every point is `verify.api.verify_spec` with the defaults of `python -m verify.run` except the one
swept value: the shipped spec of each task (experiments/specs/<task>.yaml) at each horizon in
`horizons`, and the DoorKey spec retargeted to `doorkey-<n>x<n>` for each n in `sizes` at
H = size_horizon (n = 16 is the `doorkey` task space itself). Each point runs in a fresh Python
process: Z3's search order depends on the terms a process built before (docs/verification.md), so
points measured in one process would not be independent, and a point that hangs or crashes is
recorded as such instead of ending the sweep. Recorded per point: the report's total (model
building included), the worst single check, every check's verdict and seconds, and the process's
wall time (imports included). The trap search (`mask_traps`, MiniGrid) is left out
(`trap_seeds=0`): it searches the training env, whose size and horizon the sweep does not change,
and it costs one compile of several seconds per point. `repeats` > 1 runs the whole sweep again in alternating order
(ascending, then descending) so that a change in the machine's load does not bias one end.
Writes bench_verify.json, bench_verify.md and (with matplotlib) bench_verify.png into `out`.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from experiments.bench.outputs import median, write_outputs
from mrbt_jax.cli import UsageError, key_values, parse_float, parse_int, parse_int_list, parse_list, parse_path, run

TASKS = ("doorkey", "lockedroom", "dronesupplier", "pickandplace", "pickandplace2")
OPTS = {"tasks": ",".join(TASKS), "horizons": "10,15,20,25,30", "sizes": ",".join(str(n) for n in range(5, 17)),
        "size_horizon": "25", "n_distinct": "10", "timeout_s": "60", "repeats": "1", "out": "results/bench_verify",
        "plot": "", "point": ""}
#: the paper's worst verification times (s), on stand-in grids 6x6 / 7x7 / 8x8 (docs/verification.md)
PAPER_WORST_S = {"LockedRoom composition": 437.7, "DroneSupplier completion correctness": 475.9}


def task_space_of_size(n: int) -> str:
    return "doorkey" if n == 16 else f"doorkey-{n}x{n}"


def measure_point(task: str, task_space: str, horizon: int, n_distinct: int, timeout_s: float) -> dict:
    """One verify_spec run in this process (the child side of a point)."""
    import envs  # noqa: F401  (registers the task spaces, doorkey-<n>x<n> included)
    from mrbt_jax.spec import load_spec
    from mrbt_jax.spec_files import shipped_spec_path
    from verify.api import VerifyConfig, verify_spec

    spec = load_spec(shipped_spec_path(task)).to_dict()
    spec["task_space"] = task_space  # the DoorKey formulas type-check on every doorkey-<n>x<n>
    report = verify_spec(spec, VerifyConfig(horizon=horizon, n_distinct=n_distinct, timeout_s=timeout_s, trap_seeds=0))
    checks = [{"spec": r.spec, "subtask": r.subtask, "verdict": r.verdict, "seconds": r.seconds}
              for r in report.results]
    worst = max(checks, key=lambda c: c["seconds"])
    return {"task": task, "task_space": task_space, "size": report.model.get("size"), "horizon": horizon,
            "status": report.status, "total_s": report.total_seconds,
            "build_s": round(report.total_seconds - sum(c["seconds"] for c in checks), 3),
            "worst_s": worst["seconds"],
            "worst_check": worst["spec"] + ("" if worst["subtask"] is None else f"[{worst['subtask']}]"),
            "checks": checks}


def run_point(task: str, task_space: str, horizon: int, n_distinct: int, timeout_s: float) -> dict:
    """A point in a fresh process; its last stdout line is the point's JSON."""
    arg = f"point={task}:{task_space}:{horizon}:{n_distinct}:{timeout_s:g}"
    t0 = time.monotonic()
    try:
        out = subprocess.run([sys.executable, "-m", "experiments.bench.verify", arg], capture_output=True, text=True,
                             timeout=30 * timeout_s, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    except subprocess.TimeoutExpired:
        return {"task": task, "task_space": task_space, "horizon": horizon, "status": "hung",
                "process_s": round(time.monotonic() - t0, 2)}
    wall = round(time.monotonic() - t0, 2)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        return {"task": task, "task_space": task_space, "horizon": horizon, "status": "error", "process_s": wall,
                "error": (out.stderr or out.stdout)[-1500:]}
    return {**json.loads(lines[-1]), "process_s": wall}


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def sweep(opts: dict) -> dict:
    tasks = parse_list(opts["tasks"])
    bad = [t for t in tasks if t not in TASKS]
    if bad:
        raise UsageError(f"tasks: unknown {bad}; known: {', '.join(TASKS)}")
    horizons = parse_int_list("horizons", opts["horizons"], minimum=2) if opts["horizons"] else []
    sizes = parse_int_list("sizes", opts["sizes"], minimum=5) if opts["sizes"] else []
    if any(n > 16 for n in sizes):
        raise UsageError("sizes: DoorKey grids are 5..16")
    size_h = parse_int("size_horizon", opts["size_horizon"], minimum=2)
    n_distinct = parse_int("n_distinct", opts["n_distinct"], minimum=1)
    timeout_s = parse_float("timeout_s", opts["timeout_s"])
    repeats = parse_int("repeats", opts["repeats"], minimum=1)
    plan = [("horizon", t, t, h) for t in tasks for h in horizons]
    plan += [("size", "doorkey", task_space_of_size(n), size_h) for n in sizes]
    rows = []
    for rep in range(repeats):
        for sweep_name, task, space, h in (plan if rep % 2 == 0 else plan[::-1]):
            load = _load()
            row = {"sweep": sweep_name, "repeat": rep, "load_before": load,
                   **run_point(task, space, h, n_distinct, timeout_s)}
            rows.append(row)
            print(f"{sweep_name:7s} {space:14s} H={h:<3d} {row['status']:9s} total {row.get('total_s', '-')} s, "
                  f"worst {row.get('worst_check', '-')} {row.get('worst_s', '-')} s (load {load})", flush=True)
    meta = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "n_distinct": n_distinct, "timeout_s": timeout_s,
            "size_horizon": size_h, "repeats": repeats, "paper_worst_s": PAPER_WORST_S,
            "command": "python -m experiments.bench.verify " + " ".join(
                f"{k}={v}" for k, v in opts.items() if k not in ("plot", "point") and v != OPTS[k])}
    try:
        import z3

        meta["z3"] = z3.get_version_string()
    except ImportError:
        pass
    return {"meta": meta, "rows": rows}


def summary(data: dict) -> list[dict]:
    """Per (sweep, task space, horizon): median, min and max over repeats of total and worst."""
    groups: dict = {}
    for r in data["rows"]:
        if "total_s" in r:
            groups.setdefault((r["sweep"], r["task_space"], r["horizon"], r.get("size")), []).append(r)
    out = []
    for (sw, space, h, size), rs in groups.items():
        tot, worst = [r["total_s"] for r in rs], [r["worst_s"] for r in rs]
        out.append({"sweep": sw, "task_space": space, "horizon": h, "size": size, "runs": len(rs),
                    "total_median_s": median(tot), "total_min_s": min(tot), "total_max_s": max(tot),
                    "worst_median_s": median(worst), "worst_min_s": min(worst), "worst_max_s": max(worst),
                    "worst_checks": sorted({r["worst_check"] for r in rs}),
                    "statuses": sorted({r["status"] for r in rs})})
    return out


def markdown(data: dict) -> str:
    md = [f"# Verification time ({data['meta']['cpus']} CPUs, N = {data['meta']['n_distinct']}, "
          f"z3 {data['meta'].get('z3', '?')})", "", f"`{data['meta']['command']}`", "",
          "| sweep | task space | size | H | runs | total (s) median [min, max] | worst check (s) median [min, max] "
          "| worst check | verdict |", "|---|---|---:|---:|---:|---|---|---|---|"]
    for s in summary(data):
        md.append(f"| {s['sweep']} | {s['task_space']} | {s['size'] or '-'} | {s['horizon']} | {s['runs']} | "
                  f"{s['total_median_s']:.1f} [{s['total_min_s']:.1f}, {s['total_max_s']:.1f}] | "
                  f"{s['worst_median_s']:.2f} [{s['worst_min_s']:.2f}, {s['worst_max_s']:.2f}] | "
                  f"{', '.join(s['worst_checks'])} | {', '.join(s['statuses'])} |")
    bad = [r for r in data["rows"] if "total_s" not in r]
    for r in bad:
        md.append(f"\n{r['task_space']} H={r['horizon']}: {r['status']} after {r.get('process_s')} s")
    return "\n".join(md) + "\n"


def plot(data: dict, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    rows = summary(data)
    fig, (ax_h, ax_n) = plt.subplots(1, 2, figsize=(11, 4.2))
    for space in dict.fromkeys(r["task_space"] for r in rows if r["sweep"] == "horizon"):
        pts = sorted((r for r in rows if r["sweep"] == "horizon" and r["task_space"] == space),
                     key=lambda r: r["horizon"])
        hs = [r["horizon"] for r in pts]
        line, = ax_h.plot(hs, [r["total_median_s"] for r in pts], "o-", label=f"{space} total")
        ax_h.plot(hs, [r["worst_median_s"] for r in pts], "x--", color=line.get_color(), label=f"{space} worst check")
    pts = sorted((r for r in rows if r["sweep"] == "size"), key=lambda r: r["size"])
    if pts:
        ns = [r["size"] for r in pts]
        ax_n.plot(ns, [r["total_median_s"] for r in pts], "o-", label="DoorKey total")
        ax_n.plot(ns, [r["worst_median_s"] for r in pts], "x--", label="DoorKey worst check")
        ax_n.set_xticks(ns)
    for ax in (ax_h, ax_n):
        ax.axhline(10, color="grey", lw=0.8, ls=":")
        ax.axhline(60, color="grey", lw=0.8, ls="-.")
        ax.set_yscale("log")
        ax.set_ylabel("seconds (median of runs)")
        ax.grid(alpha=0.3, which="both")
    ax_h.set_xlabel("horizon H")
    ax_h.set_title(f"shipped specs, N = {data['meta']['n_distinct']}")
    ax_h.legend(fontsize=6, ncol=2)
    ax_n.set_xlabel("DoorKey grid size n (n x n)")
    ax_n.set_title(f"DoorKey spec, H = {data['meta']['size_horizon']}")
    ax_n.legend(fontsize=7, title=("paper's worst: " + ", ".join(f"{v:.0f} s" for v in PAPER_WORST_S.values())
                                   + " on 6x6-8x8 stand-ins"), title_fontsize=7)
    fig.suptitle(f"Verification time on {data['meta']['cpus']} CPU cores (dotted: 10 s per check, dash-dot: 60 s "
                 "per task space)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def write(data: dict, out: Path) -> None:
    write_outputs(data, out, "bench_verify", markdown, plot)


def main(argv):
    opts = {**OPTS, **key_values(argv, OPTS)}
    parse_path("out", opts["out"])
    if opts["point"]:
        task, space, h, n, timeout_s = opts["point"].split(":")
        print(json.dumps(measure_point(task, space, int(h), int(n), float(timeout_s))), flush=True)
        return 0
    if opts["plot"]:
        path = Path(opts["plot"])
        write(json.loads(path.read_text()), path.parent)
        return 0
    write(sweep(opts), Path(opts["out"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
