"""Rendering Fetch states to RGB and writing a rollout GIF (skipped without an OpenGL backend)."""

import os

import jax
import numpy as np
import pytest

from envs.fetch import core as C
from envs.fetch.render import render_arrays, render_state, renderer_available, rollout_gif

_ok, _why = renderer_available()
pytestmark = pytest.mark.skipif(not _ok, reason=f"no MuJoCo OpenGL backend (try MUJOCO_GL=egl): {_why}")


def test_render_state_shows_block_and_changes_with_it():
    core = C.core_for("pickandplace2")
    state = core.initial_state(jax.random.PRNGKey(0), C.Physics)
    frame = render_state(state, 120, 160)
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 5
    qpos = np.asarray(state.physics.qpos).copy()
    qpos[0:3] += [0.0, 0.1, 0.2]  # lift and shift the block
    moved = render_arrays(qpos, state.targets, 120, 160)
    assert np.abs(moved.astype(int) - frame.astype(int)).sum() > 1000


def test_rollout_gif(tmp_path):
    import imageio.v2 as imageio

    path = rollout_gif(os.path.join(tmp_path, "pp.gif"), "pickandplace", seed=0, max_steps=12, height=64, width=80)
    frames = imageio.mimread(path)
    assert len(frames) == 13 and frames[0].shape[:2] == (64, 80)
