"""Pure-JAX MiniGrid task spaces: DoorKey-16x16, LockedRoom, DroneSupplier."""

from envs.minigrid.schema import DOORKEY, DRONESUPPLIER, LOCKEDROOM  # noqa: F401
