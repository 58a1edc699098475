"""The MJCF scene of the Fetch task spaces and the layout of its state vectors.

One model file (assets/pickandplace.xml) serves MJX and MuJoCo's C engine. The index constants
below are the only place that knows where things live in qpos / qvel / mocap_pos;
`check_layout(model)` proves them against the compiled model (tests call it).
"""

from __future__ import annotations

import functools
import os

import numpy as np

MODEL_PATH = os.path.join(os.path.dirname(__file__), "assets", "pickandplace.xml")

#: gripper body (= grip point) position at qpos = 0: Fetch's initial grip position
GRIP_HOME = np.array([1.34193, 0.74910, 0.53473], np.float32)

# qpos layout: block free joint (pos 3, quat wxyz 4), gripper slides x y z, fingers l r
QPOS_BLOCK_POS = slice(0, 3)
QPOS_BLOCK_QUAT = slice(3, 7)
QPOS_GRIP = slice(7, 10)
QPOS_FINGERS = slice(10, 12)
NQ = 12
# qvel layout: block linear (world frame) 3, block angular (body frame) 3, gripper 3, fingers 2
QVEL_BLOCK_LIN = slice(0, 3)
QVEL_BLOCK_ANG = slice(3, 6)
QVEL_GRIP = slice(6, 9)
QVEL_FINGERS = slice(9, 11)
NV = 11
NU = 2
# mocap bodies: the gripper's weld target, then one visual marker per target colour
MOCAP_GRIP = 0
MOCAP_TARGETS = (1, 2)  # green, yellow
NMOCAP = 3


@functools.lru_cache(maxsize=None)
def load_model():
    """The compiled mujoco.MjModel (cached; treat as read-only)."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(MODEL_PATH)
    check_layout(model)
    return model


def check_layout(model) -> None:
    """Raise if the index constants above disagree with the compiled model."""
    import mujoco

    def jnt(name):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise ValueError(f"model has no joint {name!r}")
        return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])

    expect = {"block": (0, 0), "grip_x": (7, 6), "grip_y": (8, 7), "grip_z": (9, 8),
              "finger_l": (10, 9), "finger_r": (11, 10)}
    for name, adr in expect.items():
        if jnt(name) != adr:
            raise ValueError(f"joint {name}: qpos/dof address {jnt(name)}, layout expects {adr}")
    if (model.nq, model.nv, model.nu, model.nmocap) != (NQ, NV, NU, NMOCAP):
        raise ValueError(f"model sizes (nq, nv, nu, nmocap) = {(model.nq, model.nv, model.nu, model.nmocap)}")
    for body, idx in (("mocap", MOCAP_GRIP), ("target_green", MOCAP_TARGETS[0]),
                      ("target_yellow", MOCAP_TARGETS[1])):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if model.body_mocapid[b] != idx:
            raise ValueError(f"mocap body {body}: index {model.body_mocapid[b]}, layout expects {idx}")
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "gripper")
    if not np.allclose(model.body_pos[g], GRIP_HOME, atol=1e-6):
        raise ValueError("gripper body position differs from GRIP_HOME")
