"""The JAX MiniGrid environment: one class, the task spaces differ by generator and success rule.

Contract: envs/base.py. Rewards, termination and truncation as minigrid: success pays
1 - 0.9 * step_count / max_steps (step_count after the increment), terminated on success (or
lava), truncated when step_count >= max_steps. In the stochastic variant the key-drop rule of
`core.stochastic_drop` runs after the action, with its uniform draw taken from the step key.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.minigrid.constants import COLOR, DOOR, GOAL, NUM_ACTIONS, OPEN, STATE, TYPE
from envs.minigrid.core import MiniGridParams, MiniGridState, apply_action, stochastic_drop
from envs.minigrid.mission import MissionCodec
from envs.minigrid.observation import observe
from envs.minigrid.predicates import predicates
from mrbt_jax.logic import compile_formula, parse_formula
from mrbt_jax.schema import TaskSpace

DROP_PROB = 0.05


class MiniGridEnv:
    """Base of the JAX task spaces. Subclasses set the class attributes and `generate`."""

    task_space: TaskSpace
    width: int
    height: int
    max_steps: int
    boxes_pickable: bool = True
    #: the most object cells (keys, doors, boxes, goals) a generated grid holds: the length of
    #: MiniGridState.objects
    max_objects: int
    #: "goal": success = stepping onto the goal; "mission_door": success = a toggle that leaves the
    #: door of colour task.door_color open
    success_rule: str = "goal"

    def __init__(self, *, stochastic: bool = False, max_steps: int | None = None):
        if max_steps is not None:
            if int(max_steps) < 1:
                raise ValueError(f"max_steps must be >= 1, got {max_steps}")
            self.max_steps = int(max_steps)
        self.stochastic = bool(stochastic)
        self.codec = MissionCodec(self.task_space)
        self._goal = compile_formula(parse_formula(self.task_space.goal, self.task_space))
        if self.success_rule == "mission_door":
            self._door_var = list(self.task_space.task_vars).index("door_color")

    # --- contract -------------------------------------------------------------------------
    @property
    def default_params(self) -> MiniGridParams:
        return MiniGridParams(max_steps=jnp.int32(self.max_steps),
                              drop_prob=jnp.float32(DROP_PROB if self.stochastic else 0.0))

    @property
    def num_actions(self) -> int:
        return NUM_ACTIONS

    def reset(self, key, params=None):
        state = self.generate(key)
        return observe(state), state

    def step(self, key, state, action, params=None):
        draw = jax.random.uniform(key)
        return self.step_with_draw(state, action, params, draw)

    def predicates(self, state) -> dict:
        return predicates(state)

    def task(self, state) -> dict:
        return {name: state.task_vars[i] for i, name in enumerate(self.task_space.task_vars)}

    # --- helpers --------------------------------------------------------------------------
    def generate(self, key) -> MiniGridState:
        raise NotImplementedError

    def observe(self, state) -> dict:
        return observe(state)

    def success(self, state):
        """The task goal g at `state`, by the task space's goal formula over the predicates."""
        return jnp.asarray(self._goal(predicates(state), self.task(state)), bool)

    def fast_success(self, state):
        """The same truth value as `success`, computed without the full predicate pass (tests hold
        the two together): "goal": the agent stands on the goal; "mission_door": the door of
        colour task.door_color is open and the agent is not standing in it."""
        grid = state.grid
        if self.success_rule == "goal":
            return grid[state.agent_pos[1], state.agent_pos[0], TYPE] == GOAL
        door_color = state.task_vars[self._door_var]
        h, w = grid.shape[:2]
        cells = state.objects
        at = grid.reshape(h * w, -1)[jnp.maximum(cells, 0)]
        is_door = (cells >= 0) & (at[:, TYPE] == DOOR) & (at[:, COLOR] == door_color)
        first = jnp.min(jnp.where(is_door, cells, h * w), initial=h * w)
        first_c = jnp.minimum(first, h * w - 1)
        open_ = grid.reshape(h * w, -1)[first_c, STATE] == OPEN
        return (first < h * w) & open_ & (first_c != state.agent_pos[1] * w + state.agent_pos[0])

    def step_with_draw(self, state, action, params, draw):
        """`step` with the stochastic drop's U[0,1) draw given explicitly (tests inject it)."""
        params = self.default_params if params is None else params
        # the faced cell and the drop's cell are written by one scatter (envs/minigrid/core.py)
        out = apply_action(state, action, self.boxes_pickable, write=False)
        new, dropped = stochastic_drop(out.state, action, draw, params.drop_prob, pending=out.front_write)
        step_count = state.step_count + 1
        new = new.replace(step_count=step_count)
        if self.success_rule == "goal":
            won = out.reached_goal
        else:
            door_color = state.task_vars[self._door_var]
            won = out.toggled_door & (out.front_cell[COLOR] == door_color) & (out.door_state_after == 0)
        terminated = won | out.entered_lava
        reward = jnp.where(won, 1.0 - 0.9 * (step_count / params.max_steps), 0.0).astype(jnp.float32)
        truncated = step_count >= params.max_steps
        info = {"success": self.fast_success(new), "key_dropped": dropped}
        return observe(new), new, reward, terminated, truncated, info

    def __repr__(self):
        return f"{type(self).__name__}(task_space={self.task_space.name!r}, stochastic={self.stochastic})"
