"""Physical sanity of the Fetch scene, stepped by MuJoCo's C engine through the shared core."""

import json
import os

import jax
import numpy as np
import pytest

from envs.fetch import GRIP_STEP
from envs.fetch import core as C
from envs.fetch import model as M
from envs.fetch.cengine import CEngineBatch
from envs.fetch.measure_grip_step import measure
from envs.fetch.schema import CLOSE, OPEN

UP, DOWN, PLUS_X = 4, 5, 0


@pytest.fixture(scope="module")
def batch():
    return CEngineBatch("pickandplace", 1)


def _start(batch, block_xy, grip):
    """Block resting at block_xy, gripper open at grip (at rest)."""
    _, state = batch.reset(jax.random.PRNGKey(0))
    qpos = np.asarray(batch.core.initial_qpos(np.asarray(block_xy, np.float32))).copy()
    qpos[M.QPOS_GRIP] = np.asarray(grip) - M.GRIP_HOME
    return batch.place(state, qpos[None], closed=[False])


def _run(batch, state, actions):
    key = jax.random.PRNGKey(1)
    for a in actions:
        key, k = jax.random.split(key)
        _, state, *_ = batch.step(k, state, np.array([a]))
    return state, jax.tree_util.tree_map(lambda x: np.asarray(x)[0], batch.predicates(state))


def test_open_gripper_passes_through_block_without_carrying_it(batch):
    bx, by = 1.30, 0.75
    state = _start(batch, (bx, by), (bx - 0.12, by, C.BLOCK_REST_Z + 0.005))
    state, p = _run(batch, state, [PLUS_X] * 16)  # sweep the open fingers across the block
    assert p["grip_pos"][0] > bx + 0.08  # the grip passed the block
    np.testing.assert_allclose(p["block_pos"], [bx, by, C.BLOCK_REST_Z], atol=0.005)
    # descend around the block with open fingers and rise again: the block stays on the table
    state = _start(batch, (bx, by), (bx, by, C.BLOCK_REST_Z + 0.1))
    state, p = _run(batch, state, [DOWN] * 8 + [UP] * 10)
    assert p["grip_pos"][2] > C.BLOCK_REST_Z + 0.1
    np.testing.assert_allclose(p["block_pos"], [bx, by, C.BLOCK_REST_Z], atol=0.005)
    assert not p["block_held"]


def test_closed_grasp_lifts_and_released_block_falls(batch):
    bx, by = 1.30, 0.75
    state = _start(batch, (bx, by), (bx, by, C.BLOCK_REST_Z + 0.005))
    state, p = _run(batch, state, [CLOSE] * 3)
    assert p["block_held"] and 0.04 <= p["finger_width"] <= 0.06
    state, p = _run(batch, state, [UP] * 15)
    assert p["block_pos"][2] > C.BLOCK_REST_Z + 0.2  # lifted about 0.25 m
    assert np.all(np.abs(p["block_pos"] - p["grip_pos"]) < 0.01)  # and still in the fingers
    state, p = _run(batch, state, [CLOSE] * 25)  # hold for a second: the block does not slip out
    assert p["block_held"] and abs(p["block_pos"][2] - p["grip_pos"][2]) < 0.01
    lifted = p["block_pos"][2]
    state, p = _run(batch, state, [OPEN] * 15)
    assert lifted > 0.6 and not p["block_held"]
    np.testing.assert_allclose(p["block_pos"][2], C.BLOCK_REST_Z, atol=0.003)  # back on the table
    assert np.all(np.abs(p["block_vel"]) < 0.05)


def test_grip_displacement_per_move_matches_recorded_measurement():
    """The mocap shift is exactly 0.025 m (test_core); the grip follows the soft weld by less.

    Tolerance: the recorded numbers (grip_step.json, which the symbolic model reads) must be
    reproduced to 0.2 mm, and lie between 50 % and 100 % of the commanded shift."""
    with open(os.path.join(os.path.dirname(C.__file__), "grip_step.json")) as f:
        recorded = json.load(f)
    fresh = measure()
    for key in ("first_move_min", "first_move_max", "steady_min", "steady_max", "grip_step"):
        assert abs(fresh[key] - recorded[key]) < 2e-4, key
    assert 0.5 * C.MOVE_STEP < fresh["first_move_min"] <= fresh["steady_max"] < C.MOVE_STEP
    assert fresh["steady_max"] - fresh["steady_min"] < 1e-3  # the same for all six directions
    assert GRIP_STEP == recorded["grip_step"]


def test_stochastic_variant_opens_a_closed_gripper_in_the_engine():
    n = 100
    b = CEngineBatch("pickandplace", n, stochastic=True)
    _, state = b.reset(jax.random.PRNGKey(2))
    key = jax.random.PRNGKey(3)
    closed_steps = replaced = 0
    for _ in range(20):
        key, k = jax.random.split(key)
        before = np.asarray(state.closed)
        _, state, _, _, _, info = b.step(k, state, np.full(n, CLOSE))
        rep = np.asarray(info["open_replaced"])
        assert not np.any(rep & ~before)
        assert not np.any(np.asarray(state.closed)[rep])  # the replaced action opened the gripper
        closed_steps += before.sum()
        replaced += rep.sum()
    rate = replaced / closed_steps
    # about 1900 closed steps: binomial sd 0.005; tolerance 0.025 (5 sd)
    assert abs(rate - C.STOCHASTIC_OPEN_PROB) < 0.025, rate
