"""`GymVectorEnv` as a stable-baselines3 `VecEnv` (needs the `[sb3]` extra): the whole batch is one
jitted vmapped step, where SB3's DummyVecEnv would loop over GymEnv copies in Python.

    from sb3_contrib import MaskablePPO
    from envs.gym_adapter import make
    from envs.sb3_vec_env import SB3VecEnv

    venv = SB3VecEnv(make("lockedroom", num_envs=8, obs_mode="flat"))
    MaskablePPO("MlpPolicy", venv).learn(50_000)     # masks: venv.env_method("action_masks")

SB3's conventions: reset() returns the observation only, infos are one dict per sub-environment,
the last observation of a finished episode is info["terminal_observation"] and a time-limit end
sets info["TimeLimit.truncated"].
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from envs.gym_adapter import GymVectorEnv


def _row(info: dict, i: int) -> dict:
    out = {}
    for k, v in info.items():
        if k.startswith("_") or k in ("final_obs", "final_info") or not info.get(f"_{k}", np.ones(i + 1, bool))[i]:
            continue
        out[k] = _row(v, i) if isinstance(v, dict) else v[i]
    return out


class SB3VecEnv(VecEnv):
    def __init__(self, venv: GymVectorEnv):
        if not isinstance(venv, GymVectorEnv):
            raise TypeError(f"SB3VecEnv wraps a GymVectorEnv, got {type(venv).__name__}")
        self.venv = venv
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos = []
        for i in range(self.num_envs):
            if dones[i]:
                row = _row(info["final_info"], i)
                row["terminal_observation"] = info["final_obs"][i]
                row["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            else:
                row = _row(info, i)
            infos.append(row)
        return obs, np.asarray(rewards, np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices):
        return list(self._get_indices(indices))

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        idx = self._indices(indices)
        if method_name == "action_masks":
            masks = self.venv.action_masks()
            return [masks[i] for i in idx]
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def get_images(self):
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs
