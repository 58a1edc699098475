"""The C-engine Fetch env that runs inside jit (envs/fetch/hostenv.py), held to the C-engine batch."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import envs
from envs.fetch import core as C
from envs.fetch import model as M
from envs.fetch.cengine import CEngineBatch
from envs.fetch.expert import expert_policy
from envs.fetch.hostenv import HostFetchEnv, HostPhysics, host_substeps

ACTIONS = [0, 0, 2, 4, 5, 5, 5, 5, 7, 7, 4, 4, 4, 1, 3, 6, 5, 5, 4, 2, 0, 7, 4, 4, 4, 4, 1, 1, 1, 1]


def test_restart_from_carried_state_is_exact():
    """qpos, qvel and qacc_warmstart are all that carries over: restarting a fresh MjData from them
    (what each callback does) gives bit-identical physics to continuing one MjData."""
    m = M.load_model()
    live, fresh = mujoco.MjData(m), mujoco.MjData(m)
    live.qpos[:] = [1.30, 0.80, C.BLOCK_REST_Z, 1, 0, 0, 0, 0, 0, 0, 0.05, 0.05]
    mujoco.mj_forward(m, live)
    rng = np.random.default_rng(0)
    grip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "gripper")
    for t in range(12):
        mocap = live.mocap_pos.copy()
        mocap[M.MOCAP_GRIP] = live.xpos[grip] + rng.normal(0, 0.02, 3)
        ctrl = np.full(M.NU, C.FINGER_CLOSED_CTRL if t > 6 else C.FINGER_OPEN_CTRL)
        state = live.qpos.copy(), live.qvel.copy(), live.qacc_warmstart.copy()
        live.mocap_pos[:], live.ctrl[:] = mocap, ctrl
        mujoco.mj_step(m, live, nstep=C.N_SUBSTEPS)
        mujoco.mj_resetData(m, fresh)
        fresh.qpos[:], fresh.qvel[:], fresh.qacc_warmstart[:] = state
        fresh.mocap_pos[:], fresh.ctrl[:] = mocap, ctrl
        mujoco.mj_step(m, fresh, nstep=C.N_SUBSTEPS)
        np.testing.assert_array_equal(live.qpos, fresh.qpos)
        np.testing.assert_array_equal(live.qvel, fresh.qvel)


def test_host_substeps_batches_keep_order():
    """A batch (any leading shape) gives each environment the result it gets alone."""
    rng = np.random.default_rng(1)
    n = 3
    qpos = np.tile(np.array([1.30, 0.80, C.BLOCK_REST_Z, 1, 0, 0, 0, 0, 0, 0, 0.05, 0.05], np.float32), (n, 1))
    qpos[:, 7:10] = rng.uniform(-0.05, 0.05, (n, 3))
    qvel, warm = np.zeros((n, M.NV), np.float32), np.zeros((n, M.NV), np.float32)
    mocap = (np.tile(M.GRIP_HOME, (n, M.NMOCAP, 1)) + rng.normal(0, 0.03, (n, M.NMOCAP, 3))).astype(np.float32)
    ctrl = np.full((n, M.NU), C.FINGER_OPEN_CTRL, np.float32)
    together = host_substeps(qpos, qvel, warm, mocap, ctrl)
    for i in range(n):
        alone = host_substeps(qpos[i], qvel[i], warm[i], mocap[i], ctrl[i])
        for a, b in zip(alone, together):
            np.testing.assert_array_equal(a, b[i])
    assert not np.allclose(together[0][0], together[0][1])  # the envs really differ
    grid = host_substeps(*(x.reshape((1, n) + x.shape[1:]) for x in (qpos, qvel, warm, mocap, ctrl)))
    for a, b in zip(grid, together):
        np.testing.assert_array_equal(a[0], b)


def test_threaded_stepping_is_bit_identical_to_one_thread():
    """Threads step contiguous shares on their own MjData; a run must not depend on the core count."""
    import os

    from envs.fetch.hostenv import stepping_threads

    assert stepping_threads() == len(os.sched_getaffinity(0))
    rng = np.random.default_rng(2)
    n = 7  # shares of 3, 2, 2 on three threads
    qpos = np.tile(np.array([1.30, 0.80, C.BLOCK_REST_Z, 1, 0, 0, 0, 0, 0, 0, 0.05, 0.05], np.float32), (n, 1))
    qpos[:, :2] += rng.uniform(-0.03, 0.03, (n, 2)).astype(np.float32)
    qvel = rng.normal(0, 0.05, (n, M.NV)).astype(np.float32)
    warm = np.zeros((n, M.NV), np.float32)
    mocap = (np.tile(M.GRIP_HOME, (n, M.NMOCAP, 1)) + rng.normal(0, 0.03, (n, M.NMOCAP, 3))).astype(np.float32)
    ctrl = np.full((n, M.NU), C.FINGER_CLOSED_CTRL, np.float32)
    one = host_substeps(qpos, qvel, warm, mocap, ctrl, threads=1)
    for threads in (3, 7, 64):
        many = host_substeps(qpos, qvel, warm, mocap, ctrl, threads=threads)
        for a, b in zip(one, many):
            np.testing.assert_array_equal(a, b)
    assert len({row.tobytes() for row in one[0]}) == n  # every env moved differently


@pytest.mark.parametrize("stochastic", [False, True])
def test_jitted_steps_track_the_cengine_batch(stochastic):
    """Same actions and keys as the C-engine batch (which keeps one float64 MjData per env): the
    only difference is float32 rounding of the carried state, which stays far below a grip step."""
    env = envs.make("pickandplace2", stochastic=stochastic, engine="c")
    assert isinstance(env, HostFetchEnv)
    batch = CEngineBatch("pickandplace2", n=1, stochastic=stochastic)
    key = jax.random.PRNGKey(3)
    _, ref = batch.reset(key)
    state = jax.tree.map(lambda x: x[0], ref)
    state = state.replace(physics=HostPhysics(qpos=state.physics.qpos, qvel=state.physics.qvel,
                                              qacc_warmstart=jnp.zeros(M.NV, jnp.float32)))
    step = jax.jit(env.step)
    for t, a in enumerate(ACTIONS):
        k = jax.random.fold_in(key, t)
        obs, state, reward, term, trunc, info = step(jax.random.split(k, 1)[0], state, jnp.int32(a))
        ref_obs, ref, ref_reward, *_ = batch.step(k, ref, np.array([a]))
        assert bool(state.closed) == bool(ref.closed[0]), t
        np.testing.assert_allclose(np.asarray(state.physics.qpos), np.asarray(ref.physics.qpos[0]), atol=2e-3)
        np.testing.assert_allclose(np.asarray(obs["state"]), np.asarray(ref_obs["state"][0]), atol=2e-3)
        assert float(reward) == float(ref_reward[0])


def test_expert_solves_episodes_under_jit_vmap_scan():
    """The scripted expert, rolled out entirely inside one jit (vmap over envs, lax.scan over time),
    succeeds as it does on the C-engine batch (>= 95 % there, tests/envs/fetch/test_expert.py)."""
    env = envs.make("pickandplace", engine="c")
    n = 12

    @jax.jit
    def rollout(key):
        _, state = jax.vmap(env.reset)(jax.random.split(key, n))

        def body(carry, k):
            state, done = carry
            preds, task = jax.vmap(env.predicates)(state), jax.vmap(env.task)(state)
            action = jax.vmap(expert_policy)(preds, task)
            _, state, _, term, trunc, _ = jax.vmap(env.step)(jax.random.split(k, n), state, action)
            success = term & ~done
            return (state, done | term | trunc), success

        _, success = jax.lax.scan(body, (state, jnp.zeros(n, bool)), jax.random.split(key, C.MAX_STEPS))
        return success.any(axis=0)

    success = np.asarray(rollout(jax.random.PRNGKey(5)))
    assert success.mean() >= 10 / 12, success


def test_unknown_engine_is_a_clear_error():
    with pytest.raises(ValueError, match="engine='warp'.*auto, mjx, c"):
        envs.make("pickandplace", engine="warp")


def test_training_on_the_c_engine_repeats_bit_for_bit():
    """The same key twice through one compiled PPO program on the C engine: the host callback has no
    hidden state (each call restarts MjData from the carried state), so every metric and the
    evaluation of the trained policy repeat."""
    from mrbt_jax import ppo
    from mrbt_jax.autoreset import AutoReset
    from mrbt_jax.spec import load_spec
    from mrbt_jax.spec_files import shipped_spec_path
    from mrbt_jax.wrappers import MRBTWrapper

    env = AutoReset(MRBTWrapper(envs.make("pickandplace2", stochastic=True, engine="c"),
                                load_spec(shipped_spec_path("pickandplace2")), "mrbt"))
    cfg = ppo.make_config("fast", total_steps=2 * 2048, num_envs=4, num_steps=512, minibatch_size=512)
    train = jax.jit(ppo.make_train(cfg, env))
    (rs, m), (rs2, m2) = train(jax.random.key(0)), train(jax.random.key(0))
    assert int(np.asarray(m["episodes"]).sum()) >= 2 * 4 * 512 // C.MAX_STEPS - 4  # episodes really ran
    for k in m:
        np.testing.assert_array_equal(np.asarray(m[k]), np.asarray(m2[k]), err_msg=k)
    jax.tree.map(np.testing.assert_array_equal, rs.params, rs2.params)
    evaluate = jax.jit(ppo.make_trainer(cfg, env).evaluate, static_argnums=(3, 4, 5))
    first, again = (evaluate(rs.params, jax.random.key(1), None, 2, C.MAX_STEPS, False) for _ in range(2))
    assert int(first["unfinished"]) == 0  # both episodes ended within the step limit
    for k in first:
        np.testing.assert_array_equal(np.asarray(first[k]), np.asarray(again[k]), err_msg=k)


def test_training_on_the_c_engine_through_the_cli(tmp_path):
    """`env_kwargs.engine=c` through experiments.run, and the failure breakdown of the folder it leaves."""
    from experiments import fetch_outcomes
    from experiments.run import main

    run = main(["config=pickandplace2", "env_kwargs.engine=c", "seeds=1", "total_steps=2048", "ppo.num_envs=4",
                "ppo.num_steps=512", "ppo.minibatch_size=512", "eval_episodes=2", "progress=false",
                f"out={tmp_path}", "name=a"])
    assert len((run / "metrics.csv").read_text().splitlines()) == 1 + 1
    assert (run / "final_eval.json").is_file()
    report = fetch_outcomes.main([f"run={run}", "episodes=2"])
    assert (run / "fetch_outcomes.json").is_file() and len(report["runs"]) == 1
    outcome = report["runs"][0]
    assert outcome["ablation"] == "mrbt" and sum(r["episodes"] for r in outcome["per_target"].values()) == 2
    with pytest.raises(SystemExit, match="unknown key 'episode'; valid keys: run, episodes"):
        fetch_outcomes.main([f"run={run}", "episode=4"])
    with pytest.raises(SystemExit, match="not a run folder"):
        fetch_outcomes.main([f"run={tmp_path}"])


def test_unknown_engine_in_a_config_is_a_config_error(tmp_path):
    from experiments.config import ConfigError
    from experiments.run import main

    with pytest.raises((ConfigError, SystemExit), match="engine='warp'"):
        main(["config=pickandplace", "env_kwargs.engine=warp", "progress=false", f"out={tmp_path}"])


def test_outcomes_tell_a_mission_blind_policy_from_the_expert():
    """experiments.fetch_outcomes counted against scripted truth: the expert succeeds and never
    parks the block at the other target; the same expert aimed at the *other* target (a policy
    that misreads its mission) fails and is counted at the other target."""
    from envs.fetch.expert import expert_action
    from experiments.fetch_outcomes import fetch_state, outcomes, summarize

    env = envs.make("pickandplace2", engine="c")

    def aimed(wrong):
        def policy(params, obs, state, key):
            fs = fetch_state(state)
            preds = jax.vmap(env.predicates)(fs)
            index = (1 - fs.target_index) if wrong else fs.target_index
            return jax.vmap(expert_action)(preds, index)
        return policy

    right = outcomes(env, env, aimed(False), jax.random.PRNGKey(0), 16)
    wrong = outcomes(env, env, aimed(True), jax.random.PRNGKey(0), 16)
    np.testing.assert_array_equal(right["target"], wrong["target"])  # same episodes
    assert right["success"].mean() >= 14 / 16 and right["held"].mean() >= 14 / 16
    assert right["other"].mean() <= 2 / 16
    assert wrong["success"].mean() <= 2 / 16 and wrong["held"].mean() >= 14 / 16
    assert wrong["other"].mean() >= 14 / 16
    assert np.all(right["closest"][right["success"]] <= 0.05)
    s = summarize(wrong, ("green", "yellow"))
    assert s["all"]["episodes"] == 16 == sum(r["episodes"] for r in s["per_target"].values())
    assert s["all"]["at_other_target"] == wrong["other"].mean()
