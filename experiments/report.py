"""Every training run as one data set: a tidy table of runs, a file of learning curves, and the
figures and tables of the docs drawn from those two files alone.

    python -m experiments.report add=results/<run>[,results/<run>...] [data=docs/results]
    python -m experiments.report add=<dir>/<name> command="config=... ..."   # loose <name>.summary.json files
    python -m experiments.report figures=docs/figures [data=docs/results]
    python -m experiments.report tables=print|<file.md> [data=docs/results]
    python -m experiments.report docs=README.md,docs/results.md   # refill their generated tables

`add=` converts run folders of experiments.run (config.yaml, metrics.csv, final_eval.json,
summary.json, optionally fetch_outcomes.json) into rows of `<data>/runs.csv`, one per (run folder,
ablation, seed), and their training windows into `<data>/curves.csv.gz`. The run_id is the folder's
name; adding a folder again replaces its rows, so `add=` is idempotent. Loose files of runs whose
folder was not kept (`<name>.summary.json`, optionally `<name>.final_eval.json`) need `command=`,
the experiments.run arguments the run was made with, because they carry no config.

Definitions (the same as experiments.run and experiments.compare_seeds):
- final_eval_success: successes / episodes of the final evaluation (final_eval.json: fresh
  episodes with the training masks), stored as the exact fraction's decimal.
- last_quarter_success: successes / ended episodes pooled over the training windows of the last
  quarter of env steps; last5_windows_success: the same over the last 5 windows (summary.json's
  figure; few episodes when envs are many).
- first_reach_80pct_steps: the first window where this seed's success, pooled over 10 windows
  and at least num_envs ended episodes (experiments.plots.pooled_rates), reaches 0.8;
  folder_reach_80pct_steps: the same for the seed-mean curve of the folder's seeds of the
  ablation (summary.json's reach_80pct).
- seed: the PRNG seed. Folders made before the run output named it (commit 381d8f1) label seed
  slots 0, 1, ... while the PRNG seed was config `seed` + slot; those labels are corrected.
- commit / date: the commit that added the folder to git and its date; for a folder git does not
  track, HEAD of the repository at `add=` time and the date final_eval.json was written.

Curves are thinned to at most MAX_CURVE_POINTS points per run by pooling consecutive windows
(episode and success counts summed, mean return weighted by ended episodes, entropy averaged).

`docs=` rewrites, in each file, every block between `<!-- report:NAME -->` and
`<!-- /report:NAME -->` with table NAME (headline, ordering, readme, variants, outcomes, per_seed, fetch_update).

Rounding everywhere: half away from zero at 2 decimals, on the exact decimal value
(`rounded`); spreads are min-max over seeds.
"""

from __future__ import annotations

import csv
import datetime as dt
import gzip
import io
import math
import re
import shlex
import subprocess
import sys
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np

KEYS = ("add", "command", "data", "docs", "figures", "tables")
USAGE = ("usage: python -m experiments.report add=<run folder>[,<run folder>...] [command=\"<run args>\"] "
         "| figures=<dir> | tables=print|<file.md> | docs=<file.md>[,...]  [data=docs/results]")
DEFAULT_DATA = Path("docs/results")
MAX_CURVE_POINTS = 250
METRICS_WINDOW = 2048  # env steps per training window of metrics.csv (ppo.window)
ABLATIONS = ("task", "procedure", "rbt", "mrbt")
ABLATION_NAMES = {"task": "Task", "procedure": "Procedure", "rbt": "RBT", "mrbt": "MRBT"}
TASK_SPACES = ("lockedroom", "doorkey", "dronesupplier", "pickandplace", "pickandplace2")
TASK_SPACE_NAMES = {"lockedroom": "LockedRoom", "doorkey": "DoorKey-16x16", "dronesupplier": "DroneSupplier",
                    "pickandplace": "PickAndPlace", "pickandplace2": "PickAndPlace2"}
MINIGRID = ("lockedroom", "doorkey", "dronesupplier")
# the paper's claims as docs/results.md states them (docs/reference.md)
PAPER_CLAIMS = {"lockedroom": "MRBT >= 0.8; RBT, Procedure <= 0.7; Task ~ 0",
                "doorkey": "MRBT high; Task ~ 0", "dronesupplier": "MRBT high; Task ~ 0",
                "pickandplace": "MRBT high", "pickandplace2": "MRBT, RBT > 0.6; Procedure ~ 0"}
RUN_COLUMNS = (
    "run_id", "config", "task_space", "stochastic", "ablation", "seed", "env_steps", "total_steps",
    "final_eval_success", "final_eval_episodes", "final_eval_mean_length",
    "last_quarter_success", "last5_windows_success", "first_reach_80pct_steps", "folder_reach_80pct_steps",
    "min_entropy", "min_entropy_steps",
    "preset", "num_envs", "num_steps", "minibatch_size", "update_epochs", "norm_adv", "ppo_overrides",
    "engine", "goal_obs", "env_kwargs", "spec", "device",
    "runs_in_program", "compile_s", "train_s", "wall_s", "env_steps_per_s",
    "outcome_episodes", "outcome_success", "outcome_held", "outcome_success_given_held",
    "outcome_at_other_target", "outcome_closest_median_m", "commit", "date")
CURVE_COLUMNS = ("run_id", "ablation", "seed", "env_steps", "episodes", "successes", "success_rate",
                 "mean_return", "entropy")
OUTCOME_FIELDS = {"episodes": "outcome_episodes", "success": "outcome_success", "held": "outcome_held",
                  "success_given_held": "outcome_success_given_held", "at_other_target": "outcome_at_other_target",
                  "closest_median_m": "outcome_closest_median_m"}


class ReportError(ValueError):
    """Bad input: ends the command with one `error: ...` line."""


# -- numbers -------------------------------------------------------------------------------------

def rounded(value, places: int = 2) -> str:
    """Half away from zero at `places` decimals, on the exact decimal value (a float goes through
    its shortest repr, so 0.975 is 0.975 and not 0.97499...)."""
    if value is None or value == "":
        return "-"
    exact = value if isinstance(value, Decimal) else Decimal(str(value))
    return str(exact.quantize(Decimal(1).scaleb(-places), rounding=ROUND_HALF_UP))


def exact_fraction(successes: int, episodes: int) -> Decimal:
    return Decimal(successes) / Decimal(episodes)


def exact_rate(rate: float, episodes: int) -> Decimal:
    """A stored float32 success rate back to successes / episodes, which it is."""
    successes = round(rate * episodes)
    if abs(successes - rate * episodes) > 1e-3:
        raise ReportError(f"success rate {rate} is not a count out of {episodes} episodes")
    return exact_fraction(successes, episodes)


def number_text(value, digits: int = 10) -> str:
    if value is None:
        return ""
    if isinstance(value, Decimal):
        return format(value.normalize(), "f") if value else "0"
    return f"{value:.{digits}g}"


# -- reading a run folder ------------------------------------------------------------------------

def read_yaml(path: Path) -> dict:
    from mrbt_jax.safe_yaml import InputFileError, read_data_file

    try:
        data = read_data_file(path, "run config")
    except InputFileError as e:
        raise ReportError(str(e)) from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: not a mapping")
    return data


def read_json(path: Path) -> dict:
    import json

    return json.loads(path.read_text())


def device_name(device: str) -> str:
    """'gpu (NVIDIA H100 80GB HBM3)' -> 'H100', 'cpu (cpu)' -> 'cpu'."""
    for card in ("H100", "H200", "A100"):
        if card in device:
            return card
    return device.split(" ")[0] if device else ""


def engine_name(task_space: str, env_kwargs: dict, recorded: str | None = None) -> str:
    """The physics engine a run used: what the run folder recorded (since engine=auto), else the
    option it was given (whose default was MJX before engine=auto)."""
    if task_space in MINIGRID:
        return "minigrid"
    return str(recorded or env_kwargs.get("engine", "mjx"))


def ppo_overrides(preset: str, given: dict) -> dict:
    """The run's `ppo.` overrides whose value differs from the preset's (`ppo.norm_adv=true` is
    the default, so no override)."""
    import dataclasses

    from mrbt_jax.ppo import make_config

    default = dataclasses.asdict(make_config(preset))
    return {k: v for k, v in given.items() if k != "total_steps" and v != default.get(k)}


def compact(mapping: dict) -> str:
    return ";".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in sorted(mapping.items()))


def setting_columns(cfg: dict, resolved_ppo: dict, spec: str, device: str, engine: str | None = None) -> dict:
    """The columns that say how a run was made, shared by every row of a folder."""
    env_kwargs = dict(cfg.get("env_kwargs") or {})
    return {"config": cfg["config"], "task_space": cfg["env"], "stochastic": bool(cfg["stochastic"]),
            "total_steps": int(cfg["total_steps"]), "preset": cfg["preset"],
            **{k: resolved_ppo[k] for k in ("num_envs", "num_steps", "minibatch_size", "update_epochs", "norm_adv")},
            "ppo_overrides": compact(ppo_overrides(cfg["preset"], dict(cfg.get("ppo") or {}))),
            "engine": engine_name(cfg["env"], env_kwargs, engine), "goal_obs": bool(env_kwargs.get("goal_obs", False)),
            "env_kwargs": compact(env_kwargs), "spec": Path(spec).stem if spec else "", "device": device_name(device)}


def true_seeds(labels: set[int], first_seed: int, seeds: int) -> dict[int, int]:
    """label -> PRNG seed. Before 381d8f1 the files labelled seed slots 0..n-1 while the PRNG seed
    was config `seed` + slot; later files label the PRNG seed itself."""
    expected = set(range(first_seed, first_seed + seeds))
    slots = set(range(seeds))
    if labels <= expected or not labels <= slots:
        return {s: s for s in labels}
    return {s: s + first_seed for s in labels}


def relabelled(table: dict, first_seed: int, seeds: int) -> dict:
    by_label = true_seeds({s for _, s in table}, first_seed, seeds)
    return {(a, by_label[s]): v for (a, s), v in table.items()}


def read_metrics(path: Path) -> dict[tuple[str, int], list[dict]]:
    runs: dict[tuple[str, int], list[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            runs.setdefault((row["ablation"], int(row["seed"])), []).append(row)
    if not runs:
        raise ReportError(f"{path} has no training windows")
    for rows in runs.values():
        rows.sort(key=lambda r: int(r["window"]))
    return runs


def training_columns(rows: list[dict], num_envs: int) -> dict:
    """Training statistics of one run (docstring of this module)."""
    from experiments.compare_seeds import run_stats
    from experiments.plots import pooled_rates

    stats = run_stats(rows, parts=4, last=5)
    episodes = np.array([int(r["episodes"]) for r in rows], float)
    successes = np.array([int(r["successes"]) for r in rows], float)
    rates = pooled_rates(episodes, successes, smooth=10, min_episodes=num_envs)
    hit = np.flatnonzero(np.nan_to_num(rates) >= 0.8)
    return {"env_steps": stats["env_steps"], "last_quarter_success": stats["last_part"],
            "last5_windows_success": stats["last_windows"],
            "first_reach_80pct_steps": int(rows[hit[0]]["env_steps"]) if hit.size else None,
            "min_entropy": stats["min_entropy"], "min_entropy_steps": stats["min_entropy_step"]}


def thinned_curve(rows: list[dict], max_points: int = MAX_CURVE_POINTS) -> list[dict]:
    """Pools runs of consecutive windows so a run keeps at most `max_points` points."""
    size = max(1, math.ceil(len(rows) / max_points))
    points = []
    for start in range(0, len(rows), size):
        chunk = rows[start:start + size]
        episodes = sum(int(r["episodes"]) for r in chunk)
        successes = sum(int(r["successes"]) for r in chunk)
        returns = [(int(r["episodes"]), float(r["mean_return"])) for r in chunk if r["mean_return"] not in ("", None)]
        weight = sum(e for e, _ in returns)
        points.append({"env_steps": int(chunk[-1]["env_steps"]), "episodes": episodes, "successes": successes,
                       "success_rate": successes / episodes if episodes else None,
                       "mean_return": sum(e * v for e, v in returns) / weight if weight else None,
                       "entropy": float(np.mean([float(r["entropy"]) for r in chunk]))})
    return points


def git_provenance(path: Path) -> tuple[str, str]:
    """(commit, date) of the commit that added `path`, or HEAD and the file's date if untracked."""
    def git(*args):
        out = subprocess.run(["git", *args], cwd=path.parent, capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else ""

    added = git("log", "--diff-filter=A", "--format=%h %cs", "--", path.name).splitlines()
    if added:
        commit, date = added[-1].split(" ")
        return commit, date
    written = next((p for p in (path / "final_eval.json", path / "summary.json",
                                path.with_name(path.name + ".summary.json")) if p.exists()), path)
    date = dt.datetime.fromtimestamp(written.stat().st_mtime, dt.timezone.utc).date().isoformat()
    return git("rev-parse", "--short", "HEAD"), date


def program_columns(summary: dict) -> dict:
    """Size and times of the program the run trained in (summary.json; shared by its runs). A run
    resumed from checkpoints that kept no timings knows only its last commands' seconds: its
    compile_s, train_s and wall_s stay empty rather than undercount (env_steps_per_s, a rate of
    the steps those commands trained, stays)."""
    complete = summary.get("timings_complete", True)
    return {"runs_in_program": summary.get("num_runs"),
            **{k: summary.get(k) if complete else None for k in ("compile_s", "train_s", "wall_s")},
            "env_steps_per_s": summary.get("env_steps_per_s")}


def outcome_columns(outcome: dict | None) -> dict:
    if not outcome:
        return {}
    return {column: outcome.get(field) for field, column in OUTCOME_FIELDS.items()}


def read_run_folder(folder: Path) -> tuple[list[dict], list[dict]]:
    """(rows of runs.csv, rows of curves.csv.gz) of one experiments.run folder."""
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder")
    needed = ("config.yaml", "metrics.csv", "final_eval.json", "summary.json")
    missing = [n for n in needed if not (folder / n).is_file()]
    if missing:
        raise ReportError(f"{folder}: not a run folder of experiments.run (no {', '.join(missing)})")
    meta = read_yaml(folder / "config.yaml")
    cfg, seeds = meta["config"], int(meta["seeds"])
    summary = read_json(folder / "summary.json")
    shared = {**setting_columns(cfg, meta["ppo"], meta.get("spec", ""), meta.get("device", summary.get("device", "")),
                                meta.get("engine") or summary.get("engine")),
              **program_columns(summary)}
    shared["commit"], shared["date"] = git_provenance(folder)
    num_envs = int(shared["num_envs"])
    fix = lambda table: relabelled(table, int(cfg["seed"]), seeds)  # noqa: E731
    metrics = fix(read_metrics(folder / "metrics.csv"))
    final = read_json(folder / "final_eval.json")
    finals = fix({(r["ablation"], int(r["seed"])): r for r in final["per_run"]})
    outcomes = {}
    if (folder / "fetch_outcomes.json").is_file():
        runs = read_json(folder / "fetch_outcomes.json")["runs"]
        outcomes = fix({(r["ablation"], int(r["seed"])): r.get("all") for r in runs})
    if set(finals) != set(metrics):
        raise ReportError(f"{folder}: final_eval.json runs {sorted(finals)} differ from "
                          f"metrics.csv runs {sorted(metrics)}")
    folder_reach = seed_mean_reach(metrics, num_envs)
    rows, curves = [], []
    for (ablation, seed), windows in sorted(metrics.items()):
        ev = finals[(ablation, seed)]
        episodes = int(final["episodes_per_run"])
        rows.append({**shared, "run_id": folder.name, "ablation": ablation, "seed": seed,
                     **training_columns(windows, num_envs),
                     "final_eval_success": exact_rate(ev["success_rate"], episodes), "final_eval_episodes": episodes,
                     "final_eval_mean_length": ev.get("mean_length"),
                     "folder_reach_80pct_steps": folder_reach[ablation],
                     **outcome_columns(outcomes.get((ablation, seed)))})
        curves += [{"run_id": folder.name, "ablation": ablation, "seed": seed, **p} for p in thinned_curve(windows)]
    return rows, curves


def seed_mean_reach(metrics: dict, num_envs: int) -> dict[str, int | None]:
    """{ablation: first step where the seed-mean pooled success reaches 0.8} (summary.json's)."""
    import warnings

    from experiments.plots import pooled_rates

    out = {}
    for ablation in sorted({a for a, _ in metrics}):
        seeds = [rows for (a, _), rows in sorted(metrics.items()) if a == ablation]
        rates = np.array([pooled_rates(np.array([int(r["episodes"]) for r in rows], float),
                                       np.array([int(r["successes"]) for r in rows], float), 10, num_envs)
                          for rows in seeds])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # pools with too few episodes in every seed
            hit = np.flatnonzero(np.nan_to_num(np.nanmean(rates, 0)) >= 0.8)
        out[ablation] = int(seeds[0][hit[0]]["env_steps"]) if hit.size else None
    return out


def read_loose_files(prefix: Path, command: str) -> tuple[list[dict], list[dict]]:
    """Rows of a run kept only as <prefix>.summary.json (+ <prefix>.final_eval.json), made with
    the experiments.run arguments `command`. No curves: the metrics were not kept."""
    from experiments.config import ConfigError, ppo_config, resolve_config

    summary_path = prefix.with_name(prefix.name + ".summary.json")
    if not summary_path.is_file():
        raise ReportError(f"{prefix}: not a run folder of experiments.run (no config.yaml) "
                          f"and no loose {summary_path.name}")
    try:
        cfg = resolve_config(shlex.split(command))
    except ConfigError as e:
        raise ReportError(f"command={command!r}: {e}") from None
    import dataclasses

    resolved = dataclasses.asdict(ppo_config(cfg))
    spec = cfg["spec"] or f"experiments/specs/{cfg['env']}.yaml"
    summary = read_json(summary_path)
    shared = {**setting_columns(cfg, resolved, spec, summary.get("device", "")), "run_id": prefix.name,
              "env_steps": summary["env_steps_per_run"], **program_columns(summary)}
    shared["commit"], shared["date"] = git_provenance(summary_path)
    final_path = prefix.with_name(prefix.name + ".final_eval.json")
    reach = {a: (v or {}).get("env_steps") for a, v in summary.get("reach_80pct", {}).items()}
    if final_path.is_file():
        final = read_json(final_path)
        episodes = int(final["episodes_per_run"])
        runs = [(r["ablation"], int(r["seed"]) + int(cfg["seed"]), exact_rate(r["success_rate"], episodes),
                 r.get("mean_length")) for r in final["per_run"]]
    else:  # one seed per ablation: the per-ablation mean is that seed's final
        if summary["num_runs"] != len(summary["final_eval_success"]):
            raise ReportError(f"{prefix}: no {final_path.name} and more than one seed per ablation")
        episodes = int(cfg["eval_episodes"])
        runs = [(a, int(cfg["seed"]), exact_rate(v, episodes), None) for a, v in summary["final_eval_success"].items()]
    rows = [{**shared, "ablation": a, "seed": s, "final_eval_success": v, "final_eval_episodes": episodes,
             "final_eval_mean_length": length, "folder_reach_80pct_steps": reach.get(a)} for a, s, v, length in runs]
    return rows, []


def read_run(path: Path, command: str | None) -> tuple[list[dict], list[dict]]:
    if command is not None or (not path.is_dir() and path.with_name(path.name + ".summary.json").is_file()):
        if command is None:
            raise ReportError(f"{path}: loose run files need command=\"<the experiments.run arguments>\"")
        return read_loose_files(path, command)
    return read_run_folder(path)


# -- the two files -------------------------------------------------------------------------------

def cell_text(value, digits: int = 10) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (Decimal, float)):
        return number_text(value, digits)
    return str(value)


def read_table(path: Path) -> list[dict]:
    if not path.exists():
        return []
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        return list(csv.DictReader(f))


def write_table(path: Path, rows: list[dict], columns) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = io.StringIO()
    w = csv.DictWriter(text, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows({k: r.get(k, "") if isinstance(r.get(k, ""), str) else cell_text(r.get(k)) for k in columns}
                for r in rows)
    if path.suffix == ".gz":
        # mtime=0: the same data gives the same bytes, so re-adding a run leaves git nothing to see
        with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") as f:
            f.write(text.getvalue().encode())
    else:
        path.write_text(text.getvalue())


def run_order(row: dict):
    return (row["run_id"], ABLATIONS.index(row["ablation"]) if row["ablation"] in ABLATIONS else 9, int(row["seed"]),
            int(row.get("env_steps") or 0))


def add_runs(data: Path, paths: list[Path], command: str | None) -> list[dict]:
    """Converts `paths` and replaces their run_ids' rows in runs.csv and curves.csv.gz."""
    new_rows, new_curves = [], []
    for path in paths:
        rows, curves = read_run(path, command)
        new_rows += [{k: cell_text(v) for k, v in r.items()} for r in rows]
        # 5 significant digits: a curve is for reading and drawing, runs.csv for the statistics
        new_curves += [{k: cell_text(v, 5) for k, v in c.items()} for c in curves]
    replaced = {r["run_id"] for r in new_rows}
    rows = [r for r in read_table(data / "runs.csv") if r["run_id"] not in replaced] + new_rows
    curves = [c for c in read_table(data / "curves.csv.gz") if c["run_id"] not in replaced] + new_curves
    write_table(data / "runs.csv", sorted(rows, key=run_order), RUN_COLUMNS)
    write_table(data / "curves.csv.gz", sorted(curves, key=run_order), CURVE_COLUMNS)
    names = ", ".join(sorted(replaced)) if len(replaced) <= 3 else f"{len(replaced)} runs"
    print(f"{data / 'runs.csv'}: {len(new_rows)} rows of {names} ({len(rows)} in all)")
    return new_rows


# -- groups and tables ---------------------------------------------------------------------------

def is_true(text: str) -> bool:
    return str(text).lower() == "true"


def budget(task_space: str) -> int:
    """The paper's env-step budget per run (the shipped config's total_steps)."""
    return int(read_yaml(Path(__file__).parent / "configs" / f"{task_space}.yaml")["total_steps"])


def headline_line(row: dict) -> str | None:
    """Which line of the headline table a run belongs to, or None: the paper's budget, the `fast`
    preset unchanged, the paper's observation; MiniGrid with the paper's or the drop-safe masks,
    Fetch on the C engine (the MJX runs used another batch)."""
    if int(row["total_steps"]) != budget(row["task_space"]) or row["ppo_overrides"]:
        return None
    if is_true(row["goal_obs"]) or row["engine"] not in ("minigrid", "c"):
        return None
    if row["engine"] == "c" and row["spec"] in (row["task_space"], ""):
        # the Fetch configs train with the paper's update (and the specs that follow the
        # original's tests); the `fast` rows are the earlier configuration
        return FETCH_LINES.get(row["preset"])
    if row["preset"] != "fast":
        return None
    # a Task run has no tree, so no spec
    if row["spec"] in (row["task_space"], ""):
        return "paper's masks"
    if row["spec"] == f"{row['task_space']}_drop_safe":
        return "drop-safe masks"
    return None


FETCH_LINES = {"paper_vec": "C engine, paper's update", "fast": "C engine, fast preset"}


def headline_rows(rows: list[dict]) -> dict[tuple, list[dict]]:
    """{(task space, stochastic, line, ablation): rows, one per seed}. A seed run twice in the same
    setting (the default command's MRBT seeds beside the ablation study, or a study run again)
    counts once: the run of the larger program, where every ablation shares it, then the later run."""
    cells: dict[tuple, dict[int, dict]] = {}
    for r in rows:
        line = headline_line(r)
        if line is None:
            continue
        key = (r["task_space"], is_true(r["stochastic"]), line, r["ablation"])
        seed, kept = int(r["seed"]), cells.setdefault(key, {})
        if seed not in kept or _preference(r) > _preference(kept[seed]):
            kept[seed] = r
    return {k: [v[s] for s in sorted(v)] for k, v in cells.items()}


def _preference(row: dict) -> tuple:
    return int(row["runs_in_program"] or 0), row["date"], row["run_id"]


def seed_stats(rows: list[dict], column: str = "final_eval_success") -> dict:
    values = [Decimal(r[column]) for r in rows if r.get(column) not in ("", None)]
    if not values:
        return {"n": 0, "mean": None, "min": None, "max": None, "values": []}
    return {"n": len(values), "mean": sum(values) / len(values), "min": min(values), "max": max(values),
            "values": values}


def headline_order(key: tuple):
    task_space, stochastic, line, ablation = key
    lines = ("paper's masks", "drop-safe masks", *FETCH_LINES.values())
    return TASK_SPACES.index(task_space), stochastic, lines.index(line), ABLATIONS.index(ablation)


def devices_of(rows: list[dict]) -> str:
    return "/".join(sorted({r["device"] for r in rows}))


def headline_table(rows: list[dict]) -> str:
    """Markdown: task space x dynamics x ablation, final evaluation mean, min-max, seeds, finals."""
    out = ["| task space | dynamics | setting | ablation | mean | min-max | seeds | per-seed finals | "
           "training, last quarter | paper's claim |", "|---|---|---|---|---|---|---|---|---|---|"]
    last = None
    for key, cell in sorted(headline_rows(rows).items(), key=lambda kv: headline_order(kv[0])):
        task_space, stochastic, line, ablation = key
        s = seed_stats(cell)
        first = (task_space, stochastic, line) != last
        last = (task_space, stochastic, line)
        setting = f"{line}, {devices_of(cell)}"
        claim = PAPER_CLAIMS[task_space] if first and not stochastic and line != "drop-safe masks" else ""
        dynamics = "stochastic" if stochastic else "deterministic"
        out.append(f"| {TASK_SPACE_NAMES[task_space] if first else ''} | "
                   f"{dynamics if first else ''} | {setting if first else ''} | "
                   f"{ABLATION_NAMES[ablation]} | {rounded(s['mean'])} | {rounded(s['min'])}-{rounded(s['max'])} | "
                   f"{s['n']} | {', '.join(rounded(v) for v in s['values'])} | "
                   f"{rounded(seed_stats(cell, 'last_quarter_success')['mean'])} | {claim} |")
    return "\n".join(out)


def readme_table(rows: list[dict]) -> str:
    """Markdown, one line per task space: mean final success per ablation, deterministic / stochastic."""
    cells = headline_rows(rows)
    # Fetch: the shipped configuration's runs where there are any, else the earlier `fast` ones
    fetch_line = lambda ts: next((line for line in FETCH_LINES.values()  # noqa: E731
                                  if any(k[0] == ts and k[2] == line for k in cells)), FETCH_LINES["paper_vec"])
    line = {ts: ("paper's masks" if ts in MINIGRID else fetch_line(ts)) for ts in TASK_SPACES}
    out = ["| task space (deterministic / stochastic) | Task | Procedure | RBT | MRBT | seeds per ablation | where |",
           "|---|---|---|---|---|---|---|"]
    for ts in TASK_SPACES:
        means, seeds, where = [], [], set()
        for ablation in ABLATIONS:
            parts = []
            for stochastic in (False, True):
                cell = cells.get((ts, stochastic, line[ts], ablation), [])
                parts.append(rounded(seed_stats(cell)["mean"]))
                seeds.append(len(cell))
                where |= {r["device"] for r in cell}
            means.append(" / ".join(parts))
        engine = "MiniGrid (JAX)" if ts in MINIGRID else line[ts]
        det, stoch = "/".join(map(str, seeds[::2])), "/".join(map(str, seeds[1::2]))
        # one count where every cell has it, else per ablation, and per dynamics (deterministic /
        # stochastic) where those differ and any stochastic cell has run
        seed_text = (str(seeds[0]) if len(set(seeds)) == 1 else det if det == stoch or not any(seeds[1::2])
                     else f"{det} / {stoch}")
        out.append(f"| {TASK_SPACE_NAMES[ts]} | {' | '.join(means)} | {seed_text} | "
                   f"{engine}, {'/'.join(sorted(where))} |")
    return "\n".join(out)


def setting_text(row: dict) -> str:
    """How a run was made, in a few words (what separates it from the others of its task space)."""
    parts = [{"minigrid": "MiniGrid", "c": "C engine", "mjx": "MJX"}.get(row["engine"], row["engine"]),
             f"{row['num_envs']} x {row['num_steps']} steps, mb {row['minibatch_size']} x {row['update_epochs']} ep",
             f"{int(row['total_steps']) / 1e6:g}M steps"]
    if row["spec"] not in (row["task_space"], ""):
        parts.append(f"spec {row['spec']}")
    overrides = [o for o in row["ppo_overrides"].split(";") if o and o.split("=")[0] not in
                 ("num_envs", "num_steps", "minibatch_size", "update_epochs")]
    if is_true(row["goal_obs"]):
        overrides.append("goal_obs")
    # runs batched in one program differ on a GPU from the same runs batched otherwise
    runs = int(row["runs_in_program"] or 0)
    return ", ".join(parts + overrides) + f" ({row['device']}, {runs} run{'' if runs == 1 else 's'} per program)"


def per_seed_table(rows: list[dict], extra: dict) -> str:
    """Markdown: one line per (task space, dynamics, setting, ablation) group of `rows`, with the
    final evaluation's mean (min-max) and per-seed values, then one column per `extra` entry
    (header -> function of the group's rows, sorted by seed)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (TASK_SPACES.index(r["task_space"]), is_true(r["stochastic"]), setting_text(r),
               ABLATIONS.index(r["ablation"]))
        groups.setdefault(key, []).append(r)
    head = ["task space", "dynamics", "setting", "ablation", "final: mean (min-max)", "per-seed finals (seed)",
            *extra]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (ts, stochastic, setting, ab), cell in sorted(groups.items()):
        cell = sorted(cell, key=lambda r: int(r["seed"]))
        st = seed_stats(cell)
        spread = f" ({rounded(st['min'])}-{rounded(st['max'])})" if st["n"] > 1 else ""
        finals = ", ".join(f"{rounded(r['final_eval_success'])} ({r['seed']})" for r in cell)
        cells = [TASK_SPACE_NAMES[TASK_SPACES[ts]], "stochastic" if stochastic else "deterministic", setting,
                 ABLATION_NAMES[ABLATIONS[ab]], f"{rounded(st['mean'])}{spread}", finals,
                 *(column(cell) for column in extra.values())]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def settings_table(rows: list[dict]) -> str:
    """Markdown: every (task space, dynamics, setting, ablation) group of runs.csv."""
    return per_seed_table(rows, {
        "last quarter, training": lambda cell: rounded(seed_stats(cell, "last_quarter_success")["mean"]),
        "runs": lambda cell: ", ".join(sorted({r["run_id"] for r in cell}))})


def _reach_80(cell: list[dict]) -> str:
    return ", ".join(f"{int(r['first_reach_80pct_steps']) / 1e6:.2f}" if r["first_reach_80pct_steps"] else "-"
                     for r in cell)


def _rate_per_run(cell: list[dict]) -> str:
    # a program of n runs steps them together: its rate per run is the program's rate / n
    rates = sorted({round(float(r["env_steps_per_s"]) / max(1, int(r["runs_in_program"] or 1)))
                    for r in cell if r["env_steps_per_s"]})
    return "" if not rates else f"{rates[0]:,}" if len(rates) == 1 else f"{rates[0]:,}-{rates[-1]:,}"


def fetch_update_table(rows: list[dict]) -> str:
    """Markdown: the Fetch runs trained with the paper's update (minibatches of 64, 10 epochs),
    per seed: the final evaluation, the env steps at which the seed's pooled training success
    first reached 0.8 and the run's env steps/s, so that engines and batch shapes compare by
    steps and by time to the same success."""
    fetch = [r for r in rows
             if r["engine"] in ("c", "mjx") and (r["minibatch_size"], r["update_epochs"]) == ("64", "10")]
    return per_seed_table(fetch, {"0.8 reached at (M steps)": _reach_80, "env steps/s per run": _rate_per_run})


def ablation_cell(cell: list[dict], column: str = "final_eval_success") -> str:
    s = seed_stats(cell, column)
    if not s["n"]:
        return ""
    spread = f", {rounded(s['min'])}-{rounded(s['max'])}" if s["n"] > 1 else ""
    return f"{rounded(s['mean'])} ({s['n']}{spread})"


def settings_groups(rows: list[dict]) -> dict[tuple, dict[str, list[dict]]]:
    """{(task space index, stochastic, setting): {ablation: rows}} of runs outside the headline."""
    in_headline = {id(r) for cell in headline_rows(rows).values() for r in cell}
    groups: dict[tuple, dict[str, list[dict]]] = {}
    for r in rows:
        if id(r) in in_headline or headline_line(r) is not None:
            continue
        key = (TASK_SPACES.index(r["task_space"]), is_true(r["stochastic"]), setting_text(r))
        groups.setdefault(key, {}).setdefault(r["ablation"], []).append(r)
    return groups


def variants_table(rows: list[dict]) -> str:
    """Markdown, one line per other setting: final mean (seeds, min-max) per ablation."""
    out = ["| task space | dynamics | setting | Task | Procedure | RBT | MRBT | run folders |",
           "|---|---|---|---|---|---|---|---|"]
    for (ts, stochastic, setting), by_ablation in sorted(settings_groups(rows).items()):
        cells = [ablation_cell(by_ablation.get(a, [])) for a in ABLATIONS]
        folders = sorted({r["run_id"] for cell in by_ablation.values() for r in cell})
        out.append(f"| {TASK_SPACE_NAMES[TASK_SPACES[ts]]} | {'stochastic' if stochastic else 'deterministic'} | "
                   f"{setting} | {' | '.join(cells)} | {len(folders)} |")
    return "\n".join(out)


def outcomes_table(rows: list[dict]) -> str:
    """Markdown: Fetch outcomes over fresh episodes (experiments.fetch_outcomes), mean over seeds."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("outcome_episodes"):
            key = (TASK_SPACES.index(r["task_space"]), is_true(r["stochastic"]), setting_text(r),
                   ABLATIONS.index(r["ablation"]))
            groups.setdefault(key, []).append(r)
    out = ["| task space | dynamics | setting | ablation | seeds | success | block held | at the other target |",
           "|---|---|---|---|---|---|---|---|"]
    for (ts, stochastic, setting, ab), cell in sorted(groups.items()):
        stats = [seed_stats(cell, c) for c in ("outcome_success", "outcome_held", "outcome_at_other_target")]
        other = rounded(stats[2]["mean"]) if TASK_SPACES[ts] == "pickandplace2" else "(one target)"
        out.append(f"| {TASK_SPACE_NAMES[TASK_SPACES[ts]]} | {'stochastic' if stochastic else 'deterministic'} | "
                   f"{setting} | {ABLATION_NAMES[ABLATIONS[ab]]} | {len(cell)} | {rounded(stats[0]['mean'])} | "
                   f"{rounded(stats[1]['mean'])} | {other} |")
    return "\n".join(out)


# the paper's ordering of the ablations (Section "Experiments"): (better, worse, relation)
ORDERING = (("mrbt", "rbt", ">="), ("rbt", "procedure", ">"), ("rbt", "task", ">"),
            ("mrbt", "procedure", ">"), ("mrbt", "task", ">"))
ORDERING_ALPHA = 0.05


def one_sided_p(better: list, worse: list) -> float | None:
    """p of Welch's test for mean(better) > mean(worse); None with fewer than 2 seeds a side.
    Without variance on either side the means decide (p 0 or 1)."""
    from experiments.compare_seeds import welch

    if len(better) < 2 or len(worse) < 2:
        return None
    x, y = [float(v) for v in better], [float(v) for v in worse]
    test = welch(x, y)
    if test["t"] is None:  # no variance anywhere
        return 0.0 if np.mean(x) > np.mean(y) else 1.0
    return test["p"] / 2 if test["t"] > 0 else 1 - test["p"] / 2


def ordering_verdict(better: list, worse: list, relation: str) -> tuple[str, float | None]:
    """'holds' / 'fails' / 'too few seeds'. ">": better is significantly above worse (one-sided
    Welch, alpha 0.05); ">=": worse is not significantly above better."""
    if relation == ">":
        p = one_sided_p(better, worse)
        return ("too few seeds", None) if p is None else ("holds" if p < ORDERING_ALPHA else "fails", p)
    p = one_sided_p(worse, better)
    return ("too few seeds", None) if p is None else ("fails" if p < ORDERING_ALPHA else "holds", p)


def ordering_table(rows: list[dict]) -> str:
    """Markdown: the paper's ablation ordering tested over seeds, per headline setting."""
    cells = headline_rows(rows)
    settings = sorted({k[:3] for k in cells}, key=lambda k: headline_order((*k, "task")))
    out = ["| task space | dynamics | setting | " + " | ".join(f"{ABLATION_NAMES[a]} {r} {ABLATION_NAMES[b]}"
                                                    for a, b, r in ORDERING) + " |",
           "|---|---|---|" + "---|" * len(ORDERING)]
    for ts, stochastic, line in settings:
        verdicts = []
        for a, b, relation in ORDERING:
            x = seed_stats(cells.get((ts, stochastic, line, a), []))["values"]
            y = seed_stats(cells.get((ts, stochastic, line, b), []))["values"]
            verdict, p = ordering_verdict(x, y, relation)
            verdicts.append(verdict if p is None else f"{verdict} (p {p:.3f})")
        out.append(f"| {TASK_SPACE_NAMES[ts]} | {'stochastic' if stochastic else 'deterministic'} | {line} | "
                   + " | ".join(verdicts) + " |")
    return "\n".join(out)


TABLES = {"headline": headline_table, "ordering": ordering_table, "readme": readme_table, "variants": variants_table,
          "outcomes": outcomes_table, "per_seed": settings_table, "fetch_update": fetch_update_table}
BLOCK = re.compile(r"(<!-- report:(\w+) -->\n)(.*?)(<!-- /report:\2 -->)", re.S)


def fill_blocks(text: str, rows: list[dict], origin: str) -> str:
    """Replaces each `<!-- report:NAME -->...<!-- /report:NAME -->` block by table NAME."""
    def table(match):
        name = match.group(2)
        if name not in TABLES:
            raise ReportError(f"{origin}: unknown table {name!r}; tables: {', '.join(TABLES)}")
        return f"{match.group(1)}{TABLES[name](rows)}\n{match.group(4)}"

    return BLOCK.sub(table, text)


def all_tables(rows: list[dict]) -> str:
    return "\n\n".join([
        "<!-- generated by `python -m experiments.report tables=...` from docs/results/runs.csv -->",
        "## Headline: final evaluation success\n\n" + headline_table(rows),
        "## The paper's ordering of the ablations, tested over seeds\n\n" + ordering_table(rows),
        "## README table\n\n" + readme_table(rows),
        "## Other settings: final evaluation success, mean (seeds, min-max)\n\n" + variants_table(rows),
        "## Fetch outcomes\n\n" + outcomes_table(rows),
        "## Every setting, per seed\n\n" + settings_table(rows)]) + "\n"


# -- figures -------------------------------------------------------------------------------------

COLORS = {"task": "tab:grey", "procedure": "tab:orange", "rbt": "tab:blue", "mrbt": "tab:green"}


def curves_by_run(curves: list[dict]) -> dict[tuple, dict]:
    """{(run_id, ablation, seed): {'steps', 'episodes', 'successes'} arrays}."""
    out: dict[tuple, dict] = {}
    for c in curves:
        key = (c["run_id"], c["ablation"], int(c["seed"]))
        run = out.setdefault(key, {"steps": [], "episodes": [], "successes": []})
        run["steps"].append(int(c["env_steps"]))
        run["episodes"].append(int(c["episodes"]))
        run["successes"].append(int(c["successes"]))
    return {k: {n: np.array(v, float) for n, v in run.items()} for k, run in out.items()}


def seed_curve(run: dict, num_envs: int, windows_per_point: float):
    """Success over about 10 training windows and at least num_envs ended episodes (as
    experiments.plots pools them), on the thinned points."""
    from experiments.plots import pooled_rates

    smooth = max(1, round(10 / windows_per_point))
    return run["steps"], pooled_rates(run["episodes"], run["successes"], smooth, num_envs)


def draw_group(ax, cell: list[dict], runs: dict, label: str, color: str) -> bool:
    """Mean over seeds with the min-max band; False when no seed of the cell has a curve."""
    import warnings

    curves = []
    for r in cell:
        run = runs.get((r["run_id"], r["ablation"], int(r["seed"])))
        if run is not None:
            # training windows of METRICS_WINDOW env steps per thinned point
            windows_per_point = int(r["env_steps"]) / METRICS_WINDOW / len(run["steps"])
            curves.append(seed_curve(run, int(r["num_envs"]), windows_per_point))
    if not curves:
        return False
    n = min(len(s) for s, _ in curves)
    steps, rates = curves[0][0][:n], np.array([c[:n] for _, c in curves])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean, low, high = np.nanmean(rates, 0), np.nanmin(rates, 0), np.nanmax(rates, 0)
    ax.plot(steps, mean, color=color, lw=1.4, label=f"{label} ({len(curves)})")
    if len(curves) > 1:
        ax.fill_between(steps, low, high, color=color, alpha=0.15, lw=0)
    return True


def panel_grid(rows, runs, panels, title, path, max_cols=3):
    """One panel per (title, [(label, color, cell rows)]) entry."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(max_cols, len(panels))
    nrows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.0 * nrows), dpi=110, squeeze=False)
    for ax, (panel_title, lines) in zip(axes.flat, panels):
        for label, color, cell in lines:
            draw_group(ax, cell, runs, label, color)
        ax.set_title(panel_title, fontsize=9)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.set_xlabel("env steps", fontsize=8)
        ax.set_ylabel("training success", fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def ablation_lines(cells: dict, task_space: str, stochastic: bool, line: str):
    return [(ABLATION_NAMES[a], COLORS[a], cells.get((task_space, stochastic, line, a), [])) for a in ABLATIONS]


def select(rows: list[dict], **where) -> list[dict]:
    return [r for r in rows if all(str(r[k]).lower() == str(v).lower() for k, v in where.items())]


def draw_figures(rows: list[dict], curves: list[dict], out: Path) -> list[Path]:
    """Every figure of the docs; legends give the seeds per line, bands the min-max over seeds."""
    out.mkdir(parents=True, exist_ok=True)
    runs, cells = curves_by_run(curves), headline_rows(rows)
    dyn = {False: "deterministic", True: "stochastic"}
    paths = [
        panel_grid(rows, runs, [(f"{TASK_SPACE_NAMES[ts]}, {dyn[st]}", ablation_lines(cells, ts, st, "paper's masks"))
                                for st in (False, True) for ts in MINIGRID],
                   "MiniGrid, paper's masks, fast preset, paper's budget", out / "minigrid.png"),
        panel_grid(rows, runs, [(f"{TASK_SPACE_NAMES[ts]}, {dyn[st]}",
                                 ablation_lines(cells, ts, st, FETCH_LINES["fast"]))
                                for ts in ("pickandplace", "pickandplace2") for st in (False, True)],
                   "Fetch, C engine, fast preset, 5M steps", out / "fetch_cengine.png", max_cols=2)]
    if any(k[2] == FETCH_LINES["paper_vec"] for k in cells):
        paths.append(panel_grid(rows, runs, [(f"{TASK_SPACE_NAMES[ts]}, {dyn[st]}",
                                              ablation_lines(cells, ts, st, FETCH_LINES["paper_vec"]))
                                             for ts in ("pickandplace", "pickandplace2") for st in (False, True)],
                                "Fetch, C engine, the paper's update, 5M steps", out / "fetch_paper_update.png",
                                max_cols=2))
    mjx = [(f"{TASK_SPACE_NAMES[ts]}, {dyn[st]}",
            [(ABLATION_NAMES[a], COLORS[a], select(rows, task_space=ts, stochastic=st, engine="mjx", num_envs=2048,
                                                    ablation=a, total_steps=5000000)) for a in ABLATIONS])
           for ts in ("pickandplace", "pickandplace2") for st in (False, True)]
    paths.append(panel_grid(rows, runs, mjx, "Fetch on MJX, 2,048 envs x 16 steps, 5M steps", out / "fetch_mjx.png",
                            max_cols=2))
    lockedroom = select(rows, task_space="lockedroom", stochastic=False, ablation="mrbt", total_steps=2000000)
    shapes = sorted({(int(r["num_envs"]), int(r["num_steps"]), int(r["update_epochs"])) for r in lockedroom})
    palette = ["tab:green", "tab:blue", "tab:purple", "tab:red", "tab:brown", "tab:olive"]
    batch = [(f"{e} x {s}, {ep} epochs", palette[i % len(palette)],
              select(lockedroom, num_envs=e, num_steps=s, update_epochs=ep)) for i, (e, s, ep) in enumerate(shapes)]
    paths.append(panel_grid(rows, runs, [("LockedRoom MRBT: envs x steps per update", batch)],
                            "What the update shape costs", out / "lockedroom_batch.png"))
    paths.append(finals_figure(rows, cells, out / "finals.png"))
    return paths


def finals_figure(rows: list[dict], cells: dict, path: Path) -> Path:
    """Per-seed final evaluations of the Fetch headline cells and the Fetch variants."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = []
    for key in sorted(cells, key=headline_order):
        ts, st, line, ab = key
        if ts not in MINIGRID:  # MiniGrid's finals lie close together: the headline table says enough
            label = f"{TASK_SPACE_NAMES[ts]}{' st.' if st else ''} {ABLATION_NAMES[ab]}"
            groups.append((label, COLORS[ab], cells[key]))
    for ts in ("pickandplace", "pickandplace2"):
        for st in (False, True):
            goal = select(rows, task_space=ts, stochastic=st, engine="c", ablation="mrbt", goal_obs=True,
                          total_steps=5000000)
            if goal:
                groups.append((f"{TASK_SPACE_NAMES[ts]}{' st.' if st else ''} MRBT goal_obs", "tab:olive", goal))
            plain = select(rows, task_space=ts, stochastic=st, engine="c", ablation="mrbt", goal_obs=False,
                           total_steps=5000000, ppo_overrides="norm_adv=false")
            if plain:
                groups.append((f"{TASK_SPACE_NAMES[ts]}{' st.' if st else ''} MRBT norm_adv off", "tab:red", plain))
    fig, ax = plt.subplots(figsize=(7, 0.2 * len(groups) + 1), dpi=110)
    for i, (label, color, cell) in enumerate(groups):
        s = seed_stats(cell)
        ax.scatter([float(v) for v in s["values"]], [i] * s["n"], color=color, s=14, alpha=0.8)
        ax.plot([float(s["mean"])] * 2, [i - 0.35, i + 0.35], color="black", lw=1)
    ax.set_yticks(range(len(groups)), [g[0] for g in groups], fontsize=6)
    ax.invert_yaxis()
    ax.set_xlim(-0.03, 1.03)
    ax.set_xlabel("final evaluation success per seed (bar: mean)", fontsize=8)
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# -- command line --------------------------------------------------------------------------------

def parse_args(argv: list[str]) -> dict[str, str]:
    args = {}
    for arg in argv:
        key, eq, value = arg.partition("=")
        if not eq:
            raise ReportError(f"argument {arg!r} is not key=value; valid keys: {', '.join(KEYS)}")
        if key not in KEYS:
            raise ReportError(f"unknown key {key!r}; valid keys: {', '.join(KEYS)}")
        args[key] = value
    if "command" in args and "add" not in args:
        raise ReportError("command= goes with add=<loose run files>")
    if not {"add", "figures", "tables", "docs"} & set(args):
        raise ReportError("nothing to do: give add=<run folder>, figures=<dir>, tables=print|<file.md> "
                          "or docs=<file.md>")
    for key in ("data", "figures", "tables"):
        if key in args and not args[key].strip():
            raise ReportError(f"{key} is empty; give the path" + (" (or tables=print)" if key == "tables" else ""))
    return args


def run(args: dict[str, str]) -> None:
    data = Path(args.get("data", DEFAULT_DATA))
    if "add" in args:
        paths = [Path(p) for p in args["add"].split(",") if p]
        if not paths:
            raise ReportError("add= names no run folder; give add=<run folder>[,<run folder>...]")
        add_runs(data, paths, args.get("command"))
    if not {"figures", "tables", "docs"} & set(args):
        return
    rows = read_table(data / "runs.csv")
    if not rows:
        raise ReportError(f"{data / 'runs.csv'}: no runs (add some with add=<run folder>)")
    if "tables" in args:
        text = all_tables(rows)
        if args["tables"] == "print":
            print(text)
        else:
            Path(args["tables"]).write_text(text)
            print(f"wrote {args['tables']}")
    for name in [d for d in args.get("docs", "").split(",") if d]:
        path = Path(name)
        if not path.is_file():
            raise ReportError(f"docs={name}: no such file")
        text = path.read_text()
        filled = fill_blocks(text, rows, name)
        if filled != text:
            path.write_text(filled)
        print(f"{name}: {len(BLOCK.findall(text))} tables {'updated' if filled != text else 'unchanged'}")
    if "figures" in args:
        for path in draw_figures(rows, read_table(data / "curves.csv.gz"), Path(args["figures"])):
            print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(USAGE, file=sys.stderr)
        raise SystemExit(2)
    try:
        run(parse_args(argv))
    except ReportError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
