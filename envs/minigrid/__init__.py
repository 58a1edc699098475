"""Pure-JAX MiniGrid task spaces: DoorKey-16x16, LockedRoom, DroneSupplier.

Importing this package registers the task spaces (including doorkey-{n}x{n} for n = 5..15) and
the Farama reference "MiniGrid-DroneSupplier-v0" with gymnasium (lazily: minigrid is imported
only when that env is made).
"""

import gymnasium as _gym

from envs.minigrid.doorkey import DoorKey, doorkey_task_space  # noqa: E402
from envs.minigrid.dronesupplier import DroneSupplier  # noqa: E402
from envs.minigrid.lockedroom import LockedRoom  # noqa: E402
from envs.minigrid.schema import DOORKEY, DRONESUPPLIER, LOCKEDROOM  # noqa: F401

for _n in range(5, 16):
    doorkey_task_space(_n)

FARAMA_DRONESUPPLIER_ID = "MiniGrid-DroneSupplier-v0"
if FARAMA_DRONESUPPLIER_ID not in _gym.registry:
    _gym.register(id=FARAMA_DRONESUPPLIER_ID, entry_point="envs.minigrid.farama_dronesupplier:DroneSupplierEnv")

__all__ = ["DOORKEY", "DRONESUPPLIER", "LOCKEDROOM", "DoorKey", "DroneSupplier", "LockedRoom", "doorkey_task_space"]
