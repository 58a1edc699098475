"""The image network's forms of its 2x2 convolutions (`PPOConfig.conv`): "shifted", "direct" and
"rowcat" must be the same function with the same parameters as "im2col", and each must equal a 2x2 VALID
convolution computed here from its definition (a sum over the four kernel taps)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax import ppo
from mrbt_jax.networks import Conv2x2, MiniGridActorCritic, _row_band, network_for
from tests.training.test_network_dtype import _minigrid_obs


def _primitive_count(fn, name, *args, where=lambda eqn: True):
    """How often primitive `name` occurs in fn's jaxpr (nested jaxprs, pjit and custom rules,
    included), counting only the equations `where` accepts."""
    def count(jaxpr):
        n = 0
        for eqn in jaxpr.eqns:
            n += eqn.primitive.name == name and where(eqn)
            for v in eqn.params.values():
                inner = getattr(v, "jaxpr", v)
                if hasattr(inner, "eqns"):
                    n += count(inner)
        return n
    return count(jax.make_jaxpr(fn)(*args).jaxpr)


def _is_patch(eqn):
    """A concatenation along channels into a 2x2 patch: four inputs, output 4x their channels."""
    out = eqn.outvars[0].aval.shape
    return len(eqn.invars) == 4 and eqn.params["dimension"] == len(out) - 1 and \
        all(v.aval.shape[-1] * 4 == out[-1] for v in eqn.invars)


@pytest.mark.parametrize("channels", [3, 8, 13])  # "direct" pads 3 and 13 to multiples of 8
@pytest.mark.parametrize("form", ["im2col", "shifted", "direct", "rowcat"])
def test_conv2x2_is_a_2x2_valid_convolution(form, channels):
    x = jax.random.normal(jax.random.key(0), (5, 7, 6, channels))
    conv = Conv2x2(4, form=form)
    params = conv.init(jax.random.key(1), x)
    kernel = params["params"]["Dense_0"]["kernel"]  # rows: views (0,0), (0,1), (1,0), (1,1), channels within
    assert kernel.shape == (4 * channels, 4)
    bias = jax.random.normal(jax.random.key(2), (4,))  # not the zeros of init
    params = {"params": {"Dense_0": {"kernel": kernel, "bias": bias}}}
    xs, k = np.asarray(x, np.float64), np.asarray(kernel, np.float64).reshape(2, 2, channels, 4)
    want = sum(xs[:, dy:dy + 6, dx:dx + 5, :] @ k[dy, dx] for dy in (0, 1) for dx in (0, 1)) + np.asarray(bias)
    got = conv.apply(params, x)
    assert got.shape == (5, 6, 5, 4)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)
    # leading batch dimensions (seeds x envs) pass through
    got2 = conv.apply(params, x.reshape(1, 5, 7, 6, channels))
    np.testing.assert_allclose(np.asarray(got2)[0], want, rtol=1e-5, atol=1e-5)
    # gradients (kernel and bias) against those of the tap sum
    w = jax.random.normal(jax.random.key(3), (5, 6, 5, 4))

    def tap_sum(p):
        k4 = p["params"]["Dense_0"]["kernel"].reshape(2, 2, channels, 4)
        y = sum(x[:, dy:dy + 6, dx:dx + 5, :] @ k4[dy, dx] for dy in (0, 1) for dx in (0, 1))
        return jnp.sum(w * (y + p["params"]["Dense_0"]["bias"]))

    got_g = jax.grad(lambda p: jnp.sum(w * conv.apply(p, x)))(params)
    for a, b in zip(jax.tree_util.tree_leaves(got_g), jax.tree_util.tree_leaves(jax.grad(tap_sum)(params))):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("form", ["shifted", "direct", "rowcat"])
def test_each_form_has_the_im2col_parameters_outputs_and_gradients(form):
    obs = _minigrid_obs(b=32)
    im2col, shifted = MiniGridActorCritic(7, conv="im2col"), MiniGridActorCritic(7, conv=form)
    params = im2col.init(jax.random.key(0), obs)
    p_shifted = shifted.init(jax.random.key(0), obs)
    # same tree and the same initial values: checkpoints of one form load in the other
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(p_shifted)
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(p_shifted)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

    def loss(net):
        return lambda p: sum(jnp.sum(jnp.sin(o)) for o in net.apply(p, obs))

    for a, b in zip(jax.jit(im2col.apply)(params, obs), jax.jit(shifted.apply)(params, obs)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=1e-5)
    g_a, g_b = jax.jit(jax.grad(loss(im2col)))(params), jax.jit(jax.grad(loss(shifted)))(params)
    for a, b in zip(jax.tree_util.tree_leaves(g_a), jax.tree_util.tree_leaves(g_b)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-5)
    # the point of both forms: no patch tensor (im2col writes one per conv layer)
    assert _primitive_count(lambda p: im2col.apply(p, obs), "concatenate", params, where=_is_patch) == 3
    assert _primitive_count(lambda p: shifted.apply(p, obs), "concatenate", params, where=_is_patch) == 0
    n_conv = _primitive_count(lambda p: shifted.apply(p, obs), "conv_general_dilated", params)
    assert n_conv == (3 if form == "direct" else 0)


@pytest.mark.parametrize("form", ["direct", "rowcat"])
def test_form_under_vmap_matches_im2col_per_seed(form):
    """Per-seed parameters (the trainer vmaps runs): the batched kernel must still pair with its own
    seed's inputs."""
    obs = _minigrid_obs(b=8)
    im2col, direct = MiniGridActorCritic(7, conv="im2col"), MiniGridActorCritic(7, conv=form)
    keys = jax.random.split(jax.random.key(3), 3)
    params = jax.vmap(lambda k: im2col.init(k, obs))(keys)
    obs3 = jax.tree_util.tree_map(lambda a: jnp.stack([a, a[::-1], jnp.roll(a, 1, axis=0)]), obs)
    want = jax.jit(jax.vmap(im2col.apply))(params, obs3)
    got = jax.jit(jax.vmap(direct.apply))(params, obs3)
    for a, b in zip(want, got):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("form", ["shifted", "direct", "rowcat"])
def test_each_form_in_bfloat16_computes_in_bfloat16(form):
    obs = _minigrid_obs(b=16)
    net = MiniGridActorCritic(7, dtype=jnp.bfloat16, conv=form)
    params = net.init(jax.random.key(0), obs)
    assert {x.dtype for x in jax.tree_util.tree_leaves(params)} == {jnp.dtype("float32")}
    jaxpr = jax.make_jaxpr(lambda p: net.apply(p, obs))(params).jaxpr
    ops = {tuple(str(v.aval.dtype) for v in e.invars) for e in jaxpr.eqns
           if e.primitive.name in ("dot_general", "conv_general_dilated")}
    assert ops == {("bfloat16", "bfloat16")}


@pytest.mark.parametrize("width, channels", [(7, 3), (6, 16), (2, 5)])
def test_row_band_places_each_tap_by_definition(width, channels):
    """band[dy][(x + dx) * c + ci, x * F + f] = kernel[dy, dx, ci, f], every other entry zero,
    checked entry by entry against loops over the definition."""
    features = 4
    kernel = jax.random.normal(jax.random.key(4), (4 * channels, features))
    band = np.asarray(_row_band(kernel, width))
    assert band.shape == (2, width * channels, (width - 1) * features)
    taps = np.asarray(kernel).reshape(2, 2, channels, features)
    want = np.zeros_like(band)
    for dy in (0, 1):
        for x in range(width - 1):
            for dx in (0, 1):
                want[dy, (x + dx) * channels:(x + dx + 1) * channels, x * features:(x + 1) * features] = taps[dy, dx]
    np.testing.assert_array_equal(band, want)
    # the one matmul per row pair: no convolution op and no patch tensor
    conv = Conv2x2(features, form="rowcat")
    x = jax.random.normal(jax.random.key(5), (3, 4, width, channels))
    params = conv.init(jax.random.key(1), x)
    assert _primitive_count(lambda p: conv.apply(p, x), "conv_general_dilated", params) == 0
    assert _primitive_count(lambda p: conv.apply(p, x), "concatenate", params, where=_is_patch) == 0


def test_conv_is_validated_and_reaches_the_network():
    with pytest.raises(ValueError, match="conv must be one of im2col, shifted, direct, rowcat"):
        ppo.make_config("fast", conv="winograd")
    with pytest.raises(ValueError, match="conv must be a string"):
        ppo.make_config("fast", conv=2)
    with pytest.raises(ValueError, match="conv 'fft'"):
        network_for(_minigrid_obs(), 7, conv="fft")
    assert network_for(_minigrid_obs(), 7, conv="shifted").conv == "shifted"
    assert network_for(_minigrid_obs(), 7, conv="rowcat").conv == "rowcat"
    assert ppo.make_config("fast", conv="rowcat").conv == "rowcat"
    assert ppo.make_config("fast").conv == "im2col"
