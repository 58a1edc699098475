"""The networks' computation dtype (`PPOConfig.compute_dtype`): bfloat16 runs the matmuls in
bfloat16 on the same float32 parameters and stays close to the float32 network."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax import ppo
from mrbt_jax.networks import MiniGridActorCritic, MLPActorCritic, network_for
from tests.training.test_ppo import SMALL, _corridor_env


def _minigrid_obs(b=64, seed=0):
    k = jax.random.split(jax.random.key(seed), 3)
    return {"image": jax.random.randint(k[0], (b, 7, 7, 3), 0, 11).astype(jnp.uint8),
            "mission": jax.random.randint(k[1], (b, 6), 0, 64),
            "direction": jax.random.randint(k[2], (b,), 0, 4)}


def _dot_dtypes(fn, *args):
    """Operand dtypes of the top-level dot_generals (an empty set fails the asserts below)."""
    return {tuple(str(v.aval.dtype) for v in eqn.invars)
            for eqn in jax.make_jaxpr(fn)(*args).jaxpr.eqns if eqn.primitive.name == "dot_general"}


@pytest.mark.parametrize("make_net,obs", [
    (lambda dt: MiniGridActorCritic(7, dtype=dt), _minigrid_obs()),
    (lambda dt: MLPActorCritic(8, dtype=dt), {"state": jax.random.normal(jax.random.key(1), (64, 31))}),
])
def test_bfloat16_network_uses_the_same_parameters_and_stays_close(make_net, obs):
    f32, bf16 = make_net(jnp.float32), make_net(jnp.bfloat16)
    params = f32.init(jax.random.key(0), obs)
    # same parameter tree, float32 leaves, for both
    p16 = bf16.init(jax.random.key(0), obs)
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(p16)
    assert {x.dtype for x in jax.tree_util.tree_leaves(p16)} == {jnp.dtype("float32")}
    logits32, value32 = f32.apply(params, obs)
    logits16, value16 = bf16.apply(params, obs)
    assert logits16.dtype == value16.dtype == jnp.float32  # outputs are float32 either way
    assert _dot_dtypes(lambda p: f32.apply(p, obs), params) == {("float32", "float32")}
    assert _dot_dtypes(lambda p: bf16.apply(p, obs), params) == {("bfloat16", "bfloat16")}
    # bfloat16 keeps 8 bits of mantissa: a few parts in a hundred of the output's scale
    scale = float(jnp.abs(logits32).max()) + float(jnp.abs(value32).max())
    np.testing.assert_allclose(np.asarray(logits16), np.asarray(logits32), atol=0.03 * scale)
    np.testing.assert_allclose(np.asarray(value16), np.asarray(value32), atol=0.03 * scale)
    assert not np.array_equal(np.asarray(logits16), np.asarray(logits32))  # it did compute in bfloat16


def test_compute_dtype_is_validated():
    with pytest.raises(ValueError, match="compute_dtype must be one of float32, bfloat16"):
        ppo.make_config("fast", compute_dtype="float16")
    with pytest.raises(ValueError, match="compute_dtype must be a string"):
        ppo.make_config("fast", compute_dtype=16)
    with pytest.raises(ValueError, match="compute_dtype 'int8'"):
        network_for(_minigrid_obs(), 7, compute_dtype="int8")


@pytest.mark.slow  # 19 s on 2 cores; the parameter and closeness tests above stay in the default run
def test_short_bfloat16_training_learns():
    env = _corridor_env("rbt")
    cfg = ppo.make_config("fast", **SMALL, compute_dtype="bfloat16")
    trainer = ppo.make_trainer(cfg, env)
    rs, m = jax.jit(ppo.make_train(cfg, env))(jax.random.key(0))
    ev = jax.jit(trainer.evaluate, static_argnums=(3, 4, 5))
    trained_sr = float(ev(rs.params, jax.random.key(5), None, 512, 30, False)["success_rate"])
    assert trained_sr > 0.8
