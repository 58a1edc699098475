"""Environments of mrbt-jax. Importing this package registers every task space."""

import envs.minigrid  # noqa: F401

try:  # Fetch task spaces register themselves once their module exists
    import envs.fetch  # noqa: F401
except ImportError:  # pragma: no cover
    pass

from envs.registry import make  # noqa: E402,F401
