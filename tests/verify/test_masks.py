"""The mask checks (mask_liveness, subtask_order) beyond the paper's five.

Independent truth on DoorKey-5x5 (H = 10): exhaustive enumeration of every mask-obeying
trajectory from every reset state, with Farama minigrid as the step function, the plain-Python
evaluator as the labeller and the *compiled MRBT* (mrbt_jax.tree, the code training runs) as the
mask: the number of reset states from which each check has a solution equals Z3's exact count.
At training scale the mutants of the issue (an interact mask without pickup / toggle, the first
two subtasks swapped) fail with a diagnosis, and the shipped specs pass."""

from __future__ import annotations

import copy
import functools

import jax
import jax.numpy as jnp
import pytest
import yaml

from mrbt_jax.logic import evaluate, parse_formula
from mrbt_jax.spec import load_spec
from mrbt_jax.tree import build_template, compile_tree
from tests.verify.test_bfs_oracle import ORACLE, SIZE, SPACE, H
from verify import VerifyConfig, verify_spec
from verify import minigrid_model as mm
from verify.properties import Checker, SubtaskFormulas

SHIPPED = yaml.safe_load(open("experiments/specs/doorkey.yaml"))["subtasks"]


def mutant(name: str) -> list[dict]:
    subs = copy.deepcopy(SHIPPED)
    if name == "no pickup":
        subs[0]["interact_mask"] = ["left", "right", "toggle"]
    elif name == "swapped":
        subs[0], subs[1] = subs[1], subs[0]
    elif name == "no toggle":
        subs[1]["interact_mask"] = ["left", "right", "pickup"]
    elif name == "no forward":
        subs[2]["navigate_mask"] = ["left", "right"]
    return subs


class TreeOracle:
    """Per explicit state: the label vector and the mask of the compiled MRBT."""

    def __init__(self, subs: list[dict]):
        spec = load_spec({"format": "mrbt-spec/1", "task_space": "doorkey", "subtasks": subs})
        self.tree = compile_tree(build_template(spec.subtasks), SPACE)
        self.psi = [parse_formula(s["completion"], SPACE) for s in subs]
        self._reset = jax.jit(self.tree.reset)

    @functools.lru_cache(maxsize=None)
    def allowed(self, s) -> tuple[int, ...]:
        preds = ORACLE.preds(s)
        labels = jnp.asarray([bool(evaluate(f, preds, {})) for f in self.tree.formulas])
        _, mask = self._reset(labels)
        return tuple(int(a) for a in jnp.nonzero(mask)[0])

    @functools.lru_cache(maxsize=None)
    def psis(self, s) -> tuple[bool, ...]:
        preds = ORACLE.preds(s)
        return tuple(bool(evaluate(f, preds, {})) for f in self.psi)

    def ticked(self, i, s) -> bool:
        p = self.psis(s)
        return all(p[:i]) and not p[i]


def masked_count(tree: TreeOracle, event) -> int:
    """Reset states with a mask-obeying trajectory s_0..s_{H-1} on which event(s_t, s_{t+1}) holds
    for some step (event=None: the goal holds at s_{H-1})."""
    n = 0
    for s0 in ORACLE.inits():
        frontier = {(s0, False)}
        for _ in range(H - 1):
            nxt = set()
            for s, flag in frontier:
                succ = [s] if ORACLE.goal(s) else [ORACLE.succ(s)[a] for a in tree.allowed(s)]
                for t in succ:
                    nxt.add((t, flag or (event is not None and not ORACLE.goal(s) and event(s, t))))
            frontier = nxt
        if event is None:
            n += any(ORACLE.goal(s) for s, _ in frontier)
        else:
            n += any(flag for _, flag in frontier)
    return n


def z3_subtasks(subs):
    return [SubtaskFormulas(s["name"], parse_formula(s["completion"], SPACE), parse_formula(s["proximity"], SPACE),
                            tuple(SPACE.action_index(a) for a in s["navigate_mask"]),
                            tuple(SPACE.action_index(a) for a in s["interact_mask"])) for s in subs]


@pytest.mark.parametrize("case", ["shipped", "no pickup", "swapped", "no forward"])
def test_mask_checks_count_exactly_what_exhaustive_enumeration_counts(case):
    subs = SHIPPED if case == "shipped" else mutant(case)
    tree = TreeOracle(subs)
    n_inits = len(list(ORACLE.inits()))
    ch = Checker(mm.DoorKeyModel(size=SIZE, horizon=H), z3_subtasks(subs), n_distinct=n_inits + 1)
    want_order = masked_count(tree, None)
    r = ch.run("subtask_order", None, 120)
    assert r.verdict == "fail" and r.solutions == want_order, (case, r.solutions, want_order, r.detail)
    for i in range(len(subs)):
        want = masked_count(tree, lambda s, t, i=i: tree.ticked(i, s) and tree.psis(t)[i])
        r = ch.run("mask_liveness", i, 120)
        assert r.verdict == "fail" and r.solutions == want, (case, i, r.solutions, want, r.detail)
    if case == "shipped":
        assert want_order > 0  # the comparison is not vacuous: the shipped masks reach the goal
        ok = Checker(mm.DoorKeyModel(size=SIZE, horizon=H), z3_subtasks(subs), n_distinct=want_order)
        assert ok.run("subtask_order", None, 120).verdict == "pass"
    else:
        assert want_order == 0


def _spec(task_space: str, subs: list[dict]) -> dict:
    return {"format": "mrbt-spec/1", "task_space": task_space, "subtasks": subs}


MASK_CHECKS = lambda k: [("mask_liveness", i) for i in range(k)] + [("subtask_order", None)]  # noqa: E731


def test_doorkey_mutants_fail_with_a_diagnosis_at_training_scale():
    rep = verify_spec(_spec("doorkey", mutant("no pickup")), VerifyConfig(), checks=MASK_CHECKS(3))
    r0 = rep.results[0]
    assert r0.verdict == "fail" and r0.solutions == 0
    assert "the interaction mask [left, right, toggle] never makes psi_0 true" in r0.detail
    assert "interact_mask eta^{0,2}: [left, right, toggle]" in r0.debug_prompt
    steps = r0.counterexample["steps"]
    assert all(s["action"] in ("left", "right", "forward", "toggle") for s in steps[:-1])  # obeys the masks
    assert rep.results[-1].spec == "subtask_order" and rep.results[-1].verdict == "fail"
    assert rep.status == "failed"

    rep = verify_spec(_spec("doorkey", mutant("swapped")), VerifyConfig(), checks=MASK_CHECKS(3))
    assert [r.verdict for r in rep.results] == ["fail"] * 4
    assert "psi_0" in rep.results[0].detail and rep.results[0].counterexample is not None
    order = rep.results[-1]
    assert "never gets past subtask 0 ('open door')" in order.detail or "no initial state" in order.detail


def test_report_runs_mask_checks_by_default_when_every_subtask_has_masks():
    from verify.api import default_checks, subtask_formulas

    space, subs = subtask_formulas(load_spec("experiments/specs/doorkey.yaml"))
    names = [n for n, _ in default_checks(subs)]
    assert names.count("mask_liveness") == 3 and names[-1] == "subtask_order"
    space, subs = subtask_formulas(load_spec("experiments/specs/pickandplace.yaml"))
    names = [n for n, _ in default_checks(subs)]
    assert names.count("mask_liveness") == 2 and names[-1] == "subtask_order"
    partial = [SubtaskFormulas(s.name, s.completion, s.proximity) for s in subs]  # the LLM loop's partial specs
    assert "mask_liveness" not in [n for n, _ in default_checks(partial)]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["no toggle", "swapped"])
def test_lockedroom_mutants_fail_at_training_scale(case):
    subs = copy.deepcopy(yaml.safe_load(open("experiments/specs/lockedroom.yaml"))["subtasks"])
    if case == "no toggle":
        subs[0]["interact_mask"] = ["left", "right", "pickup"]
    else:
        subs[0], subs[1] = subs[1], subs[0]
    rep = verify_spec(_spec("lockedroom", subs), VerifyConfig(), checks=MASK_CHECKS(4))
    assert rep.results[0].verdict == "fail" and rep.results[-1].verdict == "fail", rep.table()
    want = "interaction mask [left, right, pickup]" if case == "no toggle" else "navigation mask [left, right, forward]"
    assert want in rep.results[0].detail


@pytest.mark.slow
def test_shipped_minigrid_specs_pass_the_mask_checks():
    for name in ("doorkey", "lockedroom", "dronesupplier"):
        spec = load_spec(f"experiments/specs/{name}.yaml")
        rep = verify_spec(spec, VerifyConfig(), checks=[("maximal_reward", None)] + MASK_CHECKS(len(spec.subtasks)))
        assert rep.verified, rep.table()
