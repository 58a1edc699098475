"""verify_spec / VerifyConfig / Report as docs/verification.md states them, the CLI, and the shipped specs."""

from __future__ import annotations

import json

import pytest

from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import SPEC_DIR
from verify import Report, VerifyConfig, verify_spec
from verify import run as cli


def test_shipped_doorkey_spec_passes_with_report_roundtrip():
    rep = verify_spec(load_spec("experiments/specs/doorkey.yaml"), VerifyConfig())
    assert rep.passed, rep.table()
    assert [r.verdict for r in rep.results] == ["pass"] * 13
    assert {(r.spec, r.subtask) for r in rep.results} >= {("maximal_reward", None), ("proximity_correctness", 2)}
    assert all(r.seconds < 60 for r in rep.results)
    back = Report.from_json(rep.to_json())
    assert back.to_dict() == rep.to_dict() and back.passed
    assert json.loads(rep.to_json())["model"]["size"] == 16


def test_checks_subset_and_inconclusive_policy():
    spec = load_spec("experiments/specs/lockedroom.yaml")
    checks = [("completion_nontriviality", 0), ("maximal_reward", None)]
    rep = verify_spec(spec, VerifyConfig(timeout_s=0.001), checks=checks)
    assert [(r.spec, r.subtask) for r in rep.results] == checks
    assert all(r.verdict == "inconclusive" for r in rep.results)
    assert rep.passed and rep.warnings  # accepted with a warning (the paper's policy)
    rej = verify_spec(spec, VerifyConfig(timeout_s=0.001, inconclusive="reject"), checks=checks)
    assert not rej.passed


def test_bad_config_and_checks_are_refused():
    with pytest.raises(ValueError, match="inconclusive"):
        VerifyConfig(inconclusive="maybe")
    spec = load_spec("experiments/specs/doorkey.yaml")
    with pytest.raises(ValueError, match="unknown specification"):
        verify_spec(spec, checks=[("completeness", 0)])
    with pytest.raises(ValueError, match="subtask index"):
        verify_spec(spec, checks=[("completion_correctness", 7)])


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
