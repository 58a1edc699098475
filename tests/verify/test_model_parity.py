"""Symbolic MiniGrid model == Farama minigrid (the reference), step by step.

1. Random Farama trajectories satisfy the model's constraints with the same reset, and the model
   admits no other successor (deterministic and equal), with equal predicates at every step.
2. Trajectories Z3 produces (witnesses of the specs) replay identically in Farama.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import z3
from minigrid.envs import DoorKeyEnv, LockedRoomEnv

from envs.minigrid.farama_dronesupplier import DroneSupplierEnv, FixedBox
from tests.verify import farama_ref as fr
from verify import counterexample as cx
from verify import minigrid_model as mm


def farama_env(name: str, size: int = 16):
    if name == "doorkey":
        return DoorKeyEnv(size=size)
    if name == "lockedroom":
        return LockedRoomEnv()
    return DroneSupplierEnv()


def model_for(name: str, horizon: int, size: int = 16, **kw):
    if name == "doorkey":
        return mm.DoorKeyModel(size=size, horizon=horizon, **kw)
    return mm.make_model(name, horizon=horizon, **kw)


def run_farama(env, actions):
    """States after each action, stopping at termination (the model freezes there)."""
    states, u = [], env.unwrapped
    terminated = False
    for a in actions:
        if not terminated:
            _, _, terminated, _, _ = env.step(a)
        states.append(u)
        yield terminated


def check_trajectory(name: str, seed: int, horizon: int, size: int = 16):
    env = farama_env(name, size)
    env.reset(seed=seed)
    m = model_for(name, horizon, size)
    slots = fr.door_slots(m, env)
    rng = np.random.default_rng(seed)
    actions = fr.random_actions(rng, horizon - 1)
    states = [fr.farama_state(m, env, slots)]
    preds = [fr.farama_predicates(env)]
    terminated = False
    for a in actions:
        if not terminated:
            _, _, terminated, _, _ = env.step(a)
        states.append(fr.farama_state(m, env, slots))
        preds.append(fr.farama_predicates(env))
    base = list(m.constraints) + fr.pin_static(m, env, slots) + fr.pin_task(m, env) + fr.pin_state(m, 0, states[0])
    base += [m.actions[t] == mm.bv(a, 3) for t, a in enumerate(actions)]
    pins = [c for t in range(1, horizon) for c in fr.pin_state(m, t, states[t])]
    # the reset is in the model's reset distribution and the Farama trajectory is a model trajectory
    s, r = fr.solve(base + pins)
    assert r == z3.sat, f"{name} seed {seed}: the Farama trajectory violates the model"
    mdl = s.model()
    for t in range(horizon):
        got = cx.decode_predicates(m, mdl, t)
        assert got == preds[t], f"{name} seed {seed} step {t}: predicates differ\n{got}\n{preds[t]}"
    # ... and the only one: no model trajectory with these actions differs from it
    s2, r2 = fr.solve(base + [z3.Not(z3.And(pins))])
    assert r2 == z3.unsat, f"{name} seed {seed}: the model allows another successor"
    return actions, states


@pytest.mark.parametrize("name,size,seeds", [("doorkey", 5, range(6)), ("doorkey", 16, range(2)),
                                             ("lockedroom", 19, range(2)), ("dronesupplier", 24, range(1))])
def test_random_farama_trajectories_satisfy_model(name, size, seeds):
    for seed in seeds:
        check_trajectory(name, seed, horizon=25, size=size)


@pytest.mark.slow
@pytest.mark.parametrize("name,size", [("doorkey", 6), ("doorkey", 16), ("lockedroom", 19), ("dronesupplier", 24)])
def test_random_farama_trajectories_satisfy_model_many(name, size):
    for seed in range(10, 40):
        check_trajectory(name, seed, horizon=25, size=size)


def replay_in_farama(m: mm.MiniGridModel, mdl: z3.ModelRef):
    traj = cx.decode_trajectory(m, mdl)
    box_cls = FixedBox if isinstance(m, mm.DroneSupplierModel) else None
    env = fr.ReplayEnv(traj, box_cls=box_cls) if box_cls else fr.ReplayEnv(traj)
    env.reset(seed=0)
    u = env.unwrapped
    slots = [(d["pos"][0], d["pos"][1], u.grid.get(*d["pos"])) for d in traj["steps"][0]["state"]["doors"]]
    for t, step in enumerate(traj["steps"]):
        got = fr.farama_state(m, env, slots)
        diffs = fr.same_state(step["state"], got)
        assert not diffs, f"step {t}: Z3 and Farama differ: {diffs}\n{traj['frames'][t]}"
        assert fr.farama_predicates(env) == step["predicates"], f"step {t}: predicates differ"
        if step["state"]["done"]:
            break
        if "action" in step:
            env.step(mg_action(step["action"]))
    return traj


def mg_action(name: str) -> int:
    from envs.minigrid.schema import ACTIONS

    return ACTIONS.index(name)


WITNESS_QUERIES = {
    # reach the goal (pickup, unlock, walk through the door)
    "goal": lambda m: [m.goal_at[m.H - 1]],
    # drop the key again and close an opened door (drop/close rules)
    "drop_close": lambda m: [z3.Or([z3.And(m.states[t].carried, z3.Not(m.states[t + 1].carried))
                                    for t in range(m.H - 1)]),
                             z3.Or([z3.And(m.states[t].door[0] == mm.bv(mm.OPEN, 2),
                                           m.states[t + 1].door[0] == mm.bv(mm.CLOSED, 2)) for t in range(m.H - 1)])],
}


@pytest.mark.parametrize("name,size,query", [("doorkey", 16, "goal"), ("doorkey", 8, "drop_close"),
                                             ("lockedroom", 19, "goal"), ("dronesupplier", 24, "goal")])
def test_z3_witnesses_replay_in_farama(name, size, query):
    m = model_for(name, 25, size)
    s, r = fr.solve(list(m.constraints) + WITNESS_QUERIES[query](m), timeout_ms=120_000)
    assert r == z3.sat
    replay_in_farama(m, s.model())


def test_dronesupplier_witness_opens_other_boxes_and_doors():
    m = model_for("dronesupplier", 20)
    other_box = z3.Or([z3.And(m.key_box != mm.bv(b), z3.Not(m.states[m.H - 1].box[b])) for b in range(6)])
    other_door = z3.Or([z3.And(m.key_box != mm.bv(r), m.states[m.H - 1].door[r] == mm.bv(mm.OPEN, 2))
                        for r in range(6)])
    s, r = fr.solve(list(m.constraints) + [other_box, other_door], timeout_ms=120_000)
    assert r == z3.sat
    replay_in_farama(m, s.model())


def test_reset_distribution_covers_farama_resets():
    """Many Farama resets (every seed) are initial states of the model (sat with all pinned)."""
    for name, size, seeds in [("doorkey", 16, range(20)), ("lockedroom", 19, range(20)),
                              ("dronesupplier", 24, range(20))]:
        m = model_for(name, 2, size, lemmas=False)
        for seed in seeds:
            env = farama_env(name, size)
            env.reset(seed=seed)
            slots = fr.door_slots(m, env)
            c = list(m.constraints) + fr.pin_static(m, env, slots) + fr.pin_task(m, env)
            c += fr.pin_state(m, 0, fr.farama_state(m, env, slots))
            _, r = fr.solve(c)
            assert r == z3.sat, f"{name} seed {seed}: Farama reset outside the model's reset distribution"


def test_model_resets_are_farama_resets_doorkey_small():
    """Converse on a small grid: every initial state of the model occurs as a Farama reset."""
    size = 5
    farama = set()
    for seed in range(3000):
        env = DoorKeyEnv(size=size)
        env.reset(seed=seed)
        m = None
        u = env.unwrapped
        key = next((x, y) for x, y, o in fr.cells(env) if o.type == "key")
        door = next((x, y) for x, y, o in fr.cells(env) if o.type == "door")
        farama.add((tuple(map(int, u.agent_pos)), int(u.agent_dir), key, door))
    m = mm.DoorKeyModel(size=size, horizon=2, lemmas=False)
    s = z3.SolverFor("QF_FD")
    s.add(m.constraints)
    s0 = m.states[0]
    found = set()
    while s.check() == z3.sat:
        mdl = s.model()
        v = lambda e: cx._val(mdl, e)  # noqa: E731
        found.add(((v(s0.ax), v(s0.ay)), v(s0.dir), (v(s0.kx), v(s0.ky)), (v(m.doors[0].x), v(m.doors[0].y))))
        s.add(z3.Or([x != mdl.eval(x, model_completion=True) for x in m.decision_vars()]))
    assert found == farama, f"model-only: {found - farama}, farama-only: {farama - found}"


_ = gym  # gymnasium registers the Farama envs on import

