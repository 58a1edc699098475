"""Farama minigrid in Python: the environment a user of the paper's stack steps.

Workloads (random uniform actions, episodes reset when they end):
- one env stepped in a Python loop, raw or wrapped by `MRBTRewardWrapper` (the paper's stack:
  each step labels the Farama state in Python and ticks the Python MRBT; with `z3=True` every
  formula the tick reads is decided by a fresh Z3 solver, as the authors' code does);
- gymnasium `AsyncVectorEnv` over worker processes (as many as cores), the wrapper running inside
  each worker as an SB3-style reward wrapper would.

The labeller reads the Farama env's grid exactly as `envs/minigrid/predicates.py` reads ours:
first object of each type and colour in row-major order, the agent's own cell occluded, -1 when
missing. Task variables come from the mission text through the task space's `MissionCodec`.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import time

import numpy as np

from experiments.bench.baselines.placeholders import import_with_placeholders

FARAMA_IDS = {"doorkey": "MiniGrid-DoorKey-16x16-v0", "lockedroom": "MiniGrid-LockedRoom-v0"}
_DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))
_KEY, _DOOR, _BOX, _GOAL = 5, 4, 7, 8
_NUM_COLORS = 6


def load_minigrid():
    """Import gymnasium + minigrid (pygame gets a placeholder if missing: it only renders).
    Returns (gymnasium module, placeholder names used)."""
    _, placed = import_with_placeholders("minigrid", ["pygame", "pygame.freetype"])
    import gymnasium

    return gymnasium, placed


def farama_predicates(u) -> dict:
    """Our MiniGrid predicates of an unwrapped Farama env, in plain Python/numpy."""
    w = u.width
    ax, ay = int(u.agent_pos[0]), int(u.agent_pos[1])
    agent_idx = ay * w + ax
    key_pos = [[-1, -1] for _ in range(_NUM_COLORS)]
    door_pos = [[-1, -1] for _ in range(_NUM_COLORS)]
    door_state = [-1] * _NUM_COLORS
    box_pos = [[-1, -1] for _ in range(_NUM_COLORS)]
    box_contains = [-1] * _NUM_COLORS
    goal_pos = [-1, -1]
    for idx, obj in enumerate(u.grid.grid):  # row-major: index = y * width + x
        if obj is None or idx == agent_idx:
            continue
        t, c, s = obj.encode()
        if t == _KEY and key_pos[c][0] < 0:
            key_pos[c] = [idx % w, idx // w]
        elif t == _DOOR and door_pos[c][0] < 0:
            door_pos[c] = [idx % w, idx // w]
            door_state[c] = int(s)
        elif t == _BOX and box_pos[c][0] < 0:
            box_pos[c] = [idx % w, idx // w]
            box_contains[c] = int(obj.contains.encode()[0]) if obj.contains is not None else -1
        elif t == _GOAL and goal_pos[0] < 0:
            goal_pos = [idx % w, idx // w]
    d = int(u.agent_dir)
    carrying = u.carrying.encode() if u.carrying is not None else (-1, -1, 0)
    return {
        "agent_pos": np.array([ax, ay]),
        "agent_dir": d,
        "front_pos": np.array([ax + _DIR_VEC[d][0], ay + _DIR_VEC[d][1]]),
        "carrying_type": int(carrying[0]),
        "carrying_color": int(carrying[1]),
        "key_pos": np.array(key_pos),
        "door_pos": np.array(door_pos),
        "door_state": np.array(door_state),
        "box_pos": np.array(box_pos),
        "box_contains": np.array(box_contains),
        "goal_pos": np.array(goal_pos),
    }


def _task_space(name):
    import envs

    return envs.task_space(name)


class _Codecs:
    cache: dict = {}

    @classmethod
    def get(cls, name):
        if name not in cls.cache:
            from envs.minigrid.mission import MissionCodec

            cls.cache[name] = MissionCodec(_task_space(name))
        return cls.cache[name]


def make_env(name: str, spec_data=None, z3: bool = False):
    """A Farama env for task space `name`; with spec_data (a spec mapping), wrapped by the
    paper's-stack MRBT (formulas decided by Z3 if `z3`). Module-level so that vector-env workers
    can build it."""
    if multiprocessing.parent_process() is not None:
        # a vector-env worker: the labeller imports mrbt_jax (and so jax); keep each worker off the
        # accelerator, or every process would initialise the GPU and claim its memory
        os.environ.setdefault("JAX_PLATFORMS", "cpu")
    gym, _ = load_minigrid()
    env = gym.make(FARAMA_IDS[name])
    if spec_data is not None:
        import envs  # noqa: F401  (a fresh worker process: register the task space the spec names)
        from mrbt_jax.spec import load_spec

        env = MRBTRewardWrapper(env, name, load_spec(spec_data), z3=z3)
    elif z3:
        raise ValueError("z3=True labels the MRBT's formulas: it needs spec_data")
    return env


def _mrbt_wrapper_base():
    gym, _ = load_minigrid()
    return gym.Wrapper


class MRBTRewardWrapper(_mrbt_wrapper_base()):
    """Replaces the reward with MRBT reward + binary task reward; the mask goes to info."""

    def __init__(self, env, task_space_name: str, spec, z3: bool = False):
        from experiments.bench.baselines.python_mrbt import PythonMRBT

        super().__init__(env)
        self.codec = _Codecs.get(task_space_name)
        self.var_names = list(_task_space(task_space_name).task_vars)
        if z3:
            from experiments.bench.baselines.z3_labels import Z3Labels

            self.mrbt = PythonMRBT(spec, evaluate=Z3Labels(spec.space))
        else:
            self.mrbt = PythonMRBT(spec)

    def _label_view(self):
        u = self.env.unwrapped
        values = self.codec.parse_vars(u.mission)
        return farama_predicates(u), {n: int(v) for n, v in zip(self.var_names, values)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._task = None
        preds, self._task = self._label_view()  # the mission is fixed for the episode
        info = dict(info, action_mask=np.array(self.mrbt.reset(preds, self._task)))
        return obs, info

    def step(self, action):
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        preds = farama_predicates(self.env.unwrapped)
        reward, mask = self.mrbt.tick(preds, self._task)
        success = bool(terminated and env_reward > 0)
        info = dict(info, action_mask=np.array(mask), env_reward=env_reward, success=success)
        return obs, reward + float(success), terminated, truncated, info


def run_single(name: str, steps: int, spec_data=None, seed: int = 0, z3: bool = False) -> dict:
    """One Farama env stepped `steps` times in Python with random actions."""
    env = make_env(name, spec_data, z3=z3)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.action_space.n, size=steps)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    episodes = 0
    for a in actions:
        _, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
            episodes += 1
    run_s = time.perf_counter() - t0
    env.close()
    return {"steps": steps, "run_s": run_s, "steps_per_s": steps / run_s, "episodes": episodes}


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_vector(name: str, num_envs: int, steps_per_env: int, spec_data=None, seed: int = 0,
               context: str = "forkserver") -> dict:
    """gymnasium AsyncVectorEnv, one worker process per env (num_envs = cores by default)."""
    gym, _ = load_minigrid()
    t0 = time.perf_counter()
    venv = gym.vector.AsyncVectorEnv([functools.partial(make_env, name, spec_data)] * num_envs,
                                     shared_memory=False, context=context)
    venv.reset(seed=seed)
    startup_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    n_act = int(venv.single_action_space.n)
    actions = rng.integers(0, n_act, size=(steps_per_env, num_envs))
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)  # gymnasium's next-step autoreset restarts ended episodes
    run_s = time.perf_counter() - t0
    venv.close()
    steps = steps_per_env * num_envs
    return {"steps": steps, "num_envs": num_envs, "startup_s": startup_s, "run_s": run_s,
            "steps_per_s": steps / run_s}
