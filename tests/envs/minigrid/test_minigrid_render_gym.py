"""Rendering, the registry and the gymnasium adapters."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from minigrid.envs.lockedroom import LockedRoomEnv

import envs
from envs.gym_adapter import GymEnv, GymVectorEnv
from envs.minigrid.farama import state_from_farama
from envs.minigrid.render import render_rgb, render_rgb_jax, render_text, rollout_gif


def test_text_rendering_matches_farama_pprint():
    """Farama's pprint_grid and ours name the same object in every cell (symbols mapped)."""
    env = envs.make("lockedroom")
    for seed in range(3):
        fenv = LockedRoomEnv()
        fenv.reset(seed=seed)
        ours = render_text(state_from_farama(env, fenv), legend=False).splitlines()[:19]
        theirs = fenv.unwrapped.pprint_grid().splitlines()
        for y, (a, b) in enumerate(zip(ours, theirs)):
            for x in range(19):
                o, t = a[2 * x:2 * x + 2], b[2 * x:2 * x + 2]
                want = {"WG": "##", "__": "_"}.get(t, t if t in ("  ", ">>", "VV", "<<", "^^") else t[0] + t[1].lower())
                if t == "VV":
                    want = "vv"
                if t.startswith("__"):
                    want = o if o.startswith("_") else "__"
                if want[1:] == "g" and t[0] == "G":
                    want = "Gg"
                assert o == want or (t[1:] == "G" and o == t[0] + "e"), (seed, x, y, o, t)


def test_rgb_frames_numpy_and_jit_agree():
    env = envs.make("dronesupplier")
    st = jax.vmap(env.generate)(jax.random.split(jax.random.key(0), 3))
    frames = jax.jit(jax.vmap(render_rgb_jax))(st)
    for i in range(3):
        s = jax.tree.map(lambda x: x[i], st)
        a = render_rgb(s)
        assert a.shape == (24 * 16, 24 * 16, 3) and a.dtype == np.uint8
        np.testing.assert_array_equal(a, np.asarray(frames[i]))
        ax, ay = (int(v) for v in s.agent_pos)
        tile = a[ay * 16:(ay + 1) * 16, ax * 16:(ax + 1) * 16]
        assert np.any((tile[..., 0] > 200) & (tile[..., 1] < 80))  # the red agent triangle
        np.testing.assert_array_equal(a[4, 4], [100, 100, 100])  # grey outer wall (not highlighted)


def test_rollout_gif(tmp_path):
    import imageio.v2 as imageio

    env = envs.make("doorkey", size=5)
    # consecutive frames differ (a GIF merges equal ones)
    n = rollout_gif(env, tmp_path / "r.gif", jax.random.key(0), actions=[0, 0, 0, 1, 1], tile_size=8)
    frames = imageio.mimread(tmp_path / "r.gif")
    assert n == 5 and len(frames) == 6 and frames[0].shape[:2] == (40, 40)


def test_registry():
    assert envs.make("doorkey").task_space.name == "doorkey" and envs.make("doorkey").max_steps == 500
    small = envs.make("doorkey", size=6)
    assert small.task_space.name == "doorkey-6x6" and small.max_steps == 360
    assert small.task_space.schema.predicate("agent_pos").high == 5
    assert envs.make("lockedroom", stochastic=True).default_params.drop_prob > 0
    assert envs.make("dronesupplier").max_steps == 500 and envs.make("lockedroom").max_steps == 190
    with pytest.raises(KeyError, match="known"):
        envs.make("doorkeyy")
    with pytest.raises(TypeError, match="unexpected keyword"):
        envs.make("lockedroom", size=6)
    with pytest.raises(ValueError, match="5..16"):
        envs.make("doorkey", size=17)


def test_gym_env_follows_the_jax_env():
    jenv = envs.make("doorkey", size=5)
    g = GymEnv(jenv, render_mode="ansi")
    check_env(g, skip_render_check=True)
    obs, _ = g.reset(seed=3)
    assert g.observation_space.contains(obs)
    k = jax.random.split(jax.random.key(3))[1]
    _, state = jenv.reset(k, jenv.default_params)
    np.testing.assert_array_equal(np.asarray(g.state.grid), np.asarray(state.grid))
    assert g.action_masks().tolist() == [True] * 7
    obs, r, term, trunc, info = g.step(2)
    assert isinstance(r, float) and "success" in info
    assert "step 1" in g.render()


class _MaskedEnv:
    """Stands in for the MRBT wrapper: adds obs["action_mask"] (only left/right allowed)."""

    def __init__(self, env):
        self.env, self.default_params, self.num_actions = env, env.default_params, env.num_actions
        self.codec = env.codec

    def _mask(self, obs):
        return dict(obs, action_mask=jnp.array([True, True] + [False] * 5))

    def reset(self, key, params):
        obs, s = self.env.reset(key, params)
        return self._mask(obs), s

    def step(self, key, s, a, params):
        obs, s, r, te, tr, info = self.env.step(key, s, a, params)
        return self._mask(obs), s, r, te, tr, info


def test_action_masks_read_the_observation():
    g = GymEnv(_MaskedEnv(envs.make("doorkey", size=5)))
    g.reset(seed=0)
    assert g.action_masks().tolist() == [True, True] + [False] * 5
    v = GymVectorEnv(_MaskedEnv(envs.make("doorkey", size=5)), num_envs=3)
    v.reset(seed=0)
    assert v.action_masks().shape == (3, 7) and not v.action_masks()[:, 2:].any()


def test_vector_env_autoresets_in_the_same_step():
    jenv = envs.make("doorkey", size=5, max_steps=4)
    v = GymVectorEnv(jenv, num_envs=4, seed=1)
    obs, _ = v.reset(seed=1)
    assert obs["image"].shape == (4, 7, 7, 3) and v.observation_space.contains(obs)
    for t in range(4):
        obs, r, term, trunc, info = v.step(np.zeros(4, np.int64))
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert np.all(np.asarray(v._states.step_count) == 0)  # reset in the same step
