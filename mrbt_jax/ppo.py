"""Masked PPO, the whole run inside one `jit` (PureJaxRL-style `make_train(config) -> train(key)`).

    trainer = make_trainer(config, env)           # env: AutoReset-wrapped, obs may carry "action_mask"
    state = trainer.init(key, env_params)        # RunnerState (a pytree: params, optimiser, envs, key)
    state, metrics = trainer.run(state, env_params, num_updates)   # nested lax.scans, pure
    state, traj = trainer.rollout(state, env_params)   # one rollout: Transition of [num_steps, num_envs]
    train = make_train(config, env)              # key -> (state, metrics): init + run of the budget
    jax.jit(jax.vmap(train))(keys)               # vmapped over seeds

Design points (each guarded by a test in tests/training):
- The action mask shapes the categorical distribution both when sampling and when recomputing
  log-probabilities in the update; entropy is computed over the allowed actions only. Masking only
  at sampling makes the first update's importance ratio differ from 1 for every masked state.
- GAE bootstraps through truncation (time limit) with V(final observation) but not through
  termination; AutoReset reports the final observation in info["final_obs"], and the network
  evaluates it for the truncated envs only (`truncation_values`).
- Success rate per window of `config.window` env steps = successes / episodes ended in it.
- A run split into several `run` calls (checkpoint, resume) gives bit-identical results to one
  call: all randomness comes from the key carried in the RunnerState.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mrbt_jax.autoreset import AutoReset, batch_step_of, over_chunks_of, within_groups
from mrbt_jax.networks import (
    COMPUTE_DTYPES,
    CONV_FORMS,
    DEFAULT_MISSION_VOCAB,
    MISSION_ENCODINGS,
    network_for,
    policy_inputs,
)
from mrbt_jax.sharding import data_size, env_constraint

#: logit given to forbidden actions: finite, so 0 * log p stays 0 and gradients stay finite
MASKED_LOGIT = -1e9
#: the rollout evaluates the final observations of time-limit-truncated envs num_envs / this many
#: at a time: one pass on a step unless more envs than that hit the time limit in it
BOOTSTRAP_CHUNK_DIVISOR = 64


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters. Frozen and hashable: it is static under jit."""

    total_steps: int = 2_000_000
    num_envs: int = 1
    num_steps: int = 2048  # rollout length per env per update
    minibatch_size: int = 64
    update_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5
    norm_adv: bool = True  # per minibatch, as Stable-Baselines3 (the original's library) does
    anneal_lr: bool = False
    window: int = 2048  # env steps per success-rate window (docs/reference.md)
    mission_vocab: int = DEFAULT_MISSION_VOCAB
    compute_dtype: str = "float32"  # the network's computation: float32 or bfloat16 (parameters stay float32)
    # how mission tokens enter the network: "onehot" (flattened one-hot words, as the original's
    # feature extractor), "embedding" (a learned 8-d vector per word), "auto" (onehot for flat-vector
    # observations such as Fetch, embedding for MiniGrid images, where the measured results use it)
    mission_encoding: str = "auto"
    # the image network's 2x2 convolutions: "im2col" (one matmul over concatenated patches) or
    # "shifted" (a matmul per shifted view, summed; no patch tensor) or "direct" (one convolution op,
    # cuDNN on a GPU, far slower on XLA:CPU) or "rowcat" (each pair of image rows times a banded matrix:
    # 1.09x "direct" on an H200, equal on an H100; networks.Conv2x2); same parameters and function
    conv: str = "im2col"

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return self.total_steps // self.steps_per_update

    @property
    def windows_per_update(self) -> int:
        return self.steps_per_update // self.window

    @property
    def num_minibatches(self) -> int:
        return self.steps_per_update // self.minibatch_size

    def validate(self) -> "PPOConfig":
        errs = []
        for f in dataclasses.fields(self):
            v, kind = getattr(self, f.name), str(f.type)  # annotations are strings here
            ok = (isinstance(v, bool) if kind == "bool" else
                  isinstance(v, int) and not isinstance(v, bool) if kind == "int" else
                  isinstance(v, str) if kind == "str" else
                  isinstance(v, (int, float)) and not isinstance(v, bool))
            if not ok:
                wanted = {"bool": "true or false", "int": "an int", "str": "a string"}.get(kind, "a number")
                errs.append(f"{f.name} must be {wanted} (got {v!r})")
            elif kind == "float" and not math.isfinite(v):  # NaN passes every range comparison below
                errs.append(f"{f.name} must be a finite number (got {v!r})")
        if errs:
            raise ValueError("invalid PPO config: " + "; ".join(errs))
        for name in ("total_steps", "num_envs", "num_steps", "minibatch_size", "update_epochs", "window",
                     "mission_vocab", "lr", "clip_eps", "max_grad_norm", "adam_eps"):
            if getattr(self, name) <= 0:
                errs.append(f"{name} must be positive (got {getattr(self, name)})")
        for name in ("ent_coef", "vf_coef"):
            if getattr(self, name) < 0:
                errs.append(f"{name} must be >= 0 (got {getattr(self, name)})")
        for name in ("gamma", "gae_lambda"):
            if not 0 <= getattr(self, name) <= 1:
                errs.append(f"{name} must be in [0, 1] (got {getattr(self, name)})")
        if self.compute_dtype not in COMPUTE_DTYPES:
            errs.append(f"compute_dtype must be one of {', '.join(COMPUTE_DTYPES)} (got {self.compute_dtype!r})")
        if self.mission_encoding not in MISSION_ENCODINGS:
            errs.append(f"mission_encoding must be one of {', '.join(MISSION_ENCODINGS)} "
                        f"(got {self.mission_encoding!r})")
        if self.conv not in CONV_FORMS:
            errs.append(f"conv must be one of {', '.join(CONV_FORMS)} (got {self.conv!r})")
        if not errs:
            if self.steps_per_update % self.minibatch_size:
                errs.append(f"num_envs*num_steps = {self.steps_per_update} is not a multiple of "
                            f"minibatch_size = {self.minibatch_size}")
            if self.steps_per_update % self.window:
                errs.append(f"num_envs*num_steps = {self.steps_per_update} is not a multiple of window = {self.window}")
            elif self.num_steps % self.windows_per_update:
                errs.append(f"num_steps = {self.num_steps} must split into {self.windows_per_update} windows of "
                            f"{self.window} env steps (num_envs must divide window)")
            if self.num_updates < 1:
                errs.append(f"total_steps = {self.total_steps} is less than one update ({self.steps_per_update} steps)")
        if errs:
            raise ValueError("invalid PPO config: " + "; ".join(errs))
        return self


#: `paper`: the original's hyperparameters (Stable-Baselines3 PPO, one environment, 2048 steps per
#: update, minibatch 64, 10 epochs). `fast`: the same losses and constants with 32 parallel envs
#: x 64 steps (still 2048 steps per update, so one success-rate window per update), 4 minibatches
#: of 512 and 4 epochs: 20x fewer gradient steps, meant for throughput on CPU and GPU.
#: `paper_vec`: the paper's update (2048 samples, minibatch 64, 10 epochs: 320 gradient steps per
#: update) collected by 32 envs x 64 steps; what the Fetch configs train with.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": dict(num_envs=1, num_steps=2048, minibatch_size=64, update_epochs=10),
    "paper_vec": dict(num_envs=32, num_steps=64, minibatch_size=64, update_epochs=10),
    "fast": dict(num_envs=32, num_steps=64, minibatch_size=512, update_epochs=4),
}


def make_config(preset: str = "paper", **overrides) -> PPOConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown PPO preset {preset!r}; valid: {', '.join(PRESETS)}")
    valid = {f.name for f in dataclasses.fields(PPOConfig)}
    bad = sorted(set(overrides) - valid)
    if bad:
        raise ValueError(f"unknown PPO keys {bad}; valid: {', '.join(sorted(valid))}")
    return PPOConfig(**{**PRESETS[preset], **overrides}).validate()


# -- the masked categorical distribution ---------------------------------------------------------

def _safe_mask(mask: jax.Array) -> jax.Array:
    # an all-false mask would make the distribution undefined; treat it as "no restriction"
    return jnp.where(jnp.any(mask, axis=-1, keepdims=True), mask, True)


def masked_log_probs(logits: jax.Array, mask: jax.Array | None) -> jax.Array:
    """log pi(a | s) over all actions, with forbidden actions at (effectively) -inf."""
    if mask is not None:
        logits = jnp.where(_safe_mask(mask), logits, MASKED_LOGIT)
    return jax.nn.log_softmax(logits, axis=-1)


def masked_entropy(logits: jax.Array, mask: jax.Array | None) -> jax.Array:
    """Entropy of the masked distribution, summed over allowed actions only."""
    logp = masked_log_probs(logits, mask)
    terms = jnp.exp(logp) * logp
    if mask is not None:
        terms = jnp.where(_safe_mask(mask), terms, 0.0)
    return -jnp.sum(terms, axis=-1)


def sample_action(key: jax.Array, logits: jax.Array, mask: jax.Array | None) -> tuple[jax.Array, jax.Array]:
    logp = masked_log_probs(logits, mask)
    action = jax.random.categorical(key, logp, axis=-1)
    return action, jnp.take_along_axis(logp, action[..., None], axis=-1)[..., 0]


def action_mask_of(obs: dict, num_actions: int) -> jax.Array:
    if "action_mask" in obs:
        return obs["action_mask"]
    lead = jax.tree_util.tree_leaves(obs)[0].shape[:1]
    return jnp.ones(lead + (num_actions,), jnp.bool_)


# -- runner state and trajectories ---------------------------------------------------------------

class RunnerState(struct.PyTreeNode):
    params: Any
    opt_state: Any
    env_state: Any
    obs: Any
    key: jax.Array  # raw uint32 key data (checkpointable); see _typed_key
    ep_return: jax.Array  # float32[num_envs], return of the running episode (wrapped reward)
    ep_length: jax.Array  # int32[num_envs]
    update: jax.Array  # int32, updates done so far


def _raw_key(key: jax.Array) -> jax.Array:
    return jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key


def _typed_key(raw: jax.Array) -> jax.Array:
    return jax.random.wrap_key_data(raw)


class Transition(NamedTuple):
    obs: Any
    mask: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array  # episode ended (terminated or truncated): stops the GAE recursion
    trunc_bootstrap: jax.Array  # gamma * V(final obs) on truncation without termination, else 0
    success: jax.Array
    ep_return: jax.Array  # return of the episode that ended here (0 where none ended)
    ep_length: jax.Array


def truncation_values(value_fn, final_obs, truncated: jax.Array, chunk: int) -> jax.Array:
    """float32[n]: value_fn(final_obs[i]) where truncated[i], 0 elsewhere. value_fn maps a batch of
    observations to their values; it runs on the truncated envs' observations only, `chunk` rows a
    pass (mrbt_jax.autoreset.over_chunks_of), not on the whole batch."""
    n = truncated.shape[0]

    def evaluate(idx, values):
        rows = jax.tree_util.tree_map(lambda x: x[jnp.minimum(idx, n - 1)], final_obs)
        return values.at[idx].set(value_fn(rows).astype(jnp.float32), mode="drop")

    return over_chunks_of(truncated, chunk, evaluate, jnp.zeros((n,), jnp.float32))


def gae(traj_value, traj_reward, traj_done, traj_trunc_bootstrap, last_value, gamma, lam):
    """Generalised advantage estimation over a [T, N] rollout.

    delta_t = r_t + gamma V(s_{t+1}) (1 - done_t) + [gamma V(final obs_t) if truncated] - V(s_t);
    the recursion A_t = delta_t + gamma lam (1 - done_t) A_{t+1} stops at every episode end.
    """

    def step(carry, xs):
        adv_next, value_next = carry
        value, reward, done, boot = xs
        notdone = 1.0 - done.astype(jnp.float32)
        delta = reward + boot + gamma * value_next * notdone - value
        adv = delta + gamma * lam * notdone * adv_next
        return (adv, value), adv

    _, adv = jax.lax.scan(step, (jnp.zeros_like(last_value), last_value),
                          (traj_value, traj_reward, traj_done, traj_trunc_bootstrap), reverse=True)
    return adv, adv + traj_value


def ppo_loss(network, params, config: PPOConfig, batch: Transition, advantages, returns):
    """Clipped PPO loss on a minibatch; recomputes log-probs under the *same* action mask as the
    rollout. Returns (loss, aux dict)."""
    logits, value = network.apply(params, policy_inputs(batch.obs))
    logp_all = masked_log_probs(logits, batch.mask)
    logp = jnp.take_along_axis(logp_all, batch.action[..., None], axis=-1)[..., 0]
    log_ratio = logp - batch.log_prob
    ratio = jnp.exp(log_ratio)
    adv = advantages
    if config.norm_adv:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg_loss = jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1 - config.clip_eps, 1 + config.clip_eps)).mean()
    v_loss = jnp.mean((returns - value) ** 2)
    entropy = masked_entropy(logits, batch.mask).mean()
    loss = pg_loss + config.vf_coef * v_loss - config.ent_coef * entropy
    aux = dict(pg_loss=pg_loss, v_loss=v_loss, entropy=entropy,
               approx_kl=jnp.mean((ratio - 1) - log_ratio),
               clip_frac=jnp.mean((jnp.abs(ratio - 1) > config.clip_eps).astype(jnp.float32)))
    return loss, aux


class Trainer(NamedTuple):
    config: PPOConfig
    network: Any
    init: Callable  # (key, env_params) -> RunnerState
    run: Callable  # (RunnerState, env_params, num_updates: static int) -> (RunnerState, metrics)
    rollout: Callable  # (RunnerState, env_params) -> (RunnerState, Transition of [num_steps, num_envs])
    policy: Callable  # (params, obs, key, greedy) -> action
    evaluate: Callable  # (params, key, env_params, num_episodes, max_steps, greedy) -> dict


def make_trainer(config: PPOConfig, env, mesh=None) -> Trainer:
    """Build the pure functions of a PPO run on `env` (AutoReset-wrapped, see mrbt_jax.autoreset).

    `mesh` (mrbt_jax.sharding.make_mesh): the environments of the run are split over its "data"
    axis and the parameters replicated; the program is otherwise the one-device program."""
    config.validate()
    if not isinstance(env, AutoReset):  # finished episodes must restart inside the rollout's scan
        raise TypeError(f"make_trainer needs an auto-resetting environment: wrap it as "
                        f"mrbt_jax.autoreset.AutoReset(env) (got {type(env).__name__})")
    A = env.num_actions
    N, T = config.num_envs, config.num_steps
    if N % data_size(mesh):
        raise ValueError(f"num_envs={N} does not split over the mesh's data axis ({data_size(mesh)} devices)")
    on_data = env_constraint(mesh)
    batched_step = batch_step_of(env)
    # the truncation bootstrap compacts within each device's share of the envs (as AutoReset's
    # reset_groups), not across the whole batch
    groups = data_size(mesh)
    bootstrap_chunk = max(1, -(-(N // groups) // BOOTSTRAP_CHUNK_DIVISOR))

    def make_optimizer():
        if config.anneal_lr:
            total = config.num_updates * config.update_epochs * config.num_minibatches
            lr = optax.linear_schedule(config.lr, 0.0, total)
        else:
            lr = config.lr
        return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr, eps=config.adam_eps))

    tx = make_optimizer()

    # the network is chosen from the observation layout of one reset
    obs_shape = jax.eval_shape(lambda k: env.reset(k, env.default_params)[0], jax.random.key(0))
    network = network_for(obs_shape, A, config.mission_vocab, config.compute_dtype, config.mission_encoding,
                          config.conv)

    def init(key, env_params=None):
        env_params = env.default_params if env_params is None else env_params
        if not jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
            key = jax.random.wrap_key_data(key)
        key, k_net, k_env = jax.random.split(key, 3)
        # not constrained to the mesh: place the result with sharding.runner_state_shardings (an
        # init spread over XLA:CPU devices ran ~100x slower than one placed afterwards)
        obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_env, N), env_params)
        params = network.init(k_net, policy_inputs(obs))
        return RunnerState(params=params, opt_state=tx.init(params), env_state=env_state, obs=obs, key=_raw_key(key),
                           ep_return=jnp.zeros((N,), jnp.float32), ep_length=jnp.zeros((N,), jnp.int32),
                           update=jnp.zeros((), jnp.int32))

    def env_step(rs: RunnerState, env_params, _):
        key, k_act, k_env = jax.random.split(_typed_key(rs.key), 3)
        mask = action_mask_of(rs.obs, A)
        logits, value = network.apply(rs.params, policy_inputs(rs.obs))
        action, log_prob = sample_action(k_act, logits, mask)
        # AutoReset.batch_step: the vmapped step, bit for bit, but resetting only the finished envs
        obs, env_state, reward, term, trunc, info = on_data(batched_step(
            jax.random.split(k_env, N), rs.env_state, action, env_params))
        done = term | trunc
        # bootstrap a time-limit cut with the value of the observation the episode ended in; the
        # network sees only the truncated envs' final observations, not a second full batch
        value_fn = lambda o: network.apply(rs.params, policy_inputs(o))[1]
        final_value = within_groups(lambda o, t: truncation_values(value_fn, o, t, bootstrap_chunk), groups,
                                    info["final_obs"], trunc & ~term)
        boot = config.gamma * final_value
        ep_return = rs.ep_return + reward
        ep_length = rs.ep_length + 1
        tr = Transition(obs=rs.obs, mask=mask, action=action, log_prob=log_prob, value=value,
                        reward=reward.astype(jnp.float32), done=done, trunc_bootstrap=boot,
                        success=info["success"] & done,
                        ep_return=jnp.where(done, ep_return, 0.0), ep_length=jnp.where(done, ep_length, 0))
        rs = rs.replace(env_state=env_state, obs=obs, key=_raw_key(key),
                        ep_return=jnp.where(done, 0.0, ep_return), ep_length=jnp.where(done, 0, ep_length))
        return rs, on_data(tr)

    def update_epochs(rs: RunnerState, traj: Transition, advantages, returns):
        B = config.steps_per_update
        flat = jax.tree_util.tree_map(lambda x: x.reshape((B,) + x.shape[2:]), (traj, advantages, returns))
        grad_fn = jax.value_and_grad(lambda p, b, a, r: ppo_loss(network, p, config, b, a, r), has_aux=True)

        def epoch(carry, _):
            params, opt_state, key = carry
            key, k_perm = jax.random.split(key)
            perm = jax.random.permutation(k_perm, B)
            mbs = jax.tree_util.tree_map(
                lambda x: jnp.take(x, perm, axis=0).reshape((config.num_minibatches, -1) + x.shape[1:]), flat)

            def minibatch(carry, mb):
                params, opt_state = carry
                batch, adv, ret = mb
                (_, aux), grads = grad_fn(params, batch, adv, ret)
                updates, opt_state = tx.update(grads, opt_state, params)
                return (optax.apply_updates(params, updates), opt_state), aux

            (params, opt_state), aux = jax.lax.scan(minibatch, (params, opt_state), mbs)
            return (params, opt_state, key), aux

        key, k_upd = jax.random.split(_typed_key(rs.key))
        (params, opt_state, _), aux = jax.lax.scan(epoch, (rs.params, rs.opt_state, k_upd), None,
                                                   length=config.update_epochs)
        aux = jax.tree_util.tree_map(jnp.mean, aux)
        return rs.replace(params=params, opt_state=opt_state, key=_raw_key(key)), aux

    def window_metrics(traj: Transition):
        W = config.windows_per_update

        def per_window(x):
            return x.reshape((W, T // W) + x.shape[1:]).sum(axis=(1, 2))

        episodes = per_window(traj.done.astype(jnp.int32))
        successes = per_window(traj.success.astype(jnp.int32))
        return dict(episodes=episodes, successes=successes,
                    return_sum=per_window(traj.ep_return), length_sum=per_window(traj.ep_length),
                    reward_sum=per_window(traj.reward))

    def rollout(rs: RunnerState, env_params):
        """num_steps steps of every env under the current policy (parameters unchanged)."""
        env_params = env.default_params if env_params is None else env_params
        return jax.lax.scan(lambda r, x: env_step(r, env_params, x), rs, None, length=T)

    def one_update(rs: RunnerState, env_params):
        rs, traj = rollout(rs, env_params)
        _, last_value = network.apply(rs.params, policy_inputs(rs.obs))
        advantages, returns = gae(traj.value, traj.reward, traj.done, traj.trunc_bootstrap, last_value,
                                  config.gamma, config.gae_lambda)
        rs, losses = update_epochs(rs, traj, advantages, returns)
        rs = rs.replace(update=rs.update + 1)
        return rs, {**window_metrics(traj), **losses}

    def run(rs: RunnerState, env_params, num_updates: int):
        env_params = env.default_params if env_params is None else env_params
        return jax.lax.scan(lambda r, _: one_update(r, env_params), rs, None, length=num_updates)

    def policy(params, obs, key, greedy=False):
        logits, _ = network.apply(params, policy_inputs(obs))
        mask = action_mask_of(obs, A) if logits.ndim > 1 else obs.get("action_mask", jnp.ones((A,), bool))
        logp = masked_log_probs(logits, mask)
        return jnp.argmax(logp, axis=-1) if greedy else jax.random.categorical(key, logp, axis=-1)

    def evaluate(params, key, env_params, num_episodes: int, max_steps: int, greedy: bool = False):
        """Success of the first episode of each of `num_episodes` parallel envs (masks applied);
        an episode not ended within max_steps counts as a failure and is reported as unfinished."""
        env_params = env.default_params if env_params is None else env_params
        key, k_reset = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, num_episodes), env_params)
        # only each env's first episode counts: skip AutoReset's reset (under vmap a fresh layout
        # for every env on every step)
        env_step = env.step_without_reset

        def step(carry, _):
            obs, state, key, ended, success, length = carry
            key, k_act, k_env = jax.random.split(key, 3)
            action = policy(params, obs, k_act, greedy)
            obs, state, _, term, trunc, info = jax.vmap(env_step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_env, num_episodes), state, action, env_params)
            done = (term | trunc) & ~ended
            success = success | (done & info["success"])
            length = length + (~ended).astype(jnp.int32)
            return (obs, state, key, ended | done, success, length), None

        zeros = jnp.zeros((num_episodes,), jnp.bool_)
        (_, _, _, ended, success, length), _ = jax.lax.scan(
            step, (obs, state, key, zeros, zeros, jnp.zeros((num_episodes,), jnp.int32)), None, length=max_steps)
        return dict(success_rate=success.mean(), unfinished=jnp.sum(~ended), mean_length=length.mean())

    return Trainer(config, network, init, run, rollout, policy, evaluate)


def make_train(config: PPOConfig, env, env_params=None, mesh=None) -> Callable:
    """`train(key) -> (RunnerState, metrics)` for the whole budget; jit it, vmap it over seeds
    (with a mesh: `jax.vmap(train, spmd_axis_name="runs")`)."""
    trainer = make_trainer(config, env, mesh)

    def train(key):
        rs = trainer.init(key, env_params)
        return trainer.run(rs, env_params, config.num_updates)

    return train
