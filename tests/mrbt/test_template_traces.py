"""Hand-computed reward and mask traces of a k = 4 LockedRoom-shaped template.

Subtasks: 1 open key-room door, 2 pick up key, 3 unlock locked door, 4 reach goal. The labels
are given directly (bool predicates psiN / phiN), so every number below is written out from the
paper's semantics (docs/reference.md constants: +0.5 on a switch to true, -0.5 on a switch to false,
lazy updates of unticked leaves, mask of the last ticked leaf, reset tick discarded), not
computed by the code under test. Step 6 drops the key (psi2 false after it was true); step 9
closes the key-room door again (psi1 and phi1 false).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mrbt_jax.tree import build_template, compile_tree
from tests.mrbt.conftest import bool_space

ACTIONS = ("left", "right", "forward", "pickup", "drop", "toggle", "done")
NAMES = [f"psi{i}" for i in range(1, 5)] + [f"phi{i}" for i in range(1, 5)]
SPACE = bool_space(NAMES, ACTIONS, name="lockedroom-shaped")

NAV = ("left", "right", "forward")
INTERACT = {1: ("left", "right", "toggle"), 2: ("left", "right", "pickup"),
            3: ("left", "right", "toggle"), 4: ("left", "right", "forward")}
FULL = ACTIONS


@dataclasses.dataclass(frozen=True)
class St:
    name: str
    completion: str
    proximity: str
    navigate_mask: tuple
    interact_mask: tuple


SUBTASKS = [St(f"subtask {i}", f"psi{i}", f"phi{i}", NAV, INTERACT[i]) for i in range(1, 5)]

# (true labels at this step, MRBT/RBT reward, MRBT mask, Procedure reward)
TRACE = [
    ({"phi1"}, 0.5, INTERACT[1], 0.5),  # reach the key-room door
    ({"psi1", "phi1"}, 0.5, NAV, 0.5),  # open it; subtask 2 starts navigating
    ({"psi1", "phi2"}, 0.5, INTERACT[2], 0.5),  # next to the key
    ({"psi1", "psi2"}, 0.5, NAV, 0.5),  # key picked up; subtask 3 navigates
    ({"psi1", "psi2"}, 0.0, NAV, 0.0),  # nothing changes
    # key dropped next to the agent while it already stands at the locked door:
    # RBT: psi2 Success->Failure pays -0.5, nav2 stayed Success (lazy) and is re-ticked -> mask pickup.
    # Procedure: the root resumes at subtask 3, never re-checks psi2; nav3 turns Success: +0.5.
    ({"psi1", "phi2", "phi3"}, -0.5, INTERACT[2], 0.5),
    # key picked up again: RBT +0.5 (psi2) +0.5 (nav3); Procedure resumes at the interact leaf: 0.
    ({"psi1", "psi2", "phi2", "phi3"}, 1.0, INTERACT[3], 0.0),
    ({"psi1", "psi2", "psi3"}, 0.5, NAV, 0.5),  # locked door opened; subtask 4 navigates
    # key-room door closed again while near the goal: RBT -0.5 (psi1) -0.5 (nav1 remembered Success);
    # Procedure: no penalty, nav4 turns Success +0.5.
    ({"psi2", "psi3", "phi4"}, -1.0, NAV, 0.5),
    # reopened: RBT +0.5 (psi1) +0.5 (nav4); Procedure at interact leaf of subtask 4: 0.
    ({"psi1", "psi2", "psi3", "phi4"}, 1.0, INTERACT[4], 0.0),
    ({"psi1", "psi2", "psi3", "psi4"}, 0.5, FULL, 0.5),  # goal reached: all done, full mask
]


def run(memory):
    mrbt = compile_tree(build_template(SUBTASKS, memory=memory), SPACE)

    def labels(true):
        return mrbt.label({n: jnp.asarray(n in true) for n in NAMES}, {})

    reset = jax.jit(mrbt.reset)
    tick = jax.jit(mrbt.tick)
    state, mask0 = reset(labels(set()))
    out = [(None, tuple(a for a, m in zip(ACTIONS, np.asarray(mask0)) if m))]
    for true, *_ in TRACE:
        state, r, mask = tick(state, labels(true))
        out.append((float(r), tuple(a for a, m in zip(ACTIONS, np.asarray(mask)) if m)))
    return out


def test_reactive_template_trace():
    out = run(memory=False)
    assert out[0][1] == NAV  # the reset tick's mask: navigate to the first object
    for step, ((true, r, mask, _), (got_r, got_mask)) in enumerate(zip(TRACE, out[1:]), 1):
        assert got_r == pytest.approx(r), f"step {step} labels {sorted(true)}"
        assert got_mask == mask, f"step {step} labels {sorted(true)}"
    # four conditions end in Success (+0.5 each); go-to leaves 2-4 end in Success, but go-to 1 lost
    # its Success at step 9 and is never re-ticked once psi1 holds again: 2.0 + 1.5
    assert sum(t[1] for t in TRACE) == pytest.approx(3.5)


def test_procedure_template_trace():
    out = run(memory=True)
    for step, ((true, _, _, r), (got_r, _)) in enumerate(zip(TRACE, out[1:]), 1):
        assert got_r == pytest.approx(r), f"step {step} labels {sorted(true)}"


def test_reset_tick_reward_is_discarded():
    mrbt = compile_tree(build_template(SUBTASKS), SPACE)
    true = {"psi1", "phi2"}  # subtask 1 already done at reset
    lab = mrbt.label({n: jnp.asarray(n in true) for n in NAMES}, {})
    state, mask = mrbt.reset(lab)
    # the same tick from init would pay +0.5 (psi1) +0.5 (phi2); reset discards it
    _, r_from_init, _ = mrbt.tick(mrbt.init(), lab)
    assert float(r_from_init) == pytest.approx(1.0)
    _, r, _ = mrbt.tick(state, lab)
    assert float(r) == 0.0
    assert tuple(np.asarray(mask)) == tuple(a in INTERACT[2] for a in ACTIONS)
