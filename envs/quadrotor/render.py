"""GIF of one deployed flight: a top-down view of the 3-D map (obstacle volumes, doors, boxes, the
drone and its track) beside the grid view the policy acted on. Pure numpy (no OpenGL), so it
works on a headless CPU machine; MuJoCo's renderer is not needed."""

from __future__ import annotations

import numpy as np

from envs.minigrid.constants import BOX, COLOR, COLOR_RGB, DOOR, KEY, OPEN, STATE, TYPE
from envs.quadrotor.world import DRONE_RADIUS, World


def topdown(world: World, grid, track, pose, px: int = 12) -> np.ndarray:
    """uint8[size * px, size * px, 3]: walls dark, doors / boxes / keys in their colours (open
    doors as outlines), the track (world x, y points) in blue and the drone as a disc with a heading tick."""
    n = world.size
    img = np.full((n * px, n * px, 3), 235, np.uint8)
    g = np.asarray(grid)
    for x, y in world.walls:
        img[y * px:(y + 1) * px, x * px:(x + 1) * px] = 90
    for y in range(n):
        for x in range(n):
            t = g[y, x, TYPE]
            if t in (DOOR, BOX, KEY):
                c = COLOR_RGB[g[y, x, COLOR]]
                sl = img[y * px:(y + 1) * px, x * px:(x + 1) * px]
                if t == DOOR and g[y, x, STATE] == OPEN:
                    sl[[0, -1], :] = c
                    sl[:, [0, -1]] = c
                elif t == KEY:
                    sl[px // 3:-px // 3, px // 3:-px // 3] = c
                else:
                    sl[1:-1, 1:-1] = c
    s = px / world.cell_size

    def to_px(p):
        return np.array([p[0] * s, -p[1] * s])

    for p in track:
        u, v = to_px(p).astype(int)
        if 0 <= u < n * px and 0 <= v < n * px:
            img[v, u] = (40, 90, 220)
    if pose is not None:
        cu, cv = to_px(pose)
        r = max(DRONE_RADIUS * s, 3.0)
        vv, uu = np.mgrid[0:n * px, 0:n * px]
        img[(uu - cu) ** 2 + (vv - cv) ** 2 <= r * r] = (220, 40, 40)
        yaw = pose[3]
        for k in np.linspace(0, 3.0 * r, 16):
            u, v = int(cu + k * np.cos(yaw)), int(cv - k * np.sin(yaw))
            if 0 <= u < n * px and 0 <= v < n * px:
                img[v, u] = (0, 0, 0)
    return img


def flight_frames(world: World, trace, px: int = 12, frame_dt: float = 0.5, max_frames: int = 400) -> list:
    """Frames of a deploy.Trace: every frame_dt s of flight (coarser if there would be more than max_frames)."""
    from envs.minigrid.render import render_rgb

    if not trace.times or not trace.grid_states:
        raise ValueError("empty trace")
    t_end = trace.times[-1]
    frame_dt = max(frame_dt, t_end / max_frames)
    times = np.asarray(trace.times)
    gtimes = np.asarray(trace.grid_times)
    frames = []
    for t in np.arange(0.0, t_end + 1e-9, frame_dt):
        i = int(np.searchsorted(times, t, side="right")) - 1
        j = max(int(np.searchsorted(gtimes, t, side="right")) - 1, 0)
        state = trace.grid_states[j]
        pose = trace.poses[max(i, 0)]
        left = topdown(world, state.grid, trace.poses[:max(i, 0) + 1], pose, px)
        right = render_rgb(state, tile_size=px)
        gap = np.full((left.shape[0], 4, 3), 255, np.uint8)
        frames.append(np.concatenate([left, gap, right], axis=1))
    # the final grid state (the toggle that ends the episode happens after the last pose)
    last = trace.grid_states[-1]
    frames.append(np.concatenate([topdown(world, last.grid, trace.poses, trace.poses[-1], px),
                                  np.full((world.size * px, 4, 3), 255, np.uint8), render_rgb(last, tile_size=px)],
                                 axis=1))
    return frames
