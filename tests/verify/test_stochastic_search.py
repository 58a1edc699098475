"""verify.stochastic_search on DoorKey-5x5 with key drops: the paper's go-to mask traps the agent
when the key falls into the cell beyond the open doorway; the drop-safe spec has no trap."""

from __future__ import annotations

import dataclasses

import pytest

from envs.minigrid.constants import DOOR, KEY, OPEN
from envs.minigrid.doorkey import DoorKey
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import SPEC_DIR
from verify.stochastic_search import TrapSearch, check_searchable, search


def _spec(env, name):
    return dataclasses.replace(load_spec(SPEC_DIR / f"{name}.yaml"), task_space=env.task_space.name)


@pytest.fixture(scope="module")
def env():
    return DoorKey(size=5, stochastic=True)


def test_paper_masks_trap_the_agent_behind_a_dropped_key(env):
    res = search(env, _spec(env, "doorkey"), seed=0)
    assert res.complete and res.num_traps > 0
    assert res.can_succeed + res.num_traps == res.reachable
    # DoorKey-5x5: the split is column 2, the right room is the single column x = 3
    for t in res.traps:
        door = [o for o in t["objects"] if o["type"] == DOOR][0]
        key = [o for o in t["objects"] if o["type"] == KEY]
        assert door["state"] == OPEN and t["carrying_type"] != KEY
        assert "pickup" not in t["allowed"]
        # the key lies on the grid next to the doorway, in the passage the agent must take
        assert len(key) == 1 and abs(key[0]["pos"][1] - door["pos"][1]) + abs(key[0]["pos"][0] - door["pos"][0]) == 1


def test_drop_safe_masks_have_no_trap(env):
    res = search(env, _spec(env, "doorkey_drop_safe"), seed=0)
    assert res.complete and res.num_traps == 0 and res.can_succeed == res.reachable


def test_deterministic_search_is_the_universal_mask_check():
    """Without drops the search asks of every state reachable under the masks whether the goal is
    still reachable. The go-to mask [left, right] for "acquire key" passes the existential mask
    checks (the reset states with the key next to the agent need no forward) but traps the agent
    from the others, at its reset state (tests/verify/test_mutant_corpus.py)."""
    det = DoorKey(size=5)
    shipped = TrapSearch(det, _spec(det, "doorkey"))
    gap_spec = _spec(det, "doorkey")
    gap_spec = dataclasses.replace(gap_spec, subtasks=(dataclasses.replace(gap_spec.subtasks[0],
                                                                           navigate_mask=("left", "right")),
                                                       *gap_spec.subtasks[1:]))
    gap = TrapSearch(det, gap_spec, keep=100)
    trapped_resets = 0
    for seed in range(12):
        ok = shipped.run(seed)
        assert ok.complete and ok.num_traps == 0 and ok.reachable > 10
        bad = gap.run(seed)
        assert bad.complete
        if bad.num_traps:
            trapped_resets += bad.can_succeed == 0  # stuck from the start: every reachable state is a trap
            assert all(t["ticked"] == 0 and t["allowed"] == ["left", "right"] for t in bad.traps)
        assert bad.reachable <= ok.reachable  # fewer allowed actions reach no new state
    assert trapped_resets > 0


def test_search_refuses_a_deterministic_env_with_drops_and_non_minigrid_envs():
    import types

    det = DoorKey(size=5)
    odd = types.SimpleNamespace(step_with_draw=det.step_with_draw, stochastic=False,
                                default_params=det.default_params.replace(drop_prob=0.05))
    with pytest.raises(ValueError, match="deterministic but has drop probability"):
        check_searchable(odd)
    with pytest.raises(ValueError, match="step_with_draw"):
        check_searchable(types.SimpleNamespace(stochastic=False))
