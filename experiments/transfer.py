"""Transfer study: the DroneSupplier policies of a run folder flown on the MuJoCo quadrotor.

    python -m experiments.transfer run=<run folder> [episodes=100] [settings=deterministic,stochastic]
        [masks=paper|mrbt|none] [greedy=false] [seed=0] [time_limit=600] [wind=3.0] [winds=0,2,4,6]
        [gif=true] [gif_run=<run index>] [layout=<drone_supplier.json>] [out=<folder>] [expert=false]
        [workers=1]

Every ablation and seed of the run folder is deployed (envs/quadrotor/deploy.py) for `episodes`
episodes per setting: `deterministic` (no wind, no sensor noise, no key drop) and `stochastic`
(wind gusts of std `wind` m/s, sensor noise, the grid's key drop with p = 0.05; magnitudes in
envs/quadrotor/flight.py). `winds=` adds one stochastic setting per wind strength (the curve of
success over disturbance). masks=paper gives the MRBT's action masks to the RBT and MRBT policies
and none to Task and Procedure (the paper's deployment); masks=mrbt gives them to every policy,
masks=none to none. expert=true adds a row flown by the scripted grid planner of
envs/quadrotor/expert.py (not a policy of the run): the ceiling that the flight itself leaves,
since that planner always succeeds on the grid. Episode keys depend on the seed and the
setting, not the ablation, so all ablations of a seed fly the same missions and door layouts.
`workers=N` flies the (setting, run) batches in N processes (each loads the run folder once);
the results equal those of one process, since every batch has its own keys. Each flown batch is
kept in <out>/batches/, so the same command after a stop flies only the batches still missing.

Writes <out>/transfer.json, <out>/transfer.md (success, collisions, limits, mean flight time per
seed and mean over seeds, beside the paper's AirSim numbers), <out>/transfer_wind.png (success
over wind strength, when `winds=` is given) and <out>/transfer.gif (one
deterministic flight with the grid view beside it; gif=false skips it). `out` defaults to
<run>/transfer. Bad input (not a DroneSupplier run folder, no checkpoint, a map that disagrees
with the grid's walls, a checkpoint that does not fit the run's config) is a one-line error
before any flight, exit status 2.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

KEYS = {"run", "episodes", "settings", "masks", "greedy", "seed", "time_limit", "wind", "winds", "gif",
        "gif_run", "layout", "out", "expert", "workers"}
SETTINGS = ("deterministic", "stochastic")
MASKS = ("paper", "mrbt", "none")
DROP_PROB = 0.05
#: the paper's AirSim transfer table: (deterministic, stochastic) success over 100 episodes
PAPER = {"task": (0.00, 0.00), "procedure": (0.05, 0.57), "rbt": (0.94, 0.45), "mrbt": (0.97, 0.94)}
USAGE = ("usage: python -m experiments.transfer run=<folder> [episodes=100] [settings=deterministic,stochastic] "
         "[masks=paper|mrbt|none] [greedy=false] [seed=0] [time_limit=600] [wind=3.0] [winds=0,2,4] [gif=true] "
         "[gif_run=<i>] [layout=<json>] [out=<folder>] [expert=false] [workers=1]")


class BadInput(Exception):
    pass


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _list(v) -> list[str]:
    if isinstance(v, (list, tuple)):
        return [str(x) for x in v]
    return [s for s in str(v).split(",") if s]


def parse_args(argv) -> dict:
    from experiments.config import ConfigError, parse_overrides

    try:
        args = dict(parse_overrides(argv))
    except ConfigError as e:
        raise BadInput(f"{e}; {USAGE}") from None
    unknown = set(args) - KEYS
    if unknown or "run" not in args:
        raise BadInput(USAGE + (f"; unknown keys: {', '.join(sorted(unknown))}" if unknown else "; run= is required"))
    a = {"episodes": 100, "settings": list(SETTINGS), "masks": "paper", "greedy": False, "seed": 0,
         "time_limit": 600.0, "wind": 3.0, "winds": [], "gif": True, "gif_run": None, "layout": None, "out": None,
         "expert": False, "workers": 1,
         **args}
    a["settings"] = _list(a["settings"])
    if not a["settings"] or any(s not in SETTINGS for s in a["settings"]):
        raise BadInput(f"settings={args.get('settings')!r}: a comma list of {', '.join(SETTINGS)}")
    try:
        a["winds"] = [float(w) for w in _list(a["winds"])]
    except ValueError:
        raise BadInput(f"winds={args['winds']!r}: a comma list of wind strengths in m/s") from None
    checks = {"episodes": (lambda v: _is_int(v) and v > 0, "a positive int"), "seed": (_is_int, "an int"),
              "workers": (lambda v: _is_int(v) and v > 0, "a positive int"),
              "greedy": (lambda v: isinstance(v, bool), "true or false"),
              "gif": (lambda v: isinstance(v, bool), "true or false"),
              "expert": (lambda v: isinstance(v, bool), "true or false"),
              "time_limit": (lambda v: _num(v) and v > 0, "a positive number of seconds"),
              "wind": (lambda v: _num(v) and v >= 0, "a wind std >= 0 in m/s"),
              "gif_run": (lambda v: v is None or (_is_int(v) and v >= 0), "a run index >= 0"),
              "masks": (lambda v: v in MASKS, " | ".join(MASKS))}
    for k, (ok, wanted) in checks.items():
        if not ok(a[k]):
            raise BadInput(f"{k} must be {wanted}, got {a[k]!r}")
    if any(w < 0 for w in a["winds"]):
        raise BadInput("winds must be >= 0")
    for k in ("out", "layout"):  # an empty out= would be read as "not given"
        if a[k] is not None and not str(a[k]).strip():
            raise BadInput(f"{k} is empty; leave it out" + (" for <run>/transfer" if k == "out" else ""))
    return a


def check_run_folder(run_dir: Path, layout: str | None):
    """Everything that can be checked before building the study: returns (saved config, world)."""
    from envs.minigrid.dronesupplier import DroneSupplier
    from envs.minigrid.dronesupplier_layout import load_layout
    from envs.quadrotor.world import MapMismatch, check_against_grid, world_from_layout
    from experiments import checkpoint
    from experiments.config import read_run_config
    from mrbt_jax.cli import UsageError

    if not (run_dir / "config.yaml").is_file():
        raise BadInput(f"run={run_dir}: not a run folder of experiments.run (no config.yaml)")
    try:
        saved = read_run_config(run_dir)
    except UsageError as e:
        raise BadInput(e.message) from None
    env = (saved or {}).get("config", {}).get("env")
    if env != "dronesupplier":
        raise BadInput(f"run={run_dir}: not a DroneSupplier run folder (env={env}); the transfer study flies "
                       f"DroneSupplier policies only")
    if checkpoint.latest(run_dir) is None:
        raise BadInput(f"run={run_dir}: no checkpoint (checkpoints/<n>/state and metrics.npz)")
    try:
        lay = load_layout(str(layout)) if layout else load_layout()
    except (OSError, ValueError, KeyError) as e:
        raise BadInput(f"layout={layout}: cannot read the layout: {e}") from None
    world = world_from_layout(lay)
    grid_env = DroneSupplier(**saved["config"].get("env_kwargs", {}))
    try:
        check_against_grid(world, grid_env._base)
    except MapMismatch as e:
        raise BadInput(f"map/layout mismatch: the 3-D map{' of ' + str(layout) if layout else ''} and the "
                       f"run's DroneSupplier grid disagree: {e}") from None
    return saved, world


def restore_study(run_dir: Path, saved: dict):
    from experiments import checkpoint
    from experiments.study import build_study, load_run_spec

    try:
        study = build_study({**saved["config"], "devices": 1}, int(saved["seeds"]))
    except Exception as e:  # ConfigError, SpecError, a bad field of an edited config.yaml
        raise BadInput(f"run={run_dir}: its config.yaml does not build a study: "
                       f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    found = checkpoint.latest(run_dir)
    try:
        rs, _ = checkpoint.restore(found[1], study.abstract_state())
    except Exception as e:  # shapes of another config, a truncated write, ...
        raise BadInput(f"run={run_dir}: checkpoint {found[1].name} does not fit the run's config: "
                       f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    spec, spec_path = load_run_spec(study.cfg, study.base_env.task_space.name)
    return study, rs, found[0], spec, spec_path


def _mean_std(xs):
    xs = [x for x in xs if x is not None]
    if not xs:
        return None, None
    return float(np.mean(xs)), float(np.std(xs))


def aggregate(per_run: list[dict], ablations) -> dict:
    out = {}
    for a in ablations:
        rows = [r for r in per_run if r["ablation"] == a]
        agg = {"seeds": len(rows)}
        for k in ("success", "collisions", "time_limit", "step_limit", "mean_flight_time_s",
                  "mean_flight_time_success_s"):
            agg[k], agg[k + "_std"] = _mean_std([r[k] for r in rows])
        out[a] = agg
    return out


def _fmt(v, std=None, digits=2):
    if v is None:
        return "-"
    s = f"{v:.{digits}f}"
    return s + (f" ± {std:.{digits}f}" if std else "")


def wind_curve(result: dict) -> dict:
    """{ablation: [(wind std, success mean over seeds), ...]} over the stochastic settings, by wind."""
    curve: dict = {}
    for name, st in result["settings"].items():
        if not name.startswith("stochastic"):
            continue
        w = st["disturbance"]["wind_std"]
        for a, g in st["per_ablation"].items():
            curve.setdefault(a, {})[w] = g["success"]
    return {a: sorted(pts.items()) for a, pts in curve.items()}


def plot_wind_curve(curve: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for a, pts in curve.items():
        ax.plot([w for w, _ in pts], [v for _, v in pts], marker="o", label=a)
    ax.set_xlabel("wind gust std (m/s); sensor noise and key drop as in 'stochastic'")
    ax.set_ylabel("success")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def markdown(result: dict) -> str:
    lines = [f"# Transfer study: {result['run']}", "",
             f"{result['episodes']} episodes per run and setting; masks={result['masks']}; greedy={result['greedy']}; "
             f"checkpoint after {result['updates']} updates; flight-time limit {result['time_limit_s']:.0f} s; "
             f"cell {result['cell_size_m']} m. Flight times in simulated seconds. Paper: AirSim, 100 episodes.", ""]
    for name, s in result["settings"].items():
        d = s["disturbance"]
        lines += [f"## {name}", "",
                  f"wind std {d['wind_std']} m/s, position noise {d['pos_noise']} m, attitude noise "
                  f"{np.degrees(d['att_noise']):.1f} deg, key drop p = {s['drop_prob']}", "",
                  "| ablation | success | collisions | time limit | step limit | flight time, success (s) | "
                  "flight time, all (s) | paper |",
                  "|---|---|---|---|---|---|---|---|"]
        for a, g in s["per_ablation"].items():
            paper = PAPER.get(a)
            col = {"deterministic": 0, "stochastic": 1}.get(name)  # the paper has no wind curve
            p = f"{paper[col]:.2f}" if paper and col is not None else "-"
            lines.append(f"| {a} | {_fmt(g['success'], g['success_std'])} | {_fmt(g['collisions'])} | "
                         f"{_fmt(g['time_limit'])} | {_fmt(g['step_limit'])} | "
                         f"{_fmt(g['mean_flight_time_success_s'], None, 1)} | {_fmt(g['mean_flight_time_s'], None, 1)} "
                         f"| {p} |")
        lines += ["", "| ablation | seed | masked | success | collisions | flight time, success (s) | "
                      "flight time, all (s) | grid steps | wall (s) |", "|---|---|---|---|---|---|---|---|---|"]
        for r in s["per_run"]:
            lines.append(f"| {r['ablation']} | {r['seed']} | {r['masked']} | {r['success']:.2f} | "
                         f"{r['collisions']:.2f} | {_fmt(r['mean_flight_time_success_s'], None, 1)} | "
                         f"{r['mean_flight_time_s']:.1f} | {r['mean_grid_steps']:.1f} | {r['wall_s']:.1f} |")
        lines.append("")
    if "wind_curve" in result:
        winds = sorted({w for pts in result["wind_curve"].values() for w, _ in pts})
        lines += ["## Success over wind strength", "", "`transfer_wind.png`", "",
                  "| ablation | " + " | ".join(f"wind {w:g} m/s" for w in winds) + " |",
                  "|---|" + "---|" * len(winds)]
        for a, pts in result["wind_curve"].items():
            d = dict(pts)
            lines.append(f"| {a} | " + " | ".join(_fmt(d.get(w)) for w in winds) + " |")
        lines.append("")
    if "gif" in result:
        g = result["gif"]
        lines += [f"GIF: `{Path(g['path']).name}` (run {g['run']}, {g['ablation']} seed {g['seed']}, "
                  f"{g['setting']}, outcome {g['outcome']})", ""]
    return "\n".join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parse_args(argv)
        run_dir = Path(str(args["run"]))
        saved, world = check_run_folder(run_dir, args["layout"])
        study, rs, updates, spec, spec_path = restore_study(run_dir, saved)
        labels = study.run_labels()
        if args["gif_run"] is not None and args["gif_run"] >= study.num_runs:
            raise BadInput(f"gif_run={args['gif_run']}, but the run folder holds {study.num_runs} runs "
                           f"(0..{study.num_runs - 1})")
    except BadInput as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return run_study(args, run_dir, world, study, rs, updates, spec, spec_path, labels)


def flight_settings(args):
    from envs.quadrotor.flight import DETERMINISTIC, STOCHASTIC

    settings = [(s, STOCHASTIC.scaled_wind(args["wind"]) if s == "stochastic" else DETERMINISTIC,
                 DROP_PROB if s == "stochastic" else 0.0) for s in args["settings"]]
    return settings + [(f"stochastic wind={w:g}", STOCHASTIC.scaled_wind(w), DROP_PROB) for w in args["winds"]]


class Flights:
    """What one process needs to fly batches of a run folder: the deployment and the policies."""

    def __init__(self, args, world, study, rs, spec):
        from envs.minigrid.dronesupplier import DroneSupplier
        from envs.quadrotor.deploy import Deployment

        self.args, self.rs, self.labels = args, rs, study.run_labels()
        self.settings = flight_settings(args)
        base = DroneSupplier(**study.cfg.get("env_kwargs", {}))
        self.dep = Deployment(study.trainer, spec, world=world, base_env=base, greedy=args["greedy"],
                              time_limit=float(args["time_limit"]))

    def fly(self, si: int, i: int | None, want_trace: bool = False) -> dict:
        """Batch `args['episodes']` of setting si by run i (None: the scripted expert)."""
        import jax

        from envs.quadrotor.deploy import OUTCOMES, summarize

        args = self.args
        name, dist, drop = self.settings[si]
        t0 = time.perf_counter()
        if i is None:
            from envs.quadrotor.expert import expert_policy

            seed = self.labels[0][1]
            k = args["seed"] + 300_000 + 1_000 * si + seed
            out = self.dep.run(None, jax.random.key(k), args["episodes"], disturbance=dist, drop_prob=drop,
                               masked=False, seed=k, host_policy=expert_policy)
            ablation, masked = "expert", False
        else:
            ablation, seed = self.labels[i]
            masked = args["masks"] == "mrbt" or (args["masks"] == "paper" and ablation in ("rbt", "mrbt"))
            params = jax.tree_util.tree_map(lambda x: x[i], self.rs.params)
            k = args["seed"] + 300_000 + 1_000 * si + seed  # the same episodes for every ablation of a seed
            out = self.dep.run(params, jax.random.key(k), args["episodes"], disturbance=dist, drop_prob=drop,
                               masked=masked, seed=k, trace_episode=0 if want_trace else None)
        row = {"ablation": ablation, "seed": seed, "masked": masked, **summarize(out),
               "wall_s": round(time.perf_counter() - t0, 2),
               "outcome_counts": {o: int(np.sum(out["outcome"] == j)) for j, o in enumerate(OUTCOMES)}}
        if i is not None:
            print(f"{name:>24} {ablation:>9} seed {seed}: success {row['success']:.2f} collisions "
                  f"{row['collisions']:.2f} flight {row['mean_flight_time_s']:.1f} s  ({row['wall_s']:.1f} s wall)",
                  file=sys.stderr, flush=True)
        trace = (out["trace"], OUTCOMES[int(out["outcome"][0])]) if want_trace else None
        return {"row": row, "trace": trace}


class BatchStore:
    """Each flown batch's row as <out>/batches/<setting>-<run>.json, so that a study stopped part way
    (a time limit, a lost machine) flies only what is missing when run again with the same arguments.
    A row is reused only when everything that decides its episodes is the same: the checkpoint, the
    setting's disturbance and key drop, the arguments a batch depends on, and a hash of the run's
    policy parameters (so another run folder written to the same `out` never passes for this one)."""

    KEYS = ("episodes", "masks", "greedy", "seed", "time_limit")

    def __init__(self, folder: Path, args: dict, updates: int, settings, labels, params):
        import hashlib

        import jax

        self.folder, self.labels, self.settings = folder, labels, settings
        self.common = {"updates": int(updates), **{k: args[k] for k in self.KEYS}}
        leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(params)]
        self.policy = [hashlib.sha256(b"".join(np.ascontiguousarray(x[i]).tobytes() for x in leaves)).hexdigest()[:16]
                       for i in range(len(labels))]

    def _key(self, task) -> tuple[Path, dict]:
        si, i, _ = task
        name, dist, drop = self.settings[si]
        who = "expert" if i is None else f"run{i}-{self.labels[i][0]}-seed{self.labels[i][1]}"
        slug = "".join(c if c.isalnum() else "_" for c in name)
        key = {**self.common, "setting": name, "disturbance": dataclasses.asdict(dist), "drop_prob": drop,
               "batch": who, "policy": None if i is None else self.policy[i]}
        return self.folder / f"{si}-{slug}-{who}.json", json.loads(json.dumps(key))

    def get(self, task) -> dict | None:
        path, key = self._key(task)
        try:
            saved = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return saved["row"] if isinstance(saved, dict) and saved.get("key") == key and "row" in saved else None

    def put(self, task, flown: dict) -> dict:
        path, key = self._key(task)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": key, "row": flown["row"]}, indent=1))
        tmp.replace(path)
        return flown


_WORKER: Flights | None = None


def _start_worker(args, run_dir):
    global _WORKER
    saved, world = check_run_folder(run_dir, args["layout"])
    study, rs, _, spec, _ = restore_study(run_dir, saved)
    _WORKER = Flights(args, world, study, rs, spec)


def _fly_in_worker(task):
    return _WORKER.fly(*task)


def run_study(args, run_dir, world, study, rs, updates, spec, spec_path, labels):
    from envs.quadrotor.deploy import OUTCOMES

    out_dir = Path(args["out"]) if args["out"] else run_dir / "transfer"
    out_dir.mkdir(parents=True, exist_ok=True)
    flights = Flights(args, world, study, rs, spec)
    settings = flights.settings
    gif_run = args["gif_run"]
    if gif_run is None:
        gif_run = next((i for i, (a, _) in enumerate(labels) if a == "mrbt"), 0)
    result = {"run": str(run_dir), "updates": updates, "spec": spec_path, "episodes": args["episodes"],
              "masks": args["masks"], "greedy": args["greedy"], "time_limit_s": float(args["time_limit"]),
              "cell_size_m": world.cell_size, "altitude_m": world.altitude, "outcomes": list(OUTCOMES),
              "paper": {a: {"deterministic": v[0], "stochastic": v[1]} for a, v in PAPER.items()}, "settings": {}}
    tasks = [(si, i, bool(args["gif"] and si == 0 and i == gif_run))
             for si in range(len(settings)) for i in [*range(len(labels)), *([None] if args["expert"] else [])]]
    batches = BatchStore(out_dir / "batches", args, updates, settings, labels, rs.params)
    flown = {t: {"row": row, "trace": None} for t in tasks if not t[2] and (row := batches.get(t)) is not None}
    if flown:
        print(f"{len(flown)} of {len(tasks)} batches already flown ({batches.folder})", file=sys.stderr, flush=True)
    # slowest first (Task and RBT policies fly until a limit), so the last batches to finish are short
    todo = sorted((t for t in tasks if t not in flown), key=lambda t: t[1] is None or labels[t[1]][0] not in
                  ("task", "rbt"))
    if args["workers"] > 1 and len(todo) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn, not fork: a forked JAX runtime is not safe to use
        with ProcessPoolExecutor(args["workers"], mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_start_worker, initargs=(args, run_dir)) as pool:
            futures = {pool.submit(_fly_in_worker, t): t for t in todo}
            for f in as_completed(futures):
                flown[futures[f]] = batches.put(futures[f], f.result())
    else:
        for t in todo:
            flown[t] = batches.put(t, flights.fly(*t))
    flown = [flown[t] for t in tasks]
    trace = None
    for si, (name, dist, drop) in enumerate(settings):
        per_run = [f["row"] for t, f in zip(tasks, flown) if t[0] == si]
        for t, f in zip(tasks, flown):
            if t[0] == si and f["trace"] is not None:
                ablation, seed = labels[t[1]]
                trace = (f["trace"][0], t[1], ablation, seed, name, f["trace"][1])
        ablations = tuple(study.ablations) + (("expert",) if args["expert"] else ())
        result["settings"][name] = {"disturbance": dataclasses.asdict(dist), "drop_prob": drop, "per_run": per_run,
                                    "per_ablation": aggregate(per_run, ablations)}
    curve = wind_curve(result)
    if len({w for pts in curve.values() for w, _ in pts}) > 1:
        result["wind_curve"] = curve
        plot_wind_curve(curve, out_dir / "transfer_wind.png")
    if trace is not None:
        from envs.minigrid.render import write_gif
        from envs.quadrotor.render import flight_frames

        tr, i, ablation, seed, name, outcome = trace
        path = out_dir / "transfer.gif"
        write_gif(path, flight_frames(world, tr), fps=8)
        result["gif"] = {"path": str(path), "run": i, "ablation": ablation, "seed": seed, "setting": name,
                         "outcome": outcome, "flight_time_s": tr.times[-1] if tr.times else 0.0}
    (out_dir / "transfer.json").write_text(json.dumps(result, indent=2))
    (out_dir / "transfer.md").write_text(markdown(result))
    print(markdown(result))
    return result


if __name__ == "__main__":
    main()
