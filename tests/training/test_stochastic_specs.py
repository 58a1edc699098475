"""The stochastic configs train with the drop-safe specs (verify.stochastic_search finds traps in
the paper's masks under key drops); those specs differ from the shipped ones only by pickup in
the reach-goal go-to mask."""

from __future__ import annotations

import pytest

from experiments.config import resolve_config
from experiments.study import load_run_spec
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import shipped_spec_path


@pytest.mark.parametrize("space", ["doorkey", "lockedroom"])
def test_stochastic_config_uses_the_drop_safe_spec(space, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the config's repo-relative path resolves from any directory
    cfg = resolve_config([f"config={space}_stochastic"])
    spec, path = load_run_spec(cfg, space)
    assert path.endswith(f"experiments/specs/{space}_drop_safe.yaml")
    paper = load_spec(shipped_spec_path(space))
    assert len(spec.subtasks) == len(paper.subtasks)
    for safe, orig in zip(spec.subtasks, paper.subtasks):
        if orig.name == "reach goal":
            assert set(safe.navigate_mask) == set(orig.navigate_mask) | {"pickup"}
            assert "pickup" not in orig.navigate_mask
            assert (safe.completion, safe.proximity, safe.interact_mask) == (
                orig.completion, orig.proximity, orig.interact_mask)
        else:
            assert safe == orig


def test_deterministic_config_keeps_the_paper_spec():
    cfg = resolve_config(["config=doorkey"])
    _, path = load_run_spec(cfg, "doorkey")
    assert path.endswith("experiments/specs/doorkey.yaml")
