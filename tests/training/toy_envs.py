"""Tiny jittable environments following envs/base.py, for proving the learner and the wrapper
independently of the real MiniGrid / Fetch environments.

- `TraceEnv`: replays a hand-made table of boolean labels, one row per step (reset = row 0); the
  task succeeds on the step whose row has `goal` true. Used to check each ablation's exact reward.
- `KeyCorridor`: a 1-D corridor; pick up the key, then reach the right end. Flat "state" obs, so
  the MLP network is used. Random behaviour rarely succeeds within the time limit.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from mrbt_jax.schema import Predicate, TaskSpace, make_schema, register_task_space

TRACE_ACTIONS = ("left", "right", "pickup", "toggle")
TRACE_SPACE = register_task_space(TaskSpace(
    name="toy_trace",
    template="do subtask one, then subtask two",
    task_vars={},
    schema=make_schema([Predicate(n, "bool", doc=n) for n in ("c1", "p1", "c2", "p2", "goal")], []),
    actions=TRACE_ACTIONS,
    goal="goal",
))

TRACE_SPEC = {
    "format": "mrbt-spec/1",
    "task_space": "toy_trace",
    "provenance": {"source": "hand-written"},
    "subtasks": [
        {"name": "one", "completion": "c1", "proximity": "p1",
         "navigate_mask": ["left", "right"], "interact_mask": ["pickup"]},
        {"name": "two", "completion": "c2", "proximity": "p2",
         "navigate_mask": ["left", "right"], "interact_mask": ["toggle"]},
    ],
}


class TraceState(struct.PyTreeNode):
    t: jax.Array


@dataclasses.dataclass(frozen=True)
class TraceEnv:
    rows: tuple  # tuple of (c1, p1, c2, p2, goal) bool tuples
    task_space: TaskSpace = TRACE_SPACE

    @property
    def num_actions(self):
        return len(TRACE_ACTIONS)

    @property
    def default_params(self):
        return None

    def _table(self):
        return jnp.asarray(self.rows, jnp.bool_)

    def _obs(self, state):
        return {"state": self._table()[state.t].astype(jnp.float32)}

    def reset(self, key, params):
        s = TraceState(jnp.zeros((), jnp.int32))
        return self._obs(s), s

    def step(self, key, state, action, params):
        t = jnp.minimum(state.t + 1, len(self.rows) - 1)
        s = TraceState(t)
        success = self._table()[t, 4]
        return self._obs(s), s, success.astype(jnp.float32), success, t == len(self.rows) - 1, {"success": success}

    def predicates(self, state):
        row = self._table()[state.t]
        return {n: row[i] for i, n in enumerate(("c1", "p1", "c2", "p2", "goal"))}

    def task(self, state):
        return {}


# -- KeyCorridor -----------------------------------------------------------------------------------

CORRIDOR_ACTIONS = ("left", "right", "pickup", "drop", "noop")


def corridor_space(length: int) -> TaskSpace:
    name = f"toy_corridor{length}"
    pos = dict(kind="int", low=0, high=length - 1)
    return register_task_space(TaskSpace(
        name=name,
        template="pick up the key and go to the right end",
        task_vars={},
        schema=make_schema([
            Predicate("agent_pos", doc="agent cell", **pos),
            Predicate("key_pos", doc="key cell, -1 when carried", sentinel=True, **pos),
            Predicate("carrying", "bool", doc="agent holds the key"),
            Predicate("goal_pos", doc="the right end", **pos),
        ], []),
        actions=CORRIDOR_ACTIONS,
        goal="carrying and agent_pos == goal_pos",
    ))


def corridor_spec(length: int) -> dict:
    return {
        "format": "mrbt-spec/1",
        "task_space": f"toy_corridor{length}",
        "provenance": {"source": "hand-written"},
        "subtasks": [
            {"name": "pick up key", "completion": "carrying", "proximity": "agent_pos == key_pos",
             "navigate_mask": ["left", "right"], "interact_mask": ["pickup"]},
            {"name": "reach end", "completion": "carrying and agent_pos == goal_pos",
             "proximity": "carrying and agent_pos == goal_pos", "navigate_mask": ["left", "right"],
             "interact_mask": ["left", "right"]},
        ],
    }


class CorridorState(struct.PyTreeNode):
    agent: jax.Array
    key_pos: jax.Array  # -1 when carried
    t: jax.Array


class CorridorParams(struct.PyTreeNode):
    max_steps: int = struct.field(pytree_node=False, default=24)


@dataclasses.dataclass(frozen=True)
class KeyCorridor:
    length: int = 7
    stochastic: bool = False  # the carried key falls with probability 0.05 per step

    def __post_init__(self):
        object.__setattr__(self, "task_space", corridor_space(self.length))

    @property
    def drop_prob(self) -> float:
        return 0.05 if self.stochastic else 0.0

    @property
    def max_steps(self) -> int:
        return self.default_params.max_steps

    @property
    def num_actions(self):
        return len(CORRIDOR_ACTIONS)

    @property
    def default_params(self):
        return CorridorParams()

    def _obs(self, s):
        L = self.length
        carrying = s.key_pos < 0
        return {"state": jnp.concatenate([
            jax.nn.one_hot(s.agent, L), jax.nn.one_hot(jnp.where(carrying, L, s.key_pos), L + 1),
            carrying[None].astype(jnp.float32)])}

    def reset(self, key, params):
        ka, kk = jax.random.split(key)
        agent = jax.random.randint(ka, (), 0, self.length - 1)
        key_pos = jax.random.randint(kk, (), 0, self.length - 1)
        s = CorridorState(agent, key_pos, jnp.zeros((), jnp.int32))
        return self._obs(s), s

    def step(self, key, s, action, params):
        carrying = s.key_pos < 0
        agent = jnp.clip(s.agent + jnp.where(action == 0, -1, 0) + jnp.where(action == 1, 1, 0), 0, self.length - 1)
        key_pos = jnp.where((action == 2) & (s.key_pos == s.agent), -1, s.key_pos)
        key_pos = jnp.where((action == 3) & carrying, s.agent, key_pos)
        fall = jax.random.bernoulli(key, self.drop_prob) & (key_pos < 0)
        key_pos = jnp.where(fall, agent, key_pos)
        t = s.t + 1
        ns = CorridorState(agent, key_pos, t)
        success = (key_pos < 0) & (agent == self.length - 1)
        truncated = (t >= params.max_steps) & ~success
        return self._obs(ns), ns, success.astype(jnp.float32), success, truncated, {"success": success}

    def predicates(self, s):
        return {"agent_pos": s.agent, "key_pos": s.key_pos, "carrying": s.key_pos < 0,
                "goal_pos": jnp.asarray(self.length - 1, jnp.int32)}

    def task(self, s):
        return {}
