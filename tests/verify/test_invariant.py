"""The state invariant behind one-step induction and the BMC lemmas holds in every reachable
state: it holds at every reset and is preserved by every step (Z3 proofs, unsat = proved)."""

from __future__ import annotations

import pytest
import z3

from verify import minigrid_model as mm

MODELS = [("doorkey", dict(size=6)), ("doorkey", dict(size=16)), ("lockedroom", {}), ("dronesupplier", {})]


def build(name, **kw):
    if name == "doorkey":
        return mm.DoorKeyModel(horizon=2, lemmas=False, **kw)
    return mm.make_model(name, horizon=2, lemmas=False, **kw)


def full_invariant(m, t):
    s = m.states[t]
    return z3.And(m.invariant(s) + [z3.Implies(m.goal_at[t], s.done)] + m.history_lemmas(t))


@pytest.mark.parametrize("name,kw", MODELS)
def test_invariant_holds_at_reset(name, kw):
    m = build(name, **kw)
    s = z3.SolverFor("QF_FD")
    s.add(m.constraints)
    assert s.check() == z3.sat  # the reset distribution is not empty
    s.add(z3.Not(full_invariant(m, 0)))
    assert s.check() == z3.unsat


@pytest.mark.parametrize("name,kw", MODELS)
def test_invariant_is_inductive(name, kw):
    m = build(name, free_start=True, **kw)
    s = z3.SolverFor("QF_FD")
    s.add(m.constraints + m.history_lemmas(0))
    assert s.check() == z3.sat
    s.add(z3.Not(full_invariant(m, 1)))
    assert s.check() == z3.unsat, "a step leaves the invariant"


def test_lemmas_are_not_vacuous():
    """The history lemmas constrain something: a LockedRoom state inside a room whose door was
    never open is allowed by the invariant alone but not with the lemmas."""
    m = build("lockedroom", free_start=True)
    s0 = m.states[0]
    inside, j = m.regions()[0]
    q = [inside(s0.ax, s0.ay), z3.Not(m.monitors[0]["opened"][j])]
    s = z3.SolverFor("QF_FD")
    s.add(m.constraints + q)
    assert s.check() == z3.sat
    s.add(m.history_lemmas(0))
    assert s.check() == z3.unsat


def test_a_false_invariant_is_caught():
    """The same check refutes a fact that is not invariant (the key is never carried)."""
    m = build("doorkey", size=6, free_start=True)
    s = z3.SolverFor("QF_FD")
    s.add(m.constraints + [z3.Not(m.states[0].carried)])
    s.add(m.states[1].carried)
    assert s.check() == z3.sat
