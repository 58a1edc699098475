"""How mission words enter the network (`PPOConfig.mission_encoding`): the flattened one-hot words
of the original's feature extractor (Fetch's default) or a learned embedding (MiniGrid's)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax import ppo
from mrbt_jax.networks import MiniGridActorCritic, MLPActorCritic, _MissionEmbedding, network_for, one_hot


def _fetch_obs(b=4, words=12, vocab=12):
    k1, k2 = jax.random.split(jax.random.key(0))
    return {"state": jax.random.normal(k1, (b, 28)), "mission": jax.random.randint(k2, (b, words), 0, vocab)}


def _first_kernel(params, head="actor"):
    return params["params"][head]["Dense_0"]["kernel"]


def test_fetch_network_reads_one_hot_words_by_default():
    obs = _fetch_obs()
    net = network_for(obs, 8, mission_vocab=12)
    assert isinstance(net, MLPActorCritic) and net.mission_encoding == "onehot"
    params = net.init(jax.random.key(1), obs)
    # 28 state values + 12 words x 12 one-hot columns, no embedding table
    assert _first_kernel(params).shape == (28 + 12 * 12, 128)
    assert "_MissionEmbedding_0" not in params["params"]


def test_one_hot_words_are_the_columns_of_the_first_layer():
    """With one-hot input, word w at slot j adds row 28 + 12 j + w of the first kernel: changing one
    word changes the first pre-activation by exactly the difference of two kernel rows."""
    obs = _fetch_obs(b=1)
    net = MLPActorCritic(8, mission_vocab=12)
    params = net.init(jax.random.key(1), obs)
    k = np.asarray(_first_kernel(params))
    other = dict(obs, mission=obs["mission"].at[0, 3].set((obs["mission"][0, 3] + 1) % 12))

    def pre(o):
        x = jnp.concatenate([o["state"], jax.nn.one_hot(o["mission"], 12).reshape(1, -1)], -1)
        return np.asarray(x @ k)

    w0, w1 = int(obs["mission"][0, 3]), int(other["mission"][0, 3])
    np.testing.assert_allclose((pre(other) - pre(obs))[0], k[28 + 36 + w1] - k[28 + 36 + w0], atol=1e-5)
    # and the network's own output moves (the words are read at all)
    assert not np.allclose(net.apply(params, obs)[0], net.apply(params, other)[0])


def test_embedding_stays_available_and_minigrid_keeps_it():
    obs = _fetch_obs()
    emb = network_for(obs, 8, mission_vocab=12, mission_encoding="embedding")
    params = emb.init(jax.random.key(1), obs)
    assert _first_kernel(params).shape == (28 + 12 * 8, 128)
    image_obs = {"image": jnp.zeros((2, 7, 7, 3), jnp.uint8), "mission": jnp.zeros((2, 6), jnp.int32)}
    assert network_for(image_obs, 7).mission_encoding == "embedding"
    assert isinstance(network_for(image_obs, 7, mission_encoding="onehot"), MiniGridActorCritic)


def test_bad_mission_encoding_is_named():
    with pytest.raises(ValueError, match="mission_encoding must be one of auto, onehot, embedding.*'words'"):
        ppo.make_config("fast", mission_encoding="words")
    with pytest.raises(ValueError, match="mission_encoding 'x'"):
        network_for(_fetch_obs(), 8, mission_encoding="x")


def test_paper_vec_preset_is_the_papers_update_shape():
    paper, vec = ppo.make_config("paper"), ppo.make_config("paper_vec")
    assert vec.steps_per_update == paper.steps_per_update == 2048
    assert (vec.minibatch_size, vec.update_epochs) == (paper.minibatch_size, paper.update_epochs) == (64, 10)
    assert vec.num_minibatches * vec.update_epochs == 320  # gradient steps per update, as the original
    assert vec.num_envs == 32


_ID_CORPUS = [
    np.array(3, np.int32),                                    # a scalar id
    np.arange(-3, 12, dtype=np.int32),                        # below, inside and above [0, 9)
    np.array([[0, 8], [9, -1]], np.int32),                    # both edges and one past each
    np.random.default_rng(0).integers(-20, 30, (4, 5, 6)).astype(np.int32),
    np.array([0, 7, 200, 255], np.uint8),                     # unsigned ids, out of range above only
    np.array([np.iinfo(np.int32).min, np.iinfo(np.int32).max], np.int32),
]


@pytest.mark.parametrize("ids", _ID_CORPUS, ids=lambda a: f"{a.dtype}{list(a.shape)}")
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.bfloat16])
def test_one_hot_equals_jax_one_hot_with_zeros_out_of_range(ids, dtype):
    want = jax.nn.one_hot(ids, 9, dtype=dtype)
    for fn in (one_hot, jax.jit(one_hot, static_argnums=(1, 2))):
        got = fn(ids, 9, dtype)
        assert got.dtype == want.dtype and got.shape == ids.shape + (9,)
        np.testing.assert_array_equal(np.asarray(got, np.float32), np.asarray(want, np.float32))
    # out-of-range ids are all-zero rows, in-range ids exactly one 1
    counts = np.asarray(one_hot(ids, 9, jnp.float32)).reshape(-1, 9).sum(-1)
    np.testing.assert_array_equal(counts, ((ids >= 0) & (ids < 9)).reshape(-1).astype(np.float32))


def test_one_hot_under_vmap_and_in_the_embedding_gradient():
    ids = jnp.asarray(np.random.default_rng(1).integers(-2, 14, (3, 7, 5)), jnp.int32)
    got = jax.vmap(lambda i: one_hot(i, 12, jnp.float32))(ids)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(jax.nn.one_hot(ids, 12)))
    table = jax.random.normal(jax.random.key(2), (12, 4))
    g = jax.random.normal(jax.random.key(3), (3, 7, 5, 4))
    grad = jax.grad(lambda t: jnp.sum(g * (one_hot(ids, 12, jnp.float32) @ t)))(table)
    # d/dtable[v] is the sum of the output gradients at the positions holding word v
    want = np.zeros((12, 4), np.float32)
    for pos in np.ndindex(ids.shape):
        if 0 <= int(ids[pos]) < 12:
            want[int(ids[pos])] += np.asarray(g[pos])
    np.testing.assert_allclose(np.asarray(grad), want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.bfloat16])
def test_embedding_lookup_and_gradient_equal_the_one_hot_matmul(dtype):
    """The embedding gathers rows forward and takes a one-hot matmul's gradient backward: both must
    be those of one_hot(tokens) @ table, out-of-range ids included, per seed under vmap."""
    rng = np.random.default_rng(4)
    tokens = jnp.asarray(rng.integers(-3, 70, (2, 6, 18)), jnp.int32)  # 2 seeds; ids outside [0, 64) too
    tables = jnp.asarray(rng.normal(size=(2, 64, 8)), jnp.float32)
    g = jnp.asarray(rng.normal(size=(2, 6, 18 * 8)), jnp.float32)
    emb = _MissionEmbedding(64, dtype=dtype)

    def ours(table, tok, gi):
        out = emb.apply({"params": {"Dense_0": {"kernel": table}}}, tok)
        return jnp.sum(gi * out.astype(jnp.float32)), out

    def reference(table, tok, gi):
        out = (jax.nn.one_hot(tok, 64, dtype=dtype) @ table.astype(dtype)).reshape(6, -1)
        return jnp.sum(gi * out.astype(jnp.float32)), out

    (_, got), got_grad = jax.vmap(jax.value_and_grad(ours, has_aux=True))(tables, tokens, g)
    (_, want), want_grad = jax.vmap(jax.value_and_grad(reference, has_aux=True))(tables, tokens, g)
    np.testing.assert_array_equal(np.asarray(got, np.float32), np.asarray(want, np.float32))
    tol = 1e-5 if dtype == jnp.float32 else 3e-2
    np.testing.assert_allclose(np.asarray(got_grad), np.asarray(want_grad), rtol=tol, atol=tol)
    # rows of ids never used get no gradient; an out-of-range id reads zeros
    unused = np.setdiff1d(np.arange(64), np.asarray(tokens[0]))
    assert unused.size and np.all(np.asarray(got_grad)[0, unused] == 0)
    outside = np.repeat(np.asarray((tokens < 0) | (tokens >= 64)), 8, axis=-1)  # [2, 6, 18 * 8]
    assert outside.any() and np.all(np.asarray(got, np.float32)[outside] == 0)
