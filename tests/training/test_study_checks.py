"""experiments.study's mission-range check: statically from a MiniGrid codec, else on one jitted reset."""

import jax.numpy as jnp
import pytest

from envs.minigrid.lockedroom import LockedRoom
from experiments.study import check_mission_range, mission_vocab_of
from mrbt_jax.autoreset import AutoReset
from mrbt_jax.wrappers import MRBTWrapper


def test_codec_bound_is_static_and_exact():
    base = LockedRoom()
    env = AutoReset(MRBTWrapper(base, None, "task"))
    v = mission_vocab_of(base)
    check_mission_range(env, v, base)  # ids 1 .. v-1 fit
    with pytest.raises(ValueError, match="set ppo.mission_vocab"):
        check_mission_range(env, v - 1, base)


class _NoCodec:
    """An env without a codec whose mission tokens reach `top`."""

    def __init__(self, top):
        self.top = top
        self.default_params = None

    def reset(self, key, params):
        return {"mission": jnp.array([1, self.top, 2], jnp.int32)}, ()


def test_other_envs_are_checked_on_a_reset():
    check_mission_range(_NoCodec(9), 10)
    with pytest.raises(ValueError, match="mission token id 10 >= mission_vocab 10"):
        check_mission_range(_NoCodec(10), 10)
