"""Actor-critic networks of the paper (docs/reference.md "Training budgets and hyperparameters").

MiniGrid: a CNN over the egocentric 7x7x3 symbolic view (3 conv layers, 2x2 kernels, 16/32/64
channels, ReLU), concatenated with a mission embedding and the agent direction, then separate
actor and critic heads of two 64-unit layers. Fetch (and any flat-vector observation): an MLP of
two 128-unit layers per head.

Both networks return `(logits, value)`; masking is the learner's business (mrbt_jax.ppo) so that
the same network serves masked and unmasked ablations.
"""

from __future__ import annotations

from typing import Callable, Mapping

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from jax import custom_batching

#: mission tokens are embedded with a table of this many rows unless the env says otherwise
DEFAULT_MISSION_VOCAB = 64


def orthogonal(scale: float):
    """Flax's orthogonal initializer, except that under `vmap` the draws run one after another.

    A vmapped orthogonal init (one network per seed or ablation) lowers to batched LAPACK QRs.
    On XLA:CPU (jaxlib 0.10.2) each batched QR waits, on an intra-op pool worker, for sub-tasks
    that need another worker of that same pool; with as many independent QRs as workers (two on
    a 2-core machine) every worker waits and the program never finishes. Drawing the batch with
    `lax.map` keeps every QR unbatched: same values (each key's matrix is the unbatched draw), no
    wait inside the pool. Initialisation runs once per run, so the sequential loop costs nothing
    that matters."""
    base = nn.initializers.orthogonal(scale)

    def init(key, shape, dtype=jnp.float32):
        draw = custom_batching.custom_vmap(lambda k: base(k, shape, dtype))

        @draw.def_vmap
        def _one_key_at_a_time(axis_size, in_batched, keys):
            if not in_batched[0]:
                return draw(keys), False
            return jax.lax.map(draw, keys), True

        return draw(key)

    return init


class _DenseParams(nn.Module):
    """nn.Dense's parameters (same names, shapes, initialisers and init draws), returned instead of
    applied, so that a caller can multiply by several layers' kernels at once."""

    features: int
    kernel_init: Callable
    use_bias: bool = True

    @nn.compact
    def __call__(self, in_features: int):
        kernel = self.param("kernel", self.kernel_init, (in_features, self.features), jnp.float32)
        if not self.use_bias:
            return kernel, None
        return kernel, self.param("bias", nn.initializers.zeros_init(), (self.features,), jnp.float32)


def _affine(x, kernel, bias, dtype):
    """nn.Dense's computation: inputs, kernel and bias in `dtype`, x @ kernel + bias."""
    return jnp.matmul(x.astype(dtype), kernel.astype(dtype)) + bias.astype(dtype)


class _Head(nn.Module):
    """Two tanh hidden layers then a linear output, orthogonal init as in common PPO practice.
    Parameters: Dense_0, Dense_1, Dense_2, as nn.Dense layers would name them. `first_layer` gives
    the first layer's parameters and `rest` runs the head from that layer's pre-activation, so that
    `_actor_critic_heads` can multiply the actor's and critic's first layers in one matmul."""

    hidden: int
    out: int
    out_scale: float
    dtype: jnp.dtype = jnp.float32

    def setup(self):
        self.Dense_0 = _DenseParams(self.hidden, orthogonal(np.sqrt(2)))
        self.Dense_1 = _DenseParams(self.hidden, orthogonal(np.sqrt(2)))
        self.Dense_2 = _DenseParams(self.out, orthogonal(self.out_scale))

    def first_layer(self, in_features: int):
        return self.Dense_0(in_features)

    def rest(self, pre_activation):
        x = nn.tanh(pre_activation)
        x = nn.tanh(_affine(x, *self.Dense_1(self.hidden), self.dtype))
        return _affine(x, *self.Dense_2(self.hidden), self.dtype).astype(jnp.float32)


def _actor_critic_heads(parts, hidden: int, num_actions: int, dtype):
    """(logits, value) of the actor and critic heads over the shared features, the concatenation
    of `parts` along the last axis. Both heads' first layers read the features, so they run as one
    matmul with the two kernels side by side (the parameters stay the two heads' own): one GEMM and
    one backward pass instead of two over the widest layer of the heads. The features are never
    concatenated: each part multiplies its own rows of the kernel and the products are summed in
    float32, which saves writing (and, in the gradient, reading) a [batch, features] tensor
    (docs/performance.md, "PPO with the MRBT")."""
    actor = _Head(hidden, num_actions, 0.01, dtype, name="actor")
    critic = _Head(hidden, 1, 1.0, dtype, name="critic")
    width = sum(part.shape[-1] for part in parts)
    (ka, ba), (kc, bc) = actor.first_layer(width), critic.first_layer(width)
    kernel = jnp.concatenate([ka, kc], axis=1).astype(dtype)
    pre, row = jnp.concatenate([ba, bc]).astype(dtype).astype(jnp.float32), 0
    for part in parts:
        rows = part.shape[-1]
        pre = pre + jnp.matmul(part.astype(dtype), kernel[row:row + rows], preferred_element_type=jnp.float32)
        row += rows
    pre = pre.astype(dtype)
    return actor.rest(pre[..., :hidden]), critic.rest(pre[..., hidden:])[..., 0]


def one_hot(ids, n: int, dtype):
    """jax.nn.one_hot(ids, n, dtype=dtype): zeros for an id outside [0, n). The class ids pass
    through an optimization barrier so that XLA compares against a broadcast [n] vector instead of
    folding them into a full-size iota that it writes out (s32[2^20, 18, 64] per PPO minibatch for
    LockedRoom's mission with a 64-row table: 11 % of a minibatch gradient's time on an H100,
    docs/performance.md)."""
    classes = jax.lax.optimization_barrier(jnp.arange(n, dtype=jnp.asarray(ids).dtype))
    return (ids[..., None] == classes).astype(dtype)


@jax.custom_vjp
def _embed(table, tokens):
    """table[tokens], zero vectors for out-of-range ids (run.py checks the range up front). The
    gradient is one_hot(tokens)^T @ g, a matmul: the gather's own gradient is a scatter-add, and a
    minibatch's millions of words adding into the same few table rows serialise on a GPU (one PPO
    minibatch's gradient 90x slower on an H200). Forward, the gather reads no one-hot at all."""
    inside = (tokens >= 0) & (tokens < table.shape[0])  # take's own "fill" would wrap negative ids
    rows = jnp.take(table, jnp.clip(tokens, 0, table.shape[0] - 1), axis=0)
    return jnp.where(inside[..., None], rows, jnp.zeros_like(rows))


def _embed_forward(table, tokens):
    return _embed(table, tokens), (table, tokens)


def _embed_backward(residuals, g):
    table, tokens = residuals
    words = one_hot(tokens, table.shape[0], g.dtype)
    grad = jnp.einsum("...v,...f->vf", words, g, preferred_element_type=jnp.float32)
    return grad.astype(table.dtype), None


_embed.defvjp(_embed_forward, _embed_backward)


class _MissionEmbedding(nn.Module):
    """Token ids -> learned vectors, flattened. The table is nn.Dense(features, use_bias=False)'s
    kernel (the parameters of the one-hot matmul this replaces), looked up by `_embed`."""

    vocab: int
    features: int = 8
    dtype: jnp.dtype = jnp.float32

    @nn.compact
    def __call__(self, tokens):
        table, _ = _DenseParams(self.features, nn.initializers.lecun_normal(), use_bias=False, name="Dense_0")(
            self.vocab)
        return _embed(table.astype(self.dtype), tokens).reshape(*tokens.shape[:-1], -1)


def _mission_features(tokens, vocab: int, encoding: str, dtype):
    """Mission word ids -> a flat feature vector: the flattened one-hot words (the original's
    extractor flattens its one-hot MultiDiscrete mission) or a learned embedding per word."""
    if encoding == "onehot":
        # one_hot rather than a gather: an out-of-range id gives zeros, not NaN (run.py checks it)
        return one_hot(tokens, vocab, dtype).reshape(*tokens.shape[:-1], -1)
    return _MissionEmbedding(vocab, dtype=dtype)(tokens)


#: cuDNN's bfloat16/float16 tensor-core convolutions want input channels in multiples of this
_CHANNEL_MULTIPLE = 8


def _patch_views(x):
    """The four shifted views of a 2x2 patch, in the kernel's row order: (0,0), (0,1), (1,0), (1,1)."""
    return [x[..., :-1, :-1, :], x[..., :-1, 1:, :], x[..., 1:, :-1, :], x[..., 1:, 1:, :]]


def _conv_im2col(x, kernel, bias):
    """The four shifted views concatenated into one patch tensor, one matmul."""
    return jnp.matmul(jnp.concatenate(_patch_views(x), axis=-1), kernel) + bias


def _conv_shifted(x, kernel, bias):
    """Each shifted view times its rows of the kernel, summed: no patch tensor is written."""
    c = x.shape[-1]
    return sum(jnp.matmul(v, kernel[i * c:(i + 1) * c]) for i, v in enumerate(_patch_views(x))) + bias


def _conv_direct(x, kernel, bias):
    """One 2x2 VALID convolution op: the kernel's row order is the HWIO kernel flattened, so it is a
    reshape. An input whose channels are not a multiple of 8 (the image's 3) is padded with zero
    channels, and the kernel with zero rows: cuDNN's tensor-core kernels would pad it in a pass of
    their own, where this padding fuses into the cast that writes the input."""
    lead, (h, w, c) = x.shape[:-3], x.shape[-3:]
    x, kernel = x.reshape(-1, h, w, c), kernel.reshape(2, 2, c, -1)
    if c % _CHANNEL_MULTIPLE:
        extra = _CHANNEL_MULTIPLE - c % _CHANNEL_MULTIPLE
        x = jnp.pad(x, ((0, 0), (0, 0), (0, 0), (0, extra)))
        kernel = jnp.pad(kernel, ((0, 0), (0, 0), (0, extra), (0, 0)))
    out = jax.lax.conv_general_dilated(x, kernel, (1, 1), "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC"))
    return out.reshape(*lead, h - 1, w - 1, kernel.shape[-1]) + bias


def _row_band(kernel, width: int):
    """The 2x2 kernel (rows: views (0,0), (0,1), (1,0), (1,1), channels within) as two banded
    matrices, one per kernel row: band[dy] maps an input image row (width x channels, flattened)
    to an output row ((width - 1) x features), band[dy][(x + dx, c), (x, f)] = kernel[dy, dx, c, f]."""
    c, features = kernel.shape[0] // 4, kernel.shape[1]
    taps = kernel.reshape(2, 2, c, features)
    # the 0/1 shifts pick entries, so the band is exact in the kernel's dtype
    shift = np.stack([np.eye(width, width - 1, k=-dx) for dx in (0, 1)]).astype(kernel.dtype)
    band = jnp.einsum("dio,ydcf->yicof", shift, taps)
    return band.reshape(2, width * c, (width - 1) * features)


def _conv_rowcat(x, kernel, bias):
    """Each pair of adjacent image rows, flattened and concatenated, times the two banded matrices
    of `_row_band` stacked gives one output row: per layer one matmul of [2 x w x c, (w - 1) x F]
    (42 x 96, 192 x 160, 320 x 256 for the 7x7 view) where the patch matmul is [4 x c, F] (12 x 16
    ...), 2.5-3.5x the multiply-adds, on shapes that fill a GPU's tensor cores (docs/performance.md)."""
    lead, (h, w, c) = x.shape[:-3], x.shape[-3:]
    features = kernel.shape[-1]
    band = _row_band(kernel, w).reshape(2 * w * c, (w - 1) * features)
    x = x.reshape(-1, h, w * c)
    out = jnp.matmul(jnp.concatenate([x[:, :-1], x[:, 1:]], axis=-1), band) + jnp.tile(bias, w - 1)
    return out.reshape(*lead, h - 1, w - 1, features)


_CONVS = {"im2col": _conv_im2col, "shifted": _conv_shifted, "direct": _conv_direct, "rowcat": _conv_rowcat}


class Conv2x2(nn.Module):
    """A 2x2 VALID convolution with nn.Dense(features)'s parameters over the concatenated 2x2 patch
    (module "Dense_0", kernel rows: views (0,0), (0,1), (1,0), (1,1), channels within), so every
    form below takes the same parameters and loads the others' checkpoints.

    Same function class as nn.Conv(features, (2, 2), padding="VALID"), but vmapping nn.Conv over
    per-seed parameters turns it into a grouped convolution, which XLA:CPU runs ~10x slower; a
    batched matmul stays fast on every backend. `form` "im2col" (the default) concatenates the views
    into one patch tensor and multiplies once; "shifted" multiplies each view by its block of the
    kernel and sums, so no patch tensor is written (slower than "im2col" on an H200 and on the CPU);
    "direct" is one convolution op (cuDNN on a GPU): 1.16x im2col in PPO on an H100, 39x slower on
    XLA:CPU, and vmapped over per-seed parameters it becomes the grouped convolution above;
    "rowcat" multiplies each pair of image rows, concatenated, by a banded matrix built from the
    kernel: plain matmuls again, 1.09x "direct" in PPO on an H200, equal to it on an H100, 0.56-0.69x
    im2col on the CPU (docs/performance.md)."""

    features: int
    dtype: jnp.dtype = jnp.float32
    form: str = "im2col"

    @nn.compact
    def __call__(self, x):
        kernel, bias = _DenseParams(self.features, nn.initializers.lecun_normal(), name="Dense_0")(4 * x.shape[-1])
        return _CONVS[self.form](x.astype(self.dtype), kernel.astype(self.dtype), bias.astype(self.dtype))


class MiniGridActorCritic(nn.Module):
    """`dtype`: the computation's dtype (parameters stay float32, outputs are float32). bfloat16
    halves the activation traffic that bounds the PPO update on a GPU (docs/performance.md)."""

    num_actions: int
    mission_vocab: int = DEFAULT_MISSION_VOCAB
    hidden: int = 64
    dtype: jnp.dtype = jnp.float32
    mission_encoding: str = "embedding"
    conv: str = "im2col"  # Conv2x2.form

    @nn.compact
    def __call__(self, obs: Mapping[str, jax.Array]):
        img = obs["image"].astype(self.dtype)
        x = img
        for ch in (16, 32, 64):
            x = nn.relu(Conv2x2(ch, self.dtype, self.conv)(x))
        feats = [x.reshape(*img.shape[:-3], -1)]
        if "mission" in obs:
            feats.append(_mission_features(obs["mission"], self.mission_vocab, self.mission_encoding, self.dtype))
        if "direction" in obs:
            feats.append(one_hot(obs["direction"], 4, self.dtype))
        return _actor_critic_heads(feats, self.hidden, self.num_actions, self.dtype)


class MLPActorCritic(nn.Module):
    """For flat observations: obs["state"] (float vector) plus optional mission tokens."""

    num_actions: int
    mission_vocab: int = DEFAULT_MISSION_VOCAB
    hidden: int = 128
    dtype: jnp.dtype = jnp.float32
    mission_encoding: str = "onehot"

    @nn.compact
    def __call__(self, obs: Mapping[str, jax.Array]):
        feats = [obs["state"].astype(self.dtype)]
        if "mission" in obs:
            feats.append(_mission_features(obs["mission"], self.mission_vocab, self.mission_encoding, self.dtype))
        return _actor_critic_heads(feats, self.hidden, self.num_actions, self.dtype)


#: computation dtypes a network may run in (`PPOConfig.compute_dtype`)
COMPUTE_DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}
#: mission encodings (`PPOConfig.mission_encoding`); "auto" is each network's default
MISSION_ENCODINGS = ("auto", "onehot", "embedding")
#: how the image network's 2x2 convolutions are computed (`PPOConfig.conv`, Conv2x2.form)
CONV_FORMS = tuple(_CONVS)


def network_for(obs_example: Mapping[str, jax.Array], num_actions: int,
                mission_vocab: int = DEFAULT_MISSION_VOCAB, compute_dtype: str = "float32",
                mission_encoding: str = "auto", conv: str = "im2col") -> nn.Module:
    """The paper's network for an observation layout: "image" -> CNN, "state" -> MLP (`conv` is
    then unused: it has no convolutions)."""
    if compute_dtype not in COMPUTE_DTYPES:
        raise ValueError(f"compute_dtype {compute_dtype!r}; valid: {', '.join(COMPUTE_DTYPES)}")
    if mission_encoding not in MISSION_ENCODINGS:
        raise ValueError(f"mission_encoding {mission_encoding!r}; valid: {', '.join(MISSION_ENCODINGS)}")
    if conv not in CONV_FORMS:
        raise ValueError(f"conv {conv!r}; valid: {', '.join(CONV_FORMS)}")
    dtype = COMPUTE_DTYPES[compute_dtype]
    encoding = {} if mission_encoding == "auto" else {"mission_encoding": mission_encoding}
    if "image" in obs_example:
        return MiniGridActorCritic(num_actions, mission_vocab, dtype=dtype, conv=conv, **encoding)
    if "state" in obs_example:
        return MLPActorCritic(num_actions, mission_vocab, dtype=dtype, **encoding)
    raise ValueError(f"no network for observation keys {sorted(obs_example)}: expected 'image' (MiniGrid) "
                     f"or 'state' (Fetch / flat vector)")


def policy_inputs(obs: Mapping[str, jax.Array]) -> dict:
    """The observation without the action mask (the mask shapes the distribution, it is not an input)."""
    return {k: v for k, v in obs.items() if k != "action_mask"}
