"""Success-rate curves from metrics.csv: mean and std over seeds, one line per ablation.

    python -m experiments.plots run=results/<folder> [smooth=10] [out=success.png]

The success rate of a window is successes / episodes ended in it (docs/reference.md); windows with no
ended episode are skipped per seed, and `smooth` averages that many windows (pooled counts) so
the curve reads like the paper's figures. A pooled point needs at least `min_episodes` ended
episodes (default: the run's envs per seed, from config.yaml): with many envs a window spans few
steps per env, episodes that all began together time out together, and a pool that misses
those bursts would count only the early, successful ends. Where `smooth` windows hold fewer, the
pool reaches further back until it holds them (`pooled_rates`).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from mrbt_jax.cli import UsageError, key_values, parse_int, parse_path, run

USAGE = "usage: python -m experiments.plots run=<folder> [smooth=10] [min_episodes=<envs>] [out=...] [title=...]"

COLORS = {"task": "tab:grey", "procedure": "tab:orange", "rbt": "tab:blue", "mrbt": "tab:green"}
ORDER = ("task", "procedure", "rbt", "mrbt")


def read_window_counts(csv_path: Path) -> dict:
    """{ablation: {seed: {window: (env_steps, episodes, successes)}}} of a metrics.csv."""
    counts: dict = defaultdict(lambda: defaultdict(dict))
    with open(csv_path) as f:
        for row in csv.DictReader(f):
            counts[row["ablation"]][int(row["seed"])][int(row["window"])] = (
                int(row["env_steps"]), int(row["episodes"]), int(row["successes"]))
    return counts


def curves_from_counts(counts: dict, smooth: int = 10, min_episodes: int = 1) -> dict:
    """-> {ablation: (env_steps[n], success[seeds, n])} with pooled smoothing over windows; NaN
    where fewer than min_episodes episodes ended in the pool. `counts` as `read_window_counts`
    returns them (experiments.run_outputs builds the same from the metrics in memory)."""
    curves = {}
    for ablation, seeds in counts.items():
        windows = sorted(next(iter(seeds.values())))
        steps = np.array([next(iter(seeds.values()))[w][0] for w in windows])
        rates = []
        for s in sorted(seeds):
            ep = np.array([seeds[s][w][1] for w in windows], float)
            su = np.array([seeds[s][w][2] for w in windows], float)
            rates.append(pooled_rates(ep, su, smooth, min_episodes))
        curves[ablation] = (steps, np.array(rates))
    return curves


def load_curves(csv_path: Path, smooth: int = 10, min_episodes: int = 1):
    """The curves (`curves_from_counts`) of a metrics.csv."""
    return curves_from_counts(read_window_counts(Path(csv_path)), smooth, min_episodes)


def pooled_rates(episodes, successes, smooth: int = 10, min_episodes: int = 1):
    """Success rate at each window, pooled over the shortest run of windows ending there that
    spans at least `smooth` windows and holds at least `min_episodes` ended episodes (NaN where
    even all windows so far hold fewer). With few envs this is the plain `smooth`-window pool;
    with many (a window of 2048 steps is then a step or two per env) the pool widens until it
    holds about one episode per env, so it always contains the time-out bursts."""
    need = max(1, min_episodes)
    c_ep = np.concatenate([[0.0], np.cumsum(episodes)])
    c_su = np.concatenate([[0.0], np.cumsum(successes)])
    end = np.arange(1, len(c_ep))
    # latest start j with c_ep[end] - c_ep[j] >= need (c_ep is non-decreasing), at most end - smooth
    j = np.searchsorted(c_ep, c_ep[end] - need, side="right") - 1
    start = np.clip(np.minimum(j, end - max(1, smooth)), 0, None)
    ep_p, su_p = c_ep[end] - c_ep[start], c_su[end] - c_su[start]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ep_p >= need, su_p / ep_p, np.nan)


def first_reach(csv_path: Path, threshold: float = 0.8, smooth: int = 10, min_episodes: int = 1) -> dict:
    """{ablation: env steps of the first pooled window whose seed-mean success >= threshold, or None}."""
    return first_reach_in(load_curves(Path(csv_path), smooth, min_episodes), threshold)


def first_reach_in(curves: dict, threshold: float = 0.8) -> dict:
    """`first_reach` of curves already built (`curves_from_counts`)."""
    import warnings

    out = {}
    for ablation, (steps, rates) in curves.items():
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # pools with too few ended episodes in every seed
            hit = np.nonzero(np.nan_to_num(np.nanmean(rates, 0) if rates.size else rates) >= threshold)[0]
        out[ablation] = int(steps[hit[0]]) if hit.size else None
    return out


def run_num_envs(run_dir: Path) -> int:
    """Envs per seed of a run folder (config.yaml's ppo.num_envs), 1 when it does not say."""
    from mrbt_jax.safe_yaml import read_data_file

    path = Path(run_dir) / "config.yaml"
    if not path.exists():
        return 1
    ppo = (read_data_file(path, "run config") or {}).get("ppo") or {}
    return int(ppo.get("num_envs", 1))


def plot_success(csv_path, out_png, title: str = "", smooth: int = 10, min_episodes: int = 1):
    return plot_curves(load_curves(Path(csv_path), smooth, min_episodes), out_png, title)


def plot_curves(curves: dict, out_png, title: str = ""):
    """The success plot of curves already built (`curves_from_counts`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    for ablation in sorted(curves, key=lambda a: ORDER.index(a) if a in ORDER else 99):
        steps, rates = curves[ablation]
        with np.errstate(invalid="ignore"), __import__("warnings").catch_warnings():
            __import__("warnings").simplefilter("ignore", RuntimeWarning)
            mean, std = np.nanmean(rates, 0), np.nanstd(rates, 0)
        color = COLORS.get(ablation)
        label = {"mrbt": "MRBT", "rbt": "RBT", "procedure": "Procedure", "task": "Task"}.get(ablation, ablation)
        n = rates.shape[0]
        ax.plot(steps, mean, color=color, label=f"{label} ({n} seed{'' if n == 1 else 's'})", lw=1.5)
        ax.fill_between(steps, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), color=color, alpha=0.2, lw=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return Path(out_png)


def main(argv=None):
    args = key_values(sys.argv[1:] if argv is None else argv, ("run", "smooth", "out", "title", "min_episodes"),
                      required=("run",), usage=USAGE)
    run_dir = Path(args["run"])
    if not (run_dir / "metrics.csv").is_file():
        raise UsageError(f"run={args['run']}: not a run folder of experiments.run (no metrics.csv)")
    out = Path(parse_path("out", args["out"])) if "out" in args else run_dir / "success.png"
    smooth = parse_int("smooth", args.get("smooth", "10"), minimum=1)
    min_episodes = parse_int("min_episodes", args["min_episodes"], minimum=1) if "min_episodes" in args else None
    plot_success(run_dir / "metrics.csv", out, title=args.get("title", run_dir.name), smooth=smooth,
                 min_episodes=min_episodes if min_episodes is not None else run_num_envs(run_dir))
    print(out)


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
