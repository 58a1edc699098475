"""Replay trained policies of a run folder: success over N episodes per run, and a GIF.

    python -m experiments.evaluate run=results/<folder> [episodes=100] [masks=run|mrbt|none]
                                   [greedy=false] [gif=true] [gif_run=0] [seed=0]

masks=run applies each policy's training-time masks (MRBT masks for mrbt runs, none otherwise);
masks=mrbt gives every policy the MRBT's masks at deployment (the paper's transfer study);
masks=none evaluates without masks. Writes eval_<masks>.json (and eval_<masks>.gif) in the folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import checkpoint
from experiments.config import read_run_config
from experiments.study import build_study, load_run_spec
from mrbt_jax import ppo
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.cli import UsageError, key_values, parse_bool, parse_choice, parse_int, run
from mrbt_jax.wrappers import MRBTWrapper

KEYS = ("run", "episodes", "masks", "greedy", "gif", "gif_run", "seed")
USAGE = ("usage: python -m experiments.evaluate run=<folder> [episodes=100] [masks=run|mrbt|none] "
         "[greedy=false] [gif=true] [gif_run=0] [seed=0]")
MASKS = ("run", "mrbt", "none")


def _restore(study, run_dir: Path):
    found = checkpoint.latest(run_dir)
    if found is None:
        raise SystemExit(f"error: {run_dir} has no checkpoint")
    rs, _ = checkpoint.restore(found[1], study.abstract_state())
    return rs, found[0]


def deployment_env(study, masks: str):
    """(env, trainer, params, axes) used at deployment for the chosen mask policy."""
    if masks == "run":
        return study.env, study.trainer, study.params, study.params_axes
    spec = None
    if masks == "mrbt":
        spec, _ = load_run_spec(study.cfg, study.base_env.task_space.name)
    env = AutoReset(MRBTWrapper(study.base_env, spec, "mrbt" if masks == "mrbt" else "task"))
    return env, ppo.make_trainer(study.ppo_cfg, env), env.default_params, None


def write_gif(path: Path, env, trainer, params, env_params, key, max_steps: int, greedy: bool):
    from envs.minigrid.render import render_rgb
    from envs.minigrid.render import write_gif as _write

    step = jax.jit(env.env.step)  # no auto-reset: the GIF ends with the episode
    act = jax.jit(lambda p, o, k: trainer.policy(p, jax.tree_util.tree_map(lambda x: x[None], o), k, greedy)[0])
    key, k0 = jax.random.split(key)
    obs, state = jax.jit(env.reset)(k0, env_params)
    frames = [render_rgb(state.env_state)]
    success = False
    for _ in range(max_steps):
        key, ka, ks = jax.random.split(key, 3)
        inner_obs, inner_state, _, term, trunc, info = step(ks, state, act(params, obs, ka), env_params)
        frames.append(render_rgb(inner_state.env_state))
        if bool(term) or bool(trunc):
            success = bool(info["success"])
            break
        obs, state = inner_obs, inner_state
    _write(path, frames)
    return success, len(frames) - 1


def main(argv=None):
    args = key_values(sys.argv[1:] if argv is None else argv, KEYS, required=("run",), usage=USAGE)
    run_dir = Path(args["run"])
    masks = parse_choice("masks", args.get("masks", "run"), MASKS)
    episodes = parse_int("episodes", args.get("episodes", "100"), minimum=1)
    seed = parse_int("seed", args.get("seed", "0"))
    gif_run = parse_int("gif_run", args.get("gif_run", "0"), minimum=0)
    greedy = parse_bool("greedy", args.get("greedy", "false"))
    gif_on = parse_bool("gif", args.get("gif", "true"))
    if not (run_dir / "config.yaml").is_file():
        raise SystemExit(f"error: run={run_dir}: not a run folder of experiments.run (no config.yaml)")
    saved = read_run_config(run_dir)
    study = build_study({**saved["config"], "devices": 1}, int(saved["seeds"]))  # replay on one device
    if gif_on and gif_run >= study.num_runs:
        raise UsageError(f"gif_run={gif_run}, but the run folder holds {study.num_runs} runs "
                         f"(0..{study.num_runs - 1})")
    rs, updates = _restore(study, run_dir)
    env, trainer, env_params, axes = deployment_env(study, masks)
    ev = jax.jit(jax.vmap(lambda p, k, ep: trainer.evaluate(p, k, ep, episodes, study.eval_max_steps, greedy),
                          in_axes=(0, 0, axes)))
    keys = jnp.stack([jax.random.key(seed + 200_000 + i) for i in range(study.num_runs)])
    out = jax.device_get(ev(rs.params, keys, env_params))
    per_run = [{"ablation": a, "seed": s, "success_rate": float(out["success_rate"][i]),
                "unfinished": int(out["unfinished"][i])} for i, (a, s) in enumerate(study.run_labels())]
    per_ablation = {a: {"mean": float(np.mean([r["success_rate"] for r in per_run if r["ablation"] == a])),
                        "std": float(np.std([r["success_rate"] for r in per_run if r["ablation"] == a]))}
                    for a in study.ablations}
    result = {"run": str(run_dir), "updates": updates, "masks": masks, "episodes": episodes, "greedy": greedy,
              "per_ablation": per_ablation, "per_run": per_run}
    if gif_on and hasattr(study.base_env, "observe"):
        i = gif_run  # the run whose policy the GIF shows
        params_i = jax.tree_util.tree_map(lambda x: x[i], rs.params)
        ep_i = env_params if axes is None else jax.tree_util.tree_map(lambda x: x[i], env_params)
        gif = run_dir / f"eval_{masks}.gif"
        ok, length = write_gif(gif, env, trainer, params_i, ep_i, jax.random.key(seed), study.eval_max_steps, greedy)
        result["gif"] = {"path": str(gif), "run": i, "success": ok, "length": length}
    (run_dir / f"eval_{masks}.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "per_run"}, indent=2))
    return result


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
