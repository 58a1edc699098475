"""One experiment = (ablations x seeds) PPO runs batched into one vmapped, jitted program.

Used by experiments.run (training) and experiments.evaluate (replay). Run r of the batch is
ablation `r // seeds`, seed slot `r % seeds` (PRNG seed: config `seed` + slot, the seed the output
files name); every ablation sees the same PRNG key per seed.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments.config import ConfigError, ppo_config
from mrbt_jax import ppo
from mrbt_jax import sharding as shd
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.spec_files import load_spec_for, spec_for_config
from mrbt_jax.wrappers import ABLATIONS, MRBTWrapper


def make_base_env(cfg: dict):
    """envs.make(name, stochastic, **env_kwargs); `env: package.module:factory` names any other
    constructor taking the same arguments (how the tests train on toy environments)."""
    if ":" in str(cfg["env"]):
        import importlib

        module, _, attr = str(cfg["env"]).partition(":")
        factory = getattr(importlib.import_module(module), attr)
        return factory(stochastic=bool(cfg["stochastic"]), **cfg["env_kwargs"])
    try:
        return envs.make(cfg["env"], stochastic=bool(cfg["stochastic"]), **cfg["env_kwargs"])
    except TypeError as e:  # an option this env does not take (e.g. goal_obs, engine off Fetch)
        bad = re.search(r"unexpected keyword argument '(\w+)'", str(e))
        if bad:
            raise ConfigError(f"env_kwargs.{bad.group(1)}: env {cfg['env']} has no such option") from None
        raise ConfigError(f"env={cfg['env']}: {e.args[0] if e.args else e}") from None
    except (KeyError, ValueError) as e:  # unknown env, bad env_kwargs values
        msg = str(e.args[0] if e.args else e)
        if any(msg.startswith(f"{k}=") for k in cfg["env_kwargs"]):  # the env names the option: say where it came from
            raise ConfigError(f"env_kwargs.{msg}") from None
        raise ConfigError(f"env={cfg['env']}: {msg}") from None


def run_spec_path(cfg: dict, task_space_name: str) -> Path:
    """The spec file a config trains with (mrbt_jax.spec_files.spec_for_config): its `spec` (a
    repo-relative path also resolves from any directory), else the task space's shipped spec, else
    the family's (doorkey for doorkey-6x6)."""
    return spec_for_config(cfg["spec"], task_space_name)


def load_run_spec(cfg: dict, task_space_name: str):
    """The spec of `run_spec_path`, loaded (mrbt_jax.spec_files.load_spec_for)."""
    return load_spec_for(cfg["spec"], task_space_name)


def ablation_list(cfg: dict) -> tuple[str, ...]:
    return ABLATIONS if cfg["ablation"] == "all" else (cfg["ablation"],)


@dataclasses.dataclass
class Study:
    cfg: dict
    base_env: Any
    env: Any  # AutoReset(MRBTWrapper(...))
    ablations: tuple[str, ...]
    seeds: int
    ppo_cfg: ppo.PPOConfig
    trainer: ppo.Trainer
    params: Any  # batched env params (or None: shared)
    params_axes: Any
    spec_path: str | None
    mesh: Any = None  # jax.sharding.Mesh ("runs", "data") or None: one device

    @property
    def num_runs(self) -> int:
        return len(self.ablations) * self.seeds

    def seed_values(self) -> list[int]:
        """The PRNG seed of each seed slot: config `seed` + i, so that a run with seed=1 seeds=1 is
        labelled seed 1 and its files can be joined with those of a seed=0 run."""
        return [self.cfg["seed"] + s for s in range(self.seeds)]

    def run_labels(self) -> list[tuple[str, int]]:
        return [(a, s) for a in self.ablations for s in self.seed_values()]

    def keys(self) -> jax.Array:
        return jnp.stack([jax.random.key(s) for _ in self.ablations for s in self.seed_values()])

    @property
    def eval_max_steps(self) -> int:
        return int(getattr(self.base_env, "max_steps", 1000)) + 1

    _cache: dict = dataclasses.field(default_factory=dict)

    def _cached(self, key, build):
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def init_fn(self):
        """Batched init: one jitted, vmapped program for all runs. (Before networks.orthogonal drew
        a batch one key at a time, this deadlocked XLA:CPU with jaxlib 0.10.2, and runs were
        initialised one by one.)"""
        return self._cached("init", lambda: jax.jit(jax.vmap(self.trainer.init, in_axes=(0, self.params_axes))))

    def abstract_state(self):
        keys = jax.ShapeDtypeStruct((self.num_runs,), jax.eval_shape(lambda: jax.random.key(0)).dtype)
        return jax.eval_shape(lambda k, p: jax.vmap(self.trainer.init, in_axes=(0, self.params_axes))(k, p),
                              keys, self.params)

    def place(self, rs):
        """Put a batched runner state on the mesh (a no-op on one device)."""
        if self.mesh is None:
            return rs
        return shd.put(rs, shd.runner_state_shardings(rs, self.mesh))

    def _vmap(self, fn, in_axes):
        if self.mesh is None:
            return jax.vmap(fn, in_axes=in_axes)
        return jax.vmap(fn, in_axes=in_axes, spmd_axis_name=shd.RUNS)

    def run_fn(self, num_updates: int):
        run = self._vmap(lambda rs, p: self.trainer.run(rs, p, num_updates), (0, self.params_axes))
        if self.mesh is None:
            return self._cached(("run", num_updates), lambda: jax.jit(run))
        # fixed output shardings, so a chunk's output state is a valid input of the next chunk
        out = (shd.runner_state_shardings(self.abstract_state(), self.mesh),
               jax.sharding.NamedSharding(self.mesh, jax.sharding.PartitionSpec(shd.RUNS)))
        return self._cached(("run", num_updates), lambda: jax.jit(run, out_shardings=out))

    def eval_fn(self, episodes: int, greedy: bool):
        ev = lambda params, key, p: self.trainer.evaluate(params, key, p, episodes, self.eval_max_steps, greedy)
        return self._cached(("eval", episodes, greedy),
                            lambda: jax.jit(self._vmap(ev, (0, 0, self.params_axes))))


def mission_vocab_of(env) -> int | None:
    codec = getattr(env, "codec", None)
    if codec is not None and hasattr(codec, "vocab"):
        return len(codec.vocab)
    return getattr(env, "mission_vocab", None)


def study_mesh(cfg: dict, seeds: int):
    """The device mesh of `devices=` / `mesh=` (None on one device)."""
    pcfg = ppo_config(cfg)
    return shd.make_mesh(cfg.get("devices", 1), cfg.get("mesh"), len(ablation_list(cfg)) * seeds, pcfg.num_envs)


def build_study(cfg: dict, seeds: int) -> Study:
    mesh = study_mesh(cfg, seeds)
    base = make_base_env(cfg)
    ablations = ablation_list(cfg)
    spec, spec_path = (None, None)
    if any(a != "task" for a in ablations):
        spec, spec_path = load_run_spec(cfg, base.task_space.name)
    wrapper = MRBTWrapper(base, spec, "all" if len(ablations) > 1 else ablations[0])
    # each device of the mesh's data axis compacts and resets its own finished envs
    env = AutoReset(wrapper, reset_chunk=cfg.get("reset_chunk", "auto"), reset_groups=shd.data_size(mesh))
    pcfg = ppo_config(cfg)
    vocab = mission_vocab_of(base)
    if vocab is not None and "mission_vocab" not in cfg["ppo"]:
        pcfg = dataclasses.replace(pcfg, mission_vocab=vocab)
    check_mission_range(env, pcfg.mission_vocab, base)
    trainer = ppo.make_trainer(pcfg, env, mesh)
    if len(ablations) > 1:
        per_run = [wrapper.params_for(a) for a in ablations for _ in range(seeds)]
        params = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *per_run)
        axes = 0
        if mesh is not None:
            params = shd.put(params, shd.run_axis_shardings(params, mesh))
    else:
        params, axes = wrapper.default_params, None
    return Study(cfg, base, env, ablations, seeds, pcfg, trainer, params, axes, spec_path, mesh)


def check_mission_range(env, vocab: int, base=None):
    """Mission token ids of `env` (wrapping `base`) must stay below the network's mission_vocab.
    A MiniGrid codec bounds its ids statically (len(vocab) - 1); any other env is checked on one
    reset, jitted: an eager reset is hundreds of single-op dispatches (13 s of compiles on the
    2-core CPU)."""
    codec_vocab = mission_vocab_of(env if base is None else base)
    if codec_vocab is not None:
        top = codec_vocab - 1
    else:
        obs, _ = jax.jit(env.reset)(jax.random.key(0), env.default_params)
        if "mission" not in obs:
            return
        top = int(np.max(np.asarray(obs["mission"])))
    if top >= vocab:
        raise ConfigError(f"mission token id {top} >= mission_vocab {vocab}; set ppo.mission_vocab >= {top + 1}")


def default_seeds(cfg: dict) -> int:
    if cfg["seeds"] != "auto":
        return int(cfg["seeds"])
    return cfg["cpu_seeds"] if jax.default_backend() == "cpu" else cfg["gpu_seeds"]


def run_dir_name(cfg: dict) -> str:
    import datetime

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = cfg["config"] or cfg["env"]
    return f"{Path(str(base)).stem}-{cfg['ablation']}-{stamp}"
