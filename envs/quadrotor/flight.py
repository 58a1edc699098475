"""A batch of quadrotors on MuJoCo's C engine, flown by the JAX controller, with disturbances.

    batch = DroneBatch(n, world, disturbance=STOCHASTIC, seed=0)
    batch.place(mask, pos, yaw)                  # hovering at rest, motors at hover thrust
    batch.refs[:] = ...                           # float[n, 4]: x, y, z, yaw references
    batch.tick(active)                            # one control period (CONTROL_DT) for the active drones

Each tick: the controller (envs/quadrotor/controller.py, jitted and vmapped over the batch) reads
the *estimated* state (the true state plus sensor noise) and sets the four rotor commands; the
wind model updates the gust velocity; the air-drag force of the wind relative to the drone is
applied at the centre of mass; then `mujoco.rollout` steps all active drones SUBSTEPS physics
steps in one C call (state: time, qpos, qvel, motor activations).

Disturbances (`Disturbance`; DETERMINISTIC has none, STOCHASTIC the values below):
- wind: per horizontal axis an Ornstein-Uhlenbeck gust velocity, stationary std `wind_std`
  (3 m/s: a gentle-to-moderate breeze, Beaufort 2-3, with gusts past 6 m/s two-sigma), correlation
  time `wind_tau` 2 s; the force is quadratic drag 0.5 rho CdA |w - v| (w - v), CdA = 0.05 m^2
  (body plus propeller disks seen edge-on, Cd about 1), so a 3 m/s gust pushes with 0.28 N and a
  6 m/s one with 1.1 N (11 % of the weight);
- sensor noise on the estimate the controller and the grid read: position 0.05 m, velocity
  0.05 m/s (a VIO or RTK-GNSS plus IMU estimator), attitude 1 degree per axis, body rates
  0.02 rad/s (MEMS gyro after filtering), white at the control rate.
Air drag of the drone's own motion acts in every setting (w = 0 when there is no wind).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import numpy as np

from envs.quadrotor.controller import Gains, control_flat
from envs.quadrotor.model import load_model, quad_constants

SUBSTEPS = 2                       # physics steps per control tick
AIR_DENSITY = 1.225                # kg/m^3


@dataclasses.dataclass(frozen=True)
class Disturbance:
    wind_std: float = 0.0     # m/s, stationary std of the gust velocity per horizontal axis
    wind_tau: float = 2.0     # s, gust correlation time
    pos_noise: float = 0.0    # m
    vel_noise: float = 0.0    # m/s
    att_noise: float = 0.0    # rad, per axis
    rate_noise: float = 0.0   # rad/s
    drag_area: float = 0.05   # m^2, Cd * A

    def scaled_wind(self, wind_std: float) -> "Disturbance":
        return dataclasses.replace(self, wind_std=float(wind_std))


DETERMINISTIC = Disturbance()
STOCHASTIC = Disturbance(wind_std=3.0, pos_noise=0.05, vel_noise=0.05, att_noise=math.radians(1.0), rate_noise=0.02)


@functools.lru_cache(maxsize=None)
def batched_controller(gains: Gains):
    return jax.jit(jax.vmap(lambda x, ref, integ: control_flat(gains, x, ref, integ)))


def yaw_quat(yaw) -> np.ndarray:
    yaw = np.asarray(yaw, np.float64)
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=-1)


def quat_yaw(q) -> np.ndarray:
    q = np.asarray(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _quat_mul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


class DroneBatch:
    def __init__(self, n: int, world=None, gains: Gains | None = None, disturbance: Disturbance = DETERMINISTIC,
                 seed: int = 0):
        import mujoco

        self._mujoco = mujoco
        self.n = int(n)
        self.model = load_model(world)
        self.data = mujoco.MjData(self.model)
        self.consts = quad_constants()
        self.gains = Gains() if gains is None else gains
        self.dt = self.gains.dt
        if not math.isclose(self.dt, SUBSTEPS * self.model.opt.timestep):
            raise ValueError(f"control period {self.dt} s must be {SUBSTEPS} physics steps of "
                             f"{self.model.opt.timestep} s")
        self.disturbance = disturbance
        self.rng = np.random.default_rng(seed)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._cspec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
        self.nstate = mujoco.mj_stateSize(self.model, self._spec)
        self.ncontrol = mujoco.mj_stateSize(self.model, self._cspec)
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "drone")
        self._force = slice(self.model.nu + 6 * b, self.model.nu + 6 * b + 3)  # xfrc_applied force of the drone
        self.state = np.zeros((self.n, self.nstate))    # time, qpos 7, qvel 6, act 4
        self.integ = np.zeros((self.n, 3))
        self.wind = np.zeros((self.n, 3))
        self.refs = np.zeros((self.n, 4))
        self.ctrl = np.zeros((self.n, 4))
        self._control = batched_controller(self.gains)

    # -- state ------------------------------------------------------------------------------
    @property
    def qpos(self):
        return self.state[:, 1:8]

    @property
    def qvel(self):
        return self.state[:, 8:14]

    @property
    def pos(self):
        return self.state[:, 1:4]

    @property
    def yaw(self):
        return quat_yaw(self.state[:, 4:8])

    def place(self, mask, pos, yaw) -> None:
        """Put the drones of `mask` at rest at pos float[n, 3] with heading yaw float[n], hovering."""
        mask = np.asarray(mask, bool)
        s = np.zeros((self.n, self.nstate))
        s[:, 1:4] = pos
        s[:, 4:8] = yaw_quat(yaw)
        s[:, 14:18] = self.consts.hover_thrust
        self.state[mask] = s[mask]
        self.integ[mask] = 0.0
        self.wind[mask] = 0.0
        if self.disturbance.wind_std > 0:  # start from the stationary gust distribution
            self.wind[mask, :2] = self.rng.normal(0.0, self.disturbance.wind_std, (int(mask.sum()), 2))
        self.refs[mask, :3] = np.asarray(pos)[mask]
        self.refs[mask, 3] = np.asarray(yaw)[mask]

    def estimate(self) -> np.ndarray:
        """float[n, 13]: qpos, qvel as the drone's estimator sees them (true state plus noise)."""
        x = np.concatenate([self.qpos, self.qvel], axis=1)
        d = self.disturbance
        if d.pos_noise or d.vel_noise or d.att_noise or d.rate_noise:
            r = self.rng
            x = x.copy()
            x[:, 0:3] += r.normal(0.0, d.pos_noise, (self.n, 3))
            x[:, 7:10] += r.normal(0.0, d.vel_noise, (self.n, 3))
            half = r.normal(0.0, d.att_noise, (self.n, 3)) / 2
            dq = np.concatenate([np.ones((self.n, 1)), half], axis=1)
            dq /= np.linalg.norm(dq, axis=1, keepdims=True)
            x[:, 3:7] = _quat_mul(x[:, 3:7], dq)
            x[:, 10:13] += r.normal(0.0, d.rate_noise, (self.n, 3))
        return x

    # -- one control period --------------------------------------------------------------------
    def tick(self, active=None, est: np.ndarray | None = None) -> np.ndarray:
        """Control and step the active drones (default all) by one control period; returns the
        estimate the controller used (float[n, 13])."""
        active = np.ones(self.n, bool) if active is None else np.asarray(active, bool)
        est = self.estimate() if est is None else est
        u, integ = self._control(est, self.refs, self.integ)
        u, integ = np.asarray(u, np.float64), np.asarray(integ, np.float64)
        self.ctrl[active], self.integ[active] = u[active], integ[active]
        d = self.disturbance
        if d.wind_std > 0:
            a = math.exp(-self.dt / d.wind_tau)
            self.wind[:, :2] = a * self.wind[:, :2] + math.sqrt(1 - a * a) * d.wind_std * self.rng.normal(
                0.0, 1.0, (self.n, 2))
        rel = self.wind - self.qvel[:, 0:3]
        force = 0.5 * AIR_DENSITY * d.drag_area * np.linalg.norm(rel, axis=1, keepdims=True) * rel
        idx = np.flatnonzero(active)
        if idx.size:
            c = np.zeros((idx.size, SUBSTEPS, self.ncontrol))
            c[:, :, :4] = self.ctrl[idx, None, :]
            c[:, :, self._force] = force[idx, None, :]
            out = np.zeros((idx.size, SUBSTEPS, self.nstate))
            from mujoco import rollout

            rollout.rollout([self.model] * idx.size, [self.data], np.ascontiguousarray(self.state[idx]), c,
                            control_spec=self._cspec, nstep=SUBSTEPS, skip_checks=True, state=out)
            self.state[idx] = out[:, -1]
        return est
