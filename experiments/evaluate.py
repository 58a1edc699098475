"""Replay trained policies of a run folder: success over N episodes per run, and a GIF.

    python -m experiments.evaluate run=results/<folder> [episodes=100] [masks=run|mrbt|none]
                                   [greedy=false] [gif=true] [gif_run=0] [seed=0]

masks=run applies each policy's training-time masks (MRBT masks for mrbt runs, none otherwise);
masks=mrbt gives every policy the MRBT's masks at deployment (the paper's transfer study);
masks=none evaluates without masks. Writes eval_<masks>.json (and eval_<masks>.gif) in the folder.
The GIF shows one episode of run gif_run, each frame beside the reactive tree's view of it: leaf
states, the leaves the tick visited (>), the active leaf (boxed; its mask applies), the step's
reward and the allowed actions.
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
from mrbt_jax.cli import InputError, UsageError, key_values, parse_bool, parse_choice, parse_int, run
from mrbt_jax.wrappers import MRBTWrapper

KEYS = ("run", "episodes", "masks", "greedy", "gif", "gif_run", "seed")
USAGE = ("usage: python -m experiments.evaluate run=<folder> [episodes=100] [masks=run|mrbt|none] "
         "[greedy=false] [gif=true] [gif_run=0] [seed=0]")
MASKS = ("run", "mrbt", "none")


def _restore(study, run_dir: Path):
    found = checkpoint.latest(run_dir)
    if found is None:
        raise InputError(f"{run_dir} has no checkpoint")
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


def _tree_view(wrapper):
    """Jitted (reactive state, env state) -> the tick the wrapper makes on that env state: leaf
    states after it, which leaves it visited, the tree's mask. None when the wrapper has no
    reactive tree (the task ablation's deployment without a spec)."""
    tree = getattr(wrapper, "reactive_tree", None)
    if tree is None:
        return None, None

    @jax.jit
    def view(reactive, env_state):
        out = tree.tick_full(reactive, tree.label(wrapper.env.predicates(env_state), wrapper.env.task(env_state)))
        return out.state[: tree.num_leaves], out.ticked, out.mask

    return tree, view


def _panel(template, tree, view, reactive, env_state, reward, mask, step: int):
    from mrbt_jax.tree.picture import tree_panel

    states, ticked, tree_mask = (np.asarray(x) for x in view(reactive, env_state))
    active = int(np.max(np.where(ticked, np.arange(len(ticked)), -1)))  # the leaf whose mask applies
    names = tree.action_names
    notes = [f"step {step}" + ("" if reward is None else f"  reward {float(reward):+.2f}"),
             f"active: {tree.leaf_names[active]}",
             "mask (next action): " + " ".join(a for a, ok in zip(names, np.asarray(mask)) if ok)]
    if not np.array_equal(tree_mask, np.asarray(mask)):
        notes.append("tree's mask (not applied): " + " ".join(a for a, ok in zip(names, tree_mask) if ok))
    return tree_panel(template, states, ticked, active, notes), active


def _beside(env_frame: np.ndarray, panel: np.ndarray) -> np.ndarray:
    k = max(1, panel.shape[0] // env_frame.shape[0])  # a small grid (DoorKey-5x5) is scaled up, tiles kept sharp
    env_frame = np.repeat(np.repeat(env_frame, k, axis=0), k, axis=1)
    h = max(env_frame.shape[0], panel.shape[0])
    out = np.full((h, env_frame.shape[1] + panel.shape[1], 3), 255, np.uint8)
    out[: env_frame.shape[0], : env_frame.shape[1]] = env_frame
    out[: panel.shape[0], env_frame.shape[1]:] = panel
    return out


def episode_frames(env, act, env_params, key, max_steps: int):
    """Roll one episode of AutoReset(MRBTWrapper) `env` without its auto-reset, `act(obs, key)`
    choosing actions. Returns (frames, success, active leaf per frame); each frame is the env
    beside the tree (ticked leaves, leaf states, the active leaf, the step's reward, the allowed
    actions) when the wrapper has a reactive tree, the env alone otherwise."""
    from envs.minigrid.render import render_rgb

    wrapper = env.env
    tree, view = _tree_view(wrapper)
    template = None
    if tree is not None:
        from mrbt_jax.tree import build_template

        template = build_template(wrapper.spec.subtasks)
    step = jax.jit(wrapper.step)  # no auto-reset: the GIF ends with the episode
    key, k0 = jax.random.split(key)
    obs, state = jax.jit(env.reset)(k0, env_params)

    def frame(st, reactive_before, reward, obs, t):
        img = render_rgb(st.env_state)
        if tree is None:
            return img, None
        panel, active = _panel(template, tree, view, reactive_before, st.env_state, reward, obs["action_mask"], t)
        return _beside(img, panel), active

    first, active = frame(state, tree.init() if tree is not None else None, None, obs, 0)
    frames, actives = [first], [active]
    success = False
    for t in range(1, max_steps + 1):
        key, ka, ks = jax.random.split(key, 3)
        inner_obs, inner_state, reward, term, trunc, info = step(ks, state, act(obs, ka), env_params)
        img, active = frame(inner_state, state.reactive, reward, inner_obs, t)
        frames.append(img)
        actives.append(active)
        if bool(term) or bool(trunc):
            success = bool(info["success"])
            break
        obs, state = inner_obs, inner_state
    return frames, success, actives


def write_gif(path: Path, env, trainer, params, env_params, key, max_steps: int, greedy: bool):
    from envs.minigrid.render import write_gif as _write

    policy = jax.jit(lambda p, o, k: trainer.policy(p, jax.tree_util.tree_map(lambda x: x[None], o), k, greedy)[0])
    frames, success, _ = episode_frames(env, lambda o, k: policy(params, o, k), env_params, key, max_steps)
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
        raise InputError(f"run={run_dir}: not a run folder of experiments.run (no config.yaml)")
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
