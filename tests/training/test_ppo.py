"""The masked PPO learner: masking in the update, entropy over allowed actions, GAE with
truncation, learning on a toy task, determinism, and chunked runs equal one run."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax import ppo
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.networks import MLPActorCritic
from mrbt_jax.wrappers import MRBTWrapper
from tests.training.toy_envs import KeyCorridor, corridor_spec


def _masked_batch(B=256, A=5, D=12, seed=0):
    k = jax.random.split(jax.random.key(seed), 4)
    obs = {"state": jax.random.normal(k[0], (B, D))}
    mask = jax.random.bernoulli(k[1], 0.5, (B, A)).at[:, 0].set(True)  # at least one allowed
    net = MLPActorCritic(A)
    params = net.init(k[2], obs)
    # make the policy far from uniform so masked and unmasked log-probs differ a lot
    params = jax.tree_util.tree_map(lambda x: x * 30.0, params)
    logits, value = jax.jit(net.apply)(params, obs)
    action, logp = jax.jit(ppo.sample_action)(k[3], logits, mask)
    batch = ppo.Transition(obs=obs, mask=mask, action=action, log_prob=logp, value=value,
                           reward=None, done=None, trunc_bootstrap=None, success=None, ep_return=None,
                           ep_length=None)
    adv = jax.random.normal(k[0], (B,))
    ret = jax.random.normal(k[1], (B,))
    return net, params, batch, adv, ret, logits


def test_sampling_never_picks_forbidden_actions():
    net, params, batch, *_ = _masked_batch(B=1024)
    assert bool(jnp.all(jnp.take_along_axis(batch.mask, batch.action[:, None], 1)))


def test_update_recomputes_log_probs_under_the_mask():
    # At the rollout's own parameters the importance ratio must be exactly 1 for every sample.
    # Masking only at sampling gives ratio = pi_unmasked / pi_masked < 1 wherever actions are masked.
    net, params, batch, adv, ret, logits = _masked_batch()
    cfg = ppo.PPOConfig()
    _, aux = ppo.ppo_loss(net, params, cfg, batch, adv, ret)
    assert float(aux["approx_kl"]) == pytest.approx(0.0, abs=1e-7)
    assert float(aux["clip_frac"]) == 0.0
    # the same batch with the mask dropped in the update: the bug this test exists to catch
    unmasked = batch._replace(mask=jnp.ones_like(batch.mask))
    _, aux_bug = ppo.ppo_loss(net, params, cfg, unmasked, adv, ret)
    assert float(aux_bug["approx_kl"]) > 1e-2


def test_loss_gradient_equals_masked_distribution_reference():
    # independent reference: the distribution renormalised over the allowed actions only
    net, params, batch, adv, ret, _ = _masked_batch()
    cfg = ppo.PPOConfig()

    def reference_loss(p):
        logits, value = net.apply(p, batch.obs)
        lse = jnp.log(jnp.sum(jnp.where(batch.mask, jnp.exp(logits - logits.max(-1, keepdims=True)), 0), -1))
        logp_all = logits - logits.max(-1, keepdims=True) - lse[:, None]
        logp = jnp.take_along_axis(logp_all, batch.action[:, None], 1)[:, 0]
        ratio = jnp.exp(logp - batch.log_prob)
        a = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = jnp.maximum(-a * ratio, -a * jnp.clip(ratio, 0.8, 1.2)).mean()
        probs = jnp.where(batch.mask, jnp.exp(logp_all), 0.0)
        ent = -jnp.sum(jnp.where(batch.mask, probs * logp_all, 0.0), -1).mean()
        return pg + 0.5 * jnp.mean((ret - value) ** 2) - 0.01 * ent

    g = jax.grad(lambda p: ppo.ppo_loss(net, p, cfg, batch, adv, ret)[0])(params)
    g_ref = jax.grad(reference_loss)(params)
    for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(g_ref)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-4, atol=1e-6)


def test_entropy_over_allowed_actions_only():
    logits = jnp.array([[0.0, 0.0, 0.0, 5.0], [1.0, 2.0, 3.0, 4.0]])
    mask = jnp.array([[True, True, False, False], [True, True, True, True]])
    ent = ppo.masked_entropy(logits, mask)
    assert float(ent[0]) == pytest.approx(np.log(2.0), rel=1e-6)  # uniform over two allowed actions
    p = np.exp([1.0, 2, 3, 4]) / np.exp([1.0, 2, 3, 4]).sum()
    assert float(ent[1]) == pytest.approx(-(p * np.log(p)).sum(), rel=1e-6)


def test_gae_bootstraps_truncation_not_termination():
    gamma, lam = 0.9, 0.8
    # one env, 4 steps: step 1 truncated (time limit, bootstrap V(final)=2.0), step 3 terminated
    value = jnp.array([[1.0], [0.5], [0.2], [0.7]])
    reward = jnp.array([[1.0], [0.0], [2.0], [1.0]])
    done = jnp.array([[False], [True], [False], [True]])
    boot = jnp.array([[0.0], [gamma * 2.0], [0.0], [0.0]])
    last_value = jnp.array([9.0])  # must not leak through the terminated last step
    adv, ret = ppo.gae(value, reward, done, boot, last_value, gamma, lam)
    d3 = 1.0 - 0.7
    d2 = 2.0 + gamma * 0.7 - 0.2
    d1 = 0.0 + gamma * 2.0 - 0.5
    d0 = 1.0 + gamma * 0.5 - 1.0
    expected = [d0 + gamma * lam * d1, d1, d2 + gamma * lam * d3, d3]
    np.testing.assert_allclose(np.asarray(adv[:, 0]), expected, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret), np.asarray(adv + value), rtol=1e-6)


def test_config_validation_and_presets():
    assert ppo.make_config("paper").steps_per_update == 2048
    assert ppo.make_config("fast").steps_per_update == 2048
    p = ppo.make_config("paper")
    assert (p.lr, p.gamma, p.gae_lambda, p.clip_eps, p.minibatch_size, p.update_epochs, p.ent_coef,
            p.vf_coef, p.max_grad_norm, p.adam_eps) == (3e-4, 0.99, 0.95, 0.2, 64, 10, 0.01, 0.5, 0.5, 1e-5)
    with pytest.raises(ValueError, match="unknown PPO keys"):
        ppo.make_config("fast", learning_rate=1.0)
    with pytest.raises(ValueError, match="multiple of minibatch_size"):
        ppo.make_config("fast", minibatch_size=1000)
    with pytest.raises(ValueError, match="unknown PPO preset"):
        ppo.make_config("slow")
    # wrong types and ranges are refused before anything is traced
    for bad, msg in [(dict(lr="x"), "lr must be a number"), (dict(num_envs=2.5), "num_envs must be an int"),
                     (dict(num_envs=True), "num_envs must be an int"),
                     (dict(norm_adv=1), "norm_adv must be true or false"),
                     (dict(gamma=1.5), r"gamma must be in \[0, 1\]"), (dict(lr=0.0), "lr must be positive"),
                     (dict(ent_coef=-0.1), "ent_coef must be >= 0")]:
        with pytest.raises(ValueError, match=msg):
            ppo.make_config("fast", **bad)
    assert ppo.make_config("fast", lr=1).lr == 1  # an int where a float is declared is a number
    with pytest.raises(TypeError, match=r"wrap it as mrbt_jax.autoreset.AutoReset\(env\)"):
        ppo.make_trainer(ppo.make_config("fast"), _corridor_env("rbt").env)  # the bare MRBTWrapper


SMALL = dict(total_steps=16 * 64 * 20, num_envs=16, num_steps=64, minibatch_size=256, update_epochs=4,
             window=1024, lr=1e-3)


def _corridor_env(ablation="mrbt"):
    base = KeyCorridor(7)
    return AutoReset(MRBTWrapper(base, corridor_spec(7), ablation))


def test_short_training_learns_and_is_deterministic():
    # RBT (no mask) so that the learner, not the mask, has to find the behaviour
    env = _corridor_env("rbt")
    cfg = ppo.make_config("fast", **SMALL)
    trainer = ppo.make_trainer(cfg, env)
    train = jax.jit(ppo.make_train(cfg, env))
    rs, m = train(jax.random.key(0))
    rs0 = jax.jit(trainer.init)(jax.random.key(0))  # jitted: one dispatch, not hundreds of eager ops
    ev = jax.jit(trainer.evaluate, static_argnums=(3, 4, 5))
    random_sr = float(ev(rs0.params, jax.random.key(5), None, 512, 30, False)["success_rate"])
    trained_sr = float(ev(rs.params, jax.random.key(5), None, 512, 30, False)["success_rate"])
    sr = np.asarray(m["successes"]).sum(-1) / np.maximum(np.asarray(m["episodes"]).sum(-1), 1)
    print(f"random {random_sr:.3f} trained {trained_sr:.3f} training curve {sr[::6].round(2)}")
    assert random_sr < 0.15
    assert trained_sr > 0.8
    assert sr[-3:].mean() > sr[:3].mean() + 0.4
    # same seed, same numbers
    rs2, m2 = train(jax.random.key(0))
    for k in m:
        np.testing.assert_array_equal(np.asarray(m[k]), np.asarray(m2[k]))


def test_chunked_run_through_checkpoint_equals_one_run_and_seeds_vmap(tmp_path):
    env = _corridor_env("rbt")
    cfg = ppo.make_config("fast", **{**SMALL, "total_steps": 16 * 64 * 4})
    trainer = ppo.make_trainer(cfg, env)
    # Two chunk lengths, two traces. chex counts them: a third would mean a chunk recompiled, e.g.
    # because the state restored from the checkpoint came back with another layout (a dtype, a
    # weak type, a shape), and experiments.run would compile every chunk of a resumed run again.
    chex.clear_trace_counter()
    run = jax.jit(chex.assert_max_traces(trainer.run, n=2), static_argnums=2)
    init = jax.jit(trainer.init)  # jitted: one dispatch, not hundreds of eager ops
    rs0 = init(jax.random.key(3))
    full, m_full = run(rs0, None, 4)
    half, m_a = run(rs0, None, 2)
    # through an orbax checkpoint, as experiments.run resume does
    from experiments import checkpoint
    checkpoint.save(tmp_path, 2, half, {k: np.asarray(v) for k, v in m_a.items()})
    step, step_dir = checkpoint.latest(tmp_path)
    assert step == 2
    half, _ = checkpoint.restore(step_dir, jax.eval_shape(lambda: rs0))
    chex.assert_trees_all_equal_shapes_and_dtypes(half, rs0)
    half, m_b = run(half, None, 2)  # the restored state reuses the 2-update program: no third trace
    chex.assert_trees_all_equal(full, half)  # bit for bit, every leaf of the runner state
    chex.assert_tree_shape_prefix(m_b, (2,))  # one row per update of the chunk
    with pytest.raises(AssertionError, match="traced > 2 times"):  # the counter is live
        run(half.replace(update=half.update.astype(jnp.float32)), None, 2)
    np.testing.assert_array_equal(np.concatenate([m_a["successes"], m_b["successes"]]), m_full["successes"])
    # vmapped over seeds: seed i of the batch equals the single run with key i
    keys = jax.random.split(jax.random.key(1), 2)
    _, mv = jax.jit(jax.vmap(ppo.make_train(cfg, env)))(keys)
    chex.assert_tree_shape_prefix(mv, (2, 4))  # [seed, update, ...] for every metric
    _, m1 = run(init(keys[1]), None, 4)
    np.testing.assert_allclose(np.asarray(mv["v_loss"][1]), np.asarray(m1["v_loss"]), rtol=1e-5)
    np.testing.assert_array_equal(np.asarray(mv["episodes"][1]), np.asarray(m1["episodes"]))


def test_evaluate_skips_autoreset_but_replays_the_same_first_episodes():
    """evaluate() steps AutoReset.step_without_reset (no per-step reset); each first episode
    must be step for step the one AutoReset.step produces from the same keys."""
    from envs.minigrid.lockedroom import LockedRoom
    from mrbt_jax.spec import load_spec
    from mrbt_jax.spec_files import shipped_spec_path

    env = AutoReset(MRBTWrapper(LockedRoom(), load_spec(shipped_spec_path("lockedroom")), "rbt"))
    params = env.default_params.replace(max_steps=15)  # truncations inside the 40 steps: AutoReset resets
    n, steps = 16, 40
    key = jax.random.key(7)
    actions = jax.random.randint(jax.random.key(8), (steps, n), 0, env.num_actions)
    fast_step = env.step_without_reset  # what evaluate() steps

    @jax.jit
    def both(key):
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)

        def body(carry, xs):
            s_ref, s_fast, ended = carry
            a, k = xs
            keys = jax.random.split(k, n)
            _, s_ref, r_ref, te_ref, tr_ref, i_ref = jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, s_ref, a, params)
            _, s_fast, r_f, te_f, tr_f, i_f = jax.vmap(fast_step, in_axes=(0, 0, 0, None))(keys, s_fast, a, params)
            live = ~ended
            out = (live, r_ref, r_f, te_ref | tr_ref, te_f | tr_f, i_ref["success"], i_f["success"],
                   s_ref.env_state.agent_pos, s_fast.env_state.agent_pos, s_ref.reactive, s_fast.reactive)
            return (s_ref, s_fast, ended | te_ref | tr_ref), out

        _, out = jax.lax.scan(body, (state, state, jnp.zeros((n,), bool)), (actions, jax.random.split(key, steps)))
        return out

    live, r_ref, r_f, d_ref, d_f, s_ref, s_f, p_ref, p_f, t_ref, t_f = jax.device_get(both(key))
    for ref, fast in ((r_ref, r_f), (d_ref, d_f), (s_ref, s_f)):
        np.testing.assert_array_equal(ref[live], fast[live])
    going_on = live & ~d_ref  # after an episode's last step AutoReset holds the next episode's state
    for ref, fast in ((p_ref, p_f), (t_ref, t_f)):
        np.testing.assert_array_equal(ref[going_on], fast[going_on])
    assert d_ref.any() and not live.all()  # episodes ended (and AutoReset reset them)
    assert live.sum() >= n * 15 and len(np.unique(p_ref[live], axis=0)) > n  # every first episode ran and moved


class _KeyedEnv:
    """A stub whose reward is a draw from the step key (the LockedRoom steps above never read it)."""

    num_actions, default_params = 2, None

    def reset(self, key, params):
        return {}, jnp.int32(0)

    def step(self, key, state, action, params):
        reward = jax.random.uniform(key)
        return {}, state + 1, reward, state >= 2, jnp.bool_(False), {"success": jnp.bool_(False)}


def test_step_without_reset_hands_the_inner_env_the_same_key():
    env = AutoReset(_KeyedEnv())
    rewards = jax.jit(lambda k: (env.step(k, jnp.int32(0), 0, None)[2],  # jitted: no eager dispatch
                                 env.step_without_reset(k, jnp.int32(0), 0, None)[2]))
    for i in range(3):
        ref, fast = rewards(jax.random.key(i))
        assert float(ref) == float(fast)


@pytest.mark.parametrize("n,chunk", [(37, 1), (37, 4), (37, 37), (37, 64), (1, 1)])
def test_truncation_values_are_the_values_of_the_truncated_rows_only(n, chunk):
    obs = {"x": jax.random.normal(jax.random.key(n), (n, 3)), "poison": jnp.zeros((n,))}
    masks = [np.zeros(n, bool), np.ones(n, bool), np.arange(n) == n - 1,
             np.asarray(jax.random.bernoulli(jax.random.key(chunk), 0.3, (n,)))]
    for mask in masks:
        # a row the function must never see gives NaN: only the padding of the last chunk may
        # evaluate it, and those values are dropped
        o = {**obs, "poison": jnp.where(jnp.asarray(mask), 0.0, jnp.nan)}
        value_fn = lambda rows: jnp.sum(rows["x"] ** 2, axis=-1) + 2 * rows["x"][:, 0] + rows["poison"]
        got = jax.jit(lambda o, m: ppo.truncation_values(value_fn, o, m, chunk))(o, jnp.asarray(mask))
        full = np.sum(np.asarray(obs["x"]) ** 2, axis=-1) + 2 * np.asarray(obs["x"])[:, 0]
        np.testing.assert_allclose(np.asarray(got), np.where(mask, full, 0.0), rtol=1e-6, atol=1e-6)
    # vmapped over several masks at once (a study's runs): each row of the batch as alone
    stack = jnp.asarray(np.stack(masks))
    got = jax.vmap(lambda m: ppo.truncation_values(lambda r: r["x"][:, 1], obs, m, chunk))(stack)
    np.testing.assert_array_equal(np.asarray(got), np.where(np.stack(masks), np.asarray(obs["x"])[:, 1], 0.0))


class _Countdown:
    """Never terminates; truncates when its counter reaches LIMIT. It starts at a random count, so
    envs truncate on different steps, several per step; the final observation is always [1, 1]."""

    LIMIT = 8
    num_actions = 2
    default_params = None

    def reset(self, key, params):
        t = jax.random.randint(key, (), 0, self.LIMIT)
        return self._obs(t), t

    def _obs(self, t):
        return {"state": jnp.stack([t / self.LIMIT, 1.0]).astype(jnp.float32)}

    def step(self, key, t, action, params):
        t = t + 1
        return self._obs(t), t, jnp.float32(0.0), jnp.bool_(False), t >= self.LIMIT, {"success": jnp.bool_(False)}


def test_rollout_bootstraps_every_truncation_with_the_value_of_its_final_observation():
    config = ppo.make_config("fast", num_envs=256, num_steps=16, total_steps=4096, window=256, minibatch_size=1024)
    trainer = ppo.make_trainer(config, AutoReset(_Countdown()))
    rs = trainer.init(jax.random.key(0))
    # parameters far from the init, so that V([1, 1]) is not near 0
    rs = rs.replace(params=jax.tree_util.tree_map(lambda x: x + 0.3, rs.params))
    _, traj = jax.jit(trainer.rollout)(rs, None)
    _, final_value = trainer.network.apply(rs.params, {"state": jnp.ones((1, 2))})
    done = np.asarray(traj.done)
    assert done.sum(axis=1).max() > 256 // ppo.BOOTSTRAP_CHUNK_DIVISOR  # steps with several chunks of truncations
    assert abs(float(final_value[0])) > 1e-3
    want = np.where(done, config.gamma * float(final_value[0]), 0.0)
    np.testing.assert_allclose(np.asarray(traj.trunc_bootstrap), want, rtol=1e-6, atol=1e-7)
