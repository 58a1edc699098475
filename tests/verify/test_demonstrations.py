"""Demonstration-based checking on JAX-environment rollouts (optimal BFS expert, random policy)."""

from __future__ import annotations

import pytest

import envs
from mrbt_jax.logic import parse_formula
from mrbt_jax.spec import load_spec
from verify.demonstrations import check_demonstrations, derive_masks, jax_rollouts
from verify.properties import SubtaskFormulas

pytestmark = pytest.mark.slow  # the BFS expert steps the JAX env ~1e4 times (about 1-2 min on 2 cores)


@pytest.fixture(scope="module")
def demos():
    env = envs.make("doorkey", size=6)
    expert = jax_rollouts(env, range(6), "expert")
    random = jax_rollouts(env, range(12), "random", length=25)
    return env, expert, random


def subtasks(space, edits=None):
    spec = load_spec("experiments/specs/doorkey.yaml")
    out = []
    for i, st in enumerate(spec.subtasks):
        c, p = st.completion, st.proximity
        if edits and i in edits:
            c, p = edits[i]
        out.append(SubtaskFormulas(st.name, parse_formula(c, space), parse_formula(p, space)))
    return out


def test_expert_reaches_goal_and_shipped_formulas_pass(demos):
    env, expert, random = demos
    assert len(expert) == 6 and all(len(tr["actions"]) < 40 for tr in expert)
    res = check_demonstrations(env.task_space, subtasks(env.task_space), expert, random, n_distinct=5)
    assert all(r.verdict == "pass" for r in res), [(r.spec, r.subtask, r.verdict, r.detail) for r in res]


def test_bad_formulas_fail_on_demonstrations(demos):
    env, expert, random = demos
    sp = env.task_space
    res = check_demonstrations(sp, subtasks(sp, {0: ("True", "adjacent(agent_pos, key_pos[YELLOW])"),
                                                 1: ("door_state[YELLOW] == OPEN", "agent_pos == door_pos[YELLOW]")}),
                               expert, random, n_distinct=5)
    v = {(r.spec, r.subtask): r.verdict for r in res}
    assert v[("completion_nontriviality", 0)] == "fail"
    assert v[("proximity_correctness", 1)] == "fail"
    assert v[("maximal_reward", None)] == "fail"  # the optimal expert walks through the doorway


def test_masks_from_expert_demonstrations(demos):
    env, expert, _ = demos
    masks = derive_masks(env.task_space, subtasks(env.task_space), expert)
    assert "pickup" in masks[0]["interact_mask"] and "toggle" in masks[1]["interact_mask"]
    assert set(masks[0]["navigate_mask"]) <= {"left", "right", "forward"}
