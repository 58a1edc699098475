"""Known-bad formulas are caught at training scale, with decoded counterexamples and prompts."""

from __future__ import annotations

import yaml

from envs.minigrid.constants import CLOSED, OPEN
from envs.minigrid.schema import COLORS
from mrbt_jax.spec import load_spec
from verify import VerifyConfig, verify_spec

SPECS = "experiments/specs"


def spec_with(name: str, edits: dict):
    data = yaml.safe_load(open(f"{SPECS}/{name}.yaml"))
    for (i, field), text in edits.items():
        data["subtasks"][i][field] = text
    return load_spec(data)


def test_lockedroom_door_open_without_occlusion_fails_maximal_reward():
    spec = spec_with("lockedroom", {(0, "completion"): "door_state[task.room_color] == OPEN"})
    rep = verify_spec(spec, VerifyConfig(timeout_s=120), checks=[("maximal_reward", None)])
    (r,) = rep.results
    assert r.verdict == "fail" and not rep.passed
    assert "psi_0 is the first subtask that does not persist" in r.detail
    cx = r.counterexample
    assert cx is not None and cx["steps"][-1]["goal"]
    t, t1 = cx["violation"]["steps"]
    assert cx["steps"][t]["labels"]["psi_0"] and not cx["steps"][t1]["labels"]["psi_0"]
    # An open door stops reading OPEN in two ways: the agent stands in the doorway (the door is
    # occluded, -1: what the shipped spec's `missing(...)` covers) or toggles it shut (CLOSED).
    # Both are real regressions; which one Z3's example shows depends on the solver's history in the
    # process (run alone it shows the occlusion; once, late in the full suite, a door reading CLOSED),
    # so accept either, the second only after a toggle.
    colour = cx["task"]["room_color"]
    ci = list(COLORS).index(colour)
    before, after = (cx["steps"][s]["predicates"]["door_state"][ci] for s in (t, t1))
    assert before == OPEN
    assert after == -1 or (after == CLOSED and cx["steps"][t]["action"] == "toggle"), (after, cx["steps"][t]["action"])
    assert "door_state[task.room_color] == OPEN" in r.debug_prompt and "Grid at step" in r.debug_prompt


def test_constant_true_fails_nontriviality():
    spec = spec_with("doorkey", {(0, "completion"): "True", (0, "proximity"): "1 == 1"})
    rep = verify_spec(spec, VerifyConfig(timeout_s=60), checks=[("completion_nontriviality", 0),
                                                              ("proximity_nontriviality", 0)])
    assert [r.verdict for r in rep.results] == ["fail", "fail"]
    assert all(r.solutions == 0 for r in rep.results)
    assert "never true" in rep.results[0].debug_prompt


def test_too_tight_proximity_fails_proximity_correctness():
    spec = spec_with("lockedroom", {(1, "proximity"): "manhattan(agent_pos, key_pos[task.key_color]) < 1"})
    rep = verify_spec(spec, VerifyConfig(timeout_s=120), checks=[("proximity_correctness", 1)])
    (r,) = rep.results
    assert r.verdict == "fail"
    t, t1 = r.counterexample["violation"]["steps"]
    steps = r.counterexample["steps"]
    assert steps[t]["action"] == "pickup" and steps[t1]["predicates"]["carrying_type"] == 5
    assert not steps[t]["labels"]["phi_1"]
    assert "object proximity correctness" in r.debug_prompt


def test_wrong_completion_fails_completion_correctness_at_scale():
    # confuses the box colour with the key colour: wrong whenever they differ
    spec = spec_with("dronesupplier", {(1, "completion"): "carrying_color == task.box_color"})
    rep = verify_spec(spec, VerifyConfig(timeout_s=120), checks=[("completion_correctness", 1)])
    (r,) = rep.results
    assert r.verdict == "fail"
    cx = r.counterexample
    assert cx["steps"][-1]["goal"] and cx["task"]["box_color"] != cx["task"]["key_color"]
    assert not any(s["labels"]["psi_1"] for s in cx["steps"])
