"""The kernel-lean forms the generators and the step use (envs/minigrid/sampling.py, core.py), each
against the plain form it replaces: one draw for several bounded integers against their bounds and
a chi-square test, the permutation table against itertools, select-based cell writes against a
numpy write, the mission's gather-and-select against a per-slot loop, the unrolled first-True
against numpy's argmax, and the step's single scatter (the faced cell and the stochastic drop's
cell together) against writing the two cells one after the other."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import chisquare

from envs.minigrid.constants import (
    DIR_TO_VEC,
    DROP,
    EMPTY,
    EMPTY_CELL,
    KEY,
    NUM_ACTIONS,
    PICKUP,
    TOGGLE,
    TYPE,
    YELLOW,
    cell,
)
from envs.minigrid.core import (
    CellWrite,
    _first_index,
    _first_true,
    apply_action,
    read_cell,
    stochastic_drop,
    write_cells,
)
from envs.minigrid.doorkey import DoorKey
from envs.minigrid.dronesupplier import DroneSupplier
from envs.minigrid.lockedroom import LockedRoom
from envs.minigrid.mission import MissionCodec
from envs.minigrid.sampling import permutation, permutation_table, set_cell, uniform_ints
from envs.minigrid.schema import DRONESUPPLIER, LOCKEDROOM
from mrbt_jax.autoreset import AutoReset


def test_uniform_ints_stay_in_their_bounds_and_are_uniform_and_independent():
    bounds = (6, 1, 7, 720, 2)
    draws = np.asarray(jax.vmap(lambda k: uniform_ints(k, bounds))(jax.random.split(jax.random.key(3), 60_000)))
    assert draws.shape == (60_000, len(bounds)) and draws.dtype == np.int32
    assert (draws >= 0).all() and (draws < np.array(bounds)).all()
    for i, b in enumerate(bounds):
        if b > 1:
            counts = np.bincount(draws[:, i], minlength=b)
            assert chisquare(counts).pvalue > 1e-4, (i, counts)
    # independence of two entries: the joint counts of entries 0 and 2 are uniform over 6 x 7
    joint = np.bincount(draws[:, 0] * 7 + draws[:, 2], minlength=42)
    assert chisquare(joint).pvalue > 1e-4


def test_uniform_ints_take_traced_bounds():
    f = jax.jit(jax.vmap(lambda k, b: uniform_ints(k, (b, 2 * b))))
    bs = jnp.arange(1, 200)
    out = np.asarray(f(jax.random.split(jax.random.key(0), len(bs)), bs))
    assert (out[:, 0] < np.asarray(bs)).all() and (out[:, 1] < 2 * np.asarray(bs)).all() and (out >= 0).all()


@pytest.mark.parametrize("bounds", [(), (3, 0), (-1,)])
def test_uniform_ints_refuse_empty_or_non_positive_bounds(bounds):
    with pytest.raises(ValueError, match="uniform_ints needs"):
        uniform_ints(jax.random.key(0), bounds)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_the_permutation_table_holds_every_permutation_once_in_order(n):
    table = permutation_table(n)
    assert table.shape == (math.factorial(n), n)
    assert [tuple(r) for r in table] == list(itertools.permutations(range(n)))
    assert np.array_equal(np.asarray(jax.vmap(lambda i: permutation(i, n))(jnp.arange(len(table)))), table)


def test_set_cell_writes_one_cell_as_a_numpy_write_does_and_ignores_cells_outside():
    rng = np.random.default_rng(0)
    grid = rng.integers(0, 255, (5, 7, 5), dtype=np.uint8)
    value = np.array([1, 2, 3, 4, 5], np.uint8)
    for x, y in [(0, 0), (6, 4), (3, 2), (7, 0), (-1, 2), (2, 5)]:
        want = grid.copy()
        if 0 <= x < 7 and 0 <= y < 5:
            want[y, x] = value
        got = np.asarray(set_cell(jnp.asarray(grid), jnp.array([x, y]), value))
        assert np.array_equal(got, want), (x, y)


@pytest.mark.parametrize("space", [LOCKEDROOM, DRONESUPPLIER])
def test_the_mission_encoding_fills_each_slot_with_its_variables_colour(space):
    codec = MissionCodec(space)
    rng = np.random.default_rng(1)
    for _ in range(20):
        task_vars = rng.integers(0, 6, len(space.task_vars)).astype(np.int32)
        want = codec._base.copy()
        for slot, var in zip(codec._slots, codec._slot_vars):
            want[slot] = codec._color_ids[task_vars[var]]
        assert np.array_equal(np.asarray(codec.encode_vars(jnp.asarray(task_vars))), want)


def test_first_true_and_first_index_match_numpy_on_every_mask():
    for k in range(1, 7):
        for bits in itertools.product([False, True], repeat=k):
            mask = np.array(bits)
            want_index = int(np.argmax(mask))
            assert int(_first_index(jnp.asarray(mask))) == want_index
            want = np.zeros(k, bool)
            if mask.any():
                want[want_index] = True
            assert np.array_equal(np.asarray(_first_true(jnp.asarray(mask))), want)


def test_write_cells_lets_the_later_write_win_on_one_cell():
    grid = jnp.zeros((3, 3, 5), jnp.uint8)
    a = CellWrite(pos=jnp.array([1, 2]), cell=jnp.full((5,), 7, jnp.uint8))
    b = CellWrite(pos=jnp.array([1, 2]), cell=jnp.full((5,), 9, jnp.uint8))
    c = CellWrite(pos=jnp.array([0, 0]), cell=jnp.full((5,), 4, jnp.uint8))
    got = np.asarray(write_cells(grid, [a, c, b]))
    assert (got[2, 1] == 9).all() and (got[0, 0] == 4).all() and got.sum() == 9 * 5 + 4 * 5
    assert np.array_equal(np.asarray(read_cell(grid, jnp.int32(2), jnp.int32(1), a)), np.full(5, 7))


def _two_writes(env, state, action, draw, drop_prob):
    """The step's grid update as two separate writes (the reference for the single scatter)."""
    out = apply_action(state, action, env.boxes_pickable)
    return stochastic_drop(out.state, action, draw, drop_prob)


def _one_write(env, state, action, draw, drop_prob):
    out = apply_action(state, action, env.boxes_pickable, write=False)
    return stochastic_drop(out.state, action, draw, drop_prob, pending=out.front_write)


def _episodes_compared(env):
    """Random episodes with drop probability 0.5 and actions weighted to pickup, drop and toggle;
    every state of the single-scatter path must equal the two-write path's. Returns how often a
    drop landed on the empty cell the agent faced (where the two writes meet)."""
    n, steps = 64, 150
    params = env.default_params
    step = AutoReset(env)
    keys = jax.random.split(jax.random.key(5), n)
    _, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    probs = np.full(NUM_ACTIONS, 1.0)
    probs[[PICKUP, DROP, TOGGLE]] = 4.0
    logits = jnp.log(jnp.asarray(probs / probs.sum()))

    @jax.jit
    def one_step(states, key):
        k_act, k_draw, k_step = jax.random.split(key, 3)
        actions = jax.random.categorical(k_act, logits, shape=(n,))
        draws = jax.random.uniform(k_draw, (n,))
        ref, ref_dropped = jax.vmap(lambda s, a, d: _two_writes(env, s, a, d, 0.5))(states, actions, draws)
        got, got_dropped = jax.vmap(lambda s, a, d: _one_write(env, s, a, d, 0.5))(states, actions, draws)
        _, nxt, _, _, _, _ = jax.vmap(step.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, n), states, actions, params)
        return ref, ref_dropped, got, got_dropped, nxt

    dropped_on_front = 0
    for t in range(steps):
        ref, ref_dropped, got, got_dropped, nxt = one_step(states, jax.random.key(100 + t))
        for a, b in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(got)):
            assert np.array_equal(np.asarray(a), np.asarray(b)), t
        assert np.array_equal(np.asarray(ref_dropped), np.asarray(got_dropped))
        # the merged case: a stochastic drop onto the empty cell the agent faced
        f = np.asarray(states.agent_pos) + DIR_TO_VEC[np.asarray(states.agent_dir)]
        fy, fx = f[:, 1].clip(0, env.height - 1), f[:, 0].clip(0, env.width - 1)
        before = np.asarray(states.grid)[np.arange(n), fy, fx]
        after = np.asarray(ref.grid)[np.arange(n), fy, fx]
        onto_front = (np.asarray(ref_dropped) & (before[:, TYPE] == EMPTY)
                      & (after == np.asarray(states.carrying)).all(axis=1))
        dropped_on_front += int(onto_front.sum())
        states = nxt
    return dropped_on_front


def test_one_scatter_for_the_action_and_the_drop_equals_two_writes_along_episodes():
    met = [_episodes_compared(env) for env in (DoorKey(size=5), LockedRoom(), DroneSupplier())]
    assert met[0] > 0  # in DoorKey-5x5 the key is in reach, so the case the merge must get right occurs


def test_one_scatter_drop_onto_the_faced_cell_by_hand():
    """Agent at (1, 1) facing east, holding a yellow key, action 'left' (no cell change): the drop's
    first empty neighbour is east, the faced cell, so both writes meet on one cell."""
    env = DoorKey(size=5)
    _, st = env.reset(jax.random.key(0), env.default_params)
    grid = np.asarray(st.grid).copy()
    grid[1:4, 1:4] = EMPTY_CELL
    st = st.replace(grid=jnp.asarray(grid), agent_pos=jnp.array([1, 1], jnp.int32), agent_dir=jnp.int32(0),
                    carrying=jnp.asarray(cell(KEY, YELLOW)))
    st = st.replace(objects=jnp.full_like(st.objects, -1))
    new, dropped = _one_write(env, st, jnp.int32(0), jnp.float32(0.0), jnp.float32(1.0))
    assert bool(dropped)
    assert np.array_equal(np.asarray(new.grid[1, 2]), cell(KEY, YELLOW))
    assert int(new.carrying[TYPE]) == EMPTY
    ref, _ = _two_writes(env, st, jnp.int32(0), jnp.float32(0.0), jnp.float32(1.0))
    assert np.array_equal(np.asarray(ref.grid), np.asarray(new.grid))
