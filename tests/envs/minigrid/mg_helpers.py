"""Test helpers for the MiniGrid parity tests: a noisy planner to drive episodes through the
interesting events (pickup, unlock, box opening, goal), a Farama rollout recorder and its JAX replay.
"""

from __future__ import annotations

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import (
    BOX,
    CLOSED,
    COLOR,
    CONTENT_COLOR,
    CONTENT_TYPE,
    DIR_TO_VEC,
    DOOR,
    EMPTY,
    FORWARD,
    GOAL,
    KEY,
    LEFT,
    LOCKED,
    OPEN,
    PICKUP,
    RIGHT,
    STATE,
    TOGGLE,
    TYPE,
)
from envs.minigrid.farama import encode_grid, encode_object, state_from_farama


def _target(grid, carrying):
    """(x, y, action) of the next object to interact with, or None."""
    t, c = grid[..., TYPE], grid[..., COLOR]
    locked = np.argwhere((t == DOOR) & (grid[..., STATE] == LOCKED))
    if len(locked):
        y, x = locked[0]
        color = c[y, x]
        if carrying[TYPE] == KEY and carrying[COLOR] == color:
            return x, y, TOGGLE
        keys = np.argwhere((t == KEY) & (c == color))
        if len(keys):
            return keys[0][1], keys[0][0], PICKUP
        boxes = np.argwhere((t == BOX) & (grid[..., CONTENT_TYPE] == KEY) & (grid[..., CONTENT_COLOR] == color))
        if len(boxes):
            return boxes[0][1], boxes[0][0], TOGGLE
    goals = np.argwhere(t == GOAL)
    if len(goals):
        return goals[0][1], goals[0][0], FORWARD
    return None


def _passable(grid, carrying):
    t, s = grid[..., TYPE], grid[..., STATE]
    door_ok = (t == DOOR) & ((s == OPEN) | (s == CLOSED) |
                             ((s == LOCKED) & (carrying[TYPE] == KEY) & (grid[..., COLOR] == carrying[COLOR])))
    return (t == EMPTY) | (t == GOAL) | door_ok


def expert_action(grid, pos, direction, carrying) -> int:
    """Shortest-path action towards the next target (closed doors are opened on the way)."""
    tgt = _target(grid, carrying)
    if tgt is None:
        return LEFT
    tx, ty, act = tgt
    x, y = int(pos[0]), int(pos[1])
    fx, fy = x + DIR_TO_VEC[direction][0], y + DIR_TO_VEC[direction][1]
    if (fx, fy) == (tx, ty):
        return act
    h, w = grid.shape[:2]
    ok = _passable(grid, carrying)
    dist = np.full((h, w), -1, np.int32)
    q = deque()
    for dx, dy in DIR_TO_VEC:
        sx, sy = tx + dx, ty + dy
        if 0 <= sx < w and 0 <= sy < h and (ok[sy, sx] or (sx, sy) == (x, y)):
            dist[sy, sx] = 0
            q.append((sx, sy))
    while q:
        cx, cy = q.popleft()
        for dx, dy in DIR_TO_VEC:
            nx, ny = cx + dx, cy + dy
            if 0 <= nx < w and 0 <= ny < h and dist[ny, nx] < 0 and (ok[ny, nx] or (nx, ny) == (x, y)):
                dist[ny, nx] = dist[cy, cx] + 1
                q.append((nx, ny))
    if dist[y, x] < 0:
        return RIGHT
    if dist[y, x] == 0:  # next to the target: turn towards it
        want = next(d for d in range(4) if (x + DIR_TO_VEC[d][0], y + DIR_TO_VEC[d][1]) == (tx, ty))
    else:
        want = next(d for d in range(4)
                    if 0 <= x + DIR_TO_VEC[d][0] < w and 0 <= y + DIR_TO_VEC[d][1] < h
                    and dist[y + DIR_TO_VEC[d][1], x + DIR_TO_VEC[d][0]] == dist[y, x] - 1)
    if want == direction:
        front = grid[fy, fx]
        return TOGGLE if front[TYPE] == DOOR and front[STATE] != OPEN else FORWARD
    return RIGHT if want == (direction + 1) % 4 else LEFT


def farama_episode(fenv, rng: np.random.Generator, eps: float = 0.3, draws=None):
    """Play one episode (already reset) to its end with the eps-noisy expert. Returns per-step records.
    draws: optional float array of U[0,1) numbers, one per step, for a StochasticKeyDrop wrapper."""
    u = fenv.unwrapped
    rec = {k: [] for k in ("action", "image", "direction", "agent_pos", "carrying", "reward",
                           "terminated", "truncated", "dropped")}
    t = 0
    while True:
        if rng.random() < eps:
            a = int(rng.integers(0, 7))
        else:
            a = expert_action(encode_grid(u.grid), u.agent_pos, u.agent_dir, encode_object(u.carrying))
        if draws is not None:
            fenv.set_draw(lambda v=float(draws[t]): v)
        obs, r, term, trunc, info = fenv.step(a)
        rec["action"].append(a)
        rec["image"].append(obs["image"])
        rec["direction"].append(obs["direction"])
        rec["agent_pos"].append(np.asarray(u.agent_pos))
        rec["carrying"].append(encode_object(u.carrying)[:3])
        rec["reward"].append(r)
        rec["terminated"].append(term)
        rec["truncated"].append(trunc)
        rec["dropped"].append(info.get("key_dropped", False))
        t += 1
        if term or trunc:
            break
    return {k: np.asarray(v) for k, v in rec.items()}


def assert_same(far, jx, where=""):
    n = len(far["action"])
    for k in ("image", "direction", "agent_pos", "carrying", "terminated", "truncated", "dropped"):
        a, b = np.asarray(far[k]), np.asarray(jx[k])[:n]
        bad = np.nonzero(np.any((a != b).reshape(n, -1), axis=1))[0]
        assert len(bad) == 0, f"{where}: {k} differs first at step {bad[0]} (action {far['action'][bad[0]]})"
    np.testing.assert_allclose(far["reward"], jx["reward"][:n], atol=1e-6, err_msg=where)


def import_and_compare(env, fenv):
    """Import a reset Farama env into JAX and check the initial observation matches."""
    state = state_from_farama(env, fenv)
    obs = env.observe(state)
    fobs = fenv.unwrapped.gen_obs()
    np.testing.assert_array_equal(np.asarray(obs["image"]), fobs["image"])
    assert int(obs["direction"]) == fobs["direction"]
    np.testing.assert_array_equal(np.asarray(obs["mission"]), env.codec.encode_text(fobs["mission"]))
    return state


def run_parity(env, make_farama, seeds, eps=(0.1, 0.3, 1.0), draws_fn=None):
    """Farama episodes (one per seed) replayed in JAX in one vmapped scan; asserts every step.
    Returns the list of Farama records (for coverage checks) and the JAX records."""
    fars, states, draws_all = [], [], []
    horizon = int(env.max_steps)
    eps_cycle = eps if isinstance(eps, (tuple, list)) else (eps,)
    for i_seed, seed in enumerate(seeds):
        fenv = make_farama()
        fenv.reset(seed=int(seed))
        states.append(import_and_compare(env, fenv))
        draws = None if draws_fn is None else draws_fn(int(seed), horizon)
        fars.append(farama_episode(fenv, np.random.default_rng(int(seed) + 7919),
                                  eps=eps_cycle[i_seed % len(eps_cycle)], draws=draws))
        draws_all.append(np.ones(horizon, np.float32) if draws is None else draws.astype(np.float32))
    actions = np.zeros((len(seeds), horizon), np.int32)
    for i, f in enumerate(fars):
        actions[i, :len(f["action"])] = f["action"]
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *states)
    out = _replay_fn(env)(batch, jnp.asarray(actions), jnp.asarray(np.stack(draws_all)), env.default_params)
    out = jax.tree.map(np.asarray, out)
    jxs = []
    for i, (seed, f) in enumerate(zip(seeds, fars)):
        jx = {k: v[i] for k, v in out.items()}
        assert_same(f, jx, where=f"{env!r} seed {seed}")
        # info["success"] (direct) is the task space's goal formula over the predicates
        np.testing.assert_array_equal(jx["success"], jx["success_formula"])
        jxs.append(jx)
    return fars, jxs


_REPLAY_CACHE = {}


def _replay_fn(env):
    """One compiled replay per env class and grid size: envs that differ only in their params
    (deterministic / stochastic, max_steps) share it, which keeps the test run short."""
    key = (type(env), env.width, env.height)
    if key not in _REPLAY_CACHE:
        _REPLAY_CACHE[key] = jax.jit(jax.vmap(lambda s, a, d, p: _replay_traced(env, s, a, d, p),
                                              in_axes=(0, 0, 0, None)))
    return _REPLAY_CACHE[key]


def _replay_traced(env, state0, actions, draws, params):
    def body(state, xs):
        a, d = xs
        obs, state, r, term, trunc, info = env.step_with_draw(state, a, params, d)
        return state, {"image": obs["image"], "direction": obs["direction"], "agent_pos": state.agent_pos,
                       "carrying": state.carrying[:3], "reward": r, "terminated": term, "truncated": trunc,
                       "dropped": info["key_dropped"], "success": info["success"],
                       "success_formula": env.success(state)}

    return jax.lax.scan(body, state0, (actions, draws))[1]
