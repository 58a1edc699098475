"""A corpus of semantically wrong specs: formula and mask mutants of the shipped specs under
experiments/specs/, each with its expected verdict, within a time bound.

Every mutant changes one thing of a shipped spec. Its expected outcome is either a type error
(the formula is rejected when the spec loads, for every consumer) or the verdicts of the checks
named (the check the mutant must fail, or, for harmless rewrites, the checks it must still pass:
no false alarm). Why each verdict is right is stated with it; the mask and formula faults also
have independent truth elsewhere (tests/verify/test_masks.py, test_bfs_oracle.py: exhaustive
enumeration on DoorKey-5x5). Training-scale Z3 runs are slow on the shared 2-core machine: the
type-error part runs by default, the verifier part is marked slow."""

from __future__ import annotations

import copy
import time

import pytest
import yaml

from mrbt_jax.spec import SpecError, load_spec
from verify import VerifyConfig, verify_spec

TIME_BOUND_S = 240  # per mutant, all its checks together (timeout 60 s per check)


def shipped(name: str) -> dict:
    with open(f"experiments/specs/{name}.yaml") as f:
        return yaml.safe_load(f)


def mutate(name: str, edits: dict | None = None, swap: tuple[int, int] | None = None,
           order: list[int] | None = None) -> dict:
    """edits: {(subtask, field): value}; swap: exchange two subtasks; order: a permutation."""
    d = copy.deepcopy(shipped(name))
    for (i, field), v in (edits or {}).items():
        d["subtasks"][i][field] = v
    if swap is not None:
        a, b = swap
        d["subtasks"][a], d["subtasks"][b] = d["subtasks"][b], d["subtasks"][a]
    if order is not None:
        d["subtasks"] = [d["subtasks"][j] for j in order]
    return d


NAV, LR_NAV = ["left", "right", "forward"], ["left", "right", "forward"]

# (id, spec dict, expected): expected is ("type error", words) or {(check, subtask): verdict}
TYPE_ERRORS = [
    ("dk psi2 float literal (issue)", mutate("doorkey", {(2, "completion"): "agent_pos[0] * 1.0 > 100.0"}),
     "float literal 1.0 in an integer formula"),
    ("dk psi0 int32 overflow (issue)", mutate("doorkey", {(0, "completion"):
     "carrying_type * 65536 * 65536 == KEY * 65536 * 65536 or door_state[YELLOW] != LOCKED"}),
     "integer overflow: `carrying_type * 65536 * 65536`"),
    ("dk phi0 fractional distance",
     mutate("doorkey", {(0, "proximity"): "manhattan(agent_pos, key_pos[YELLOW]) <= 1.5"}),
     "float literal 1.5"),
    ("lr phi1 float offset",
     mutate("lockedroom", {(1, "proximity"): "agent_pos[0] + 0.5 > key_pos[task.key_color][0]"}),
     "float literal 0.5"),
    ("lr psi3 overflow in a product", mutate("lockedroom", {(3, "completion"):
     "missing(goal_pos) or agent_pos[0] * agent_pos[1] * 10000000 < 0"}), "integer overflow"),
    ("ds psi2 literal beyond int32", mutate("dronesupplier", {(2, "completion"):
     "door_state[task.door_color] == OPEN or agent_pos[0] == 3000000000"}), "outside int32"),
    ("ds phi0 float max", mutate("dronesupplier", {(0, "proximity"):
     "max(abs(agent_pos[0] - box_pos[task.box_color][0]), 0.0) <= 1"}), "float literal 0.0"),
]

F, P = "fail", "pass"
R = "rejected"  # fail or inconclusive: either rejects the spec under the default inconclusive=reject
VERDICTS = [
    # -- formula mutants, DoorKey --------------------------------------------------------------
    ("dk psi0 constant true", mutate("doorkey", {(0, "completion"): "True"}),
     {("completion_nontriviality", 0): F}),  # true in every initial state
    ("dk phi0 constant true", mutate("doorkey", {(0, "proximity"): "True"}), {("proximity_nontriviality", 0): F}),
    ("dk psi0 constant false", mutate("doorkey", {(0, "completion"): "False"}),
     {("completion_correctness", 0): F}),  # the goal is reachable, psi_0 never true
    ("dk phi2 constant false", mutate("doorkey", {(2, "proximity"): "False"}),
     {("proximity_correctness", 2): F}),  # psi_2 turns true, phi_2 never was
    ("dk psi2 never true", mutate("doorkey", {(2, "completion"): "agent_pos[0] > 100"}),
     {("completion_correctness", 2): F}),
    ("dk psi0 door closed", mutate("doorkey", {(0, "completion"): "door_state[YELLOW] == CLOSED"}),
     {("completion_correctness", 0): F}),  # the goal is reached without the door ever closed
    ("dk phi0 too tight", mutate("doorkey", {(0, "proximity"): "agent_pos == key_pos[YELLOW]"}),
     {("proximity_correctness", 0): F}),  # the key is picked up from the next cell
    ("dk phi1 wrong object", mutate("doorkey", {(1, "proximity"): "adjacent(agent_pos, key_pos[YELLOW])"}),
     {("proximity_correctness", 1): F}),  # the door opens next to the door, not the key
    ("dk psi1 without occlusion", mutate("doorkey", {(1, "completion"): "door_state[YELLOW] == OPEN"}),
     {("maximal_reward", None): F}),  # psi_1 turns false in the doorway on every way to the goal
    ("dk psi1 only in the doorway", mutate("doorkey", {(1, "completion"): "missing(door_state[YELLOW])"}),
     {("maximal_reward", None): F}),
    # harmless rewrites: no false alarm
    ("dk psi2 equivalent disjunct", mutate("doorkey", {(2, "completion"): "missing(goal_pos) or agent_pos[0] > 100"}),
     {("completion_correctness", 2): P, ("completion_nontriviality", 2): P}),
    ("dk phi0 looser", mutate("doorkey", {(0, "proximity"): "manhattan(agent_pos, key_pos[YELLOW]) <= 3"}),
     {("proximity_correctness", 0): P, ("proximity_nontriviality", 0): P}),
    # -- mask mutants, DoorKey -----------------------------------------------------------------
    ("dk interact0 without pickup (issue)", mutate("doorkey", {(0, "interact_mask"): ["left", "right", "toggle"]}),
     {("mask_liveness", 0): F, ("subtask_order", None): F}),
    ("dk first two swapped (issue)", mutate("doorkey", swap=(0, 1)),
     {("mask_liveness", 0): F, ("subtask_order", None): F}),  # the locked door cannot open before the key
    ("dk interact1 without toggle", mutate("doorkey", {(1, "interact_mask"): ["left", "right", "pickup"]}),
     {("mask_liveness", 1): F, ("subtask_order", None): F}),
    ("dk nav2 without forward", mutate("doorkey", {(2, "navigate_mask"): ["left", "right"]}),
     {("mask_liveness", 2): F}),
    # the existential mask checks pass it: from the reset states where the key already lies next to the
    # agent the go-to mask [left, right] is never needed; from every other reset state the agent is
    # stuck, which the trap search (mask_traps) catches (test_the_trap_search_closes_the_doorkey_gap)
    ("gap of mask liveness: dk nav0 without forward", mutate("doorkey", {(0, "navigate_mask"): ["left", "right"]}),
     {("mask_liveness", 0): P}),
    ("dk interact2 without forward", mutate("doorkey", {(2, "interact_mask"): ["left", "right"]}),
     {("mask_liveness", 2): F}),  # next to the goal, the last step onto it is masked
    ("dk last two swapped", mutate("doorkey", swap=(1, 2)),
     {("mask_liveness", 1): F, ("subtask_order", None): F}),  # "reach goal" ticked with the door shut
    ("dk reversed", mutate("doorkey", order=[2, 1, 0]), {("subtask_order", None): F}),
    ("dk interact0 only drop", mutate("doorkey", {(0, "interact_mask"): ["drop"]}), {("mask_liveness", 0): F}),
    # a harmless mask change: pickup added to a go-to mask (the drop-safe spec's change)
    ("dk nav2 with pickup", mutate("doorkey", {(2, "navigate_mask"): ["left", "right", "forward", "pickup"]}),
     {("mask_liveness", 2): P, ("subtask_order", None): P}),
    # -- LockedRoom ------------------------------------------------------------------------------
    ("lr interact0 without toggle (issue)", mutate("lockedroom", {(0, "interact_mask"): ["left", "right", "pickup"]}),
     {("mask_liveness", 0): F}),
    ("lr first two swapped (issue)", mutate("lockedroom", swap=(0, 1)), {("mask_liveness", 0): F}),
    ("lr interact2 without toggle", mutate("lockedroom", {(2, "interact_mask"): ["left", "right", "pickup"]}),
     {("mask_liveness", 2): F}),  # the locked door opens only by toggle
    ("lr interact1 without pickup", mutate("lockedroom", {(1, "interact_mask"): ["left", "right", "toggle"]}),
     {("mask_liveness", 1): F}),
    ("lr psi0 constant true", mutate("lockedroom", {(0, "completion"): "True"}), {("completion_nontriviality", 0): F}),
    ("lr phi1 constant true", mutate("lockedroom", {(1, "proximity"): "True"}), {("proximity_nontriviality", 1): F}),
    ("lr psi2 constant false", mutate("lockedroom", {(2, "completion"): "False"}), {("completion_correctness", 2): F}),
    ("lr phi2 wrong door", mutate("lockedroom", {(2, "proximity"): "adjacent(agent_pos, door_pos[task.room_color])"}),
     {("proximity_correctness", 2): F}),  # the locked door is unlocked next to itself, not the key-room door
    # -- DroneSupplier ---------------------------------------------------------------------------
    ("ds interact0 without toggle", mutate("dronesupplier", {(0, "interact_mask"): ["left", "right", "pickup"]}),
     {("mask_liveness", 0): F}),  # the box opens only by toggle
    ("ds interact1 without pickup", mutate("dronesupplier", {(1, "interact_mask"): ["left", "right", "toggle"]}),
     {("mask_liveness", 1): F}),
    ("ds psi1 constant true", mutate("dronesupplier", {(1, "completion"): "True"}),
     {("completion_nontriviality", 1): F}),
    ("ds phi0 constant false", mutate("dronesupplier", {(0, "proximity"): "False"}),
     {("proximity_correctness", 0): F}),
    # -- PickAndPlace ----------------------------------------------------------------------------
    # the existential checks pass it (ten reset states exist from which carrying the block straight up
    # still completes "move to target"); the universal progress check does not: a held block away
    # from the target in x or y cannot get closer by +z
    ("pp nav1 only up", mutate("pickandplace", {(1, "navigate_mask"): ["+z"]}),
     {("mask_liveness", 1): P, ("subtask_order", None): P, ("mask_progress", 1): F}),
    ("pp2 nav1 only up", mutate("pickandplace2", {(1, "navigate_mask"): ["+z"]}), {("mask_progress", 1): F}),
    ("pp nav0 without x", mutate("pickandplace", {(0, "navigate_mask"): ["+y", "-y", "+z", "-z"]}),
     {("mask_progress", 0): F}),  # a block 0.06 m away along x stays 0.06 m away
    ("pp2 nav0 without -y", mutate("pickandplace2", {(0, "navigate_mask"): ["+x", "-x", "+y", "+z", "-z"]}),
     {("mask_progress", 0): F}),
    # harmless: the approach mask with open added (the original's approach mask has the six moves only)
    ("pp nav0 with open", mutate("pickandplace", {(0, "navigate_mask"): ["+x", "-x", "+y", "-y", "+z", "-z", "open"]}),
     {("mask_progress", 0): P}),
    # no move at the block: the grip cannot come down to it; on the 2-core CPU Z3 did not decide it
    # within 60 s, and an inconclusive verdict rejects the spec by default as a failure does
    ("pp interact0 only open/close", mutate("pickandplace", {(0, "interact_mask"): ["open", "close"]}),
     {("mask_liveness", 0): R}),
]


def test_corpus_size():
    assert len(TYPE_ERRORS) + len(VERDICTS) >= 30
    fails = [m for m in VERDICTS if F in m[2].values()]
    assert len(fails) >= 25 and len([m for m in VERDICTS if "mask" in str(m[2])]) >= 10


@pytest.mark.parametrize("case", TYPE_ERRORS, ids=[c[0] for c in TYPE_ERRORS])
def test_type_error_mutants_are_rejected_when_the_spec_loads(case):
    _, spec, words = case
    with pytest.raises(SpecError) as e:
        load_spec(spec)
    assert words in str(e.value) and "hint:" in str(e.value)


@pytest.mark.slow
@pytest.mark.parametrize("case", VERDICTS, ids=[c[0] for c in VERDICTS])
def test_verdict_mutants(case):
    _, spec, expected = case
    t0 = time.monotonic()
    rep = verify_spec(load_spec(spec), VerifyConfig(), checks=list(expected))
    got = {(r.spec, r.subtask): R if r.verdict in (F, "inconclusive") and expected.get((r.spec, r.subtask)) == R
           else r.verdict for r in rep.results}
    assert got == expected, rep.table()
    assert time.monotonic() - t0 < TIME_BOUND_S
    for r in rep.results:
        if r.verdict == F:  # a failure explains itself
            assert r.debug_prompt and r.detail
    if R in expected.values():
        assert rep.status in ("failed", "inconclusive")
    else:
        assert rep.status == ("failed" if F in expected.values() else "verified")


def test_the_known_gap_is_a_real_gap():
    """Independent truth for the known-gap mutant: on DoorKey-5x5 the compiled tree with the go-to
    mask [left, right] completes "acquire key" from some reset states (key next to the agent) and
    gets stuck from others (exhaustive enumeration, tests/verify/test_masks.py)."""
    from tests.verify.test_masks import ORACLE, TreeOracle, masked_count
    subs = copy.deepcopy(shipped("doorkey")["subtasks"])
    subs[0]["navigate_mask"] = ["left", "right"]
    tree = TreeOracle(subs)
    done = masked_count(tree, lambda s, t: tree.ticked(0, s) and tree.psis(t)[0])
    assert 0 < done < len(list(ORACLE.inits()))


def test_the_trap_search_closes_the_doorkey_gap():
    """The mutant that mask liveness passes fails mask_traps at training size, naming the subtask
    whose mask traps the agent, so the LLM loop asks for that subtask's masks again."""
    spec = mutate("doorkey", {(0, "navigate_mask"): ["left", "right"]})
    rep = verify_spec(load_spec(spec), VerifyConfig(), checks=[("mask_traps", None)])
    (r,) = rep.results
    assert r.verdict == F and r.subtask == 0 and rep.status == "failed"
    assert "navigate_mask eta^{0,1}: [left, right]" in r.debug_prompt and "traps" in r.detail
    assert r.counterexample["traps"][0]["allowed"] == ["left", "right"]
    ok = verify_spec(load_spec(shipped("doorkey")), VerifyConfig(), checks=[("mask_traps", None)])
    assert ok.results[0].verdict == P
