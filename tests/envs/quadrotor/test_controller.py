"""The cascaded controller flies the MuJoCo quadrotor through waypoints on the C engine.

Waypoints: a 2 m square at 5 m altitude (one grid cell of the 3-D DroneSupplier map per leg),
with a 90 degree turn in place at each corner, as the deployment loop flies them. Stated bounds:
every leg settles (position within 0.05 m, speed below 0.05 m/s, yaw within 0.03 rad) in
under 4.0 s for a 2 m move and 2.5 s for a 90 degree turn; during a move the drone stays within
0.15 m of the straight line between waypoints and 0.1 m of the altitude; after settling it holds
within 0.05 m for 3 s.
"""

import math

import numpy as np

from envs.quadrotor.flight import DroneBatch, quat_yaw
from envs.quadrotor.model import quad_constants

SETTLE_MOVE_S, SETTLE_TURN_S = 4.0, 2.5
POS_TOL, SPEED_TOL, YAW_TOL = 0.05, 0.05, 0.03
CROSS_TRACK, ALT_TOL, HOLD_TOL = 0.15, 0.1, 0.05


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_constants_from_model():
    c = quad_constants()
    assert abs(c.mass - 1.0) < 1e-9 and abs(c.max_thrust - 4.1794) < 1e-4
    assert 1.6 < 4 * c.max_thrust / (c.mass * 9.81) < 1.8
    assert np.allclose(np.diag(c.inertia), [0.00673, 0.00805, 0.01432], atol=2e-5)
    assert c.motor_tau == 0.03 and list(c.spin) == [1, -1, 1, -1]


def test_tracks_waypoints_and_settles():
    batch = DroneBatch(1)
    start = np.array([0.0, 0.0, 5.0])
    batch.place([True], start[None], np.zeros(1))
    legs, p, yaw = [], start, 0.0
    for _ in range(4):  # forward 2 m along the heading, then turn left 90 degrees
        p = p + 2.0 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        legs.append(("move", p.copy(), yaw))
        yaw = _wrap(yaw + math.pi / 2)
        legs.append(("turn", p.copy(), yaw))
    prev = start
    report = []
    for kind, target, yaw_ref in legs:
        batch.refs[0] = [*target, yaw_ref]
        t, settled, cross, alt = 0.0, None, 0.0, 0.0
        line = (target - prev) / max(np.linalg.norm(target - prev), 1e-9)
        while t < 10.0:
            batch.tick()
            t += batch.dt
            pos = batch.pos[0]
            off = pos - prev
            cross = max(cross, float(np.linalg.norm(off - np.dot(off, line) * line)))
            alt = max(alt, abs(pos[2] - 5.0))
            ok = (np.linalg.norm(pos - target) < POS_TOL and np.linalg.norm(batch.qvel[0, :3]) < SPEED_TOL
                  and abs(_wrap(quat_yaw(batch.qpos[0, 3:7]) - yaw_ref)) < YAW_TOL)
            if ok:
                settled = t
                break
        hold = 0.0
        for _ in range(300):
            batch.tick()
            hold = max(hold, float(np.linalg.norm(batch.pos[0] - target)))
        report.append((kind, settled, cross, alt, hold))
        assert settled is not None, f"{kind} to {target} did not settle in 10 s"
        assert settled < (SETTLE_MOVE_S if kind == "move" else SETTLE_TURN_S), report
        assert cross < CROSS_TRACK and alt < ALT_TOL and hold < HOLD_TOL, report
        prev = target
    print(report)
