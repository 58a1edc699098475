"""Measure how far the grip moves per move action (the soft weld moves it less than commanded).

    python -m envs.fetch.measure_grip_step        # rewrites envs/fetch/grip_step.json

Uses MuJoCo's C engine on the shipped MJCF and the shared core's action semantics (mocap
re-anchored on the grip, shifted by MOVE_STEP, N_SUBSTEPS substeps). For each of the six moves,
from rest at the home position with the fingers open and no block in hand: the first move, the
steady per-action displacement of a run of identical moves, and the coast after the run stops.
The verification helper's symbolic model reads `GRIP_STEP` in envs/fetch/__init__.py.
"""

from __future__ import annotations

import json
import os

import numpy as np

from envs.fetch import core as C
from envs.fetch import model as M

OUT_PATH = os.path.join(os.path.dirname(__file__), "grip_step.json")


def measure(run_length: int = 8, carrying: bool = False) -> dict:
    import mujoco

    model = M.load_model()
    data = mujoco.MjData(model)
    results = {}
    for a, name in enumerate(("+x", "-x", "+y", "-y", "+z", "-z")):
        mujoco.mj_resetData(model, data)
        data.qpos[M.QPOS_BLOCK_POS] = [1.25, 0.60, C.BLOCK_REST_Z]
        data.qpos[M.QPOS_BLOCK_QUAT] = [1, 0, 0, 0]
        data.qpos[M.QPOS_FINGERS] = C.FINGER_OPEN_CTRL
        data.ctrl[:] = C.FINGER_OPEN_CTRL
        start = M.GRIP_HOME + np.array([0.0, 0.0, 0.15 if name == "-z" else 0.0])  # room for the run
        data.qpos[M.QPOS_GRIP] = start - M.GRIP_HOME
        data.mocap_pos[M.MOCAP_GRIP] = start
        mujoco.mj_forward(model, data)

        def act(delta):
            grip = M.GRIP_HOME + data.qpos[M.QPOS_GRIP]
            data.mocap_pos[M.MOCAP_GRIP] = np.clip(grip + delta, C.WORKSPACE_LOW, C.WORKSPACE_HIGH)
            mujoco.mj_step(model, data, nstep=C.N_SUBSTEPS)
            return M.GRIP_HOME + data.qpos[M.QPOS_GRIP]

        axis, sign = a // 2, 1.0 - 2.0 * (a % 2)
        delta = np.zeros(3)
        delta[axis] = sign * C.MOVE_STEP
        prev = M.GRIP_HOME + data.qpos[M.QPOS_GRIP]
        steps = []
        for _ in range(run_length):
            now = act(delta)
            steps.append(float(sign * (now[axis] - prev[axis])))
            prev = now
        coast = []
        for _ in range(3):
            now = act(np.zeros(3))
            coast.append(float(sign * (now[axis] - prev[axis])))
            prev = now
        results[name] = {"first": steps[0], "steady": steps[-1], "run": steps, "coast_after_run": coast}
    firsts = [r["first"] for r in results.values()]
    steadies = [r["steady"] for r in results.values()]
    return {
        "commanded": C.MOVE_STEP,
        "first_move_min": min(firsts), "first_move_max": max(firsts),
        "steady_min": min(steadies), "steady_max": max(steadies),
        "grip_step": float(np.mean(steadies)),
        "notes": "metres of grip displacement per move action, open gripper, no block; a run of identical "
                 "moves settles at 'steady' after a shorter first move; after the run the grip coasts a "
                 "little further (coast_after_run). grip_step is the mean steady displacement. "
                 "carrying_block: the same while holding the 2 kg block, and the z drift per idle action.",
        "per_action": results,
    }


def measure_carrying(run_length: int = 6) -> dict:
    """Per-action grip displacement while holding the 2 kg block (grasped at the home x, y)."""
    import mujoco

    model = M.load_model()
    data = mujoco.MjData(model)
    out = {}
    for a, name in enumerate(("+x", "-x", "+y", "-y", "+z", "-z")):
        mujoco.mj_resetData(model, data)
        home = M.GRIP_HOME.astype(np.float64)
        data.qpos[M.QPOS_BLOCK_POS] = [home[0], home[1], C.BLOCK_REST_Z]
        data.qpos[M.QPOS_BLOCK_QUAT] = [1, 0, 0, 0]
        data.qpos[M.QPOS_FINGERS] = C.FINGER_OPEN_CTRL
        data.qpos[M.QPOS_GRIP] = [0.0, 0.0, C.BLOCK_REST_Z + 0.005 - home[2]]
        data.mocap_pos[M.MOCAP_GRIP] = home + data.qpos[M.QPOS_GRIP]
        mujoco.mj_forward(model, data)

        def act(delta, ctrl):
            grip = home + data.qpos[M.QPOS_GRIP]
            data.mocap_pos[M.MOCAP_GRIP] = np.clip(grip + delta, C.WORKSPACE_LOW, C.WORKSPACE_HIGH)
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, nstep=C.N_SUBSTEPS)
            return home + data.qpos[M.QPOS_GRIP]

        for _ in range(3):
            act(np.zeros(3), C.FINGER_CLOSED_CTRL)
        for _ in range(10):  # lift clear of the table (room for -z runs), then settle
            act(np.array([0.0, 0.0, C.MOVE_STEP]), C.FINGER_CLOSED_CTRL)
        for _ in range(3):
            prev = act(np.zeros(3), C.FINGER_CLOSED_CTRL)
        axis, sign = a // 2, 1.0 - 2.0 * (a % 2)
        delta = np.zeros(3)
        delta[axis] = sign * C.MOVE_STEP
        steps = []
        for _ in range(run_length):
            now = act(delta, C.FINGER_CLOSED_CTRL)
            steps.append(float(sign * (now[axis] - prev[axis])))
            prev = now
        hold = []
        for _ in range(3):
            now = act(np.zeros(3), C.FINGER_CLOSED_CTRL)
            hold.append(float(now[2] - prev[2]))
            prev = now
        block_in_hand = bool(np.all(np.abs(data.qpos[M.QPOS_BLOCK_POS] - now) < 0.02))
        out[name] = {"first": steps[0], "steady": steps[-1], "run": steps, "z_drift_while_holding": hold,
                     "block_in_hand": block_in_hand}
    return out


def main():
    result = measure()
    result["carrying_block"] = measure_carrying()
    with open(OUT_PATH, "w") as f:
        json.dump(result, f, indent=2)
    print(json.dumps({k: v for k, v in result.items() if k != "per_action"}, indent=2))


if __name__ == "__main__":
    main()
