"""verify.stochastic_search on DoorKey-5x5 with key drops: the paper's go-to mask traps the agent
when the key falls into the cell beyond the open doorway; the drop-safe spec has no trap."""

from __future__ import annotations

import dataclasses

import pytest

from envs.minigrid.constants import DOOR, KEY, OPEN
from envs.minigrid.doorkey import DoorKey
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import SPEC_DIR
from verify.stochastic_search import search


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


def test_search_refuses_deterministic_envs():
    det = DoorKey(size=5)
    with pytest.raises(ValueError, match="deterministic"):
        search(det, _spec(det, "doorkey"), seed=0)
