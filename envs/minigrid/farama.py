"""Bridges to Farama minigrid, the reference: import a Farama env's state into the JAX state, and
the stochastic key-drop rule as a Farama wrapper (so both sides can be driven with the same
injected draws). Used by the parity tests and the benchmark."""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import CHANNELS, EMPTY, EMPTY_CELL, TOGGLE, TYPE
from envs.minigrid.core import OBJECT_TYPES, MiniGridState, object_cells
from envs.minigrid.env import DROP_PROB, MiniGridEnv


def encode_object(obj) -> np.ndarray:
    """A Farama WorldObj (or None) -> our uint8[5] cell."""
    if obj is None:
        return EMPTY_CELL.copy()
    out = np.zeros(CHANNELS, np.uint8)
    out[:3] = obj.encode()
    out[3:] = (EMPTY, 0)
    inner = getattr(obj, "contains", None)
    if inner is not None:
        if getattr(inner, "contains", None) is not None:
            raise ValueError("nested box contents cannot be represented")
        out[3:] = inner.encode()[:2]
    return out


def encode_grid(grid) -> np.ndarray:
    """Farama Grid -> uint8[H, W, 5] indexed [y, x]."""
    out = np.zeros((grid.height, grid.width, CHANNELS), np.uint8)
    for y in range(grid.height):
        for x in range(grid.width):
            out[y, x] = encode_object(grid.get(x, y))
    return out


def state_from_farama(env: MiniGridEnv, farama_env) -> MiniGridState:
    """The JAX state equal to a (reset or mid-episode) Farama env's state."""
    u = farama_env.unwrapped
    if (u.width, u.height) != (env.width, env.height):
        raise ValueError(f"grid size {u.width}x{u.height} does not match {env!r} ({env.width}x{env.height})")
    task_vars = env.codec.parse_vars(u.mission)
    grid = encode_grid(u.grid)
    return MiniGridState(
        grid=jnp.asarray(grid),
        agent_pos=jnp.asarray(np.asarray(u.agent_pos), jnp.int32),
        agent_dir=jnp.int32(u.agent_dir),
        carrying=jnp.asarray(encode_object(u.carrying)),
        step_count=jnp.int32(u.step_count),
        task_vars=jnp.asarray(task_vars),
        mission=env.codec.encode_vars(jnp.asarray(task_vars)),
        objects=jnp.asarray(object_cells_of(grid, encode_object(u.carrying), env.max_objects, grow=True)),
    )


def object_cells_of(grid: np.ndarray, carrying: np.ndarray, capacity: int, grow: bool = False) -> np.ndarray:
    """`core.object_cells` on the host. A state with more objects (the carried one included: it can
    be dropped) than `capacity` is refused, or with `grow` gets a longer index (states of grids an
    env's generator never makes, such as the tests' cluttered ones; the rules work at any length)."""
    cells = np.flatnonzero(np.isin(grid[..., TYPE].reshape(-1), OBJECT_TYPES)).astype(np.int32)
    held = int(np.isin(carrying[TYPE], OBJECT_TYPES))
    if grow:
        capacity = max(capacity, len(cells) + held)
    if len(cells) + held > capacity:
        raise ValueError(f"the grid holds {len(cells)} keys/doors/boxes/goals and {held} carried, more than the "
                         f"env's max_objects={capacity}")
    return np.asarray(object_cells(jnp.asarray(grid), capacity))


class StochasticKeyDrop(gym.Wrapper):
    """The original's stochastic MiniGrid rule (docs/reference.md) on a Farama env: after a step in which the agent
    carries an object and the action was not toggle, with probability p the object is dropped
    into the first empty neighbouring cell (east, south, west, north). `draw()` supplies the
    U[0,1) number of each step (default: the env's np_random); tests inject their own."""

    def __init__(self, env, p: float = DROP_PROB, draw: Callable[[], float] | None = None):
        super().__init__(env)
        self.p = float(p)
        self._draw = draw
        self.last_dropped = False

    def set_draw(self, draw: Callable[[], float] | None):
        self._draw = draw

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        u = self.env.unwrapped
        u_draw = self._draw() if self._draw is not None else float(u.np_random.random())
        self.last_dropped = False
        if u.carrying is not None and int(action) != TOGGLE and u_draw < self.p:
            ax, ay = (int(v) for v in u.agent_pos)
            for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
                x, y = ax + dx, ay + dy
                if 0 <= x < u.width and 0 <= y < u.height and u.grid.get(x, y) is None:
                    u.grid.set(x, y, u.carrying)
                    u.carrying.cur_pos = (x, y)
                    u.carrying = None
                    self.last_dropped = True
                    obs = u.gen_obs()
                    break
        info = dict(info, key_dropped=self.last_dropped)
        return obs, reward, terminated, truncated, info
