"""Fly a trained DroneSupplier grid policy on the MuJoCo quadrotor: the deployment loop.

    dep = Deployment(trainer, spec)                      # trainer: mrbt_jax.ppo Trainer of the run
    out = dep.run(params, jax.random.key(0), episodes=100, disturbance=STOCHASTIC, drop_prob=0.05,
                  masked=True, seed=0)
    out["outcome"]  # int[episodes]: OUTCOMES index; out["flight_time"], out["grid_steps"], ...

A batch of episodes flies at once (one drone per episode, asynchronous). For each drone, a
decision is taken when its previous action is done:
1. The grid state is derived from the drone's continuous state as its estimator sees it: the cell
   under the estimated position and the direction of the nearest quadrant of the estimated yaw
   replace the grid's agent position and direction; doors, boxes, keys and what is carried stay
   symbolic (grid) state.
2. The observation of that grid state and the MRBT's action mask on it (masked=True; the reactive
   tree is ticked on the derived state, exactly as MRBTWrapper ticks it after a grid step)
   go to the policy, which picks an action.
3. The action is a grid transition (envs/minigrid rules, with the stochastic key drop where
   drop_prob > 0). A forward move that the grid allows becomes a flight to the next cell centre,
   a left / right turn becomes a 90 degree turn in place (position held at the cell centre);
   pickup, drop, toggle, done and blocked moves are interactions: the drone hovers HOLD_S at the
   cell centre. A flight is done when the estimate is within ARRIVE_XY of the target horizontally,
   ARRIVE_Z vertically, slower than ARRIVE_SPEED and within ARRIVE_YAW of the heading, or after
   MOVE_TIMEOUT_S (then the policy decides from wherever the drone is).
An episode ends with success (a toggle opens the mission door, the grid's success), a collision
(the drone's bounding sphere touches an obstacle volume, or it falls below the minimum
altitude: envs/quadrotor/world.py), the flight-time limit, or the grid's step limit.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from envs.minigrid.core import MiniGridParams
from envs.quadrotor.flight import DETERMINISTIC, Disturbance, DroneBatch, quat_yaw
from envs.quadrotor.world import World, check_against_grid, dir_of_yaw, world_from_layout, yaw_of_dir
from mrbt_jax.wrappers import MRBTState, MRBTWrapper

OUTCOMES = ("running", "success", "collision", "time_limit", "step_limit")
RUNNING, SUCCESS, COLLISION, TIME_LIMIT, STEP_LIMIT = range(len(OUTCOMES))

TIME_LIMIT_S = 600.0      # s of flight per episode
MOVE_TIMEOUT_S = 15.0
HOLD_S = 0.5
ARRIVE_XY, ARRIVE_Z, ARRIVE_SPEED, ARRIVE_YAW = 0.10, 0.20, 0.20, 0.05


@dataclasses.dataclass
class Trace:
    """One episode's flight for the GIF: true poses every `every` ticks and the grid state after
    each decision (numpy pytrees), with the time of each."""

    times: list = dataclasses.field(default_factory=list)
    poses: list = dataclasses.field(default_factory=list)       # (x, y, z, yaw)
    grid_times: list = dataclasses.field(default_factory=list)
    grid_states: list = dataclasses.field(default_factory=list)
    actions: list = dataclasses.field(default_factory=list)


class Deployment:
    def __init__(self, trainer, spec, world: World | None = None, base_env=None, greedy: bool = False,
                 time_limit: float = TIME_LIMIT_S):
        from envs.minigrid.dronesupplier import DroneSupplier

        self.base = DroneSupplier() if base_env is None else base_env
        self.world = world_from_layout() if world is None else world
        check_against_grid(self.world, self.base._base)  # the walls the grid env starts every episode from
        self.wrapper = MRBTWrapper(self.base, spec, "mrbt")
        self.tree = self.wrapper.reactive_tree
        self.trainer = trainer
        self.greedy = bool(greedy)
        self.time_limit = float(time_limit)
        self._reset = jax.jit(jax.vmap(self.wrapper.reset, in_axes=(0, None)))
        self._jprepare = jax.jit(self._prepare_batch)
        self._jpolicy = jax.jit(self._policy_batch)
        self._jstep = jax.jit(self._step_batch)

    # -- the grid side, in JAX ----------------------------------------------------------------
    def _prepare(self, ws: MRBTState, prev_r, first, pos, d, masked):
        env = ws.env_state.replace(agent_pos=pos.astype(jnp.int32), agent_dir=d.astype(jnp.int32))
        labels = self.wrapper._labels(env)
        r0, m0 = self.tree.reset(labels)
        r1, _, m1 = self.tree.tick(prev_r, labels)
        r = jnp.where(first, r0, r1)
        mask = jnp.where(first, m0, m1) | ~masked
        obs = {**self.base.observe(env), "action_mask": mask}
        return MRBTState(env_state=env, reactive=r, memory=ws.memory), obs

    def _prepare_batch(self, ws, prev_r, first, pos, d, masked):
        return jax.vmap(self._prepare, in_axes=(0, 0, 0, 0, 0, None))(ws, prev_r, first, pos, d, masked)

    def _policy_batch(self, params, obs, key):
        return self.trainer.policy(params, obs, key, self.greedy)

    def _step_batch(self, env_params, key, cur, ws, prev_r, action, need):
        n = action.shape[0]
        _, new, _, term, trunc, info = jax.vmap(self.wrapper.step, in_axes=(0, 0, 0, None))(
            jax.random.split(key, n), cur, action, env_params)

        def sel(a, b):
            return jnp.where(need.reshape((n,) + (1,) * (a.ndim - 1)), a, b)

        ws_out = jax.tree_util.tree_map(sel, new, ws)
        prev_out = sel(cur.reactive, prev_r)
        return dict(ws=ws_out, prev_r=prev_out, success=need & term & info["success"],
                    terminated=need & term, truncated=need & trunc, pos=new.env_state.agent_pos,
                    dir=new.env_state.agent_dir, key_dropped=need & info["key_dropped"])

    def decide(self, params, env_params, key, ws, prev_r, first, pos, d, need, masked, host_policy=None):
        """One decision for the episodes of `need`: derive, observe, mask, act, grid-step."""
        cur, obs = self._jprepare(ws, prev_r, first, pos, d, masked)
        k_act, k_env = jax.random.split(key)
        if host_policy is None:
            action = self._jpolicy(params, obs, k_act)
        else:  # a host-side policy of the (derived) grid states, e.g. envs.quadrotor.expert
            action = jnp.asarray(host_policy(cur.env_state, need), jnp.int32)
        out = self._jstep(env_params, k_env, cur, ws, prev_r, action, need)
        return {**out, "action": action, "mask": obs["action_mask"]}

    # -- the loop ----------------------------------------------------------------------------------
    def run(self, params, key, episodes: int, disturbance: Disturbance = DETERMINISTIC, drop_prob: float = 0.0,
            masked: bool = True, seed: int = 0, gains=None, trace_episode: int | None = None,
            trace_every: int = 10, host_policy=None) -> dict:
        """Fly `episodes` episodes of the policy with parameters `params` (or of `host_policy`, a
        function (grid states, need) -> int actions of a batch); see the module docstring."""
        n = int(episodes)
        world = self.world
        env_params = MiniGridParams(max_steps=jnp.int32(self.base.max_steps), drop_prob=jnp.float32(drop_prob))
        masked = jnp.asarray(bool(masked))
        batch = DroneBatch(n, world, gains, disturbance, seed)
        key, k_reset = jax.random.split(key)
        _, ws = self._reset(jax.random.split(k_reset, n), env_params)
        prev_r = ws.reactive
        first = np.ones(n, bool)
        start = np.asarray(ws.env_state.agent_pos)
        centres = np.stack([world.cell_center(x, y) for x, y in start])
        batch.place(np.ones(n, bool), centres, yaw_of_dir(np.asarray(ws.env_state.agent_dir)))

        outcome = np.zeros(n, np.int32)
        t = np.zeros(n)
        steps = np.zeros(n, np.int32)
        drops = np.zeros(n, np.int32)
        flights = np.zeros(n, np.int32)
        need = np.ones(n, bool)
        flying = np.zeros(n, bool)
        deadline = np.zeros(n)
        trace = Trace() if trace_episode is not None else None
        ticks = 0
        est = batch.estimate()
        while True:
            active = outcome == RUNNING
            if not active.any():
                break
            decide = need & active
            if decide.any():
                cell = world.cell_of(est[:, :3])
                d = dir_of_yaw(quat_yaw(est[:, 3:7]))
                key, k = jax.random.split(key)
                out = self.decide(params, env_params, k, ws, prev_r, jnp.asarray(first), jnp.asarray(cell),
                                  jnp.asarray(d), jnp.asarray(decide), masked, host_policy)
                ws, prev_r = out["ws"], out["prev_r"]
                o = jax.device_get({k_: v for k_, v in out.items() if k_ not in ("ws", "prev_r")})
                first &= ~decide
                steps += decide
                drops += o["key_dropped"]
                outcome[o["success"]] = SUCCESS
                outcome[o["truncated"] & ~o["success"]] = STEP_LIMIT
                go = decide & (outcome == RUNNING)
                idx = np.flatnonzero(go)
                if idx.size:
                    new_pos, new_dir = o["pos"][idx], o["dir"][idx]
                    batch.refs[idx, :3] = np.stack([world.cell_center(x, y) for x, y in new_pos])
                    batch.refs[idx, 3] = yaw_of_dir(new_dir)
                    moved = np.any(new_pos != cell[idx], axis=1) | (new_dir != d[idx])
                    flying[idx] = moved
                    flights[idx] += moved
                    deadline[idx] = t[idx] + np.where(moved, MOVE_TIMEOUT_S, HOLD_S)
                need[decide] = False
                if trace is not None and decide[trace_episode]:
                    trace.grid_times.append(float(t[trace_episode]))
                    trace.grid_states.append(jax.device_get(
                        jax.tree_util.tree_map(lambda x: x[trace_episode], ws.env_state)))
                    trace.actions.append(int(o["action"][trace_episode]))
                active = outcome == RUNNING
                if not active.any():
                    break
            batch.tick(active, est)
            ticks += 1
            t[active] += batch.dt
            hit = active & world.collides(batch.pos)
            outcome[hit] = COLLISION
            over = (outcome == RUNNING) & (t >= self.time_limit - 1e-9)
            outcome[over] = TIME_LIMIT
            est = batch.estimate()
            if trace is not None and ticks % trace_every == 0 and (active[trace_episode] or hit[trace_episode]):
                p = batch.pos[trace_episode]
                trace.times.append(float(t[trace_episode]))
                trace.poses.append((*p, float(batch.yaw[trace_episode])))
            running = outcome == RUNNING
            err = batch.refs[:, :3] - est[:, :3]
            yaw_err = np.abs((quat_yaw(est[:, 3:7]) - batch.refs[:, 3] + np.pi) % (2 * np.pi) - np.pi)
            arrived = ((np.linalg.norm(err[:, :2], axis=1) < ARRIVE_XY) & (np.abs(err[:, 2]) < ARRIVE_Z)
                       & (np.linalg.norm(est[:, 7:10], axis=1) < ARRIVE_SPEED) & (yaw_err < ARRIVE_YAW))
            done_now = running & ~need & ((flying & arrived) | (t >= deadline - 1e-9))
            need |= done_now
            flying &= ~done_now
        result = dict(outcome=outcome, flight_time=t, grid_steps=steps, key_drops=drops, flights=flights,
                      ticks=ticks)
        if trace is not None:
            result["trace"] = trace
        return result


def summarize(out: dict) -> dict:
    """Success / collision / limit rates and mean flight times of one batch of episodes."""
    o, t = out["outcome"], out["flight_time"]
    n = len(o)
    ok = o == SUCCESS
    return {"episodes": n, "success": float(ok.mean()), "collisions": float((o == COLLISION).mean()),
            "time_limit": float((o == TIME_LIMIT).mean()), "step_limit": float((o == STEP_LIMIT).mean()),
            "mean_flight_time_s": float(t.mean()),
            "mean_flight_time_success_s": float(t[ok].mean()) if ok.any() else None,
            "mean_grid_steps": float(out["grid_steps"].mean()), "key_drops": int(out["key_drops"].sum())}
