"""Where trained Fetch policies fail: grasp, transport, or the wrong target.

    python -m experiments.fetch_outcomes run=results/<folder> [episodes=200] [seed=0]

For every run of a Fetch run folder (pickandplace, pickandplace2; either engine) this replays the
last checkpoint's policy with its training masks, one episode per parallel env, and counts per
mission target: success, episodes in which the block was ever held (the `block_held`
predicate), and episodes in which the block came within the success box (0.05 m per axis) of a
target that is *not* the mission's, the signature of a policy that does not read its mission.
Prints a table and writes fetch_outcomes.json in the folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments.config import read_run_config
from mrbt_jax.cli import InputError, key_values, parse_int, run

KEYS = ("run", "episodes", "seed")
USAGE = "usage: python -m experiments.fetch_outcomes run=<folder> [episodes=200] [seed=0]"


def fetch_state(state):
    """The innermost Fetch state of a (wrapped) env state."""
    while not hasattr(state, "targets"):
        if not hasattr(state, "env_state"):
            raise TypeError(f"not a Fetch env state: {type(state).__name__}")
        state = state.env_state
    return state


def make_outcomes(env, base, policy, episodes: int):
    """A jitted `roll(params, env_params, key) -> dict` of `episodes` parallel episodes (first
    episode per env only) of `policy(params, obs, state, key)` on `env` (a Fetch env or a wrapper
    of one; `base` is the Fetch env, for predicates). Compiled once for all runs of a folder.

    Returns arrays over episodes: success, held (block ever held), other (block ever within the
    success box of a non-mission target; always False with one target), target (mission target
    index) and closest (closest per-axis-max distance of the block to the mission target)."""
    from envs.fetch.schema import GOAL_TOLERANCE

    step = getattr(env, "step_without_reset", env.step)
    max_steps = int(base.default_params.max_steps) + 1

    @jax.jit
    def roll(params, env_params, key):
        key, k0 = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k0, episodes), env_params)
        target = fetch_state(state).target_index
        is_mission = jnp.arange(fetch_state(state).targets.shape[1]) == target[:, None]  # [episodes, h]

        def body(carry, _):
            obs, state, key, ended, success, held, other, closest = carry
            key, k_act, k_env = jax.random.split(key, 3)
            action = policy(params, obs, state, k_act)
            obs, state, _, term, trunc, info = jax.vmap(step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_env, episodes), state, action, env_params)
            preds = jax.vmap(base.predicates)(fetch_state(state))
            dist = jnp.max(jnp.abs(preds["block_pos"][:, None] - preds["target_pos"]), axis=-1)  # [episodes, h]
            d = jnp.sum(jnp.where(is_mission, dist, 0.0), axis=-1)
            at_other = jnp.any((dist <= GOAL_TOLERANCE) & ~is_mission, axis=-1)
            live = ~ended
            done = (term | trunc) & live
            return (obs, state, key, ended | done, success | (done & info["success"]),
                    held | (live & preds["block_held"]), other | (live & at_other),
                    jnp.where(live, jnp.minimum(closest, d), closest)), None

        z = jnp.zeros(episodes, bool)
        carry = (obs, state, key, z, z, z, z, jnp.full(episodes, jnp.inf))
        (_, _, _, _, success, held, other, closest), _ = jax.lax.scan(body, carry, None, length=max_steps)
        return dict(success=success, held=held, other=other, target=target, closest=closest)

    return roll


def outcomes(env, base, policy, key, episodes: int, params=None, env_params=None) -> dict:
    """One call of make_outcomes' rollout, as numpy arrays."""
    roll = make_outcomes(env, base, policy, episodes)
    env_params = env.default_params if env_params is None else env_params
    return {k: np.asarray(v) for k, v in jax.device_get(roll(params, env_params, key)).items()}


def summarize(out: dict, target_names) -> dict:
    def rates(m):
        n = int(m.sum())
        if n == 0:
            return {"episodes": 0}
        return {"episodes": n, "success": float(out["success"][m].mean()), "held": float(out["held"][m].mean()),
                "at_other_target": float(out["other"][m].mean()),
                "success_given_held": float(out["success"][m & out["held"]].mean()) if (m & out["held"]).any()
                else None, "closest_median_m": float(np.median(out["closest"][m]))}

    per_target = {name: rates(out["target"] == i) for i, name in enumerate(target_names)}
    return {"all": rates(np.ones_like(out["success"])), "per_target": per_target}


def main(argv=None) -> dict:
    args = key_values(sys.argv[1:] if argv is None else argv, KEYS, required=("run",), usage=USAGE)
    episodes = parse_int("episodes", args.get("episodes", "200"), minimum=1)
    seed = parse_int("seed", args.get("seed", "0"))
    run_dir = Path(args["run"])
    if not (run_dir / "config.yaml").is_file():
        raise InputError(f"run={run_dir}: not a run folder of experiments.run (no config.yaml)")
    saved = read_run_config(run_dir)
    if saved["config"]["env"] not in ("pickandplace", "pickandplace2"):
        raise InputError(f"run={run_dir} trained env={saved['config']['env']!r}; this tool reads Fetch runs "
                         "(pickandplace, pickandplace2)")

    from envs.fetch.schema import TARGET_COLORS
    from experiments.evaluate import _restore
    from experiments.study import build_study

    study = build_study({**saved["config"], "devices": 1}, int(saved["seeds"]))
    rs, updates = _restore(study, run_dir)
    names = TARGET_COLORS[: study.base_env.core.num_targets]
    report = {"run": str(run_dir), "updates": int(updates), "episodes": episodes, "seed": seed, "runs": []}
    print(f"{run_dir}: {study.num_runs} runs, checkpoint after {updates} updates, {episodes} episodes each")
    print(f"{'ablation':>10} {'seed':>4} {'target':>7} {'episodes':>8} {'success':>7} {'held':>5} "
          f"{'succ|held':>9} {'at other':>8} {'closest m':>9}")
    roll = make_outcomes(study.env, study.base_env,
                         lambda params, obs, state, key: study.trainer.policy(params, obs, key, False), episodes)
    for i, (ablation, s) in enumerate(study.run_labels()):
        params = jax.tree_util.tree_map(lambda x, i=i: x[i], rs.params)
        env_params = study.env.default_params if study.params is None else (
            study.params if study.params_axes is None else jax.tree_util.tree_map(lambda x, i=i: x[i], study.params))
        out = {k: np.asarray(v) for k, v in
               jax.device_get(roll(params, env_params, jax.random.key(seed + 300_000 + i))).items()}
        summary = summarize(out, names)
        report["runs"].append({"ablation": ablation, "seed": s, **summary})
        for name, r in [("all", summary["all"])] + list(summary["per_target"].items()):
            if r["episodes"]:
                sg = "-" if r["success_given_held"] is None else f"{r['success_given_held']:.2f}"
                print(f"{ablation:>10} {s:>4} {name:>7} {r['episodes']:>8} {r['success']:>7.2f} {r['held']:>5.2f} "
                      f"{sg:>9} {r['at_other_target']:>8.2f} {r['closest_median_m']:>9.3f}")
    (run_dir / "fetch_outcomes.json").write_text(json.dumps(report, indent=2))
    print(run_dir / "fetch_outcomes.json")
    return report


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
