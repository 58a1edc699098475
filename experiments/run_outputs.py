"""What `python -m experiments.run` writes into a run folder besides config.yaml and checkpoints:
metrics.csv, final_eval.json, success.png and summary.json.

Every file is computed from the metrics and the evaluation held in memory (the training loop's
arrays); none is re-read from another file. metrics.csv is a record for people and tools, not an
input of the summary.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from experiments.plots import curves_from_counts, first_reach_in, plot_curves

LOSS_KEYS = ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")
CSV_COLUMNS = ("ablation", "seed", "window", "env_steps", "episodes", "successes", "success_rate",
               "mean_return", "mean_length") + LOSS_KEYS


def write_metrics_csv(path: Path, labels, metrics: dict, window: int):
    """One row per run and success-rate window; metrics are [run, update, window] arrays (losses
    [run, update]) and labels the (ablation, seed) of each run."""
    episodes = metrics["episodes"]  # [R, U, W]
    R, U, W = episodes.shape
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r, (ablation, seed) in enumerate(labels):
            for u in range(U):
                losses = [f"{float(metrics[k][r, u]):.6g}" for k in LOSS_KEYS]
                for j in range(W):
                    n = int(episodes[r, u, j])
                    s = int(metrics["successes"][r, u, j])
                    idx = u * W + j
                    sr = f"{s / n:.6g}" if n else ""
                    ret = f"{float(metrics['return_sum'][r, u, j]) / n:.6g}" if n else ""
                    length = f"{float(metrics['length_sum'][r, u, j]) / n:.6g}" if n else ""
                    w.writerow([ablation, seed, idx, (idx + 1) * window, n, s, sr, ret, length, *losses])


def window_counts(labels, metrics: dict, window: int) -> dict:
    """{ablation: {seed: {window: (env_steps, episodes, successes)}}}: the table that
    experiments.plots.read_window_counts reads back from metrics.csv, from the arrays."""
    episodes = metrics["episodes"].reshape(len(labels), -1)
    successes = metrics["successes"].reshape(len(labels), -1)
    counts: dict = {}
    for r, (ablation, seed) in enumerate(labels):
        counts.setdefault(ablation, {})[int(seed)] = {
            j: ((j + 1) * window, int(episodes[r, j]), int(successes[r, j])) for j in range(episodes.shape[1])}
    return counts


def last_success(metrics: dict, labels, ablations, last_windows: int = 5) -> dict[str, float]:
    """Seed-mean success rate over each ablation's last `last_windows` windows (pooled counts)."""
    e = metrics["episodes"].reshape(len(labels), -1)[:, -last_windows:].sum(-1)
    s = metrics["successes"].reshape(len(labels), -1)[:, -last_windows:].sum(-1)
    sr = s / np.maximum(e, 1)
    return {a: float(np.mean([sr[i] for i, (ab, _) in enumerate(labels) if ab == a])) for a in ablations}


def final_eval(ev: dict, labels, ablations, episodes: int, greedy: bool) -> dict:
    """final_eval.json: the evaluation success per run, and its mean and std per ablation."""
    per_run = [{"ablation": a, "seed": s, "success_rate": float(ev["success_rate"][i]),
                "unfinished": int(ev["unfinished"][i]), "mean_length": float(ev["mean_length"][i])}
               for i, (a, s) in enumerate(labels)]
    per_ablation = {}
    for a in ablations:
        xs = [r["success_rate"] for r in per_run if r["ablation"] == a]
        per_ablation[a] = {"mean": float(np.mean(xs)), "std": float(np.std(xs)), "seeds": len(xs)}
    return {"episodes_per_run": episodes, "greedy": greedy, "per_ablation": per_ablation, "per_run": per_run}


def write_run_outputs(run_dir: Path, cfg: dict, study, metrics: dict, ev: dict, timings: dict) -> dict:
    """Write metrics.csv, final_eval.json, success.png and summary.json; return the summary.
    `timings`: device, placement, compile_s, train_s, steps_trained, eval_s, wall_s, commands
    (how many experiments.run commands made the run: 1 + resumes) and complete (False when a
    resume started from a checkpoint without timings, so the earlier commands' time is missing)."""
    pcfg, labels = study.ppo_cfg, study.run_labels()
    write_metrics_csv(run_dir / "metrics.csv", labels, metrics, pcfg.window)
    final = final_eval(ev, labels, study.ablations, cfg["eval_episodes"], bool(cfg["eval_greedy"]))
    (run_dir / "final_eval.json").write_text(json.dumps(final, indent=2))

    # the plot's pooling: 10 windows, and at least one ended episode per env in each pool
    curves = curves_from_counts(window_counts(labels, metrics, pcfg.window), smooth=10, min_episodes=pcfg.num_envs)
    title = f"{cfg['env']}{' (stochastic)' if cfg['stochastic'] else ''}"
    plot_curves(curves, run_dir / "success.png", title=title)
    total_steps = pcfg.num_updates * pcfg.steps_per_update
    train_s = timings["train_s"]
    to_80 = {a: None if at is None else {
        "env_steps": at, "train_wall_s_est": round(at / total_steps * train_s, 1) if train_s else None}
        for a, at in first_reach_in(curves, 0.8).items()}
    summary = {"device": timings["device"], "engine": getattr(study.base_env, "engine", None),
               "placement": timings["placement"], "num_runs": study.num_runs,
               "env_steps_per_run": total_steps, "compile_s": round(timings["compile_s"], 2),
               "train_s": round(train_s, 2),
               "env_steps_per_s": round(timings["steps_trained"] / train_s, 1) if train_s else None,
               "eval_s": round(timings["eval_s"], 2), "wall_s": round(timings["wall_s"], 2),
               "commands": timings.get("commands", 1), "timings_complete": timings.get("complete", True),
               "bit_identical": timings.get("bit_identical"),
               "last_windows_success": last_success(metrics, labels, study.ablations),
               "final_eval_success": {a: v["mean"] for a, v in final["per_ablation"].items()},
               # first window where the seed-mean success rate (10-window pooled, >= num_envs ended
               # episodes per pool) reaches 0.8; the wall time is the run's training time (all its
               # commands) scaled to that step (compile excluded)
               "reach_80pct": to_80}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
