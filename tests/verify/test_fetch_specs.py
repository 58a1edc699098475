"""The five specifications on the Fetch task spaces (verify/fetch_model.py through verify_spec).

Independent truths used here: Z3 proofs that the nominal sub-model is contained in the
over-approximation; counterexamples re-checked by evaluating the formulas (mrbt_jax.logic.evaluate)
on the decoded per-step predicates and by the model's one-step rules; the shipped specs checked
against C-engine demonstrations (verify/demonstrations.py) of the scripted expert and a random policy.
The full five-spec runs of both shipped specs are marked slow (30-60 s each on the shared
2-core machine); the default run keeps one test per spec kind.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
import z3

import envs
from mrbt_jax.logic import evaluate, parse_formula
from mrbt_jax.spec import load_spec
from verify import VerifyConfig, verify_spec
from verify import fetch_model as fm
from verify.api import subtask_formulas
from verify.demonstrations import check_demonstrations

SPACES = ("pickandplace", "pickandplace2")


def _spec(name: str) -> dict:
    with open(f"experiments/specs/{name}.yaml") as f:
        return yaml.safe_load(f)


def _box(a: str, b: str, dist: tuple) -> str:
    return " and ".join(f"abs({a}[{i}] - {b}[{i}]) <= {d}" for i, d in enumerate(dist))


# -- the nominal sub-model is inside the over-approximation (what makes its witnesses sound) -------------

@pytest.mark.parametrize("name", SPACES)
def test_nominal_steps_are_model_steps(name):
    m = fm.make_model(name, horizon=2, free_start=True)
    s, n = m.states
    a = m.actions[0]
    for goal in (z3.Not(z3.And(m.step_constraints(s, a, n))),  # a nominal step the model forbids
                 z3.Not(m.nominal_invariant(n))):  # the invariant is not kept
        solver = z3.Solver()
        solver.add(*m._definitions(), m.nominal_invariant(s), *m.nominal_step(s, a, n), goal)
        assert solver.check() == z3.unsat
    # the nominal reset is the model's reset, and inside the invariant
    bmc = fm.make_model(name, horizon=3)
    solver = z3.Solver()
    solver.add(*bmc.existential_constraints(), z3.Not(m.nominal_invariant(bmc.states[0])))
    assert solver.check() == z3.unsat
    solver = z3.Solver()
    solver.add(*bmc.existential_constraints(), z3.Not(z3.And(bmc._initial())))
    assert solver.check() == z3.unsat


# -- shipped specs: one fast test per spec kind, the full runs marked slow ------------------------------

@pytest.mark.parametrize("name", SPACES)
def test_shipped_universal_specs_pass(name):
    checks = [(k, i) for i in (0, 1) for k in ("completion_correctness", "proximity_correctness")]
    report = verify_spec(f"experiments/specs/{name}.yaml", VerifyConfig(timeout_s=60.0), checks=checks)
    assert [r.verdict for r in report.results] == ["pass"] * 4, report.table()
    assert all("induction" in r.detail for r in report.results)  # proved for every horizon
    assert all(r.seconds < 10 for r in report.results)


def test_shipped_existential_specs_pass():
    checks = [("completion_nontriviality", 0), ("proximity_nontriviality", 1), ("maximal_reward", None),
              ("mask_liveness", 0), ("mask_liveness", 1), ("subtask_order", None)]
    # H = 20 and N = 3 keep the default run short; the shipped H = 25, N = 10 runs are the slow tests
    report = verify_spec("experiments/specs/pickandplace2.yaml",
                         VerifyConfig(horizon=20, n_distinct=3, timeout_s=60.0), checks=checks)
    assert [r.verdict for r in report.results] == ["pass"] * 6, report.table()
    assert [r.solutions for r in report.results] == [3] * 6
    # maximal reward's mask-obeying witnesses answer both mask checks: its query prefers
    # trajectories that complete every subtask while ticked (without that, the carry subtask's
    # check needs a query of its own)
    assert all("3 of them witnesses of subtask_order" in r.detail for r in report.results[3:5]), report.table()
    # maximal reward's witnesses reach the goal in the nominal model, where a block moves only
    # carried or falling: so the nominal model grasps and carries (it is not vacuous)


@pytest.mark.slow
@pytest.mark.parametrize("name", SPACES)
def test_shipped_specs_pass_every_default_check(name):
    report = verify_spec(f"experiments/specs/{name}.yaml", VerifyConfig(timeout_s=60.0, inconclusive="reject"))
    assert report.passed, report.table()
    # the paper's five (9 checks), mask liveness x 2, subtask order, mask progress x 2
    assert [r.spec for r in report.results].count("mask_progress") == 2 and len(report.results) == 14
    assert all(r.seconds < 60 for r in report.results)
    liveness = [r for r in report.results if r.spec == "mask_liveness"]
    assert all("10 of them witnesses of subtask_order" in r.detail for r in liveness), report.table()


# -- known-bad formulas are caught --------------------------------------------------------------------

def test_constant_true_fails_both_nontriviality_checks():
    d = _spec("pickandplace")
    d["subtasks"][0]["completion"] = "grip_pos[2] >= 0.0"
    d["subtasks"][0]["proximity"] = "finger_width >= 0.0"
    report = verify_spec(d, VerifyConfig(timeout_s=30.0),
                         checks=[("completion_nontriviality", 0), ("proximity_nontriviality", 0)])
    assert [(r.verdict, r.solutions) for r in report.results] == [("fail", 0), ("fail", 0)]
    assert all(r.debug_prompt and "non-triviality" in r.debug_prompt for r in report.results)


def _check_counterexample(name, spec_dict, result, subtask):
    """The decoded counterexample is a per-step table whose formula values, recomputed from its
    predicates, show the violation, and whose steps obey the model's one-step rules."""
    space = envs.task_space(name)
    _, subs = subtask_formulas(load_spec(spec_dict))
    cx = result.counterexample
    H = len(cx["steps"])
    assert cx is not None and H == cx["horizon"] and len(cx["actions"]) == H - 1
    task = {k: space.schema.domain("target").values.index(v) for k, v in cx["task"].items()}
    psi = [bool(evaluate(subs[subtask].completion, s["predicates"], task)) for s in cx["steps"]]
    phi = [bool(evaluate(subs[subtask].proximity, s["predicates"], task)) for s in cx["steps"]]
    assert psi == [s["labels"][f"psi_{subtask}"] for s in cx["steps"]]
    t = cx["violation"]["steps"][0]
    assert not psi[t] and psi[t + 1] and not phi[t]
    checker = fm.StepChecker(name)
    for k in range(H - 1):
        if cx["steps"][k]["goal"]:
            break
        pre, post = cx["steps"][k]["predicates"], cx["steps"][k + 1]["predicates"]
        assert checker.violations(pre, fm.ACTIONS.index(cx["actions"][k]), post) == []
    # the debug prompt renders the per-step table and the state at the violation
    prompt = result.debug_prompt
    assert f"t={t:2d}" in prompt and f"phi_{subtask}=F" in prompt and f"State at step {t}:" in prompt
    assert "gripper_closed=" in prompt


def test_too_tight_grasp_proximity_fails_with_counterexample():
    """phi_1 = the grip within 0.02 m of the block (the first hand-written version): a closing
    gripper moved onto the block grasps it from farther away, as the simulator does."""
    d = _spec("pickandplace")
    d["subtasks"][0]["proximity"] = _box("grip_pos", "block_pos", (0.02, 0.02, 0.02))
    # H = 16 (a grasp needs about 11 steps) keeps the counterexample search to seconds
    report = verify_spec(d, VerifyConfig(horizon=16, timeout_s=60.0), checks=[("proximity_correctness", 0)])
    (r,) = report.results
    assert r.verdict == "fail", report.table()
    _check_counterexample("pickandplace", d, r, 0)


def test_goal_sized_target_proximity_fails_with_counterexample():
    """phi_2 = psi_2 (proximity box as small as the goal box): the block enters the goal box
    without having been in the proximity box one step before (the paper's PickAndPlace2 case)."""
    d = _spec("pickandplace2")
    d["subtasks"][1]["proximity"] = d["subtasks"][1]["completion"]
    report = verify_spec(d, VerifyConfig(horizon=16, timeout_s=60.0), checks=[("proximity_correctness", 1)])
    (r,) = report.results
    assert r.verdict == "fail", report.table()
    _check_counterexample("pickandplace2", d, r, 1)


def _horizontal(a: str, b: str, d: float) -> str:
    return f"abs({a}[0] - {b}[0]) <= {d} and abs({a}[1] - {b}[1]) <= {d}"


def test_originals_grip_near_target_fails_proximity_correctness():
    """phi_2 = the original's "grip within 0.08 m of the target in x and y": the open fingers push
    the block into the goal box while the grip stays farther than 0.08 m from the target, which is
    why the shipped phi_2 tests the block (envs/fetch/README.md, "Fidelity")."""
    d = _spec("pickandplace")
    d["subtasks"][1]["proximity"] = _horizontal("grip_pos", "target_pos[GREEN]", 0.08)
    report = verify_spec(d, VerifyConfig(timeout_s=60.0), checks=[("proximity_correctness", 1)])
    (r,) = report.results
    assert r.verdict == "fail", report.table()
    _check_counterexample("pickandplace", d, r, 1)
    t = r.counterexample["violation"]["steps"][0]
    grip = r.counterexample["steps"][t]["predicates"]["grip_pos"]
    target = r.counterexample["steps"][t]["predicates"]["target_pos"][0]
    assert max(abs(grip[0] - target[0]), abs(grip[1] - target[1])) > 0.08


@pytest.mark.slow  # 15-25 s of Z3 search
def test_shipped_phi_1_needs_its_target_alternative():
    """phi_1 = the original's near-block test alone: psi_1 can turn true through the goal (a pushed
    block) while the grip is not over the block."""
    d = _spec("pickandplace2")
    d["subtasks"][0]["proximity"] = _horizontal("grip_pos", "block_pos", 0.05)
    report = verify_spec(d, VerifyConfig(horizon=16, timeout_s=60.0), checks=[("proximity_correctness", 0)])
    (r,) = report.results
    assert r.verdict == "fail", report.table()
    _check_counterexample("pickandplace2", d, r, 0)


def test_block_held_alone_fails_completion_correctness():
    """psi_1 = block_held (the first hand-written version): the open fingers push the block along
    the table onto a target on the table, never holding it."""
    d = _spec("pickandplace")
    d["subtasks"][0]["completion"] = "block_held"
    report = verify_spec(d, VerifyConfig(timeout_s=60.0), checks=[("completion_correctness", 0)])
    (r,) = report.results
    assert r.verdict == "fail", report.table()
    steps = r.counterexample["steps"]
    assert steps[-1]["goal"] and not any(s["predicates"]["block_held"] for s in steps)
    assert r.seconds < 60 and "psi_0 is false at every step" in r.debug_prompt


# -- the shipped formulas against simulated demonstrations -------------------------------------------

def _random_policy(preds, task):
    import jax.numpy as jnp

    h = jnp.abs(jnp.sin(jnp.sum(preds["grip_pos"]) * 4321.123 + preds["block_pos"][1] * 999.9))
    return ((h * 1e4) % 8).astype(jnp.int32)


def _demos(name, n, seed, policy=None):
    from envs.fetch.expert import run_expert_cengine

    rec = run_expert_cengine(name, n, seed=seed, record=True, policy=policy)
    P, done = rec["predicates"], rec["done"]
    out = []
    for e in range(n):
        end = int(np.argmax(done[:, e])) + 1 if done[:, e].any() else done.shape[0]
        out.append({"task": {k: int(v[e]) for k, v in rec["task"].items()},
                    "predicates": [{k: P[k][t, e] for k in P} for t in range(end + 1)],
                    "actions": [int(a) for a in rec["actions"][:end, e]]})
    return rec, out


@pytest.mark.parametrize("name", SPACES)
def test_shipped_specs_hold_on_demonstrations(name):
    rec, expert = _demos(name, 6, seed=5)
    assert rec["success"].all()
    _, rnd = _demos(name, 6, seed=6, policy=_random_policy)
    space, subs = subtask_formulas(load_spec(_spec(name)))
    results = check_demonstrations(space, subs, expert, rnd, n_distinct=3)
    assert [r.verdict for r in results] == ["pass"] * len(results), [(r.spec, r.subtask, r.detail) for r in results]
    # and the first hand-written phi_2 (0.1 m in z) holds there too: the counterexample needs a drop
    first = parse_formula(_box("block_pos", "target_pos[GREEN]" if name == "pickandplace"
                               else "target_pos[task.target_color]", (0.1, 0.1, 0.1)), space)
    for tr in expert:
        labels = [bool(evaluate(first, p, tr["task"])) for p in tr["predicates"]]
        goal = [bool(evaluate(subs[1].completion, p, tr["task"])) for p in tr["predicates"]]
        t = goal.index(True)
        assert labels[t - 1]


def test_mask_progress_passes_the_shipped_specs_and_is_not_run_outside_its_fragment():
    """The universal navigation-mask check: the shipped Fetch specs pass it in well under a second per
    subtask; a proximity formula it has no distance for (a bool predicate) leaves it out of the
    default checks rather than guessing."""
    import copy

    from verify import fetch_progress
    from verify.api import default_checks, subtask_formulas

    for name in ("pickandplace", "pickandplace2"):
        space, subs = subtask_formulas(load_spec(f"experiments/specs/{name}.yaml"))
        for i in range(len(subs)):
            r = fetch_progress.check_subtask(space, subs, i, 60.0)
            assert r.verdict == "pass", (name, i, r.detail)
    d = copy.deepcopy(yaml.safe_load(open("experiments/specs/pickandplace.yaml")))
    d["subtasks"][0]["proximity"] = "block_held or " + d["subtasks"][0]["proximity"]
    space, subs = subtask_formulas(load_spec(d))
    assert not fetch_progress.applicable(space, subs)
    assert not [c for c in default_checks(subs, space) if c[0] == "mask_progress"]


def test_mask_progress_reads_a_disjunction_inside_a_conjunction():
    """phi_1 of PickAndPlace as "near in x and (near in y or near in y)": as checkable as the shipped
    one (it was a traceback once), passing with the shipped carry mask and failing with only +z."""
    from verify import fetch_progress

    d = _spec("pickandplace")
    near = lambda j: f"abs(block_pos[{j}] - target_pos[GREEN][{j}]) <= 0.1"  # noqa: E731
    d["subtasks"][1]["proximity"] = f"{near(0)} and ({near(1)} or {near(1)})"
    space, subs = subtask_formulas(load_spec(d))
    assert fetch_progress.applicable(space, subs)
    assert fetch_progress.check_subtask(space, subs, 1, 60.0).verdict == "pass"
    d["subtasks"][1]["navigate_mask"] = ["+z"]
    space, subs = subtask_formulas(load_spec(d))
    r = fetch_progress.check_subtask(space, subs, 1, 60.0)
    assert r.verdict == "fail", r.detail


# -- the scripted plans tried first by the mask-obeying maximal-reward query ---------------------------

@pytest.mark.parametrize("name", SPACES)
def test_scripted_plans_are_mask_obeying_goal_reaching_model_trajectories(name):
    """Each plan of FetchModel.existential_plans fixes the whole trajectory of the nominal model;
    decoded and re-checked in Python (formulas by mrbt_jax.logic.evaluate, steps by the
    over-approximation's one-step rules), it reaches the goal, keeps every psi once true, obeys the
    shipped spec's masks at every step and completes each subtask while that subtask is ticked: a
    witness of maximal reward, subtask order and mask liveness, so verification can start from it."""
    space = envs.task_space(name)
    _, subs = subtask_formulas(load_spec(_spec(name)))
    H = 25
    m = fm.make_model(name, horizon=H)
    plans = m.existential_plans()
    assert len(plans) == 2 * m.num_targets  # lift 0 and 3, per mission
    checker = fm.StepChecker(name)
    for plan in plans:
        solver = z3.Solver()
        solver.add(*m.existential_constraints(), *plan)
        assert solver.check() == z3.sat
        traj = m.decode_trajectory(solver.model())
        task = {k: space.schema.domain("target").values.index(v) for k, v in traj["task"].items()}
        preds = [s["predicates"] for s in traj["steps"]]
        psi = [[bool(evaluate(st.completion, p, task)) for p in preds] for st in subs]
        phi = [[bool(evaluate(st.proximity, p, task)) for p in preds] for st in subs]
        goal = [bool(evaluate(parse_formula(space.goal, space), p, task)) for p in preds]
        assert goal[-1] and not goal[0]
        completed_ticked = set()
        for t in range(H - 1):
            for i in range(len(subs)):
                assert not (psi[i][t] and not psi[i][t + 1])  # non-regressive
            if goal[t]:
                break
            assert checker.violations(preds[t], fm.ACTIONS.index(traj["actions"][t]), preds[t + 1]) == []
            ticked = next((i for i in range(len(subs)) if not psi[i][t]), None)
            if ticked is None:
                continue
            mask = subs[ticked].interact_mask if phi[ticked][t] else subs[ticked].navigate_mask
            assert space.actions.index(traj["actions"][t]) in mask
            if psi[ticked][t + 1]:
                completed_ticked.add(ticked)
        assert completed_ticked == set(range(len(subs)))


def test_scripted_plans_that_the_horizon_cannot_hold_are_left_out():
    # approach 5 + descend 6 + close 2 + carry 3 = 16 actions; with the lift 19
    assert len(fm.make_model("pickandplace", horizon=17).existential_plans()) == 1
    assert len(fm.make_model("pickandplace", horizon=16).existential_plans()) == 0
    assert len(fm.make_model("pickandplace2", horizon=20).existential_plans()) == 4
