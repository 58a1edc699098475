"""The egocentric view against Farama minigrid's own functions on random grids."""

import jax
import jax.numpy as jnp
import numpy as np
from mg_helpers import import_and_compare
from minigrid.core.grid import Grid
from minigrid.core.world_object import Ball, Box, Door, Goal, Key, Wall

from envs.minigrid.doorkey import DoorKey
from envs.minigrid.farama import encode_object, state_from_farama
from envs.minigrid.observation import visibility


def _random_object(rng):
    r = rng.random()
    c = ["red", "green", "blue", "purple", "yellow", "grey"][rng.integers(6)]
    if r < 0.35:
        return None
    if r < 0.6:
        return Wall()
    if r < 0.8:
        return Door(c, is_open=bool(rng.integers(2)), is_locked=bool(rng.integers(2)))
    return [Key(c), Ball(c), Box(c), Goal()][rng.integers(4)]


def test_visibility_matches_process_vis():
    rng = np.random.default_rng(0)
    fn = jax.jit(jax.vmap(visibility))
    sees, wants = [], []
    for _ in range(3000):
        g = Grid(7, 7)
        see = np.zeros((7, 7), bool)
        for x in range(7):
            for y in range(7):
                o = _random_object(rng) if (x, y) != (3, 6) else None
                g.set(x, y, o)
                see[x, y] = o is None or o.see_behind()
        wants.append(g.process_vis(agent_pos=(3, 6)))
        sees.append(see)
    got = np.asarray(fn(jnp.asarray(np.stack(sees))))
    np.testing.assert_array_equal(got, np.stack(wants))


def test_occlusion_is_materialised_on_accelerators_only():
    # the GPU path is lowered (not run) here: the two fusion barriers must reach the CUDA
    # program, and the CPU program must stay without them (docs/performance.md, GPU profile)
    f = jax.jit(jax.vmap(visibility))
    x = jnp.ones((4, 7, 7), bool)
    lowered = {p: f.trace(x).lower(lowering_platforms=(p,)).as_text() for p in ("cpu", "cuda")}
    assert lowered["cuda"].count("optimization_barrier") == 2
    assert "optimization_barrier" not in lowered["cpu"]


def test_observation_in_random_worlds_all_directions():
    """Random clutter on a 10x10 DoorKey grid, agent anywhere (including next to the border, where
    the view leaves the grid) in every direction, carrying or not."""
    from minigrid.envs.doorkey import DoorKeyEnv

    env = DoorKey(size=10)
    obs_fn = jax.jit(env.observe)
    rng = np.random.default_rng(1)
    for trial in range(120):
        fenv = DoorKeyEnv(size=10)
        fenv.reset(seed=trial)
        u = fenv.unwrapped
        for x in range(1, 9):
            for y in range(1, 9):
                if (x, y) != tuple(u.agent_pos) and rng.random() < 0.3:
                    u.grid.set(x, y, _random_object(rng))
        ax, ay = int(rng.integers(1, 9)), int(rng.integers(1, 9))
        u.agent_pos = (ax, ay)
        u.grid.set(ax, ay, [None, Door("red", is_open=True), Goal()][rng.integers(3)])
        u.carrying = [None, Key("blue"), Ball("green")][rng.integers(3)]
        for d in range(4):
            u.agent_dir = d
            state = state_from_farama(env, fenv)
            got = np.asarray(obs_fn(state)["image"])
            np.testing.assert_array_equal(got, u.gen_obs()["image"], err_msg=f"trial {trial} dir {d}")


def test_initial_observation_and_mission():
    from minigrid.envs.doorkey import DoorKeyEnv

    env = DoorKey(size=16)
    for seed in range(5):
        fenv = DoorKeyEnv(size=16, max_steps=500)
        fenv.reset(seed=seed)
        import_and_compare(env, fenv)


def test_encode_object_of_boxes():
    cell = encode_object(Box("purple", contains=Key("red")))
    assert cell.tolist() == [7, 3, 0, 5, 0]
    assert encode_object(Box("grey")).tolist() == [7, 5, 0, 1, 0]
    assert encode_object(None).tolist() == [1, 0, 0, 1, 0]
