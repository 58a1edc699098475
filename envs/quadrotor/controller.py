"""Cascaded quadrotor controller in pure JAX: position -> attitude -> rotor thrusts.

    gains = Gains.default()
    ctrl, integ = control(gains, est, ref, integ)      # est, ref: DroneEstimate / Reference
    jax.vmap(control, in_axes=(None, 0, 0, 0))         # a batch of drones

1. Position (outer loop, world frame): a PID on the position error with the horizontal error
   saturated at `max_xy_err` (so a long move flies at about kp / kd * max_xy_err m/s), the
   integral taken only within `integ_zone` of the reference, and the commanded horizontal
   acceleration limited to the tilt limit; the thrust vector is
   F = m (a + g e_z).
2. Attitude (inner loop, on SO(3)): the geometric controller of Lee, Leok and McClamroch (2010):
   desired body z along F, desired heading from the yaw reference; the yaw reference handed to it
   is the current yaw plus the wrapped yaw error clipped to +-`max_yaw_err`, so a 90 degree turn in
   place stays inside the controller's domain and turns at a bounded rate. Torque
   tau = -K_R e_R - K_w w + w x J w, with K_R = J wn^2 and K_w = J 2 zeta wn per axis.
3. Mixer: the allocation matrix of the four rotors (thrust, roll, pitch, yaw torque), inverted;
   the yaw torque is cut to the margin the other three leave, then thrusts are clipped to
   [0, max_thrust]. Motor lag is not compensated (the physics has it, the controller does not).
All constants of the vehicle come from envs/quadrotor/model.quad_constants() (read from the MJCF).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.quadrotor.model import GRAVITY, quad_constants


class DroneEstimate(struct.PyTreeNode):
    pos: jax.Array   # float[3], world
    vel: jax.Array   # float[3], world
    quat: jax.Array  # float[4], (w, x, y, z), body -> world
    omega: jax.Array  # float[3], body frame


class Reference(struct.PyTreeNode):
    pos: jax.Array   # float[3]
    yaw: jax.Array   # float, rad


class Gains(struct.PyTreeNode):
    kp_xy: float = struct.field(pytree_node=False, default=4.0)     # 1/s^2 (wn 2 rad/s)
    kd_xy: float = struct.field(pytree_node=False, default=3.6)     # 1/s   (zeta 0.9)
    ki_xy: float = struct.field(pytree_node=False, default=0.3)     # 1/s^3
    kp_z: float = struct.field(pytree_node=False, default=6.25)     # wn 2.5 rad/s
    kd_z: float = struct.field(pytree_node=False, default=4.5)
    ki_z: float = struct.field(pytree_node=False, default=0.5)
    max_xy_err: float = struct.field(pytree_node=False, default=1.0)  # m: cruise ~ kp/kd * 1.0 = 1.1 m/s
    integ_zone: float = struct.field(pytree_node=False, default=0.3)  # m: integrate only this close
    max_integ: float = struct.field(pytree_node=False, default=1.0)   # m s, integrator clamp
    max_tilt: float = struct.field(pytree_node=False, default=0.436)  # rad (25 deg)
    wn_att: float = struct.field(pytree_node=False, default=12.0)     # rad/s, roll and pitch
    wn_yaw: float = struct.field(pytree_node=False, default=3.0)      # rad/s
    zeta_att: float = struct.field(pytree_node=False, default=0.8)
    max_yaw_err: float = struct.field(pytree_node=False, default=0.5)  # rad
    dt: float = struct.field(pytree_node=False, default=0.01)          # s, control period (100 Hz)

    @classmethod
    def default(cls) -> "Gains":
        return cls()


def quat_to_mat(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def yaw_of(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def wrap(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def _vee(m):
    return jnp.array([m[2, 1], m[0, 2], m[1, 0]])


def mixer_matrix() -> np.ndarray:
    """[T, tau_x, tau_y, tau_z] = A @ f for rotor thrusts f (body frame)."""
    c = quad_constants()
    x, y = c.rotor_xy[:, 0], c.rotor_xy[:, 1]
    return np.stack([np.ones(4), y, -x, c.spin * c.drag_torque_ratio])


def mix(wrench):
    """Rotor thrusts float[4] for a wanted [T, tau_x, tau_y, tau_z] (see the module docstring)."""
    c = quad_constants()
    a_inv = jnp.asarray(np.linalg.inv(mixer_matrix()))
    f0 = a_inv @ wrench.at[3].set(0.0)
    margin = jnp.maximum(jnp.minimum(jnp.min(f0), c.max_thrust - jnp.max(f0)), 0.0)
    tau_z = jnp.clip(wrench[3], -4 * c.drag_torque_ratio * margin, 4 * c.drag_torque_ratio * margin)
    f = f0 + a_inv[:, 3] * tau_z
    return jnp.clip(f, 0.0, c.max_thrust)


def control(gains: Gains, est: DroneEstimate, ref: Reference, integ):
    """One control step. Returns (rotor thrust commands float[4] in N, new integrator float[3])."""
    c = quad_constants()
    J = jnp.asarray(c.inertia)
    e = ref.pos - est.pos
    n_xy = jnp.linalg.norm(e[:2])
    e_xy = e[:2] * jnp.minimum(1.0, gains.max_xy_err / jnp.maximum(n_xy, 1e-9))
    e_sat = jnp.concatenate([e_xy, jnp.clip(e[2:], -1.0, 1.0)])
    # conditional integration (anti-windup): only near the reference, where the integrator's job
    # is to cancel steady forces (wind, mass error), not during a move
    near = jnp.linalg.norm(e) < gains.integ_zone
    integ = jnp.where(near, jnp.clip(integ + e_sat * gains.dt, -gains.max_integ, gains.max_integ), integ)
    kp = jnp.array([gains.kp_xy, gains.kp_xy, gains.kp_z])
    kd = jnp.array([gains.kd_xy, gains.kd_xy, gains.kd_z])
    ki = jnp.array([gains.ki_xy, gains.ki_xy, gains.ki_z])
    acc = kp * e_sat - kd * est.vel + ki * integ
    a_max = GRAVITY * jnp.tan(gains.max_tilt)
    n_acc = jnp.linalg.norm(acc[:2])
    acc = acc.at[:2].multiply(jnp.minimum(1.0, a_max / jnp.maximum(n_acc, 1e-9)))
    acc = acc.at[2].set(jnp.clip(acc[2], -0.5 * GRAVITY, 0.5 * GRAVITY))
    F = c.mass * (acc + jnp.array([0.0, 0.0, GRAVITY]))

    R = quat_to_mat(est.quat)
    yaw = yaw_of(est.quat)
    yaw_cmd = yaw + jnp.clip(wrap(ref.yaw - yaw), -gains.max_yaw_err, gains.max_yaw_err)
    b3d = F / jnp.linalg.norm(F)
    b1c = jnp.array([jnp.cos(yaw_cmd), jnp.sin(yaw_cmd), 0.0])
    b2d = jnp.cross(b3d, b1c)
    b2d = b2d / jnp.linalg.norm(b2d)
    b1d = jnp.cross(b2d, b3d)
    Rd = jnp.stack([b1d, b2d, b3d], axis=1)
    eR = 0.5 * _vee(Rd.T @ R - R.T @ Rd)
    wn = jnp.array([gains.wn_att, gains.wn_att, gains.wn_yaw])
    kR = jnp.diag(J) * wn ** 2
    kw = jnp.diag(J) * 2 * gains.zeta_att * wn
    w = est.omega
    tau = -kR * eR - kw * w + jnp.cross(w, J @ w)
    thrust = F @ R[:, 2]
    return mix(jnp.concatenate([thrust[None], tau])), integ


def state_estimate(x) -> DroneEstimate:
    """DroneEstimate from the flat float[13] (qpos 7, qvel 6) of the free joint."""
    return DroneEstimate(pos=x[0:3], vel=x[7:10], quat=x[3:7] / jnp.linalg.norm(x[3:7]), omega=x[10:13])


def control_flat(gains: Gains, x, ref, integ):
    """`control` on flat arrays: x float[13] (qpos, qvel of the free joint), ref float[4] (x, y, z, yaw)."""
    return control(gains, state_estimate(x), Reference(pos=ref[:3], yaw=ref[3]), integ)
