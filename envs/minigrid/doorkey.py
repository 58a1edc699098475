"""DoorKey (minigrid's DoorKeyEnv): a wall with a locked yellow door splits the grid; the yellow
key lies left of it, the goal is in the bottom-right corner.

Generator (same distribution as minigrid's `_gen_grid`): split column uniform in [2, n-3]; agent
uniform on the free cells left of the split with a uniform direction; door row uniform in
[1, n-3]; key uniform on the free cells left of the split other than the agent's (those free
cells are the rectangle x in [1, split-1], y in [1, n-2], so no masks are needed).
Sizes 5..16 as minigrid's DoorKey-5x5 ... 16x16. Max steps 10 n^2 as minigrid, except size 16,
which uses the paper's 500.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.minigrid.constants import DOOR, EMPTY_CELL, GOAL_CELL, KEY, LOCKED, WALL_CELL, YELLOW, cell
from envs.minigrid.core import MiniGridState
from envs.minigrid.env import MiniGridEnv
from envs.minigrid.sampling import set_cell, uniform_ints, walled_grid
from envs.minigrid.schema import ACTIONS, AT_GOAL, DOORKEY, minigrid_schema
from mrbt_jax.schema import TaskSpace, get_task_space, register_task_space

PAPER_MAX_STEPS_16 = 500


def doorkey_task_space(size: int) -> TaskSpace:
    """The task space of DoorKey-{size}x{size}: 'doorkey' for 16, 'doorkey-{n}x{n}' otherwise
    (registered on first use)."""
    if size == 16:
        return DOORKEY
    name = f"doorkey-{size}x{size}"
    try:
        return get_task_space(name)
    except KeyError:
        return register_task_space(TaskSpace(
            name=name, template=DOORKEY.template, task_vars={}, schema=minigrid_schema(size),
            actions=ACTIONS, goal=AT_GOAL,
            description=f"MiniGrid-DoorKey-{size}x{size}: as doorkey on a {size}x{size} grid, "
                        f"{10 * size * size} steps."))


class DoorKey(MiniGridEnv):
    max_objects = 3  # the door, the key, the goal

    def __init__(self, *, size: int = 16, stochastic: bool = False, max_steps: int | None = None):
        if not isinstance(size, int) or not 5 <= size <= 16:
            raise ValueError(f"DoorKey size must be an int in 5..16, got {size!r}")
        self.size = self.width = self.height = size
        self.task_space = doorkey_task_space(size)
        self.max_steps = PAPER_MAX_STEPS_16 if size == 16 else 10 * size * size
        self._base = walled_grid(size, size)
        self._base[size - 2, size - 2] = GOAL_CELL
        super().__init__(stochastic=stochastic, max_steps=max_steps)

    def generate(self, key) -> MiniGridState:
        n = self.size
        # two draws (envs/minigrid/sampling.py says why so few): the second's bounds depend on the split
        k_layout, k_cells = jax.random.split(key)
        split, agent_dir, door_y = uniform_ints(k_layout, (n - 4, 4, n - 3)) + jnp.array([2, 0, 1], jnp.int32)
        # left of the split, the free cells are exactly x in [1, split-1], y in [1, n-2]: sample the
        # agent uniformly there, then the key uniformly among the same cells minus the agent's
        width, height = split - 1, n - 2
        a, k = uniform_ints(k_cells, (width * height, width * height - 1))
        k = k + (k >= a)  # skip the agent's cell
        agent_pos = jnp.stack([1 + a % width, 1 + a // width])
        key_pos = jnp.stack([1 + k % width, 1 + k // width])
        xs = jnp.arange(n)[None, :]
        grid = jnp.where((xs == split)[..., None], jnp.asarray(WALL_CELL), jnp.asarray(self._base))
        grid = set_cell(grid, jnp.stack([split, door_y]), cell(DOOR, YELLOW, LOCKED))
        grid = set_cell(grid, key_pos, cell(KEY, YELLOW))
        task_vars = jnp.zeros((0,), jnp.int32)
        objects = jnp.stack([door_y * n + split, key_pos[1] * n + key_pos[0], jnp.int32((n - 2) * n + n - 2)])
        return MiniGridState(grid=grid, agent_pos=agent_pos, agent_dir=agent_dir, carrying=jnp.asarray(EMPTY_CELL),
                             step_count=jnp.int32(0), task_vars=task_vars,
                             mission=self.codec.encode_vars(task_vars), objects=objects.astype(jnp.int32))
