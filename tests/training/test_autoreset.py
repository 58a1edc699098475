"""AutoReset.batch_step: resets only the envs that finished, and is exactly the vmapped step.

Truth is the per-env `AutoReset.step` under `jax.vmap` (a full reset for every env on every step,
selected where the episode ended): `batch_step` must reproduce it bit for bit, for every chunk
size (chunks smaller than the number of finished envs exercise the overflow passes). On top,
the initial states of the episodes it starts must be fresh (never a repeat of an earlier one) and
distributed as `env.reset` (chi-square against independent plain resets).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import chi2_contingency

import mrbt_jax.autoreset as autoreset_module
from envs.minigrid.constants import COLOR, DOOR, GOAL, KEY, LOCKED, STATE, TYPE
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.lockedroom import LockedRoom
from mrbt_jax.autoreset import AUTO_RESET_ALL_MAX_ENVS_GPU, AutoReset, auto_resets_every_env, batch_step_of
from mrbt_jax.wrappers import MRBTWrapper
from tests.training.toy_envs import TRACE_SPEC, TraceEnv

P_MIN = 1e-4
TRACE = ((0, 0, 0, 0, 0), (0, 1, 0, 0, 0), (1, 0, 1, 0, 1))  # (c1, p1, c2, p2, goal) per step


def desynchronised_reset(env, key, n, max_steps, field="step_count"):
    """n fresh states with the inner env's `field` (step count) spread over [0, max_steps), so
    episodes end on different steps."""
    def init(key):
        k_reset, k_count = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, n), env.default_params)
        counts = jax.random.randint(k_count, (n,), 0, max_steps)
        if hasattr(state, "env_state"):
            return obs, state.replace(env_state=state.env_state.replace(**{field: counts}))
        return obs, state.replace(**{field: counts})

    return jax.jit(init)(key)


def rollout(env, step_fn, obs, state, key, steps):
    """Scan `steps` batched steps with uniform random actions; returns the stacked outputs."""
    n = jax.tree_util.tree_leaves(state)[0].shape[0]

    def body(carry, k):
        obs, state = carry
        k_act, k_env = jax.random.split(k)
        actions = jax.random.randint(k_act, (n,), 0, env.num_actions)
        obs, state, reward, term, trunc, info = step_fn(jax.random.split(k_env, n), state, actions, env.default_params)
        return (obs, state), (obs, state, reward, term, trunc, info)

    return jax.jit(lambda o, s, k: jax.lax.scan(body, (o, s), jax.random.split(k, steps))[1])(obs, state, key)


def assert_trees_equal(a, b):
    la, lb = jax.tree_util.tree_leaves_with_path(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for (path, x), y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=jax.tree_util.keystr(path))


def test_batch_step_is_bit_identical_to_vmapped_step():
    """DoorKey-5x5, 16 envs, chunks of 3: up to 16 envs finish on one step, so the loop makes
    several passes; obs, state, reward, flags and info (final_obs included) must all be equal."""
    max_steps = 8
    env = AutoReset(DoorKey(size=5, max_steps=max_steps), reset_chunk=3)
    obs, state = desynchronised_reset(env, jax.random.key(0), 16, max_steps)
    plain = rollout(env, jax.vmap(env.step, in_axes=(0, 0, 0, None)), obs, state, jax.random.key(1), 16)
    batched = rollout(env, env.batch_step, obs, state, jax.random.key(1), 16)
    per_step = np.asarray(plain[3] | plain[4]).sum(axis=1)
    assert per_step.max() > 3 and (per_step == 0).any() and per_step.sum() > 16  # 0, 1 and several passes
    assert_trees_equal(batched, plain)


@pytest.mark.parametrize("chunk,groups", [(1, 1), (2, 1), (1, 2)])
def test_batch_step_with_mrbt_wrapper_and_raw_keys(chunk, groups):
    """Under MRBTWrapper the tree state and action mask of a new episode come from the wrapper's
    reset tick, as in the per-env step; old-style uint32 keys work too; compaction per group of
    envs (reset_groups, for sharded batches) changes nothing (toy env: cheap to compile)."""
    env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"), reset_chunk=chunk, reset_groups=groups)
    obs, state = desynchronised_reset(env, jax.random.PRNGKey(2), 8, len(TRACE) - 1, field="t")
    plain = rollout(env, jax.vmap(env.step, in_axes=(0, 0, 0, None)), obs, state, jax.random.PRNGKey(3), 7)
    batched = rollout(env, batch_step_of(env), obs, state, jax.random.PRNGKey(3), 7)
    assert np.asarray(plain[3] | plain[4]).sum() >= 8
    assert np.asarray(plain[1].reactive).std() > 0  # the tree state actually varies
    assert_trees_equal(batched, plain)


def test_batch_step_vmapped_over_runs():
    """Vmapped over independent runs (as ppo.make_train under jax.vmap over seeds), where the
    while loop's pass count differs per run, batch_step still equals the vmapped step."""
    env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"), reset_chunk=1)
    n = 4
    _, state = desynchronised_reset(env, jax.random.key(4), 2 * n, len(TRACE) - 1, field="t")
    runs = jax.tree_util.tree_map(lambda x: x.reshape((2, n) + x.shape[1:]), state)
    keys = jax.random.split(jax.random.key(5), (2, n))
    actions = jnp.zeros((2, n), jnp.int32)
    per_env = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    ref = jax.jit(jax.vmap(lambda k, s, a: per_env(k, s, a, None)))(keys, runs, actions)
    out = jax.jit(jax.vmap(lambda k, s, a: env.batch_step(k, s, a, None)))(keys, runs, actions)
    done = np.asarray(ref[3] | ref[4]).sum(axis=1)
    assert done[0] != done[1] and done.max() >= 2  # different numbers of passes per run
    assert_trees_equal(out, ref)


def test_batch_step_of_falls_back_to_vmap():
    env = MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt")
    assert not hasattr(env, "batch_step")
    _, state = desynchronised_reset(env, jax.random.key(0), 3, len(TRACE) - 1, field="t")
    keys, actions = jax.random.split(jax.random.key(1), 3), jnp.zeros(3, jnp.int32)
    out = jax.jit(lambda s: batch_step_of(env)(keys, s, actions, None))(state)
    ref = jax.jit(lambda s: jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, s, actions, None))(state)
    assert_trees_equal(out, ref)


@pytest.mark.parametrize("bad", [0, -1, "fast", True, 1.5])
def test_bad_reset_chunk_and_groups_are_rejected(bad):
    with pytest.raises(ValueError, match="reset_chunk"):
        AutoReset(DoorKey(size=5), reset_chunk=bad)
    if bad != "fast":
        with pytest.raises(ValueError, match="reset_groups"):
            AutoReset(DoorKey(size=5), reset_groups=bad)


def test_groups_must_divide_the_batch():
    env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"), reset_groups=2)
    _, state = desynchronised_reset(env, jax.random.key(0), 3, len(TRACE) - 1, field="t")
    with pytest.raises(ValueError, match="splits into 2 groups, got 3 envs"):
        env.batch_step(jax.random.split(jax.random.key(1), 3), state, jnp.zeros(3, jnp.int32), None)


def test_auto_resets_every_env_only_on_a_gpu_up_to_the_threshold():
    m = AUTO_RESET_ALL_MAX_ENVS_GPU
    assert auto_resets_every_env(1, "gpu") and auto_resets_every_env(m, "gpu")
    assert not auto_resets_every_env(m + 1, "gpu")
    assert not any(auto_resets_every_env(n, b) for n in (1, 64, m) for b in ("cpu", "tpu"))


def _has_while(fn, *args):
    return "while" in str(jax.make_jaxpr(fn)(*args))


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_auto_reset_chunk_is_the_plain_vmap_on_a_small_gpu_batch_and_gives_the_same_results(backend, monkeypatch):
    """reset_chunk="auto" compacts the finished envs on a CPU and, on a GPU, resets every env every
    step for groups up to the threshold (no while loop in the step); the results are the same."""
    monkeypatch.setattr(autoreset_module.jax, "default_backend", lambda: backend)
    m = AUTO_RESET_ALL_MAX_ENVS_GPU
    env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"))
    assert env.resets_every_env(8) == (backend == "gpu")
    assert not env.resets_every_env(2 * m)
    assert AutoReset(env.env, reset_groups=2).resets_every_env(2 * m) == (backend == "gpu")  # m per group
    assert AutoReset(env.env, reset_chunk=None).resets_every_env(2 * m)
    assert not AutoReset(env.env, reset_chunk=4).resets_every_env(8)
    obs, state = desynchronised_reset(env, jax.random.key(6), 8, len(TRACE) - 1, field="t")
    keys, actions = jax.random.split(jax.random.key(7), 8), jnp.zeros(8, jnp.int32)
    assert _has_while(lambda s: env.batch_step(keys, s, actions, None), state) == (backend == "cpu")
    plain = rollout(env, jax.vmap(env.step, in_axes=(0, 0, 0, None)), obs, state, jax.random.key(8), 6)
    auto = rollout(env, env.batch_step, obs, state, jax.random.key(8), 6)
    assert np.asarray(plain[3] | plain[4]).sum() >= 8
    assert_trees_equal(auto, plain)


@pytest.fixture(scope="module")
def lockedroom_new_episodes():
    """Initial states (grid, agent_pos, agent_dir, env index) of every episode that batch_step
    starts in 32 steps of 256 LockedRoom envs with 4-step episodes (chunks of 8: several passes)."""
    env = AutoReset(LockedRoom(max_steps=4), reset_chunk=8)
    obs, state = desynchronised_reset(env, jax.random.key(10), 256, 4)
    _, states, _, term, trunc, _ = rollout(env, env.batch_step, obs, state, jax.random.key(11), 32)
    done = np.asarray(term | trunc)
    assert np.all(np.asarray(states.step_count)[done] == 0)  # a new episode starts at step 0
    t_idx, e_idx = np.nonzero(done)
    return (np.asarray(states.grid)[t_idx, e_idx], np.asarray(states.agent_pos)[t_idx, e_idx],
            np.asarray(states.agent_dir)[t_idx, e_idx], e_idx)


def layout_ids(grids, pos, dirs):
    return [g.tobytes() + p.tobytes() + d.tobytes() for g, p, d in zip(grids, pos, dirs)]


def test_every_new_episode_is_a_fresh_sample(lockedroom_new_episodes):
    """LockedRoom has ~4e9 layouts (room, goal, colours, key, agent, direction): among ~2000 fresh
    samples a repeat has probability ~5e-4, so a repeat means a reused reset."""
    grids, pos, dirs, envs_of = lockedroom_new_episodes
    ids = layout_ids(grids, pos, dirs)
    assert len(ids) >= 1800
    assert len(set(ids)) == len(ids)
    # each env's successive episodes differ too (implied by the above, stated for clarity)
    for e in range(256):
        mine = [i for i, k in zip(ids, envs_of) if k == e]
        assert all(a != b for a, b in zip(mine, mine[1:]))


def test_the_freshness_check_detects_reuse(lockedroom_new_episodes):
    """The same check fails when one finished env is handed another's initial state."""
    grids, pos, dirs, _ = lockedroom_new_episodes
    reused = [np.concatenate([x, x[:1]]) for x in (grids, pos, dirs)]
    ids = layout_ids(*reused)
    assert len(set(ids)) < len(ids)


def features(grid, pos, direction):
    t, c, s = grid[..., TYPE], grid[..., COLOR], grid[..., STATE]
    w = grid.shape[1]
    cell_of = lambda mask: tuple(int(y) * w + int(x) for y, x in zip(*np.nonzero(mask)))
    f = {"agent_cell": int(pos[1]) * w + int(pos[0]), "agent_dir": int(direction),
         "key_cell": cell_of(t == KEY), "goal_cell": cell_of(t == GOAL),
         "locked_door": cell_of((t == DOOR) & (s == LOCKED)), "key_color": tuple(int(v) for v in c[t == KEY])}
    for k, cidx in enumerate(cell_of(t == DOOR)):
        f[f"door{k}_color"] = int(c[cidx // w, cidx % w])
    return f


def test_new_episode_statistics_match_plain_reset(lockedroom_new_episodes):
    """Initial states of the episodes batch_step starts vs independent env.reset samples: a
    chi-square test of homogeneity per layout feature (fixed seeds, so deterministic)."""
    grids, pos, dirs, _ = lockedroom_new_episodes
    fb = [features(*x) for x in zip(grids, pos, dirs)]
    n = len(fb)
    assert n >= 1800
    _, st = jax.jit(jax.vmap(LockedRoom().reset, in_axes=(0, None)))(jax.random.split(jax.random.key(99), n), None)
    fr = [features(*x) for x in zip(np.asarray(st.grid), np.asarray(st.agent_pos), np.asarray(st.agent_dir))]
    for name in fr[0]:
        a, b = [f[name] for f in fb], [f[name] for f in fr]
        cats = sorted(set(a) | set(b), key=repr)
        assert len(cats) > 1, name
        idx = {v: i for i, v in enumerate(cats)}
        table = np.zeros((2, len(cats)))
        for row, vals in enumerate((a, b)):
            for v in vals:
                table[row, idx[v]] += 1
        p = chi2_contingency(table)[1]
        assert p > P_MIN, f"{name}: chi-square p = {p:.2e}"


def _sharded_check():
    """Run in a subprocess with 2 host devices: batch_step on a batch sharded over a "data" axis
    equals the unsharded vmapped step; with reset_groups=2 the partitioned program has no
    all-gather (each device compacts and resets its own envs), with one group it has some."""
    import json

    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    sharded = NamedSharding(Mesh(np.array(jax.devices()[:2]), ("data",)), PartitionSpec("data"))
    n, report = 8, {}
    for groups in (1, 2):
        env = AutoReset(MRBTWrapper(TraceEnv(TRACE), TRACE_SPEC, "mrbt"), reset_chunk=1, reset_groups=groups)
        _, state = desynchronised_reset(env, jax.random.key(0), n, len(TRACE) - 1, field="t")
        keys, actions = jax.random.split(jax.random.key(1), n), jnp.zeros(n, jnp.int32)
        ref = jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state, actions, None)
        fn = jax.jit(lambda k, s, a: env.batch_step(k, s, a, None))
        args = jax.device_put((keys, state, actions), sharded)
        assert_trees_equal(fn(*args), ref)
        report[groups] = fn.lower(*args).compile().as_text().count("all-gather")
    print(json.dumps(report))


def test_reset_groups_keep_a_sharded_batch_local():
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", "from tests.training.test_autoreset import _sharded_check as c; c()"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    all_gathers = json.loads(proc.stdout.strip().splitlines()[-1])
    assert all_gathers["2"] == 0 and all_gathers["1"] > 0, all_gathers
