"""Compare two groups of seeds: per-seed finals, pooled training success, entropy, Fetch
outcomes, and Welch's t-test between the groups.

    python -m experiments.compare_seeds a=<folder>[,<folder>...] b=<folder>[,<folder>...] \
        [ablation_a=mrbt] [ablation_b=rbt] [parts=4] [last=5] [out=compare.json]

Each folder is a run folder of experiments.run; every (ablation, seed) run in it joins the group,
or only those of `ablation_a` / `ablation_b`. Per run it reads metrics.csv (training windows),
final_eval.json (the final evaluation) and, where present, fetch_outcomes.json. Training success
is pooled (sum of successes over sum of ended episodes) over `parts` equal spans of env steps and
over the `last` windows, so a window with few ended episodes weighs little. Group means are over
per-seed values, std with ddof=0; Welch's test (unequal variances) compares the groups' per-seed
values, so with few seeds read its p-value as a rough guide. Prints a table; `out=` also writes
JSON. This is the script behind the seed comparisons in docs/results.md.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from mrbt_jax.cli import InputError, UsageError, key_values, parse_int, parse_list, run

KEYS = ("a", "b", "ablation_a", "ablation_b", "parts", "last", "out")
USAGE = ("usage: python -m experiments.compare_seeds a=<folder>[,<folder>...] b=<folder>[,<folder>...] "
         "[ablation_a=NAME] [ablation_b=NAME] [parts=4] [last=5] [out=FILE.json]")
# per-seed quantities that get a group mean and a Welch test
COMPARED = ("final", "last_part", "last_windows", "outcome_success")


def run_stats(rows: list[dict], parts: int, last: int) -> dict:
    """Training statistics of one run from its metrics.csv rows (window order)."""
    steps = np.array([float(r["env_steps"]) for r in rows])
    episodes = np.array([int(r["episodes"]) for r in rows])
    successes = np.array([int(r["successes"]) for r in rows])
    entropy = np.array([float(r["entropy"]) for r in rows])
    # window w belongs to part floor((steps_w - 1) / (total / parts)): a window ending exactly on a
    # part boundary stays in the part it closes
    part = np.minimum(parts - 1, ((steps - 1) // (steps[-1] / parts)).astype(int))
    pooled = []
    for p in range(parts):
        e = episodes[part == p].sum()
        pooled.append(float(successes[part == p].sum() / e) if e else None)
    e_last = episodes[-last:].sum()
    hit = np.flatnonzero(successes > 0)
    i_min = int(np.argmin(entropy))
    return {"env_steps": int(steps[-1]), "parts": pooled, "last_part": pooled[-1],
            "last_windows": float(successes[-last:].sum() / e_last) if e_last else None,
            "min_entropy": float(entropy[i_min]), "min_entropy_step": int(steps[i_min]),
            "first_success_step": int(steps[hit[0]]) if hit.size else None,
            "successful_windows": int(hit.size), "windows": len(rows)}


def load_runs(folder: Path, ablation: str | None, parts: int, last: int) -> list[dict]:
    """Every (ablation, seed) run of a run folder, or those of `ablation`."""
    metrics = folder / "metrics.csv"
    if not metrics.is_file():
        raise InputError(f"{folder}: not a run folder of experiments.run (no metrics.csv)")
    by_run: dict[tuple[str, int], list[dict]] = {}
    with open(metrics, newline="") as f:
        for r in csv.DictReader(f):
            by_run.setdefault((r["ablation"], int(r["seed"])), []).append(r)
    if not by_run:
        raise InputError(f"{metrics} has no training windows")
    if ablation is not None and not any(a == ablation for a, _ in by_run):
        have = sorted({a for a, _ in by_run})
        raise InputError(f"{folder} has no runs of ablation {ablation!r} (it has {', '.join(have)})")

    def per_run(name, key):
        path = folder / name
        if not path.is_file():
            return {}
        return {(r["ablation"], int(r["seed"])): r for r in json.loads(path.read_text())[key]}

    finals, outcomes = per_run("final_eval.json", "per_run"), per_run("fetch_outcomes.json", "runs")
    for name, table in (("final_eval.json", finals), ("fetch_outcomes.json", outcomes)):
        if table and set(table) != set(by_run):
            # run folders made before experiments.run labelled seeds from `seed=` (it labelled them
            # 0, 1, ...) can disagree with files written later; the runs are in the same order
            if [a for a, _ in sorted(table)] == [a for a, _ in sorted(by_run)]:
                print(f"note: {folder}/{name} labels runs {sorted(table)}, metrics.csv {sorted(by_run)}; "
                      "matched in order")
                table.update({k: table.pop(j) for j, k in zip(sorted(table), sorted(by_run))})
            else:
                print(f"note: {folder}/{name} has no entry for some runs of metrics.csv {sorted(by_run)}")
    runs = []
    for (a, s), rows in sorted(by_run.items()):
        if ablation is not None and a != ablation:
            continue
        rows.sort(key=lambda r: int(r["window"]))
        o = outcomes.get((a, s), {}).get("all")
        runs.append({"folder": str(folder), "ablation": a, "seed": s,
                     "final": finals[(a, s)]["success_rate"] if (a, s) in finals else None,
                     **run_stats(rows, parts, last),
                     "outcome_success": o["success"] if o else None, "outcome_held": o["held"] if o else None})
    return runs


def welch(x, y) -> dict:
    """Welch's t-test of mean(x) - mean(y); t, Welch-Satterthwaite df, two-sided p."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2 or len(y) < 2:
        return {"t": None, "df": None, "p": None, "why": "needs at least 2 seeds per group"}
    vx, vy = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    if vx + vy == 0:
        return {"t": None, "df": None, "p": None, "why": "no variance in either group"}
    from scipy.stats import t as student_t  # scipy comes with jax

    t = (x.mean() - y.mean()) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx**2 / (len(x) - 1) + vy**2 / (len(y) - 1))
    return {"t": float(t), "df": float(df), "p": float(2 * student_t.sf(abs(t), df))}


def group_summary(runs: list[dict]) -> dict:
    out = {"seeds": len(runs)}
    for k in COMPARED + ("outcome_held", "min_entropy"):
        v = [r[k] for r in runs if r[k] is not None]
        out[k] = {"mean": float(np.mean(v)), "std": float(np.std(v)), "n": len(v)} if v else None
    parts = np.array([[np.nan if p is None else p for p in r["parts"]] for r in runs])
    out["parts_mean"] = [None if np.isnan(m) else float(m) for m in np.nanmean(parts, axis=0)] if runs else []
    return out


def compare(a: list[dict], b: list[dict]) -> dict:
    tests = {}
    for k in COMPARED:
        x, y = [r[k] for r in a if r[k] is not None], [r[k] for r in b if r[k] is not None]
        tests[k] = welch(x, y)
    return {"a": group_summary(a), "b": group_summary(b), "welch_a_minus_b": tests}


def _fmt(v, digits=3):
    return "-" if v is None else f"{v:.{digits}f}"


def print_report(a: list[dict], b: list[dict], result: dict) -> None:
    print(f"{'group':>5} {'ablation':>10} {'seed':>4} {'final':>6} {'parts (pooled)':>31} {'last w':>6} "
          f"{'200ep':>6} {'held':>5} {'min ent':>7} {'at step':>9} {'1st success':>11}  folder")
    for name, runs in (("a", a), ("b", b)):
        for r in runs:
            parts = " / ".join(_fmt(p) for p in r["parts"])
            print(f"{name:>5} {r['ablation']:>10} {r['seed']:>4} {_fmt(r['final'], 2):>6} {parts:>31} "
                  f"{_fmt(r['last_windows'], 2):>6} {_fmt(r['outcome_success']):>6} {_fmt(r['outcome_held'], 2):>5} "
                  f"{r['min_entropy']:>7.3f} {r['min_entropy_step']:>9} {str(r['first_success_step'] or '-'):>11}  "
                  f"{r['folder']}")
    for k in COMPARED:
        ga, gb, w = result["a"][k], result["b"][k], result["welch_a_minus_b"][k]
        if ga is None or gb is None:
            continue
        test = (f"Welch t = {w['t']:.2f}, df = {w['df']:.1f}, p = {w['p']:.3f}" if w["t"] is not None
                else f"no test ({w['why']})")
        print(f"{k:>16}: a {ga['mean']:.4f} (std {ga['std']:.3f}, n {ga['n']})  "
              f"b {gb['mean']:.4f} (std {gb['std']:.3f}, n {gb['n']})  {test}")


def main(argv=None) -> dict:
    args = key_values(sys.argv[1:] if argv is None else argv, KEYS, required=("a", "b"), usage=USAGE)
    ints = {k: parse_int(k, args.get(k, str(default)), minimum=1) for k, default in (("parts", 4), ("last", 5))}
    groups = {}
    for g in ("a", "b"):
        folders = [Path(f) for f in parse_list(args[g])]
        if not folders:
            raise UsageError(f"{g}= names no folder\n{USAGE}")
        groups[g] = [r for f in folders for r in load_runs(f, args.get(f"ablation_{g}"), ints["parts"], ints["last"])]
    result = {"args": args, **compare(groups["a"], groups["b"]), "runs_a": groups["a"], "runs_b": groups["b"]}
    print_report(groups["a"], groups["b"], result)
    if "out" in args:
        Path(args["out"]).write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote {args['out']}")
    return result


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
