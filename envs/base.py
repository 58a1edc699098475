"""The environment contract every task space implements (gymnax style, pure functions).

    env = SomeEnv(...)                       # a frozen, hashable Python object (static under jit)
    params = env.default_params              # a flax.struct pytree of episode settings
    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

- `state` is a flax.struct pytree; `obs` a dict of arrays (MiniGrid: image uint8[7,7,3],
  direction int32, mission int32[L]; Fetch: state float32[D], mission int32[L]).
- `reward` is the environment's own reward (MiniGrid: 1 - 0.9 t/T on success); the MRBT wrapper
  replaces it per ablation. `info["success"]` is the task goal g at the new state.
- `env.predicates(state)` -> dict name -> array, exactly as `env.task_space.schema` declares;
  `env.task(state)` -> dict task variable -> int32 scalar. These two are the labelling view that
  MRBT formulas read.
- `step` does not auto-reset; wrap with `mrbt_jax.autoreset.AutoReset` for training loops.
Everything is jittable and vmappable; no Python control flow depends on traced values.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax

from mrbt_jax.schema import TaskSpace


class Environment(Protocol):
    task_space: TaskSpace

    @property
    def default_params(self) -> Any: ...

    @property
    def num_actions(self) -> int: ...

    def reset(self, key: jax.Array, params: Any) -> tuple[dict, Any]: ...

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Any
             ) -> tuple[dict, Any, jax.Array, jax.Array, jax.Array, dict]: ...

    def predicates(self, state: Any) -> dict[str, jax.Array]: ...

    def task(self, state: Any) -> dict[str, jax.Array]: ...
