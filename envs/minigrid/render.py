"""Renderings of a MiniGrid state: text (terminals, counterexamples), RGB frames (numpy, or
jitted through the same tile atlas) and a GIF writer for rollouts."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.constants import (
    BALL,
    BOX,
    CLOSED,
    COLOR_RGB,
    CONTENT_TYPE,
    DOOR,
    EMPTY,
    FLOOR,
    GOAL,
    KEY,
    LAVA,
    LOCKED,
    OPEN,
    UNSEEN,
    WALL,
)
from envs.minigrid.schema import COLORS, OBJECT_TYPES

COLOR_LETTERS = "rgbpye"  # red green blue purple yellow grey(e)
_DIR_TEXT = (">>", "vv", "<<", "^^")
_OBJ_TEXT = {WALL: "#", FLOOR: "f", KEY: "K", BALL: "A", BOX: "B", GOAL: "G", LAVA: "V"}


def _np(state):
    return jax.tree.map(np.asarray, state)


def cell_text(c) -> str:
    t, col, s = int(c[0]), int(c[1]), int(c[2])
    if t in (EMPTY, UNSEEN):
        return "  "
    if t == WALL:
        return "##"
    if t == DOOR:
        return {OPEN: "_", CLOSED: "D", LOCKED: "L"}[s] + COLOR_LETTERS[col]
    if t == BOX and int(c[CONTENT_TYPE]) != EMPTY:
        return "X" + COLOR_LETTERS[col]  # a box with something inside
    return _OBJ_TEXT.get(t, "?") + COLOR_LETTERS[col]


def render_text(state, mission: str | None = None, legend: bool = True) -> str:
    """Two characters per cell, rows top to bottom; the agent as >> vv << ^^ (it hides its cell)."""
    s = _np(state)
    ax, ay = (int(v) for v in s.agent_pos)
    lines = []
    for y in range(s.grid.shape[0]):
        row = []
        for x in range(s.grid.shape[1]):
            row.append(_DIR_TEXT[int(s.agent_dir)] if (x, y) == (ax, ay) else cell_text(s.grid[y, x]))
        lines.append("".join(row))
    carry = s.carrying
    held = "nothing" if int(carry[0]) == EMPTY else f"{COLORS[int(carry[1])]} {OBJECT_TYPES[int(carry[0])]}"
    under = s.grid[ay, ax]
    facing = ("east", "south", "west", "north")[int(s.agent_dir)]
    on = "" if int(under[0]) == EMPTY else f"  standing on {cell_text(under)}"
    lines.append(f"step {int(s.step_count)}  agent ({ax}, {ay}) facing {facing}  carrying {held}{on}")
    if mission:
        lines.append(f"mission: {mission}")
    if legend:
        lines.append("legend: ## wall, D/L/_ closed/locked/open door, K key, B box, X box with contents, A ball, "
                     "G goal; colour letters r g b p y e(grey)")
    return "\n".join(lines)


# --- RGB -----------------------------------------------------------------------------------
def _tile(obj_type, color, state, size):
    """One tile (uint8[size, size, 3]) drawn from unit-square shapes, supersampled 3x."""
    n = size * 3
    v, u = (np.mgrid[0:n, 0:n] + 0.5) / n  # v down, u right
    img = np.zeros((n, n, 3), np.float32)
    c = COLOR_RGB[color].astype(np.float32)

    def rect(x0, x1, y0, y1):
        return (u >= x0) & (u <= x1) & (v >= y0) & (v <= y1)

    def circle(cx, cy, r):
        return (u - cx) ** 2 + (v - cy) ** 2 <= r * r

    img[(u < 0.031) | (v < 0.031)] = 100  # grid lines
    if obj_type in (WALL, GOAL):
        img[rect(0, 1, 0, 1)] = c
    elif obj_type == FLOOR:
        img[rect(0.031, 1, 0.031, 1)] = c / 2
    elif obj_type == LAVA:
        img[rect(0, 1, 0, 1)] = (255, 128, 0)
    elif obj_type == DOOR:
        if state == OPEN:
            img[rect(0.88, 1, 0, 1)] = c
            img[rect(0.92, 0.96, 0.04, 0.96)] = 0
        elif state == LOCKED:
            img[rect(0, 1, 0, 1)] = c
            img[rect(0.06, 0.94, 0.06, 0.94)] = 0.45 * c
            img[rect(0.52, 0.75, 0.50, 0.56)] = c
        else:
            img[rect(0, 1, 0, 1)] = c
            img[rect(0.04, 0.96, 0.04, 0.96)] = 0
            img[rect(0.08, 0.92, 0.08, 0.92)] = c
            img[rect(0.12, 0.88, 0.12, 0.88)] = 0
            img[circle(0.75, 0.5, 0.08)] = c
    elif obj_type == KEY:
        img[rect(0.50, 0.63, 0.31, 0.88) | rect(0.38, 0.50, 0.59, 0.66) | rect(0.38, 0.50, 0.81, 0.88)] = c
        img[circle(0.56, 0.28, 0.19)] = c
        img[circle(0.56, 0.28, 0.064)] = 0
    elif obj_type == BALL:
        img[circle(0.5, 0.5, 0.31)] = c
    elif obj_type == BOX:
        img[rect(0.12, 0.88, 0.12, 0.88)] = c
        img[rect(0.18, 0.82, 0.18, 0.82)] = 0
        img[rect(0.16, 0.84, 0.47, 0.53)] = c
    return img.reshape(size, 3, size, 3, 3).mean(axis=(1, 3)).astype(np.uint8)


def _agent_mask(direction, size):
    n = size * 3
    v, u = (np.mgrid[0:n, 0:n] + 0.5) / n
    # rotate the query point back to the east-facing triangle (0.12,0.19)-(0.87,0.5)-(0.12,0.81)
    ang = -0.5 * np.pi * direction
    du, dv = u - 0.5, v - 0.5
    ru = 0.5 + du * np.cos(ang) - dv * np.sin(ang)
    rv = 0.5 + du * np.sin(ang) + dv * np.cos(ang)
    inside = (ru >= 0.12) & (rv >= 0.19 + (ru - 0.12) * (0.31 / 0.75)) & (rv <= 0.81 - (ru - 0.12) * (0.31 / 0.75))
    return inside.reshape(size, 3, size, 3).mean(axis=(1, 3))


@functools.lru_cache(maxsize=8)
def tile_atlas(size: int = 16):
    """(tiles uint8[11, 6, 3, s, s, 3] by (type, colour, state), agent alpha float32[4, s, s])."""
    tiles = np.zeros((len(OBJECT_TYPES), len(COLORS), 3, size, size, 3), np.uint8)
    for t in range(len(OBJECT_TYPES)):
        for c in range(len(COLORS)):
            for s in range(3):
                tiles[t, c, s] = _tile(t, c, s, size)
    agent = np.stack([_agent_mask(d, size) for d in range(4)]).astype(np.float32)
    return tiles, agent


def _compose(xp, grid, agent_pos, agent_dir, tiles, agent, highlight):
    h, w = grid.shape[:2]
    size = tiles.shape[3]
    img = tiles[grid[..., 0].astype(xp.int32), grid[..., 1].astype(xp.int32), grid[..., 2].astype(xp.int32)]
    ys, xs = xp.arange(h)[:, None], xp.arange(w)[None, :]
    at_agent = ((xs == agent_pos[0]) & (ys == agent_pos[1]))[:, :, None, None, None]
    alpha = agent[agent_dir][None, None, :, :, None]
    red = xp.asarray(np.array([255, 0, 0], np.float32))
    img = xp.where(at_agent, img * (1 - alpha) + red * alpha, img.astype(xp.float32))
    if highlight is not None:
        img = xp.where(highlight[:, :, None, None, None], img + (255 - img) * 0.3, img)
    img = img.astype(xp.uint8)
    return img.transpose(0, 2, 1, 3, 4).reshape(h * size, w * size, 3)


@jax.jit
def _highlight(state):
    from envs.minigrid.observation import see_through, view_cells, view_coords, visibility

    h, w = state.grid.shape[:2]
    wx, wy = view_coords(state.agent_pos, state.agent_dir)
    vis = visibility(see_through(view_cells(state.grid, state.agent_pos, state.agent_dir)))
    inside = vis & (wx >= 0) & (wx < w) & (wy >= 0) & (wy < h)
    mask = jnp.zeros((h, w), bool)
    return mask.at[jnp.clip(wy, 0, h - 1), jnp.clip(wx, 0, w - 1)].max(inside)


def render_rgb(state, tile_size: int = 16, highlight: bool = True) -> np.ndarray:
    """uint8[H * tile, W * tile, 3] of one state (numpy), the agent's visible cells brightened."""
    tiles, agent = tile_atlas(tile_size)
    s = _np(state)
    hl = np.asarray(_highlight(state)) if highlight else None
    return _compose(np, s.grid, s.agent_pos, int(s.agent_dir), tiles, agent, hl)


def render_grid(grid, agent_pos, agent_dir: int, tile_size: int = 16) -> np.ndarray:
    """uint8[H * tile, W * tile, 3] of a bare grid (uint8[H, W, 5]) and agent pose, for frames that
    come from elsewhere than an EnvState (the verifier's decoded counterexamples)."""
    tiles, agent = tile_atlas(tile_size)
    return _compose(np, np.asarray(grid, np.uint8), np.asarray(agent_pos), int(agent_dir), tiles, agent, None)


def render_rgb_jax(state, tile_size: int = 16, highlight: bool = True):
    """The same frame as render_rgb, as a jittable / vmappable function of the state."""
    tiles, agent = tile_atlas(tile_size)
    hl = _highlight(state) if highlight else None
    return _compose(jnp, state.grid, state.agent_pos, state.agent_dir, jnp.asarray(tiles), jnp.asarray(agent), hl)


def write_gif(path, frames, fps: int = 8) -> None:
    """Write frames (uint8[H, W, 3] each, or a stacked array) as a looping GIF."""
    import imageio.v2 as imageio

    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("write_gif: no frames")
    imageio.mimsave(str(path), frames, duration=1000.0 / fps, loop=0)  # milliseconds


def rollout_gif(env, path, key, actions=None, policy=None, steps: int = 100, tile_size: int = 16, fps: int = 8):
    """Roll out `actions` (or `policy(obs, key) -> action`, or random actions) from a reset and write
    the frames as a GIF; stops at the episode's end. Returns the number of steps taken."""
    k_reset, key = jax.random.split(key)
    params = env.default_params
    obs, state = jax.jit(env.reset)(k_reset, params)
    step = jax.jit(env.step)
    frames = [render_rgb(state, tile_size)]
    n = len(actions) if actions is not None else steps
    for t in range(n):
        key, k_act, k_step = jax.random.split(key, 3)
        if actions is not None:
            a = int(actions[t])
        elif policy is not None:
            a = int(policy(obs, k_act))
        else:
            a = int(jax.random.randint(k_act, (), 0, env.num_actions))
        obs, state, _, term, trunc, _ = step(k_step, state, a, params)
        frames.append(render_rgb(state, tile_size))
        if bool(term) or bool(trunc):
            break
    write_gif(path, frames, fps=fps)
    return len(frames) - 1
