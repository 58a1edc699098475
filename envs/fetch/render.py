"""Render Fetch states to RGB on the CPU with MuJoCo's renderer, and write rollout GIFs.

MuJoCo needs an OpenGL backend (MUJOCO_GL=egl, osmesa or glfw). `renderer_available()` tells
whether one works here; rendering raises RuntimeError with the reason when none does.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np

from envs.fetch import core as C
from envs.fetch import model as M


@functools.lru_cache(maxsize=None)
def _renderer(height: int, width: int):
    import mujoco

    return mujoco.Renderer(M.load_model(), height=height, width=width)


@functools.lru_cache(maxsize=None)
def renderer_available() -> tuple[bool, str]:
    """(works, why not): probed once per process, in a child process, because a GL backend that
    fails can abort the whole process instead of raising (GLFW tried again after a failed start,
    or after another library opened a display)."""
    probe = ("import mujoco; from envs.fetch import model as M; "
             "mujoco.Renderer(M.load_model(), height=64, width=64)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    try:
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, env=env)
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, f"{type(e).__name__}: {e}"
    if r.returncode != 0:
        lines = [line for line in r.stderr.strip().splitlines() if line.strip()]
        return False, lines[-1] if lines else f"renderer probe exited with status {r.returncode}"
    return True, ""


def render_arrays(qpos, targets, height: int = 240, width: int = 320, camera: str = "front") -> np.ndarray:
    """uint8[height, width, 3] of the scene at qpos with target markers at targets (float[h, 3])."""
    import mujoco

    ok, why = renderer_available()
    if not ok:
        raise RuntimeError(f"MuJoCo rendering needs an OpenGL backend (set MUJOCO_GL=egl or osmesa): {why}")
    renderer = _renderer(height, width)
    model = M.load_model()
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(qpos, np.float64)
    targets = np.asarray(targets, np.float64).reshape(-1, 3)
    for i, mocap in enumerate(M.MOCAP_TARGETS):
        data.mocap_pos[mocap] = targets[i] if i < len(targets) else C.HIDDEN_MARKER
    data.mocap_pos[M.MOCAP_GRIP] = M.GRIP_HOME + data.qpos[M.QPOS_GRIP]
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=camera)
    return renderer.render().copy()


def render_state(state, height: int = 240, width: int = 320) -> np.ndarray:
    """Frame of one (unbatched) FetchState, from either engine."""
    return render_arrays(np.asarray(state.physics.qpos), np.asarray(state.targets), height, width)


def save_gif(frames, path: str, fps: int = 12) -> str:
    """Write uint8[H, W, 3] frames as an animated GIF."""
    import imageio.v2 as imageio

    frames = [np.asarray(f, np.uint8) for f in frames]
    if not frames:
        raise ValueError("save_gif needs at least one frame")
    imageio.mimsave(path, frames, duration=1000.0 / fps, loop=0)  # milliseconds
    return path


def rollout_gif(path: str, name: str = "pickandplace", seed: int = 0, policy=None, stochastic: bool = False,
                max_steps: int = C.MAX_STEPS, height: int = 240, width: int = 320) -> str:
    """Roll one episode on the C engine (policy(preds, task) -> action; default: the scripted
    expert) and write it as a GIF."""
    import jax

    from envs.fetch.cengine import CEngineBatch
    from envs.fetch.expert import expert_policy

    policy = expert_policy if policy is None else policy
    batch = CEngineBatch(name, 1, stochastic=stochastic)
    act = jax.jit(jax.vmap(policy))
    key = jax.random.PRNGKey(seed)
    key, k = jax.random.split(key)
    _, state = batch.reset(k)
    one = lambda s: jax.tree_util.tree_map(lambda x: np.asarray(x)[0], s)
    frames = [render_state(one(state), height, width)]
    for _ in range(max_steps):
        key, k = jax.random.split(key)
        a = np.asarray(act(batch.predicates(state), batch.task(state)))
        _, state, _, term, trunc, _ = batch.step(k, state, a)
        frames.append(render_state(one(state), height, width))
        if bool(term[0]) or bool(trunc[0]):
            break
    return save_gif(frames, path)
