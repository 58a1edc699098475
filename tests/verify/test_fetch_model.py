"""The symbolic Fetch model (verify/fetch_model.py) against the C-engine simulator, and its checks.

Independent truth: trajectories of envs/fetch on MuJoCo's C engine (scripted expert, and the expert
with pseudo-random actions mixed in); every consecutive pair of predicate states must be an allowed
successor under the model's one-step rules, and every state must satisfy its bounds and the
block_held definition.
"""

from __future__ import annotations

import numpy as np
import pytest
import z3

import envs.fetch  # noqa: F401  (registers the task spaces)
from mrbt_jax.logic import parse_formula
from mrbt_jax.schema import get_task_space
from verify import VerifyConfig, verify_spec
from verify import fetch_model as fm
from verify.specs import Checker, SubtaskFormulas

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


def test_noisy_trajectories_mostly_model_trajectories(checker):
    """With random actions mixed in, the block is dropped, pushed and thrown: every rule holds
    except the free-block slide bound right after a block lands with momentum (known limitation,
    docs/verification.md); that must stay rare."""
    from envs.fetch.expert import run_expert_cengine

    rec = run_expert_cengine("pickandplace2", 4, seed=1, record=True, policy=_noisy_expert())
    trans = _transitions(rec, stride=6)
    bad = []
    for pre, a, post in trans:
        v = checker.violations(pre, a, post)
        assert checker.state_violations(post) == []
        if v:
            bad.append(v)
    for v in bad:
        assert all("b0_1 - b0_0" in r or "b1_1 - b1_0" in r for r in v), v  # only the x/y slide rule
    assert len(bad) <= max(1, len(trans) // 100)


def test_a_wrong_step_is_rejected(checker):
    pre = {"grip_pos": np.array(fm.HOME), "block_pos": np.array([1.25, 0.65, 0.425]), "finger_width": 0.1,
           "gripper_closed": False, "block_held": False}
    good = dict(pre, grip_pos=np.array(fm.HOME) + [0.0166, 0, 0])
    assert checker.violations(pre, 0, good) == []
    assert checker.violations(pre, 0, dict(pre, grip_pos=np.array(fm.HOME) + [0.025, 0, 0]))  # commanded, not real
    assert checker.violations(pre, 1, good)  # wrong direction
    assert checker.violations(pre, 0, dict(good, block_pos=np.array([1.25, 0.65, 0.45])))  # block rises by itself
    assert checker.violations(pre, 0, dict(good, gripper_closed=True))  # a move does not close


def _goal_checker(name, formula, horizon=6):
    space = get_task_space(name)
    m = fm.make_model(name, horizon=horizon)
    sub = SubtaskFormulas("const", parse_formula(formula, space), parse_formula(formula, space))
    return Checker(m, [sub], n_distinct=3)


def test_constant_true_fails_nontriviality():
    c = _goal_checker("pickandplace", "abs(grip_pos[0] - grip_pos[0]) <= 0.0")
    assert c.run("completion_nontriviality", 0, 30.0).verdict == "fail"
    assert c.run("proximity_nontriviality", 0, 30.0).verdict == "fail"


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


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pickandplace", "pickandplace2"])
def test_shipped_specs(name):
    report = verify_spec(f"experiments/specs/{name}.yaml", VerifyConfig(timeout_s=60.0))
    got = {(r.spec, r.subtask): r.verdict for r in report.results}
    # see docs/verification.md (Fetch): the model finds real counterexamples for the shipped specs
    assert got[("completion_nontriviality", 0)] == "pass"
    assert got[("maximal_reward", None)] == "pass"
    for r in report.failures:
        assert r.counterexample is not None or r.debug_prompt
