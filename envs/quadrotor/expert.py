"""A scripted DroneSupplier grid policy (breadth-first search on the grid), for testing the
deployment loop without a trained policy: if the loop, the controller and the grid derivation
are right, this expert succeeds on the drone as it does on the grid.

The plan: while the key of the mission colour is not carried, face the cell holding it (the
mission box until toggled open, then the key, also after a stochastic drop) and toggle the box /
pick up the key; then face the locked mission door and toggle it. Moves are the shortest
left / right / forward sequence to a pose facing the target (BFS over (x, y, direction)).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from envs.minigrid.constants import (
    BOX,
    COLOR,
    CONTENT_COLOR,
    CONTENT_TYPE,
    DIR_TO_VEC,
    DONE,
    DOOR,
    EMPTY,
    FLOOR,
    FORWARD,
    GOAL,
    KEY,
    LEFT,
    OPEN,
    PICKUP,
    RIGHT,
    STATE,
    TOGGLE,
    TYPE,
)


def _passable(c) -> bool:
    t = c[TYPE]
    return t in (EMPTY, GOAL, FLOOR) or (t == DOOR and c[STATE] == OPEN)


def _first_action(grid, pos, d, target) -> int:
    """First action of a shortest left/right/forward path to a pose facing `target`; DONE if none."""
    h, w = grid.shape[:2]
    start = (int(pos[0]), int(pos[1]), int(d))
    seen = {start: None}
    q = deque([start])
    while q:
        s = q.popleft()
        x, y, k = s
        if (x + DIR_TO_VEC[k][0], y + DIR_TO_VEC[k][1]) == target:
            while seen[s] is not None and seen[s][0] != start:
                s = seen[s][0]
            return int(seen[s][1]) if seen[s] is not None else -1
        nxt = [((x, y, (k + 3) % 4), LEFT), ((x, y, (k + 1) % 4), RIGHT)]
        fx, fy = x + DIR_TO_VEC[k][0], y + DIR_TO_VEC[k][1]
        if 0 <= fx < w and 0 <= fy < h and _passable(grid[fy, fx]):
            nxt.append(((fx, fy, k), FORWARD))
        for n, a in nxt:
            if n not in seen:
                seen[n] = (s, a)
                q.append(n)
    return DONE


def expert_action(state) -> int:
    """The expert's action for one MiniGridState (numpy or JAX arrays)."""
    grid = np.asarray(state.grid)
    pos, d = np.asarray(state.agent_pos), int(state.agent_dir)
    box_c, key_c, door_c = (int(v) for v in np.asarray(state.task_vars)[:3])
    carrying = np.asarray(state.carrying)
    if carrying[TYPE] == KEY and carrying[COLOR] == key_c:
        target = np.argwhere((grid[..., TYPE] == DOOR) & (grid[..., COLOR] == door_c))
        act = TOGGLE
    else:
        target = np.argwhere((grid[..., TYPE] == KEY) & (grid[..., COLOR] == key_c))
        act = PICKUP
        if not len(target):
            target = np.argwhere((grid[..., TYPE] == BOX) & (grid[..., COLOR] == box_c)
                                 & (grid[..., CONTENT_TYPE] == KEY) & (grid[..., CONTENT_COLOR] == key_c))
            act = TOGGLE
    if not len(target):
        return DONE
    ty, tx = (int(v) for v in target[0])
    first = _first_action(grid, pos, d, (tx, ty))
    return act if first == -1 else first


def expert_policy(env_states, need=None) -> np.ndarray:
    """Actions int32[n] for a batch of MiniGridStates (leading axis n); where `need` (bool[n]) is
    false the action is DONE without planning."""
    import jax

    s = jax.device_get(env_states)
    n = s.agent_pos.shape[0]
    need = np.ones(n, bool) if need is None else np.asarray(need, bool)
    return np.array([expert_action(jax.tree_util.tree_map(lambda x: x[i], s)) if need[i] else DONE
                     for i in range(n)], np.int32)
