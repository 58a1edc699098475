"""Engine-neutral parts of the Fetch task spaces: schema, sampling, observation, predicates, actions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.fetch import core as C
from envs.fetch import model as M
from envs.fetch.schema import ACTIONS, CLOSE, OPEN
from mrbt_jax.logic import evaluate, parse_formula


def test_task_spaces_registered():
    pp, pp2 = envs.task_space("pickandplace"), envs.task_space("pickandplace2")
    assert pp.actions == pp2.actions == ("+x", "-x", "+y", "-y", "+z", "-z", "open", "close")
    assert dict(pp.task_vars) == {} and dict(pp2.task_vars) == {"target_color": "target"}
    assert pp.schema.domain("target").values == ("green",)
    assert pp2.schema.domain("target").values == ("green", "yellow")
    for ts in (pp, pp2):
        parse_formula(ts.goal, ts)


def test_model_layout_matches_constants():
    M.check_layout(M.load_model())


def _state(core, qpos, targets, target_index=0, closed=False, qvel=None):
    qvel = np.zeros(M.NV) if qvel is None else qvel
    return C.FetchState(physics=C.Physics(qpos=jnp.asarray(qpos, jnp.float32), qvel=jnp.asarray(qvel, jnp.float32)),
                        targets=jnp.asarray(targets, jnp.float32), target_index=jnp.int32(target_index),
                        closed=jnp.asarray(closed), time=jnp.int32(0))


@pytest.mark.parametrize("name", ["pickandplace", "pickandplace2"])
def test_sampling_follows_fetch_rules(name):
    core = C.core_for(name)
    targets, index, block_xy = jax.vmap(core.sample)(jax.random.split(jax.random.PRNGKey(0), 4000))
    targets, index, block_xy = map(np.asarray, (targets, index, block_xy))
    home = M.GRIP_HOME
    assert targets.shape == (4000, core.num_targets, 3)
    assert np.all(np.abs(targets[..., :2] - home[:2]) <= C.SAMPLE_RANGE + 1e-6)
    assert np.all(np.abs(block_xy - home[:2]) <= C.SAMPLE_RANGE + 1e-6)
    assert np.all(np.linalg.norm(block_xy - home[:2], axis=-1) >= C.MIN_BLOCK_GRIP_DIST)
    # horizontal distance, as the original's _reset_sim (a lifted target may hang above the block's disc)
    assert np.all(np.linalg.norm(targets[..., :2] - block_xy[:, None], axis=-1) >= C.MIN_BLOCK_TARGET_DIST)
    lifted = targets[..., 2] > C.BLOCK_REST_Z + 1e-6
    assert abs(lifted.mean() - 0.5) < 0.03  # 4000 draws: 4 sigma
    assert np.all(targets[..., 2] <= C.BLOCK_REST_Z + C.TARGET_LIFT_MAX + 1e-6)
    if core.num_targets == 1:
        assert np.all(index == 0)
    else:
        assert abs((index == 1).mean() - 0.5) < 0.03


def test_observation_layout_and_block_velocity_entries():
    core = C.core_for("pickandplace2")
    rng = np.random.default_rng(0)
    qpos = core.initial_qpos(jnp.array([1.30, 0.80]))
    quat = rng.normal(size=4)
    qpos = np.asarray(qpos).copy()
    qpos[M.QPOS_BLOCK_QUAT] = quat / np.linalg.norm(quat)
    qpos[M.QPOS_GRIP] = [0.01, -0.02, 0.03]
    qvel = rng.normal(size=M.NV)
    targets = np.array([[1.2, 0.7, 0.425], [1.4, 0.8, 0.6]])
    st = _state(core, qpos, targets, target_index=1, qvel=qvel)
    obs = core.observation(st)
    vec = np.asarray(obs["state"])
    assert vec.shape == (25 + 6,) and vec.dtype == np.float32
    grip = M.GRIP_HOME + qpos[M.QPOS_GRIP]
    np.testing.assert_allclose(vec[0:3], grip, atol=1e-6)
    np.testing.assert_allclose(vec[3:6], qpos[0:3], atol=1e-6)
    np.testing.assert_allclose(vec[6:9], qpos[0:3] - grip, atol=1e-6)
    np.testing.assert_allclose(vec[9:11], qpos[M.QPOS_FINGERS], atol=1e-6)
    # block velocity relative to the grip, times dt (the original read the wrong entries here)
    np.testing.assert_allclose(vec[14:17], (qvel[0:3] - qvel[6:9]) * C.DT, atol=1e-6)
    np.testing.assert_allclose(vec[20:23], qvel[6:9] * C.DT, atol=1e-6)
    np.testing.assert_allclose(vec[23:25], qvel[9:11] * C.DT, atol=1e-6)
    np.testing.assert_allclose(vec[25:], targets.reshape(-1), atol=1e-6)
    # the predicates' block velocity is the absolute one, recoverable from the observation
    preds = core.predicates(st)
    np.testing.assert_allclose((vec[14:17] + vec[20:23]) / C.DT, preds["block_vel"], atol=1e-5)
    words = [C.MISSION_VOCAB[i] for i in np.asarray(obs["mission"]) if i]
    assert " ".join(words) == "pick up and move the block to the yellow target location"


@pytest.mark.parametrize("target_index", [0, 1])
def test_goal_obs_appends_the_mission_target(target_index):
    """goal_obs keeps the paper's 31 values and appends the position of the target the mission
    names (the one the success test measures against), not of the other one."""
    plain, with_goal = C.core_for("pickandplace2"), C.core_for("pickandplace2", goal_obs=True)
    assert (plain.obs_size, with_goal.obs_size) == (31, 34)
    qpos = np.asarray(plain.initial_qpos(jnp.array([1.30, 0.80])))
    targets = np.array([[1.2, 0.7, 0.425], [1.4, 0.8, 0.6]])
    a = np.asarray(plain.observation(_state(plain, qpos, targets, target_index))["state"])
    b = np.asarray(with_goal.observation(_state(with_goal, qpos, targets, target_index))["state"])
    assert b.shape == (34,)
    np.testing.assert_array_equal(b[:31], a)
    np.testing.assert_allclose(b[31:], targets[target_index], atol=1e-6)


def test_goal_obs_through_envs_make():
    import envs

    env = envs.make("pickandplace2", engine="c", goal_obs=True)
    obs, state = env.reset(jax.random.PRNGKey(3))
    assert obs["state"].shape == (34,) and "goal_obs=True" in repr(env)
    np.testing.assert_allclose(obs["state"][31:], state.targets[state.target_index])
    with pytest.raises(ValueError, match="goal_obs='yes'"):
        envs.make("pickandplace2", engine="c", goal_obs="yes")


def test_euler_and_angular_velocity_against_mujoco():
    import mujoco

    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        mat = mat.reshape(3, 3)
        w = rng.normal(size=3)
        np.testing.assert_allclose(C.quat_rotate(jnp.asarray(q), jnp.asarray(w)), mat @ w, atol=1e-5)
        r, p, y = np.asarray(C.quat_to_euler(jnp.asarray(q)))
        rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
        ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
        rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
        np.testing.assert_allclose(rz @ ry @ rx, mat, atol=1e-5)


def test_predicates_match_schema_and_goal_formula():
    for name in ("pickandplace", "pickandplace2"):
        core = C.core_for(name)
        schema = core.task_space.schema
        st = core.initial_state(jax.random.PRNGKey(3), C.Physics)
        preds = core.predicates(st)
        assert set(preds) == {p.name for p in schema.predicates}
        for p in schema.predicates:
            assert preds[p.name].shape == schema.shape(p), p.name
            assert preds[p.name].dtype == (jnp.bool_ if p.kind == "bool" else jnp.float32), p.name
        # success == the goal formula in plain Python, on and off the target
        goal = parse_formula(core.task_space.goal, core.task_space)
        for offset, expect in ((0.049, True), (0.051, False), (-0.049, True)):
            qpos = np.asarray(st.physics.qpos).copy()
            target = np.asarray(st.targets)[int(st.target_index)]
            qpos[0:3] = target + np.array([0.0, offset, -0.02])
            s2 = st.replace(physics=C.Physics(qpos=jnp.asarray(qpos), qvel=st.physics.qvel))
            got = bool(core.success(s2))
            py = evaluate(goal, {k: np.asarray(v) for k, v in core.predicates(s2).items()},
                          {k: int(v) for k, v in core.task(s2).items()})
            assert got == py == expect, (name, offset)


def test_block_held_geometry():
    core = C.core_for("pickandplace")
    qpos = np.asarray(core.initial_qpos(jnp.array([1.34193, 0.74910]))).copy()
    qpos[M.QPOS_GRIP] = [0.0, 0.0, C.BLOCK_REST_Z - M.GRIP_HOME[2]]
    qpos[M.QPOS_FINGERS] = 0.025
    tg = [[1.2, 0.7, 0.425]]
    assert bool(core.predicates(_state(core, qpos, tg, closed=True))["block_held"])
    assert not bool(core.predicates(_state(core, qpos, tg, closed=False))["block_held"])  # open command
    qpos[M.QPOS_FINGERS] = 0.0  # closed on nothing
    assert not bool(core.predicates(_state(core, qpos, tg, closed=True))["block_held"])


def test_actions_decode_to_mocap_shift_and_persistent_gripper():
    core = C.core_for("pickandplace")
    st = core.initial_state(jax.random.PRNGKey(0), C.Physics)
    params = C.FetchParams()
    grip = np.asarray(C.grip_pos(st.physics.qpos))
    for a in range(6):
        cmd = core.command(jax.random.PRNGKey(1), st, a, params)
        shift = np.asarray(cmd.mocap_pos[M.MOCAP_GRIP]) - grip
        expect = np.zeros(3)
        expect[a // 2] = 0.025 * (1 if a % 2 == 0 else -1)
        np.testing.assert_allclose(shift, expect, atol=1e-6)
        assert not bool(cmd.closed)
    closed = core.command(jax.random.PRNGKey(1), st, CLOSE, params)
    assert bool(closed.closed) and np.all(np.asarray(closed.ctrl) == C.FINGER_CLOSED_CTRL)
    st_closed = st.replace(closed=jnp.array(True))
    for a in range(6):  # moves keep the closed command
        assert bool(core.command(jax.random.PRNGKey(1), st_closed, a, params).closed)
    assert not bool(core.command(jax.random.PRNGKey(1), st_closed, OPEN, params).closed)
    with pytest.raises(ValueError, match="Fetch action"):
        core.command(jax.random.PRNGKey(1), st, len(ACTIONS), params)


def test_workspace_clip():
    core = C.core_for("pickandplace")
    st = core.initial_state(jax.random.PRNGKey(0), C.Physics)
    qpos = np.asarray(st.physics.qpos).copy()
    qpos[M.QPOS_GRIP] = C.WORKSPACE_HIGH - M.GRIP_HOME
    st = st.replace(physics=C.Physics(qpos=jnp.asarray(qpos), qvel=st.physics.qvel))
    cmd = core.command(jax.random.PRNGKey(0), st, 0, C.FetchParams())  # +x at the +x limit
    np.testing.assert_allclose(cmd.mocap_pos[M.MOCAP_GRIP], C.WORKSPACE_HIGH, atol=1e-6)


def test_stochastic_open_rate():
    core = C.core_for("pickandplace")
    st = core.initial_state(jax.random.PRNGKey(0), C.Physics).replace(closed=jnp.array(True))
    n = 40000
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    actions = jax.random.randint(jax.random.PRNGKey(8), (n,), 0, 8)
    stoch = C.FetchParams(open_prob=C.STOCHASTIC_OPEN_PROB)
    cmd = jax.vmap(core.command, in_axes=(0, None, 0, None))(keys, st, actions, stoch)
    replaced = np.asarray(cmd.open_replaced)
    # binomial(40000, 0.05): sd 0.0011; tolerance 0.005 is 4.6 sd
    assert abs(replaced.mean() - 0.05) < 0.005
    assert np.all(np.asarray(cmd.action)[replaced] == OPEN) and not np.any(np.asarray(cmd.closed)[replaced])
    # never while open, never in the deterministic variant
    cmd_open = jax.vmap(core.command, in_axes=(0, None, 0, None))(keys, st.replace(closed=jnp.array(False)),
                                                                  actions, stoch)
    assert not np.any(np.asarray(cmd_open.open_replaced))
    det = jax.vmap(core.command, in_axes=(0, None, 0, None))(keys, st, actions, C.FetchParams())
    assert not np.any(np.asarray(det.open_replaced))
