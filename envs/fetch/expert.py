"""A scripted, jittable expert for PickAndPlace and PickAndPlace2, reading predicates only.

Stateless and reactive, so it recovers from a dropped block (the stochastic variant):
- holding the block: lift it clear of the table, move it over the mission target along the axis
  of largest error, then lower it to the target height;
- not holding it: open the gripper if it is closed on nothing, wait while the fingers close
  around the block or open, rise if the fingers are too low to pass over the block, align over
  the block in x/y, descend, close.
One move shifts the grip by about 0.015-0.017 m (grip_step.json), hence the tolerances below.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from envs.fetch.core import HELD_OFFSET, HELD_WIDTH
from envs.fetch.schema import CLOSE, OPEN

ALIGN_TOL = 0.01  # x/y alignment over the block before descending (m)
GRASP_HEIGHT_TOL = 0.01  # grip no more than this above the block centre before closing
PLACE_TOL = 0.015  # block-to-target tolerance per axis the expert aims for (success allows 0.05)
CLEARANCE = 0.04  # open fingers pass over a resting block when the grip is this far above its centre
LIFT_CLEAR_Z = 0.45  # block centre height before carrying it sideways
OPEN_WIDTH = 0.09  # finger gap counted as open


def _move(err: jax.Array, axes: jax.Array) -> jax.Array:
    """The move action that reduces the largest |err| among the selected axes."""
    mag = jnp.where(axes, jnp.abs(err), -1.0)
    axis = jnp.argmax(mag)
    return (2 * axis + (err[axis] < 0)).astype(jnp.int32)


def expert_action(preds: dict, target_index: jax.Array) -> jax.Array:
    """Action int32 for one environment; `preds` as env.predicates returns them."""
    grip, block = preds["grip_pos"], preds["block_pos"]
    target = preds["target_pos"][target_index]
    width, closed, held = preds["finger_width"], preds["gripper_closed"], preds["block_held"]
    xy = jnp.array([True, True, False])
    z_only = jnp.array([False, False, True])

    # carrying
    err = target - block
    far_xy = jnp.max(jnp.abs(err[:2])) > PLACE_TOL
    carry = jnp.select(
        [far_xy & (block[2] < LIFT_CLEAR_Z), err[2] > PLACE_TOL, far_xy, err[2] < -PLACE_TOL],
        [_move(jnp.array([0.0, 0.0, 1.0]), z_only), _move(err, z_only), _move(err, xy), _move(err, z_only)],
        CLOSE,
    )

    # reaching
    rel = block - grip
    between = jnp.all(jnp.abs(rel) <= HELD_OFFSET)
    aligned = jnp.max(jnp.abs(rel[:2])) <= ALIGN_TOL
    reach = jnp.select(
        [closed & between & (width > HELD_WIDTH[1]),  # fingers still closing on the block
         closed,  # closed on nothing, or on a block it does not hold
         width < OPEN_WIDTH,  # wait for the fingers to open
         ~aligned & (grip[2] - block[2] < CLEARANCE),
         ~aligned,
         grip[2] - block[2] > GRASP_HEIGHT_TOL],
        [CLOSE, OPEN, OPEN, _move(jnp.array([0.0, 0.0, 1.0]), z_only), _move(rel, xy), _move(rel, z_only)],
        CLOSE,
    )
    return jnp.where(held, carry, reach).astype(jnp.int32)


def expert_policy(preds: dict, task: dict) -> jax.Array:
    """Same, taking env.task(state) (target_color for PickAndPlace2; green otherwise)."""
    return expert_action(preds, task.get("target_color", jnp.array(0, jnp.int32)))


@functools.lru_cache(maxsize=None)
def _observer(core, policy):
    @jax.jit
    def observe(state):
        preds = jax.vmap(core.predicates)(state)
        task = jax.vmap(core.task)(state)
        return preds, task, jax.vmap(policy)(preds, task)

    return observe


def run_expert_cengine(name: str, n_episodes: int, seed: int = 0, stochastic: bool = False,
                       record: bool = False, policy=None) -> dict:
    """Roll `n_episodes` episodes of a policy (default: this expert) in parallel on MuJoCo's C engine.

    Returns success bool[n], steps int[n] (actions until success, or max_steps) and, with
    record=True, `predicates` (dict of arrays [T + 1, n, ...], the first entry at reset), `actions`
    int[T, n], `task` (dict of int32[n]) and `done` bool[T, n] (episode over after that action).
    Episodes that end keep being stepped (no auto-reset) but count only up to their end.
    """
    import numpy as np

    from envs.fetch.cengine import CEngineBatch

    policy = expert_policy if policy is None else policy
    batch = CEngineBatch(name, n_episodes, stochastic=stochastic)
    core = batch.core

    observe = _observer(core, policy)
    key = jax.random.PRNGKey(seed)
    key, k = jax.random.split(key)
    _, state = batch.reset(k)
    success = np.zeros(n_episodes, bool)
    over = np.zeros(n_episodes, bool)
    steps = np.full(n_episodes, batch.default_params.max_steps)
    log_preds, log_actions, log_done = [], [], []
    preds, task, action = observe(state)
    for t in range(batch.default_params.max_steps):
        if record:
            log_preds.append(jax.device_get(preds))
            log_actions.append(np.asarray(action))
        key, k = jax.random.split(key)
        _, state, _, term, trunc, _ = batch.step(k, state, np.asarray(action))
        term, trunc = np.asarray(term), np.asarray(trunc)
        newly = term & ~over
        success |= newly
        steps[newly] = t + 1
        over |= term | trunc
        if record:
            log_done.append(over.copy())
        preds, task, action = observe(state)
        if over.all() and not record:
            break
    out = {"success": success, "steps": steps}
    if record:
        log_preds.append(jax.device_get(preds))
        out["predicates"] = {k: np.stack([p[k] for p in log_preds]) for k in log_preds[0]}
        out["actions"] = np.stack(log_actions)
        out["done"] = np.stack(log_done)
        out["task"] = jax.device_get(task)
    return out
