"""Demonstration-based checking (paper appendix "Testing MRBTs using Demonstrations").

The five specifications checked on recorded trajectories instead of the symbolic model:
completion correctness, proximity correctness and non-regressive maximal reward on expert
demonstrations (all of them, or at least N for maximal reward), the two non-triviality specs on
random-policy demonstrations (at least N with the formula never true). Also derives initial
action masks from expert demonstrations: the actions taken while each subtask's navigation
(phi false) or interaction (phi true) leaf is the active one.

A trajectory is a dict {"task": {var: index}, "predicates": [dict per step], "actions": [int]}
(len(actions) == len(predicates) - 1). `jax_rollouts` records them from the JAX environments:
an optimal breadth-first planner over the environment's own step function (the MiniGrid
expert) and a uniform random policy. No demonstration check proves anything (the paper's
caveat): they test in-distribution behaviour of one policy.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Mapping, Sequence

import numpy as np

from mrbt_jax.logic import evaluate, parse_formula
from mrbt_jax.schema import TaskSpace
from verify.properties import SubtaskFormulas


@dataclasses.dataclass
class DemoResult:
    spec: str
    subtask: int | None
    verdict: str  # pass | fail
    satisfied: int
    total: int
    detail: str = ""
    failing: int | None = None  # index of a violating trajectory


def _labels(f, traj) -> list[bool]:
    return [bool(evaluate(f, p, traj["task"])) for p in traj["predicates"]]


def check_demonstrations(space: TaskSpace, subs: Sequence[SubtaskFormulas], expert: Sequence[Mapping],
                         random: Sequence[Mapping], n_distinct: int = 10) -> list[DemoResult]:
    goal = parse_formula(space.goal, space)
    out = []
    goals = [_labels(goal, tr) for tr in expert]
    reached = [i for i, g in enumerate(goals) if any(g)]
    for i, st in enumerate(subs):
        psi = [_labels(st.completion, tr) for tr in expert]
        bad = [k for k in reached if not any(psi[k][: goals[k].index(True) + 1])]
        out.append(DemoResult("completion_correctness", i, "fail" if bad else "pass", len(reached) - len(bad),
                              len(reached), "expert reaches the goal without psi" if bad else "",
                              bad[0] if bad else None))
        rnd = [_labels(st.completion, tr) for tr in random]
        never = sum(not any(x) for x in rnd)
        out.append(DemoResult("completion_nontriviality", i, "pass" if never >= n_distinct else "fail", never,
                              len(random), f"{never} random demonstrations never satisfy psi"))
        if st.proximity is not None:
            phi = [_labels(st.proximity, tr) for tr in expert]
            viol = [k for k in range(len(expert))
                    if any(not psi[k][t] and psi[k][t + 1] and not phi[k][t] for t in range(len(psi[k]) - 1))]
            out.append(DemoResult("proximity_correctness", i, "fail" if viol else "pass", len(expert) - len(viol),
                                  len(expert), "psi switched on without phi" if viol else "",
                                  viol[0] if viol else None))
            rphi = [_labels(st.proximity, tr) for tr in random]
            never = sum(not any(x) for x in rphi)
            out.append(DemoResult("proximity_nontriviality", i, "pass" if never >= n_distinct else "fail", never,
                                  len(random), f"{never} random demonstrations never satisfy phi"))
    psis = [[_labels(st.completion, tr) for st in subs] for tr in expert]
    good = 0
    for k in reached:
        end = goals[k].index(True)
        if all(not ps[t] or ps[t + 1] for ps in psis[k] for t in range(end)):
            good += 1
    need = min(n_distinct, len(reached)) if reached else n_distinct
    out.append(DemoResult("maximal_reward", None, "pass" if reached and good >= need else "fail", good, len(reached),
                          f"{good} of {len(reached)} goal-reaching expert demonstrations are non-regressive"))
    return out


def derive_masks(space: TaskSpace, subs: Sequence[SubtaskFormulas], expert: Sequence[Mapping]) -> list[dict]:
    """Per subtask: the action names the experts used while it was the first incomplete subtask,
    split by its proximity formula (navigate: phi false, interact: phi true)."""
    nav = [set() for _ in subs]
    act = [set() for _ in subs]
    for tr in expert:
        psi = [_labels(st.completion, tr) for st in subs]
        phi = [_labels(st.proximity, tr) if st.proximity is not None else None for st in subs]
        for t, a in enumerate(tr["actions"]):
            active = next((i for i in range(len(subs)) if not psi[i][t]), None)
            if active is None:
                continue
            near = phi[active][t] if phi[active] is not None else False
            (act if near else nav)[active].add(space.actions[a])
    order = list(space.actions)
    return [{"name": st.name, "navigate_mask": sorted(nav[i], key=order.index),
             "interact_mask": sorted(act[i], key=order.index)} for i, st in enumerate(subs)]


# -- recording demonstrations from the JAX environments -------------------------------------------

def _as_np(preds) -> dict:
    return {k: np.asarray(v) for k, v in preds.items()}


@functools.lru_cache(maxsize=8)
def _expander(env):
    """Jitted step of a batch of states under every action (cached per env: compile once)."""
    import jax

    one = lambda s, a: env.step(jax.random.PRNGKey(0), s, a, env.default_params)  # noqa: E731
    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None)))


def expert_plan(env, state, max_depth: int = 200, max_states: int = 200_000):
    """Shortest action sequence to the task goal by breadth-first search over the environment's
    own (deterministic) step function, one batched step per depth; None if none within limits."""
    import jax
    import jax.numpy as jnp

    acts = jnp.arange(env.num_actions, dtype=jnp.int32)
    expand = _expander(env)

    def keys(s):
        g, p, d, c = (np.asarray(x) for x in (s.grid, s.agent_pos, s.agent_dir, s.carrying))
        return [(g[i].tobytes(), tuple(p[i]), int(d[i]), c[i].tobytes()) for i in range(len(d))]

    frontier = jax.tree_util.tree_map(lambda x: x[None], state)
    plans = [[]]
    seen = set(keys(frontier))
    for _ in range(max_depth):
        _, ns, _, _, _, info = expand(frontier, acts)
        succ = np.asarray(info["success"])[: len(plans)]
        hit = np.argwhere(succ)
        if len(hit):
            i, a = hit[0]
            return plans[i] + [int(a)]
        flat = jax.tree_util.tree_map(lambda x: x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:]), ns)
        keep, new_plans = [], []
        for k, key in enumerate(keys(flat)[: len(plans) * env.num_actions]):
            if key not in seen:
                seen.add(key)
                keep.append(k)
                new_plans.append(plans[k // env.num_actions] + [k % env.num_actions])
        if not keep or len(seen) > max_states:
            return None
        # pad the frontier to a power of two so the batched step compiles only ~log2(n) times
        size = 1 << (len(keep) - 1).bit_length()
        idx = jnp.asarray(keep + [keep[0]] * (size - len(keep)))
        frontier = jax.tree_util.tree_map(lambda x: x[idx], flat)
        plans = new_plans
    return None


def jax_rollouts(env, seeds: Sequence[int], policy: str = "expert", length: int = 25, rng_seed: int = 0) -> list:
    """Demonstrations from env.reset(PRNGKey(seed)): 'expert' (optimal plan, then stop) or
    'random' (uniform actions for `length` steps; stops at the goal)."""
    import jax
    import jax.numpy as jnp

    step = jax.jit(lambda k, s, a: env.step(k, s, a, env.default_params))
    rng = np.random.default_rng(rng_seed)
    out = []
    for seed in seeds:
        _, st = env.reset(jax.random.PRNGKey(seed), env.default_params)
        task = {k: int(v) for k, v in env.task(st).items()}
        if policy == "expert":
            actions = expert_plan(env, st)
            if actions is None:
                continue
        elif policy == "random":
            actions = [int(a) for a in rng.integers(0, env.num_actions, size=length)]
        else:
            raise ValueError(f"policy must be 'expert' or 'random', got {policy!r}")
        preds = [_as_np(env.predicates(st))]
        done_actions = []
        for t, a in enumerate(actions):
            _, st, _, term, _, info = step(jax.random.PRNGKey(t), st, jnp.int32(a))
            preds.append(_as_np(env.predicates(st)))
            done_actions.append(int(a))
            if bool(term):
                break
        out.append({"task": task, "predicates": preds, "actions": done_actions, "seed": int(seed)})
    return out
