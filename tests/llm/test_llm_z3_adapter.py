"""The loop's verifier interface over the real `verify.verify_spec` (small horizons: fast)."""

import pytest

from llm.verifier import PartialSpec, Z3Verifier, as_verifiable
from mrbt_jax.spec import Spec
from tests.llm.fakes import FORMULAS, PSI1_WRONG, SUBTASKS

try:
    from verify import verify_spec  # noqa: F401

    HAVE_Z3_VERIFIER = True
except ImportError:  # pragma: no cover
    HAVE_Z3_VERIFIER = False

needs_verifier = pytest.mark.skipif(not HAVE_Z3_VERIFIER, reason="verify.verify_spec is not available")


def partial(completion, proximity=None):
    sub = {"name": "open key-room door", "completion": completion}
    if proximity is not None:
        sub["proximity"] = proximity
    return {"format": "mrbt-spec/1", "task_space": "lockedroom", "subtasks": [sub]}


def test_partial_and_complete_specs_are_handed_over_as_they_are():
    p = as_verifiable(partial(PSI1_WRONG))
    assert isinstance(p, PartialSpec) and p.subtasks[0].proximity is None  # no placeholder formula
    full = {"format": "mrbt-spec/1", "task_space": "lockedroom",
            "subtasks": [{"name": n, "completion": c, "proximity": p, "navigate_mask": nav, "interact_mask": it}
                         for (n, _), (c, p, nav, it) in zip(SUBTASKS, FORMULAS)]}
    assert isinstance(as_verifiable(full), Spec)


@needs_verifier
def test_z3_adapter_reports_verdicts_and_debug_prompts():
    v = Z3Verifier(horizon=6, n_distinct=3, timeout_s=60.0, inconclusive="reject")
    # doors start closed: there are initial states from which the key-room door stays shut
    ok = v.check(partial(PSI1_WRONG), [("completion_nontriviality", 0)])
    assert ok.passed and [(o.spec, o.subtask, o.verdict) for o in ok.outcomes] == [
        ("completion_nontriviality", 0, "pass")]
    assert ok.report["format"] == "mrbt-verification/1"
    # a formula that holds in every state is trivial
    bad = v.check(partial("agent_pos[0] >= 0"), [("completion_nontriviality", 0)])
    assert not bad.passed
    (f,) = bad.failures
    assert f.spec == "completion_nontriviality" and f.verdict == "fail" and "agent_pos[0] >= 0" in f.debug_prompt


def test_z3_adapter_validates_its_settings():
    if not HAVE_Z3_VERIFIER:
        pytest.skip("verify.verify_spec is not available")
    with pytest.raises(ValueError, match="inconclusive"):
        Z3Verifier(inconclusive="maybe")
