"""The actor and critic heads multiply their first layers as one matmul over the shared features.
The networks must stay the paper's: the same parameters (names, shapes and initial values) and the
same outputs as heads written as separate nn.Dense layers, which this file writes out as the
reference."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax.networks import Conv2x2, network_for, orthogonal
from tests.training.test_network_dtype import _minigrid_obs


class _SeparateHead(nn.Module):
    hidden: int
    out: int
    out_scale: float
    dtype: jnp.dtype

    @nn.compact
    def __call__(self, x):
        for _ in range(2):
            x = nn.tanh(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), dtype=self.dtype)(x))
        return nn.Dense(self.out, kernel_init=orthogonal(self.out_scale), dtype=self.dtype)(x).astype(jnp.float32)


class _ReferenceEmbedding(nn.Module):
    """The mission embedding as jax.nn.one_hot words times an nn.Dense table, flattened."""

    dtype: jnp.dtype

    @nn.compact
    def __call__(self, tokens):
        emb = nn.Dense(8, use_bias=False, dtype=self.dtype)(jax.nn.one_hot(tokens, 64, dtype=self.dtype))
        return emb.reshape(*tokens.shape[:-1], -1)


class _ReferenceMiniGrid(nn.Module):
    """The image network with each head as three nn.Dense layers applied one after another."""

    num_actions: int
    dtype: jnp.dtype

    @nn.compact
    def __call__(self, obs):
        x = obs["image"].astype(self.dtype)
        for ch in (16, 32, 64):
            x = nn.relu(Conv2x2(ch, self.dtype)(x))
        mission = _ReferenceEmbedding(self.dtype, name="_MissionEmbedding_0")(obs["mission"])
        h = jnp.concatenate([x.reshape(*x.shape[:-3], -1), mission,
                             jax.nn.one_hot(obs["direction"], 4, dtype=self.dtype)], axis=-1)
        return (_SeparateHead(64, self.num_actions, 0.01, self.dtype, name="actor")(h),
                _SeparateHead(64, 1, 1.0, self.dtype, name="critic")(h)[..., 0])


class _ReferenceMLP(nn.Module):
    num_actions: int
    dtype: jnp.dtype

    @nn.compact
    def __call__(self, obs):
        h = obs["state"].astype(self.dtype)
        return (_SeparateHead(128, self.num_actions, 0.01, self.dtype, name="actor")(h),
                _SeparateHead(128, 1, 1.0, self.dtype, name="critic")(h)[..., 0])


def _perturbed(params, seed):
    rng = np.random.default_rng(seed)
    return jax.tree_util.tree_map(lambda x: x + 0.1 * rng.normal(size=x.shape).astype(np.float32), params)


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_minigrid_heads_have_nn_dense_parameters_and_outputs(dtype):
    obs = _minigrid_obs(9)
    net = network_for(obs, 7, compute_dtype=dtype)
    ref = _ReferenceMiniGrid(7, jnp.dtype(dtype))
    params = net.init(jax.random.key(4), obs)
    ref_params = ref.init(jax.random.key(4), obs)
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(ref_params)
    for got, want in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(ref_params)):
        assert got.dtype == jnp.float32
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    # non-trivial parameters: the critic's and actor's first layers must not be swapped or mixed
    params = _perturbed(params, 5)
    logits, value = net.apply(params, obs)
    want_logits, want_value = ref.apply(params, obs)
    tol = 1e-6 if dtype == "float32" else 2e-2
    assert logits.shape == (9, 7) and value.shape == (9,)
    np.testing.assert_allclose(np.asarray(logits), np.asarray(want_logits), rtol=tol, atol=tol)
    np.testing.assert_allclose(np.asarray(value), np.asarray(want_value), rtol=tol, atol=tol)


def test_mlp_heads_have_nn_dense_parameters_and_outputs():
    obs = {"state": jax.random.normal(jax.random.key(0), (6, 11))}
    net = network_for(obs, 4)
    ref = _ReferenceMLP(4, jnp.float32)
    params = net.init(jax.random.key(2), obs)
    ref_params = ref.init(jax.random.key(2), obs)
    for got, want in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(ref_params)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(ref_params)
    params = _perturbed(params, 3)
    for got, want in zip(net.apply(params, obs), ref.apply(params, obs)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-6, atol=1e-6)


def test_heads_gradients_equal_the_reference_gradients():
    obs = _minigrid_obs(5)
    net = network_for(obs, 7)
    ref = _ReferenceMiniGrid(7, jnp.float32)
    params = net.init(jax.random.key(6), obs)
    loss = lambda apply: lambda p: sum(jnp.sum(jnp.sin(y)) for y in apply(p, obs))
    got = jax.grad(loss(net.apply))(params)
    want = jax.grad(loss(ref.apply))(params)
    for g, w in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want)):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-5, atol=1e-6)
