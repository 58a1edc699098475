"""A DroneSupplier run folder with randomly initialised policies, written by the project's own
code path (experiments.study builds the study, the study's network initialises each run's
parameters, experiments.checkpoint writes the checkpoint that experiments.evaluate and
experiments.transfer restore), so that the transfer study can be tested without a trained run.

The rest of the runner state (optimizer moments, the rollout's env states) is zeros of the
study's abstract state: `trainer.init` would also reset 32 grid environments, whose compile
alone takes 15-25 s on the shared 2-core CPU, and nothing at deployment reads it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from experiments import checkpoint
from experiments.config import resolve_config
from experiments.study import build_study
from mrbt_jax.networks import policy_inputs


def make_run_folder(path: Path, ablation: str = "all", seeds: int = 1, env: str = "dronesupplier") -> Path:
    argv = [f"config={env}" if env in ("dronesupplier", "doorkey") else f"env={env}", f"ablation={ablation}",
            f"seeds={seeds}", "total_steps=4096", "progress=false"]
    cfg = resolve_config(argv)
    study = build_study(cfg, seeds)
    abstract = study.abstract_state()
    obs = jax.eval_shape(lambda k: study.env.reset(k, study.env.default_params)[0], jax.random.key(0))
    inputs = jax.tree_util.tree_map(lambda s: jnp.zeros((1,) + s.shape, s.dtype), policy_inputs(obs))
    init = jax.jit(jax.vmap(lambda k: study.trainer.network.init(k, inputs)))
    params = init(jax.random.split(jax.random.key(cfg["seed"]), study.num_runs))
    rs = jax.tree_util.tree_map(lambda s: np.zeros(s.shape, s.dtype), abstract).replace(params=params)
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    resolved = {"config": {k: v for k, v in cfg.items() if k != "resume"}, "seeds": seeds,
                "device": f"{jax.default_backend()}", "ablations": list(study.ablations),
                "ppo": dataclasses.asdict(study.ppo_cfg), "spec": study.spec_path, "jax": jax.__version__}
    (path / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))
    checkpoint.save(path, 0, rs, {})
    return path
