"""verify_spec / VerifyConfig / Report as docs/verification.md states them, the CLI, and the shipped specs."""

from __future__ import annotations

import json
import re

import pytest

from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import SPEC_DIR
from verify import Report, VerifyConfig, verify_spec
from verify import run as cli


def test_shipped_doorkey_spec_passes_with_report_roundtrip():
    rep = verify_spec(load_spec("experiments/specs/doorkey.yaml"), VerifyConfig())
    assert rep.passed, rep.table()
    # the paper's five (13 checks), the 4 mask checks and the trap search
    assert [r.verdict for r in rep.results] == ["pass"] * 18
    assert {(r.spec, r.subtask) for r in rep.results} >= {("maximal_reward", None), ("proximity_correctness", 2),
                                                          ("mask_liveness", 2), ("subtask_order", None),
                                                          ("mask_traps", None)}
    searched = re.search(r"no trap among the (\d+) states reachable under the masks from reset seeds 0..3",
                         rep.results[-1].detail)
    assert searched and int(searched.group(1)) > 1000, rep.results[-1].detail
    assert rep.verified and rep.status == "verified"
    assert all(r.seconds < 60 for r in rep.results)
    back = Report.from_json(rep.to_json())
    assert back.to_dict() == rep.to_dict() and back.passed
    assert json.loads(rep.to_json())["model"]["size"] == 16


def test_checks_subset_and_inconclusive_policy():
    spec = load_spec("experiments/specs/lockedroom.yaml")
    checks = [("completion_nontriviality", 0), ("maximal_reward", None)]
    rej = verify_spec(spec, VerifyConfig(timeout_s=0.001), checks=checks)  # the default policy rejects
    assert [(r.spec, r.subtask) for r in rej.results] == checks
    assert all(r.verdict == "inconclusive" for r in rej.results)
    assert not rej.passed and not rej.verified and rej.status == "inconclusive"
    assert all("solver timeout after" in r.reason and "limit 0.001 s" in r.reason for r in rej.results)
    acc = verify_spec(spec, VerifyConfig(timeout_s=0.001, inconclusive="accept"), checks=checks)
    assert acc.passed and not acc.verified and acc.warnings  # accepted, with a warning
    assert acc.status == "not verified (inconclusive accepted)"
    assert "not verified (inconclusive accepted)" in acc.table()
    assert json.loads(acc.to_json())["status"] == "not verified (inconclusive accepted)"
    assert all("NOT verified" in w for w in acc.warnings if "inconclusive" in w)


def test_an_early_unknown_names_z3s_reason_not_a_timeout():
    """Z3 gives up on a mixed integer/real problem in well under a second: the verdict says so
    (the parser now rejects float literals in integer formulas, so the IR is built by hand)."""
    from mrbt_jax.logic import ir
    from verify import minigrid_model as mm
    from verify.properties import Checker, SubtaskFormulas

    pos = ir.Index(ir.INT, (1, 0), ir.Pred(ir.Type("int", (2,)), (1, 0), "agent_pos"), ir.Const(ir.INT, (1, 10), 0))
    prod = ir.Arith(ir.FLOAT, (1, 0), "*", pos, ir.Const(ir.FLOAT, (1, 16), 1.0))
    psi = ir.Formula("agent_pos[0] * 1.0 > 100.0", ir.Compare(ir.BOOL, (1, 0), ">", prod,
                                                             ir.Const(ir.FLOAT, (1, 22), 100.0)))
    ch = Checker(mm.DoorKeyModel(size=5, horizon=6), [SubtaskFormulas("s", psi)], n_distinct=2)
    r = ch.run("completion_nontriviality", 0, timeout_s=60)
    if r.verdict == "inconclusive":  # the Z3 release in use gives up (4.x does)
        assert r.seconds < 30 and r.reason.startswith("Z3 gave up after") and "timeout" not in r.reason
        assert "limit 60 s" in r.reason and r.reason in r.detail
    else:  # a solver that decides it must find psi never true
        assert r.verdict == "pass"


def test_cli_exit_codes(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert cli.exit_code(["config=doorkey", "horizn=3"]) == cli.EXIT_USAGE
    assert "unknown key" in capsys.readouterr().err
    assert cli.exit_code(["config=doorkey", "only=nonsense"]) == cli.EXIT_USAGE
    assert cli.exit_code([f"spec={tmp_path}/missing.yaml"]) == cli.EXIT_USAGE
    bad = tmp_path / "bad.yaml"
    spec = load_spec("experiments/specs/doorkey.yaml").to_dict()
    spec["subtasks"][0]["completion"] = "True"
    bad.write_text(json.dumps(spec))
    assert cli.exit_code([f"spec={bad}", f"out={out}", "only=completion_nontriviality:0"]) == cli.EXIT_FAILED
    args = ["config=doorkey", f"out={out}", "only=completion_nontriviality:0", "timeout_s=0.001"]
    assert cli.exit_code(args) == cli.EXIT_INCONCLUSIVE
    assert cli.exit_code(args + ["inconclusive=accept"]) == cli.EXIT_VERIFIED
    assert "not verified (inconclusive accepted)" in capsys.readouterr().out
    assert Report.from_json(out.read_text()).status == "not verified (inconclusive accepted)"


def test_bad_config_and_checks_are_refused():
    with pytest.raises(ValueError, match="inconclusive"):
        VerifyConfig(inconclusive="maybe")
    spec = load_spec("experiments/specs/doorkey.yaml")
    with pytest.raises(ValueError, match="unknown specification"):
        verify_spec(spec, checks=[("completeness", 0)])
    with pytest.raises(ValueError, match="subtask index"):
        verify_spec(spec, checks=[("completion_correctness", 7)])
    with pytest.raises(ValueError, match="without a subtask index"):
        verify_spec(spec, checks=[("mask_traps", 0)])
    with pytest.raises(ValueError, match="trap_seeds"):
        VerifyConfig(trap_seeds=-1)
    with pytest.raises(ValueError, match="MiniGrid"):
        verify_spec("experiments/specs/pickandplace.yaml", checks=[("mask_traps", None)])
    fetch = verify_spec("experiments/specs/pickandplace.yaml", checks=[])
    assert fetch.results == []  # (no check asked for) and the default list of a Fetch spec has no trap search
    from verify.api import default_checks, subtask_formulas

    space, subs = subtask_formulas(load_spec("experiments/specs/pickandplace.yaml"))
    assert ("mask_traps", None) not in default_checks(subs, space)
    assert [c for c in default_checks(subs, space) if c[0] == "mask_progress"] == [("mask_progress", 0),
                                                                                   ("mask_progress", 1)]
    with pytest.raises(ValueError, match="checked per subtask"):
        verify_spec("experiments/specs/pickandplace.yaml", checks=[("mask_progress", None)])
    with pytest.raises(ValueError, match="needs a Fetch task space"):
        verify_spec(spec, checks=[("mask_progress", 0)])
    space, subs = subtask_formulas(spec)
    assert ("mask_traps", None) in default_checks(subs, space)
    assert ("mask_traps", None) not in default_checks(subs, space, VerifyConfig(trap_seeds=0))


def test_distinct_trajectories_mode():
    spec = load_spec("experiments/specs/doorkey.yaml")
    rep = verify_spec(spec, VerifyConfig(distinct="trajectory", n_distinct=5), checks=[("maximal_reward", None)])
    assert rep.results[0].verdict == "pass" and rep.results[0].solutions == 5


def test_cli_prints_table_and_writes_report(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = cli.main(["config=doorkey", f"out={out}", "only=completion_correctness:0,maximal_reward",
                   "timeout_s=30"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "[1/2] completion_correctness[0]: pass" in text and "PASSED" in text
    rep = Report.from_json(out.read_text())
    assert [r.spec for r in rep.results] == ["completion_correctness", "maximal_reward"]


def test_cli_config_of_an_experiment_verifies_the_spec_it_trains_with(tmp_path, capsys):
    path, note = cli.spec_for_config("doorkey_stochastic")
    assert path.name == "doorkey_drop_safe.yaml" and path.exists()
    assert "stochastic" in note and "verify.stochastic_search env=doorkey" in note
    assert cli.spec_for_config("doorkey") == (SPEC_DIR / "doorkey.yaml", None)
    out = tmp_path / "r.json"
    rc = cli.main(["config=doorkey_stochastic", f"out={out}", "only=completion_correctness:0", "timeout_s=30"])
    text = capsys.readouterr().out
    assert rc == 0 and "doorkey_drop_safe.yaml" in text and "Z3 checks the deterministic" in text


def test_cli_names_known_specs_and_configs_for_an_unknown_name():
    with pytest.raises(SystemExit, match="known: .*doorkey_stochastic"):
        cli.main(["config=nosuch"])


def test_cli_rejects_unknown_keys():
    with pytest.raises(SystemExit, match="unknown key"):
        cli.main(["config=doorkey", "horizn=3"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lockedroom", "dronesupplier"])
def test_shipped_specs_pass_at_training_scale(name):
    rep = verify_spec(load_spec(f"experiments/specs/{name}.yaml"), VerifyConfig(inconclusive="reject"))
    assert rep.passed, rep.table()


def test_the_smaller_doorkey_grids_have_their_own_model():
    """doorkey-<n>x<n> task spaces verify on an n x n model (its walls and goal where n puts them),
    not on the 16x16 one; a spec that is wrong there still fails."""
    from verify import minigrid_model as mm

    assert [mm.doorkey_size(n) for n in ("doorkey", "doorkey-5x5", "doorkey-15x15")] == [16, 5, 15]
    assert [mm.doorkey_size(n) for n in ("doorkey-4x4", "doorkey-5x6", "doorkey-17x17", "lockedroom")] == [None] * 4
    spec = load_spec("experiments/specs/doorkey.yaml").to_dict()
    spec["task_space"] = "doorkey-5x5"
    rep = verify_spec(spec, VerifyConfig(horizon=12), checks=[("maximal_reward", None), ("completion_correctness", 2)])
    assert rep.status == "verified", rep.table()
    assert rep.model["size"] == 5 and rep.model["task_space"] == "doorkey-5x5"
    m = mm.make_model("doorkey-5x5", horizon=2)
    assert m.size == 5 and [v.as_long() for v in m.goal] == [3, 3]
    spec["subtasks"][0]["completion"] = "1 == 1"  # always complete: no trajectory keeps it false
    bad = verify_spec(spec, VerifyConfig(horizon=12), checks=[("completion_nontriviality", 0)])
    assert bad.status == "failed" and bad.results[0].solutions == 0


def test_n_distinct_solutions_first_reuse_the_last_plan_one_step_later():
    """MiniGridModel.neighbour_hints: the first hint after a solution is that solution's plan
    started one step later (a distinct reset state, itself a solution), the second its layout;
    an N-distinct search with the hints finds N pairwise distinct solutions of the query."""
    import z3

    from verify import minigrid_model as mm
    from verify.api import subtask_formulas
    from verify.properties import Checker

    _, subs = subtask_formulas(load_spec("experiments/specs/doorkey.yaml"))
    m = mm.DoorKeyModel(size=6, horizon=14)
    goal = m.goal_at[m.H - 1]
    s0, s1 = m.states[0], m.states[1]
    solver = z3.Solver()
    solver.add(m.constraints + [goal, m.actions[0] == mm.bv(mm.LEFT, 3)])  # a first step that changes the state
    assert solver.check() == z3.sat
    first = solver.model()
    ev = lambda w, v: w.eval(v, model_completion=True).as_long()  # noqa: E731
    shifted, layout = m.neighbour_hints(first)
    assert len(layout) == len(m.static)
    later = z3.Solver()
    later.add(m.constraints + [goal] + shifted)
    assert later.check() == z3.sat  # the plan from one step in still reaches the goal
    w = later.model()
    assert [ev(w, v) for v in (s0.ax, s0.ay, s0.dir)] == [ev(first, v) for v in (s1.ax, s1.ay, s1.dir)]
    assert [ev(w, a) for a in m.actions[:-1]] == [ev(first, a) for a in m.actions[1:]]
    assert [ev(w, v) for v in m.static] == [ev(first, v) for v in m.static]
    ch = Checker(m, subs, n_distinct=6)
    models = []
    verdict, found, _ = ch._exists_n(goal, 60.0, models=models)
    assert verdict == "pass" and found == 6 == len(models)
    starts = {tuple(ev(x, v) for v in m.decision_vars()) for x in models}
    assert len(starts) == 6 and all(z3.is_true(x.eval(goal, model_completion=True)) for x in models)
