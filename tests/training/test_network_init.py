"""Orthogonal initialisation under vmap (mrbt_jax.networks.orthogonal).

Truth: flax's own orthogonal initializer, called once per key. The second test is the CI hang of
2026-12-13 in miniature: with jaxlib 0.10.2 on a 2-worker XLA:CPU pool, six vmapped flax
orthogonal draws in one program never finished (every run of the reproducer below hung on the
2-core VM), and a vmapped network init hung one test run in five."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import flax.linen as nn
import jax
import numpy as np
import pytest

from mrbt_jax import networks

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("shape", [(64, 64), (147, 16), (7, 64)])
def test_vmapped_draws_equal_flax_per_key(shape):
    init = networks.orthogonal(np.sqrt(2))
    reference = nn.initializers.orthogonal(np.sqrt(2))
    keys = jax.random.split(jax.random.key(0), 6).reshape(2, 3)
    got = jax.jit(jax.vmap(jax.vmap(lambda k: init(k, shape))))(keys)
    assert got.shape == (2, 3, *shape)
    for i in range(2):
        for j in range(3):
            want = jax.jit(lambda k: reference(k, shape))(keys[i, j])
            np.testing.assert_allclose(np.asarray(got[i, j]), np.asarray(want), rtol=1e-6, atol=1e-7)
    # orthogonal columns (or rows, for a wide matrix), scaled
    m = np.asarray(got[1, 2], dtype=np.float64) / np.sqrt(2)
    gram = m.T @ m if shape[0] >= shape[1] else m @ m.T
    np.testing.assert_allclose(gram, np.eye(min(shape)), atol=1e-5)


def test_unbatched_draw_equals_flax():
    key = jax.random.key(4)
    got = jax.jit(lambda k: networks.orthogonal(0.01)(k, (64, 7)))(key)
    want = jax.jit(lambda k: nn.initializers.orthogonal(0.01)(k, (64, 7)))(key)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))


_CONCURRENT_DRAWS = textwrap.dedent("""
    import os
    os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])  # XLA sizes its pool from this
    import jax
    from mrbt_jax import networks
    init = networks.orthogonal(1.0)
    draw = jax.jit(jax.vmap(lambda k: [init(kk, (64, 64)) for kk in jax.random.split(k, 6)]))
    for i in range(20):
        jax.block_until_ready(draw(jax.random.split(jax.random.key(i), 2)))
    print("finished")
""")


def test_concurrent_vmapped_draws_finish_on_a_two_worker_pool():
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(REPO)}
    try:
        out = subprocess.run([sys.executable, "-c", _CONCURRENT_DRAWS], env=env, capture_output=True,
                             text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("vmapped orthogonal draws did not finish within 240 s (the XLA:CPU pool deadlock)")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("finished")
