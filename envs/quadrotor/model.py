"""The quadrotor MJCF (assets/quadrotor.xml) and the physical constants read back from it.

`quad_constants()` is the one place the controller learns mass, inertia, rotor geometry, thrust
limit, drag-torque ratio and motor lag: from the compiled MuJoCo model, so the controller and the
physics cannot disagree. `load_model(world)` adds a map's obstacle volumes (visual boxes; contacts
are off, collisions are geometric: envs/quadrotor/world.py) to the drone model.
"""

from __future__ import annotations

import dataclasses
import functools
import os

import numpy as np

MODEL_PATH = os.path.join(os.path.dirname(__file__), "assets", "quadrotor.xml")
GRAVITY = 9.81
NQ, NV, NU = 7, 6, 4  # free joint: pos 3 + quat (w, x, y, z) 4; lin vel (world) 3 + ang vel (body) 3


@dataclasses.dataclass(frozen=True)
class QuadConstants:
    mass: float                 # kg
    inertia: np.ndarray         # float[3, 3], body frame about the centre of mass, kg m^2
    rotor_xy: np.ndarray        # float[4, 2], rotor positions relative to the centre of mass (body x, y), m
    spin: np.ndarray            # float[4], +1 / -1: sign of each rotor's drag torque about body z
    drag_torque_ratio: float    # N m of yaw torque per N of thrust
    max_thrust: float           # N per rotor
    motor_tau: float            # s, first-order lag of each rotor's thrust
    timestep: float             # s, physics step

    @property
    def hover_thrust(self) -> float:
        return self.mass * GRAVITY / 4


def _drone_xml() -> str:
    with open(MODEL_PATH) as f:
        return f.read()


@functools.lru_cache(maxsize=None)
def _model_for(obstacles: tuple, floor_size: float):
    import mujoco

    spec = mujoco.MjSpec.from_string(_drone_xml())
    for i, (cx, cy, cz, hx, hy, hz) in enumerate(obstacles):
        spec.worldbody.add_geom(name=f"obstacle{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                                pos=[cx, cy, cz], rgba=[0.55, 0.5, 0.45, 1.0], contype=0, conaffinity=0)
    if floor_size:
        floor = spec.geom("floor")
        floor.size = [floor_size, floor_size, 0.1]
        floor.pos = [floor_size, -floor_size, 0.0]
    model = spec.compile()
    check_layout(model)
    return model


def load_model(world=None):
    """The compiled mujoco.MjModel of the drone, with `world`'s obstacle volumes when given
    (cached per map; treat as read-only)."""
    if world is None:
        return _model_for((), 0.0)
    return _model_for(tuple(tuple(float(v) for v in b) for b in world.obstacle_boxes()), world.extent / 2)


def check_layout(model) -> None:
    import mujoco

    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "drone")
    if j < 0 or model.jnt_qposadr[j] != 0 or model.jnt_dofadr[j] != 0:
        raise ValueError("the drone's free joint must come first (qpos 0..6, qvel 0..5)")
    if (model.nq, model.nv, model.nu, model.na) != (NQ, NV, NU, NU):
        raise ValueError(f"model sizes (nq, nv, nu, na) = {(model.nq, model.nv, model.nu, model.na)}")


@functools.lru_cache(maxsize=None)
def quad_constants() -> QuadConstants:
    import mujoco

    model = load_model()
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "drone")
    # inertia in the body frame: principal moments rotated by the inertial frame's quaternion
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[b])
    rot = rot.reshape(3, 3)
    inertia = rot @ np.diag(model.body_inertia[b]) @ rot.T
    com = model.body_ipos[b]
    xy, spin, ratio, fmax, tau = [], [], set(), set(), set()
    for i in range(NU):
        s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"rotor{i}")
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"rotor{i}")
        if model.actuator_trnid[a, 0] != s:
            raise ValueError(f"actuator rotor{i} must drive site rotor{i}")
        xy.append(model.site_pos[s][:2] - com[:2])
        gear = model.actuator_gear[a]
        if not np.allclose(gear[:5], [0, 0, 1, 0, 0]):
            raise ValueError(f"rotor{i}: thrust must act along the rotor's z axis (gear {gear})")
        spin.append(np.sign(gear[5]))
        ratio.add(round(abs(float(gear[5])), 9))
        fmax.add(round(float(model.actuator_ctrlrange[a, 1]), 9))
        tau.add(round(float(model.actuator_dynprm[a, 0]), 9))
    if len(ratio) != 1 or len(fmax) != 1 or len(tau) != 1:
        raise ValueError("all four rotors must share drag ratio, thrust limit and motor lag")
    return QuadConstants(mass=float(model.body_subtreemass[b]), inertia=inertia, rotor_xy=np.array(xy),
                         spin=np.array(spin), drag_torque_ratio=ratio.pop(), max_thrust=fmax.pop(),
                         motor_tau=tau.pop(), timestep=float(model.opt.timestep))
