"""Environments of mrbt-jax. Importing this package registers every task space."""

import envs.fetch  # noqa: F401
import envs.minigrid  # noqa: F401
from envs.checked import checked  # noqa: F401
from envs.registry import make  # noqa: F401
from mrbt_jax import schema as _schema


def task_space(name: str):
    """The task space `name` of the project (importing envs has registered every one)."""
    return _schema.get_task_space(name)


def task_space_names() -> list[str]:
    """Names of every task space of the project."""
    return _schema.task_space_names()
