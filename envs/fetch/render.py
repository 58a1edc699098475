"""Render Fetch states to RGB on the CPU with MuJoCo's renderer, and write rollout GIFs.

MuJoCo needs an OpenGL backend (MUJOCO_GL=egl, osmesa or glfw). `renderer_available()` tells
whether one works here; rendering raises RuntimeError with the reason when none does.
"""

from __future__ import annotations

import functools

import numpy as np

from envs.fetch import core as C
from envs.fetch import model as M


@functools.lru_cache(maxsize=None)
def _renderer(height: int, width: int):
    import mujoco

    return mujoco.Renderer(M.load_model(), height=height, width=width)


def renderer_available() -> tuple[bool, str]:
    try:
        _renderer(64, 64)
    except Exception as e:  # no GL context: the reason is in the message
        return False, f"{type(e).__name__}: {e}"
    return True, ""


def render_arrays(qpos, targets, height: int = 240, width: int = 320, camera: str = "front") -> np.ndarray:
    """uint8[height, width, 3] of the scene at qpos with target markers at targets (float[h, 3])."""
    import mujoco

    try:
        renderer = _renderer(height, width)
    except Exception as e:
        raise RuntimeError(f"MuJoCo rendering needs an OpenGL backend (set MUJOCO_GL=egl or osmesa): {e}") from e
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
