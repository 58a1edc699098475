"""Train PPO with an MRBT (or an ablation of it) as reward and action-mask function.

    python -m experiments.run config=lockedroom                    # MRBT, 2M steps, auto seeds
    python -m experiments.run config=lockedroom ablation=all seeds=4
    python -m experiments.run config=doorkey env_kwargs.size=6 total_steps=200000 ppo.lr=1e-3
    python -m experiments.run resume=results/lockedroom-mrbt-20261213-140000

All ablations x seeds of a command train as one vmapped program, jitted once per chunk length
(the run is cut into about `checkpoints` chunks to report progress and write checkpoints; a
chunked run equals an unchunked one bit for bit). The run folder holds:
    config.yaml       resolved config (+ seeds, device, PPO fields, spec path)
    metrics.csv       per run and 2048-step window: episodes, successes, success_rate, losses
    success.png       success-rate curves, mean and std over seeds, one line per ablation
    final_eval.json   evaluation success per run and per ablation (mean, std)
    summary.json      timings (compile separate), throughput, final numbers
    checkpoints/      orbax checkpoints (resume continues the same curve)
    tb/               TensorBoard event files with logger=tensorboard (experiments.loggers)
This module is the training loop; experiments/run_outputs.py writes the files from the metrics in
memory.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np
import yaml

from experiments import checkpoint, reproducibility
from experiments import run_outputs as outputs
from experiments.config import DEFAULTS, ConfigError, read_run_config, resolve_config
from experiments.study import build_study, default_seeds, run_dir_name
from mrbt_jax import sharding as shd
from mrbt_jax.cli import InputError, UsageError, run
from mrbt_jax.sharding import MeshError
from mrbt_jax.spec import SpecError


def chunk_size(num_updates: int, target_chunks: int) -> int:
    """Updates per chunk: a divisor of num_updates near num_updates / target_chunks if one is
    close (one compiled chunk length), else that size with a shorter last chunk."""
    want = max(1, -(-num_updates // target_chunks))
    for c in range(want, max(1, want // 2) - 1, -1):
        if num_updates % c == 0:
            return c
    for c in range(want + 1, 2 * want + 1):
        if num_updates % c == 0:
            return c
    return want


def _progress(total, initial, enabled):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", unit_scale=True, dynamic_ncols=True,
                file=sys.stderr, desc="train")


def start_runtime(cfg: dict):
    """Multi-host: join the JAX distributed runtime before any device is touched (coordinator,
    process count and id come from the cluster environment, e.g. SLURM, or JAX_COORDINATOR_* )."""
    if cfg["distributed"] and not getattr(start_runtime, "done", False):
        jax.distributed.initialize()
        start_runtime.done = True


def prepare(argv: list[str]):
    cfg = resolve_config(argv)
    if cfg["resume"] is not None:
        run_dir = Path(cfg["resume"])
        saved_path = run_dir / "config.yaml"
        if not saved_path.exists():
            raise ConfigError(f"resume={run_dir}: no config.yaml there (not a run folder)")
        # where and how fast it runs, not what it computes
        allowed = {"resume", "progress", "devices", "mesh", "distributed", "logger", "reset_chunk"}
        given = [k.split("=")[0] for k in argv]
        extra = [k for k in given if k not in allowed]
        if extra:
            raise ConfigError(f"resume takes the run's own config; only {sorted(allowed)} may be given, got {extra}")
        saved = read_run_config(run_dir)
        keep = {"reset_chunk"} - set(given)  # the run's own choice unless this command gives another
        cfg = {**DEFAULTS, **saved["config"], "resume": str(run_dir),
               **{k: cfg[k] for k in allowed - {"resume"} - keep}}
        reproducibility.request(cfg["reproducible"])
        start_runtime(cfg)
        return cfg, int(saved["seeds"]), run_dir
    reproducibility.request(cfg["reproducible"])
    start_runtime(cfg)
    seeds = default_seeds(cfg)
    run_dir = Path(cfg["out"]) / (cfg["name"] or run_dir_name(cfg))
    if (run_dir / "checkpoints").exists():
        raise ConfigError(f"{run_dir} already holds a run; continue it with resume={run_dir} or pick another name=")
    return cfg, seeds, run_dir


def main(argv: list[str] | None = None) -> Path:
    argv = sys.argv[1:] if argv is None else argv
    try:
        cfg, seeds, run_dir = prepare(argv)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    t_start = time.perf_counter()
    try:
        study = build_study(cfg, seeds)
    except (ConfigError, MeshError) as e:  # a bad value of the command line or config
        raise UsageError(str(e)) from None
    except SpecError as e:  # a bad spec file
        raise InputError(str(e)) from None
    primary = jax.process_index() == 0  # multi-host: one process writes the run folder
    pcfg = study.ppo_cfg
    labels = study.run_labels()
    device = f"{jax.default_backend()} ({jax.devices()[0].device_kind})"
    placement = shd.describe(study.mesh)
    run_dir.mkdir(parents=True, exist_ok=True)
    resolved = {"config": {k: v for k, v in cfg.items() if k != "resume"}, "seeds": seeds, "device": device,
                "ablations": list(study.ablations), "ppo": dataclasses.asdict(pcfg), "spec": study.spec_path,
                "jax": jax.__version__, "placement": placement, "engine": getattr(study.base_env, "engine", None),
                "bit_identical": reproducibility.bit_identical(jax.default_backend())}
    if cfg["resume"] is None and primary:
        (run_dir / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))
    print(f"run folder {run_dir}  device {device}  ablations {','.join(study.ablations)}  seeds {seeds}  "
          f"{pcfg.num_updates} updates x {pcfg.steps_per_update} steps  on {placement}", file=sys.stderr)

    keys = study.keys()
    init = study.init_fn()
    abstract = study.abstract_state()
    found = checkpoint.latest(run_dir) if cfg["resume"] is not None else None
    if cfg["resume"] is not None and found is None:
        raise InputError(f"resume={run_dir}: no checkpoint to resume from")
    done, metrics = (found[0] if found else 0), None
    nu, spu = pcfg.num_updates, pcfg.steps_per_update
    chunk = chunk_size(nu, cfg["checkpoints"])
    eval_keys = jax.numpy.stack([jax.random.key(s + 100_000) for _ in study.ablations for s in study.seed_values()])
    eval_fn = study.eval_fn(cfg["eval_episodes"], bool(cfg["eval_greedy"]))
    # Compile the first training chunk and the final evaluation in background threads while the
    # runs initialise (or restore): XLA releases the GIL while it compiles, so on a GPU host the
    # three compiles overlap. One device only (the mesh path keeps its placement logic in order).
    ahead: dict = {}
    if study.mesh is None:
        pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="compile")
        first_n = min(chunk, nu - done)
        if first_n > 0:
            ahead[first_n] = pool.submit(lambda: study.run_fn(first_n).lower(abstract, study.params).compile())
        ahead["eval"] = pool.submit(lambda: eval_fn.lower(abstract.params, eval_keys, study.params).compile())
        pool.shutdown(wait=False)
    # time spent by earlier commands of this run (resumes): the summary reports the whole run
    before = {"compile_s": 0.0, "train_s": 0.0, "steps_trained": 0, "wall_s": 0.0, "commands": 0, "complete": True}
    if found:
        step_dir = found[1]
        saved = checkpoint.saved_timings(step_dir)
        before = saved if saved is not None else {**before, "complete": False}
        rs, metrics = checkpoint.restore(step_dir, abstract)
        rs = study.place(rs)
        print(f"resumed from {step_dir} ({done} updates done)", file=sys.stderr)
    else:
        rs = study.place(init(keys, study.params))

    compiled: dict[int, object] = {}
    compile_s, train_s, steps_trained = 0.0, 0.0, 0  # compile_s: time spent waiting for compiles

    def run_timings() -> dict:
        return {"compile_s": before["compile_s"] + compile_s, "train_s": before["train_s"] + train_s,
                "steps_trained": before["steps_trained"] + steps_trained,
                "wall_s": before["wall_s"] + time.perf_counter() - t_start,
                "commands": before["commands"] + 1, "complete": before["complete"]}

    bar = _progress(nu * spu, done * spu, cfg["progress"])
    from experiments.loggers import make_logger

    logger = make_logger(cfg, run_dir, labels, study.ablations, pcfg.window, done) if primary else None
    while done < nu:
        n = min(chunk, nu - done)
        if n not in compiled:
            t0 = time.perf_counter()
            compiled[n] = ahead.pop(n).result() if n in ahead else study.run_fn(n).lower(rs, study.params).compile()
            compile_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        rs, m = compiled[n](rs, study.params)
        m = shd.gather(m)
        dt = time.perf_counter() - t0
        train_s += dt
        steps_trained += n * spu * study.num_runs
        metrics = m if metrics is None else {k: np.concatenate([metrics[k], m[k]], axis=1) for k in m}
        done += n
        checkpoint.save(run_dir, done, rs, metrics, run_timings())
        if primary:  # the curve so far, readable while the run goes on
            outputs.write_metrics_csv(run_dir / "metrics.csv", labels, metrics, pcfg.window)
        if logger is not None:  # TensorBoard / W&B scalars of this chunk, host side
            logger.log_chunk(metrics, steps_per_s=n * spu * study.num_runs / dt)
        if bar is not None:
            last = outputs.last_success(metrics, labels, study.ablations)
            bar.update(n * spu)
            bar.set_postfix({"steps/s": f"{n * spu * study.num_runs / dt:,.0f}",
                             **{f"sr[{a}]": f"{v:.2f}" for a, v in last.items()}})
    if bar is not None:
        bar.close()
    if logger is not None:
        logger.close()

    # final evaluation with the training wrapper (masks as trained; see experiments.evaluate)
    t0 = time.perf_counter()
    ev = shd.gather((ahead.pop("eval").result() if "eval" in ahead else eval_fn)(rs.params, eval_keys, study.params))
    eval_s = time.perf_counter() - t0
    if not primary:
        return run_dir
    timings = {"device": device, "placement": placement, "eval_s": eval_s, **run_timings(),
               "bit_identical": reproducibility.bit_identical(jax.default_backend())}
    summary = outputs.write_run_outputs(run_dir, cfg, study, metrics, ev, timings)

    print(json.dumps(summary, indent=2))
    return run_dir


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
