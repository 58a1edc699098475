"""Drop-in gymnasium use: observation modes, action checks and gymnasium's vector conventions,
tested with gymnasium's own checker, SyncVectorEnv and vector wrappers; sb3-contrib where installed."""

import importlib.util

import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers.vector import RecordEpisodeStatistics

from envs.gym_adapter import OBS_MODES, GymEnv, GymVectorEnv, _jitted, make

HAS_SB3 = importlib.util.find_spec("sb3_contrib") is not None


@pytest.fixture(scope="module")
def mrbt_env():
    """DoorKey-5x5 with its MRBT (reward and mask): adapters over this one object share compiles."""
    return make("doorkey", size=5).env


def _params(env, max_steps):
    return env.default_params.replace(max_steps=jnp.int32(max_steps))


@pytest.fixture(scope="module")
def gym_envs(mrbt_env):
    return {m: GymEnv(mrbt_env, obs_mode=m) for m in OBS_MODES}


@pytest.mark.parametrize("mode", OBS_MODES)
def test_check_env_passes_in_every_obs_mode(gym_envs, mode):
    env = gym_envs[mode]
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_masks().dtype == np.bool_ and env.action_masks().shape == (7,)
    assert env.metadata["render_fps"] > 0


def test_obs_modes_are_what_sb3_stock_policies_take(gym_envs):
    flat = gym_envs["flat"].observation_space
    assert isinstance(flat, spaces.Box) and flat.dtype == np.float32 and flat.shape == (147 + 4 + 13,)
    multi = gym_envs["multi"].observation_space
    assert set(multi.spaces) == {"image", "direction", "mission"}  # no action_mask: action_masks() has it
    # SB3 sends uint8 HxWxC Boxes to NatureCNN (needs 36x36); a float32 image is flattened instead
    assert multi["image"].dtype == np.float32 and multi["image"].shape == (7, 7, 3)
    env = gym_envs["flat"]
    obs, _ = env.reset(seed=4)
    d, _ = gym_envs["dict"].reset(seed=4)
    # the Dict space's key order: direction (one-hot), image, mission
    np.testing.assert_array_equal(obs[:4], np.eye(4)[d["direction"]])
    np.testing.assert_array_equal(obs[4:151], d["image"].ravel())
    np.testing.assert_array_equal(obs[151:], d["mission"])
    assert gym_envs["dict"].action_masks().tolist() == env.action_masks().tolist()


@pytest.mark.parametrize("bad", [3.7, "2", True, np.bool_(True), np.float32(1.0), np.array([1]), np.array(1.0), None])
def test_gym_env_refuses_non_integer_actions(gym_envs, bad):
    env = gym_envs["dict"]
    env.reset(seed=0)
    with pytest.raises(TypeError, match="integer"):
        env.step(bad)


def test_gym_env_range_checks_and_takes_numpy_ints(gym_envs):
    env = gym_envs["dict"]
    env.reset(seed=0)
    for bad in (-1, 7, np.int64(9)):
        with pytest.raises(ValueError, match="outside"):
            env.step(bad)
    for ok in (2, np.int64(1), np.array(0), np.uint8(2)):
        env.step(ok)


def _vec(env, n=3, max_steps=3, obs_mode="dict", render_mode=None):
    return GymVectorEnv(env, n, obs_mode=obs_mode, seed=1, params=_params(env, max_steps), render_mode=render_mode)


def _layout(info):
    """Keys and mask values of a vector info, recursively (values differ between envs)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = _layout(v)
        elif k.startswith("_"):
            out[k] = np.asarray(v).tolist()
        elif k == "final_obs":
            out[k] = [o is None for o in v]
    return out


def test_vector_info_layout_matches_gymnasiums_sync_vector_env(mrbt_env):
    """Same-step autoreset as gymnasium's SyncVectorEnv(SAME_STEP) lays it out over GymEnv copies:
    final_obs object array, final_info with `_key` masks, top-level keys masked off where reset."""
    ours = _vec(mrbt_env)
    ref = SyncVectorEnv([lambda: GymEnv(mrbt_env, params=_params(mrbt_env, 3)) for _ in range(3)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    assert ours.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert ours.metadata["render_fps"] > 0
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.observation_space == ref.observation_space and ours.action_space == ref.action_space
    o1, _ = ours.reset(seed=0)
    o2, _ = ref.reset(seed=0)
    assert ours.observation_space.contains(o1) and ref.observation_space.contains(o2)
    acts = np.array([0, 1, 0])
    for t in range(3):
        s1, s2 = ours.step(acts), ref.step(acts)
        assert _layout(s1[4]) == _layout(s2[4]), t
        for a, b in zip(s1[:4], s2[:4]):
            a, b = np.asarray(a), np.asarray(b)
            assert (a.shape, a.dtype) == (b.shape, b.dtype)
    info = s1[4]
    assert info["_final_obs"].all() and ours.single_observation_space.contains(info["final_obs"][0])
    assert info["final_info"]["success"].shape == (3,) and "success" not in info  # all were reset


def test_vector_env_with_gymnasium_wrappers_and_partial_resets(mrbt_env):
    env = RecordEpisodeStatistics(_vec(mrbt_env, max_steps=4, obs_mode="flat"))
    env.reset(seed=0)
    for _ in range(4):
        obs, r, term, trunc, info = env.step(np.array([2, 2, 2]))
    assert trunc.all() and info["episode"]["l"].tolist() == [4, 4, 4]  # same-step mode: 4 steps, not 3
    assert obs.shape == (3, 164) and obs.dtype == np.float32
    v = _vec(mrbt_env, max_steps=50, render_mode="rgb_array")
    v.reset(seed=0)
    frames = v.render()
    assert len(frames) == 3 and frames[0].shape == (80, 80, 3) and frames[0].dtype == np.uint8
    # toggle in front of nothing never ends an episode; a done env is reset while others go on
    steps = np.asarray(v._states.env_state.step_count)
    assert steps.tolist() == [0, 0, 0]
    _, _, term, trunc, info = v.step(np.array([5, 5, 5]))
    assert not (term | trunc).any() and "final_obs" not in info and info["_success"].all()
    # every adapter over this env (obs modes, params, action dtypes) ran one compiled vector step
    assert _jitted(mrbt_env)["vector_step"]._cache_size() == 1


@pytest.mark.parametrize("bad", [np.array([0, 1, 7]), np.array([-1, 0, 0]), np.array([0, 1]),
                                 np.array([0.0, 1.0, 2.0]), np.array([True, False, True])])
def test_vector_step_checks_actions(mrbt_env, bad):
    v = _vec(mrbt_env)
    v.reset(seed=0)
    with pytest.raises((TypeError, ValueError), match="actions|integers"):
        v.step(bad)
    v.step(np.array([0, 1, 2], np.uint8))  # any integer dtype in range


@pytest.mark.skipif(not HAS_SB3, reason="sb3-contrib not installed (pip install -e .[sb3])")
@pytest.mark.parametrize("mode,policy", [("flat", "MlpPolicy"), ("multi", "MultiInputPolicy")])
def test_maskable_ppo_takes_the_env_out_of_the_box(mrbt_env, mode, policy):
    from sb3_contrib import MaskablePPO
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from envs.sb3_vec_env import SB3VecEnv

    env = GymEnv(mrbt_env, obs_mode=mode)
    sb3_check_env(env, warn=False)
    model = MaskablePPO(policy, env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.learn(64)
    venv = SB3VecEnv(_vec(mrbt_env, max_steps=8, obs_mode=mode))
    model = MaskablePPO(policy, venv, n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.learn(32)
    assert get_action_masks(venv).shape == (3, 7)
    obs = venv.reset()
    for _ in range(8):
        obs, r, dones, infos = venv.step(np.array([0, 1, 0]))
    assert dones.all() and all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_SB3, reason="sb3-contrib not installed (pip install -e .[sb3])")
def test_maskable_ppo_learns_doorkey_with_mrbt_masks():
    """MaskablePPO (stock MlpPolicy) through SB3VecEnv(GymVectorEnv) on DoorKey-5x5 with the MRBT's
    reward and masks and a 20-step limit: success rises from about 0 to most episodes in 24k steps
    (seen: 0.00 before, 0.80 after; a few minutes on two busy CPU cores)."""
    import torch
    from sb3_contrib import MaskablePPO

    from envs.sb3_vec_env import SB3VecEnv

    torch.set_num_threads(1)

    def success_rate(model, steps=200):
        v = make("doorkey", size=5, max_steps=20, obs_mode="flat", num_envs=16, seed=123)
        obs, _ = v.reset(seed=123)
        episodes = successes = 0
        for _ in range(steps):
            a, _ = model.predict(obs, action_masks=v.action_masks())
            obs, _, _, _, info = v.step(a)
            if "final_info" in info:
                done = info["_final_info"]
                episodes += int(done.sum())
                successes += int(info["final_info"]["success"][done].sum())
        return successes / max(episodes, 1)

    venv = SB3VecEnv(make("doorkey", size=5, max_steps=20, obs_mode="flat", num_envs=8))
    model = MaskablePPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=4, seed=0)
    before = success_rate(model)
    model.learn(24_576)
    after = success_rate(model)
    assert before < 0.2 and after > 0.5, (before, after)
