"""The symbolic Fetch model (verify/fetch_model.py) against the C-engine simulator, and its checks.

Independent truth: trajectories of envs/fetch on MuJoCo's C engine (scripted expert, and the expert
with pseudo-random actions mixed in); every consecutive pair of predicate states must be an allowed
successor under the model's one-step rules, and every state must satisfy its bounds and the
block_held definition. The specifications themselves are tested in test_fetch_specs.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import z3

import envs.fetch  # noqa: F401  (registers the task spaces)
from verify import fetch_model as fm

KEYS = ["grip_pos", "block_pos", "finger_width", "gripper_closed", "block_held"]


def _noisy_expert():
    import jax.numpy as jnp

    from envs.fetch.expert import expert_policy

    def policy(preds, task):
        a = expert_policy(preds, task)
        # a pure, state-derived pseudo-random substitution (30 %) so the policy stays jittable
        h = jnp.abs(jnp.sin(jnp.sum(preds["grip_pos"]) * 12345.678 + preds["block_pos"][0] * 777.7))
        return jnp.where(h * 10 % 1.0 < 0.3, (h * 1000).astype(jnp.int32) % 8, a).astype(jnp.int32)

    return policy


def _transitions(rec, limit=None, stride=1):
    P = {k: rec["predicates"][k] for k in KEYS}
    a, done = rec["actions"], rec["done"]
    out = []
    for e in range(a.shape[1]):
        for t in range(0, a.shape[0], stride):
            if t > 0 and done[t - 1, e]:
                break
            out.append(({k: P[k][t, e] for k in KEYS}, int(a[t, e]), {k: P[k][t + 1, e] for k in KEYS}))
    return out[:limit] if limit else out


@pytest.fixture(scope="module")
def checker():
    return fm.StepChecker("pickandplace2")


def test_expert_trajectories_are_model_trajectories(checker):
    from envs.fetch.expert import run_expert_cengine

    rec = run_expert_cengine("pickandplace2", 4, seed=3, record=True)
    assert rec["success"].all()
    trans = _transitions(rec, stride=5)
    assert len(trans) > 25
    for pre, a, post in trans:
        assert checker.violations(pre, a, post) == [], (pre, a, post)
        assert checker.state_violations(post) == []
    # the reset state is a model reset: grip home, open, block on the table
    p0 = {k: rec["predicates"][k][0, 0] for k in KEYS}
    np.testing.assert_allclose(p0["grip_pos"], fm.HOME, atol=1e-6)
    assert not p0["gripper_closed"] and abs(p0["finger_width"] - fm.W_OPEN) < 1e-3


def test_noisy_trajectories_are_model_trajectories(checker):
    """With random actions mixed in, blocks are pushed, dropped, thrown and knocked off the table;
    every transition must still be a model transition (the tolerances were calibrated on 8,151
    transitions of 160 such episodes, docs/verification.md; these are fresh seeds)."""
    from envs.fetch.expert import run_expert_cengine

    rec = run_expert_cengine("pickandplace2", 6, seed=1, record=True, policy=_noisy_expert())
    trans = _transitions(rec, stride=2)
    assert len(trans) > 150
    for pre, a, post in trans:
        assert checker.violations(pre, a, post) == [], (pre, a, post)
        assert checker.state_violations(post) == []
    assert not rec["success"].all()  # the noise matters


def test_a_wrong_step_is_rejected(checker):
    pre = {"grip_pos": np.array(fm.HOME), "block_pos": np.array([1.25, 0.65, 0.425]), "finger_width": 0.1,
           "gripper_closed": False, "block_held": False}
    good = dict(pre, grip_pos=np.array(fm.HOME) + [0.0166, 0, 0])
    assert checker.violations(pre, 0, good) == []
    assert checker.violations(pre, 0, dict(pre, grip_pos=np.array(fm.HOME) + [0.025, 0, 0]))  # commanded, not real
    assert checker.violations(pre, 1, good)  # wrong direction
    assert checker.violations(pre, 0, dict(good, block_pos=np.array([1.25, 0.65, 0.45])))  # block rises by itself
    assert checker.violations(pre, 0, dict(good, gripper_closed=True))  # a move does not close
    # a free block next to closed fingers rises at most RISE_SQ (0.02) per step, not 0.06 (old push zone)
    near = dict(pre, grip_pos=np.array([1.25, 0.65, 0.43]), gripper_closed=True, finger_width=0.07)
    up = dict(near, grip_pos=np.array([1.25, 0.65, 0.43 + 0.0166]), finger_width=0.062)  # closing, not held yet
    assert checker.violations(near, 4, dict(up, block_pos=np.array([1.25, 0.65, 0.425 + 0.015]))) == []
    assert checker.violations(near, 4, dict(up, block_pos=np.array([1.25, 0.65, 0.425 + 0.03])))
    # ... and with open fingers it does not rise off the table at all
    up_open = dict(up, gripper_closed=False, finger_width=0.1)
    assert checker.violations(dict(near, gripper_closed=False, finger_width=0.1), 4,
                              dict(up_open, block_pos=np.array([1.25, 0.65, 0.425 + 0.015])))
    # a grasp does not start on a block that jumps into the fingers
    grab = dict(near, block_pos=np.array([1.25, 0.65 + 0.03, 0.425]))
    held = dict(near, block_pos=np.array([1.25, 0.65, 0.425]), finger_width=0.05, block_held=True)
    assert checker.violations(grab, 7, held)
    assert checker.violations(dict(grab, block_pos=np.array([1.25, 0.65 + 0.015, 0.425])), 7, held) == []
    # a free block falls at most FALL_MAX (0.15 m) per step
    air = dict(pre, block_pos=np.array([1.25, 0.65, 0.7]))
    assert checker.violations(air, 0, dict(good, block_pos=np.array([1.25, 0.65, 0.58]))) == []
    assert checker.violations(air, 0, dict(good, block_pos=np.array([1.25, 0.65, 0.5])))


def test_reset_covers_both_targets_and_starts_open():
    m = fm.make_model("pickandplace2", horizon=2)
    s = z3.Solver()
    s.add(m.constraints)
    for colour in (0, 1):
        s.push()
        s.add(m.task_vars["target_color"] == colour)
        assert s.check() == z3.sat
        s.pop()
    s.add(m.states[0].closed)
    assert s.check() == z3.unsat  # the simulator starts open
