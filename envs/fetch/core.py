"""Engine-neutral definition of the Fetch task spaces: actions, sampling, observation, predicates.

Everything here is pure JAX and reads the physical state only through `physics.qpos` and
`physics.qvel`, so the same functions serve the MJX environment (physics = mjx.Data, see env.py)
and the C-engine path used by CPU tests (physics = `Physics`, see cengine.py). A step is

    cmd = core.command(key, state, action, params)        # action -> mocap target, finger ctrl
    physics = <engine>(physics, cmd.mocap_pos, cmd.ctrl)   # N_SUBSTEPS physics steps
    state = core.advance(state, cmd, physics)
    obs, reward, terminated, truncated, info = core.outputs(state, cmd, params)

Semantics (docs/reference.md, Gymnasium-Robotics FetchPickAndPlace with discrete actions):
- a move action shifts the gripper's mocap target by MOVE_STEP from the grip's *current*
  position (Fetch re-anchors the mocap to the gripper body before adding the shift), clipped to
  the workspace box; the soft weld then moves the grip less than commanded (grip_step.json);
- open / close set a persistent finger command; moves keep it;
- stochastic variant: while the command is "close", the action becomes "open" with probability
  params.open_prob (0.05);
- success when the block is within 0.05 m of the mission target on each axis (the task space's
  goal formula, compiled once); reward 1.0 on success, which terminates; truncation at max_steps.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.fetch import model as M
from envs.fetch.schema import ACTIONS, CLOSE, OPEN, PICKANDPLACE, PICKANDPLACE2, TARGET_COLORS
from mrbt_jax.schema import TaskSpace

MOVE_STEP = 0.025  # commanded mocap shift per move action (m)
N_SUBSTEPS = 20  # physics steps per action
TIMESTEP = 0.002  # physics step (s); must equal the MJCF option
DT = N_SUBSTEPS * TIMESTEP  # 0.04 s per action; observation velocities are multiplied by it
MAX_STEPS = 100
STOCHASTIC_OPEN_PROB = 0.05

#: the mocap target is clipped to this box (stands in for the reach of Fetch's arm, and keeps the
#: fingers above the table top (z 0.40) and the palm above a block resting on it)
WORKSPACE_LOW = np.array([1.10, 0.45, 0.42], np.float32)
WORKSPACE_HIGH = np.array([1.50, 1.05, 0.95], np.float32)

FINGER_OPEN_CTRL = 0.05
FINGER_CLOSED_CTRL = 0.0

BLOCK_HALF_SIZE = 0.025
BLOCK_REST_Z = 0.425  # block centre resting on the table (Fetch's height_offset)
SAMPLE_RANGE = 0.15  # block and targets are sampled within +-0.15 of the initial grip (x, y)
TARGET_LIFT_PROB = 0.5
TARGET_LIFT_MAX = 0.45
MIN_BLOCK_GRIP_DIST = 0.1  # in the xy plane, as Fetch
# in the xy plane, as the original (fetch_pickandplace_env.py, _reset_sim); > sqrt(2) * 0.05, so no
# episode starts solved
MIN_BLOCK_TARGET_DIST = 0.1
HIDDEN_MARKER = np.array([1.30, 0.75, -1.0], np.float32)  # unused target marker, below the floor

#: block_held geometry (see the predicate's doc in schema.py)
HELD_OFFSET = 0.02
HELD_WIDTH = (0.04, 0.06)

#: mocap shift per action, in units of MOVE_STEP
MOVES = np.zeros((len(ACTIONS), 3), np.float32)
for _i in range(3):
    MOVES[2 * _i, _i], MOVES[2 * _i + 1, _i] = 1.0, -1.0

#: mission vocabulary; word id 0 pads
MISSION_VOCAB = ("<pad>", "pick", "up", "and", "move", "the", "block", "to", "target", "location") + TARGET_COLORS
MISSION_LEN = 12


def _tokens(text: str) -> np.ndarray:
    ids = [MISSION_VOCAB.index(w) for w in text.split()]
    if len(ids) > MISSION_LEN:
        raise ValueError(f"mission {text!r} longer than {MISSION_LEN} words")
    return np.array(ids + [0] * (MISSION_LEN - len(ids)), np.int32)


@struct.dataclass
class Physics:
    """The physical state as the C-engine path carries it (mjx.Data has the same two fields)."""

    qpos: jax.Array  # float[NQ]
    qvel: jax.Array  # float[NV]


@struct.dataclass
class FetchParams:
    max_steps: int = MAX_STEPS
    open_prob: float = 0.0  # STOCHASTIC_OPEN_PROB in the stochastic variant


@struct.dataclass
class FetchState:
    physics: Any  # Physics or mjx.Data
    targets: jax.Array  # float32[h, 3]
    target_index: jax.Array  # int32: the mission target (0 = green)
    closed: jax.Array  # bool: persistent gripper command
    time: jax.Array  # int32: actions taken


@struct.dataclass
class Command:
    """What one action asks of the physics engine."""

    mocap_pos: jax.Array  # float32[NMOCAP, 3]: gripper weld target and target markers
    ctrl: jax.Array  # float32[NU]: finger position targets
    closed: jax.Array  # bool: gripper command after the action
    action: jax.Array  # int32: the action applied (after the stochastic replacement)
    open_replaced: jax.Array  # bool: the stochastic variant replaced the action by "open"


class FetchCore:
    """Everything of a Fetch task space except the physics engine. Hashable by identity."""

    def __init__(self, task_space: TaskSpace, goal_obs: bool = False):
        from mrbt_jax.logic import compile_formula, parse_formula

        if task_space.name not in ("pickandplace", "pickandplace2"):
            raise ValueError(f"not a Fetch task space: {task_space.name!r}")
        self.task_space = task_space
        # goal_obs: also observe the mission target's position (Gymnasium-Robotics' desired_goal), so
        # that a policy need not learn to pick a target by the mission words. Not the paper's layout.
        self.goal_obs = bool(goal_obs)
        self.num_targets = len(task_space.schema.domain("target").values)
        self._goal = compile_formula(parse_formula(task_space.goal, task_space))
        if self.num_targets == 1:
            missions = [task_space.template]
        else:
            missions = [task_space.template.format(target_color=c) for c in TARGET_COLORS[: self.num_targets]]
        self.mission_table = np.stack([_tokens(t) for t in missions])

    @property
    def num_actions(self) -> int:
        return len(ACTIONS)

    @property
    def obs_size(self) -> int:
        return 25 + 3 * self.num_targets + 3 * self.goal_obs

    # ---------------------------------------------------------------- sampling
    def sample(self, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(targets float32[h, 3], target_index int32, block_xy float32[2]) of a fresh episode."""
        k_t, k_i, k_b = jax.random.split(key, 3)
        home = jnp.asarray(M.GRIP_HOME)

        def one_target(k):
            k1, k2, k3 = jax.random.split(k, 3)
            xy = home[:2] + jax.random.uniform(k1, (2,), minval=-SAMPLE_RANGE, maxval=SAMPLE_RANGE)
            lift = jnp.where(jax.random.uniform(k2) < TARGET_LIFT_PROB,
                             jax.random.uniform(k3, maxval=TARGET_LIFT_MAX), 0.0)
            return jnp.concatenate([xy, jnp.array([BLOCK_REST_Z]) + lift])

        targets = jax.vmap(one_target)(jax.random.split(k_t, self.num_targets)).astype(jnp.float32)
        target_index = jax.random.randint(k_i, (), 0, self.num_targets).astype(jnp.int32)

        def draw(k):
            return home[:2] + jax.random.uniform(k, (2,), minval=-SAMPLE_RANGE, maxval=SAMPLE_RANGE)

        def bad(xy):
            near_grip = jnp.linalg.norm(xy - home[:2]) < MIN_BLOCK_GRIP_DIST
            near_target = jnp.any(jnp.linalg.norm(targets[:, :2] - xy, axis=-1) < MIN_BLOCK_TARGET_DIST)
            return near_grip | near_target

        def body(carry):
            k, _ = carry
            k, k_draw = jax.random.split(k)
            return k, draw(k_draw)

        k_b, k0 = jax.random.split(k_b)
        _, block_xy = jax.lax.while_loop(lambda c: bad(c[1]), body, (k_b, draw(k0)))
        return targets, target_index, block_xy.astype(jnp.float32)

    def initial_qpos(self, block_xy: jax.Array) -> jax.Array:
        """Block resting on the table, gripper at home, fingers open."""
        qpos = jnp.zeros(M.NQ, jnp.float32)
        qpos = qpos.at[M.QPOS_BLOCK_POS].set(jnp.concatenate([block_xy, jnp.array([BLOCK_REST_Z])]))
        qpos = qpos.at[M.QPOS_BLOCK_QUAT].set(jnp.array([1.0, 0.0, 0.0, 0.0]))
        return qpos.at[M.QPOS_FINGERS].set(FINGER_OPEN_CTRL)

    def initial_state(self, key: jax.Array, make_physics) -> FetchState:
        """make_physics(qpos, qvel) -> the engine's physics object."""
        targets, target_index, block_xy = self.sample(key)
        physics = make_physics(self.initial_qpos(block_xy), jnp.zeros(M.NV, jnp.float32))
        return FetchState(physics=physics, targets=targets, target_index=target_index,
                          closed=jnp.array(False), time=jnp.array(0, jnp.int32))

    def marker_mocap(self, targets: jax.Array, grip_target: jax.Array) -> jax.Array:
        rows = [grip_target] + [targets[i] for i in range(self.num_targets)]
        rows += [jnp.asarray(HIDDEN_MARKER)] * (M.NMOCAP - len(rows))
        return jnp.stack(rows).astype(jnp.float32)

    def initial_command(self, state: FetchState) -> Command:
        """The mocap and ctrl values the engine holds at reset (no action taken)."""
        return Command(mocap_pos=self.marker_mocap(state.targets, grip_pos(state.physics.qpos)),
                       ctrl=jnp.full(M.NU, FINGER_OPEN_CTRL, jnp.float32), closed=jnp.array(False),
                       action=jnp.array(-1, jnp.int32), open_replaced=jnp.array(False))

    # ---------------------------------------------------------------- stepping
    def command(self, key: jax.Array, state: FetchState, action: jax.Array, params: FetchParams) -> Command:
        _check_action(action, len(ACTIONS))
        action = jnp.asarray(action, jnp.int32)
        replaced = state.closed & (jax.random.uniform(key) < params.open_prob)
        action = jnp.where(replaced, OPEN, action)
        closed = jnp.where(action == OPEN, False, jnp.where(action == CLOSE, True, state.closed))
        delta = jnp.asarray(MOVES)[action] * MOVE_STEP
        grip_target = jnp.clip(grip_pos(state.physics.qpos) + delta, WORKSPACE_LOW, WORKSPACE_HIGH)
        ctrl = jnp.full(M.NU, jnp.where(closed, FINGER_CLOSED_CTRL, FINGER_OPEN_CTRL), jnp.float32)
        return Command(mocap_pos=self.marker_mocap(state.targets, grip_target), ctrl=ctrl, closed=closed,
                       action=action, open_replaced=replaced)

    def advance(self, state: FetchState, cmd: Command, physics) -> FetchState:
        return state.replace(physics=physics, closed=cmd.closed, time=state.time + 1)

    def outputs(self, state: FetchState, cmd: Command, params: FetchParams):
        success = self.success(state)
        truncated = (state.time >= params.max_steps) & ~success
        info = {"success": success, "open_replaced": cmd.open_replaced, "action": cmd.action}
        return self.observation(state), success.astype(jnp.float32), success, truncated, info

    # ---------------------------------------------------------------- views
    def observation(self, state: FetchState) -> dict:
        """25 values of FetchPickAndPlace + 3 per target, and the mission word ids.

        [0:3] grip pos, [3:6] block pos, [6:9] block - grip, [9:11] finger joints, [11:14] block
        Euler angles (roll, pitch, yaw), [14:17] block velocity relative to the grip * DT,
        [17:20] block angular velocity (world frame) * DT, [20:23] grip velocity * DT,
        [23:25] finger joint velocities * DT, [25:25 + 3 h] target positions, and with goal_obs
        [25 + 3 h:] the mission target's position again.
        """
        qpos, qvel = state.physics.qpos, state.physics.qvel
        grip, block = grip_pos(qpos), qpos[M.QPOS_BLOCK_POS]
        quat = qpos[M.QPOS_BLOCK_QUAT]
        grip_v, block_v = qvel[M.QVEL_GRIP], qvel[M.QVEL_BLOCK_LIN]
        block_w = quat_rotate(quat, qvel[M.QVEL_BLOCK_ANG])  # free-joint angular velocity is in the body frame
        vec = jnp.concatenate([
            grip, block, block - grip, qpos[M.QPOS_FINGERS], quat_to_euler(quat),
            (block_v - grip_v) * DT, block_w * DT, grip_v * DT, qvel[M.QVEL_FINGERS] * DT,
            state.targets.reshape(-1),
            *([state.targets[state.target_index]] if self.goal_obs else []),
        ]).astype(jnp.float32)
        return {"state": vec, "mission": jnp.asarray(self.mission_table)[state.target_index]}

    def predicates(self, state: FetchState) -> dict:
        qpos, qvel = state.physics.qpos, state.physics.qvel
        grip, block = grip_pos(qpos), qpos[M.QPOS_BLOCK_POS].astype(jnp.float32)
        width = jnp.sum(qpos[M.QPOS_FINGERS]).astype(jnp.float32)
        near = jnp.all(jnp.abs(block - grip) <= HELD_OFFSET)
        held = state.closed & near & (width >= HELD_WIDTH[0]) & (width <= HELD_WIDTH[1])
        return {
            "grip_pos": grip,
            "grip_vel": qvel[M.QVEL_GRIP].astype(jnp.float32),
            "finger_width": width,
            "gripper_closed": jnp.asarray(state.closed, jnp.bool_),
            "block_pos": block,
            "block_vel": qvel[M.QVEL_BLOCK_LIN].astype(jnp.float32),
            "block_held": held,
            "target_pos": state.targets.astype(jnp.float32),
        }

    def task(self, state: FetchState) -> dict:
        if self.num_targets == 1:
            return {}
        return {"target_color": jnp.asarray(state.target_index, jnp.int32)}

    def success(self, state: FetchState) -> jax.Array:
        return jnp.asarray(self._goal(self.predicates(state), self.task(state)), jnp.bool_)


def grip_pos(qpos: jax.Array) -> jax.Array:
    """The grip point is the gripper body's origin; its slides start at GRIP_HOME."""
    return (jnp.asarray(M.GRIP_HOME) + qpos[M.QPOS_GRIP]).astype(jnp.float32)


def quat_rotate(q: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate v by the unit quaternion q = (w, x, y, z)."""
    w, u = q[0], q[1:]
    return v + 2.0 * jnp.cross(u, jnp.cross(u, v) + w * v)


def quat_to_euler(q: jax.Array) -> jax.Array:
    """(roll, pitch, yaw) of q = (w, x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw])


def _check_action(action, n: int) -> None:
    """Reject out-of-range actions when they are concrete (traced values cannot be checked)."""
    try:
        a = np.asarray(action)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    if a.dtype.kind not in "iu" or np.any(a < 0) or np.any(a >= n):
        raise ValueError(f"Fetch action must be an integer in [0, {n}) ({', '.join(ACTIONS)}); got {action!r}")


@functools.lru_cache(maxsize=None)
def core_for(name: str, goal_obs: bool = False) -> FetchCore:
    spaces = {"pickandplace": PICKANDPLACE, "pickandplace2": PICKANDPLACE2}
    if name not in spaces:
        raise ValueError(f"unknown Fetch task space {name!r}; known: {', '.join(spaces)}")
    return FetchCore(spaces[name], goal_obs=goal_obs)
