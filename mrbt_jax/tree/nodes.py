"""MRBT nodes: masking behavior reward machines (leaves) and Sequence / Fallback composites.

Node status semantics, stated once (the compiled tick and the reference interpreter in the
tests both follow this text):

- A tick starts at the root and propagates depth-first, left to right. Every node ticked
  returns Success, Running or Failure.
- Leaf (an MBRM with state u in {Success, Running, Failure}, conditioned on one formula rho):
  when ticked with label assignment sigma it moves to u' = next[u][rho in sigma], pays
  reward[u][rho in sigma], and returns u'. Leaves that are not ticked keep their state and pay
  nothing (lazy update, the paper's Definition 2).
- Sequence ticks its children from `start` on: a child returning Success passes the tick to the
  next child; Running or Failure ends the tick of the Sequence with that status; if every child
  succeeds the Sequence succeeds. Fallback is the dual: Failure passes the tick on, Success or
  Running ends it; if every child fails the Fallback fails.
- Reactive composites (memory=False) always start at child 0. Composites with memory start at
  the child that returned Running on their previous tick, if they returned Running then;
  otherwise at child 0.
- Halting: a composite that is not ticked in a tick forgets its running child (its memory is
  reset, as BehaviorTree.CPP halts the children a parent skips). Halting never changes leaf
  states: an MBRM remembers its state until it is ticked again.
- The tick's reward is the sum of the rewards of the ticked leaves; its action mask is the mask
  of the last ticked leaf.
"""

from __future__ import annotations

import dataclasses
import enum


class Status(enum.IntEnum):
    SUCCESS = 0
    RUNNING = 1
    FAILURE = 2


S, R, F = Status.SUCCESS, Status.RUNNING, Status.FAILURE


@dataclasses.dataclass(frozen=True)
class Machine:
    """A masking behavior reward machine's transition structure (its mask lives on the Leaf).

    states: the declared state set U (used for counting and rendering).
    next_state[u][l], reward[u][l]: successor and reward from state u under label value l
    (l = 0: the formula is false, 1: true), for every u in Status (undeclared rows included, so
    the tables are total).
    """

    kind: str
    states: tuple[Status, ...]
    init: Status
    next_state: tuple[tuple[Status, Status], ...]
    reward: tuple[tuple[float, float], ...]

    def __post_init__(self):
        if len(self.next_state) != 3 or len(self.reward) != 3:
            raise ValueError("machine tables need one row per status")
        if self.init not in self.states:
            raise ValueError("initial state must be a declared state")


def condition_machine(switch_reward: float = 0.5) -> Machine:
    """MB(psi): Failure <-> Success following psi; +r on Failure->Success, -r on Success->Failure."""
    r = float(switch_reward)
    return Machine(
        kind="condition",
        states=(F, S),
        init=F,
        next_state=((F, S), (F, S), (F, S)),  # rows: from SUCCESS, RUNNING, FAILURE
        reward=((-r, 0.0), (0.0, r), (0.0, r)),
    )


def action_machine(switch_reward: float = 0.5) -> Machine:
    """MB(phi): Running <-> Success following phi; +r on Running->Success, -r on Success->Running.

    With the constant-false formula this is the template's interaction leaf MB(bottom): always
    Running, never paying.
    """
    r = float(switch_reward)
    return Machine(
        kind="action",
        states=(R, S),
        init=R,
        next_state=((R, S), (R, S), (R, S)),
        reward=((-r, 0.0), (0.0, r), (0.0, r)),
    )


@dataclasses.dataclass(frozen=True)
class Leaf:
    """An MBRM leaf. formula: formula text, or None for the constant-false formula (bottom).
    mask: allowed action names while this leaf is the last ticked one, or None for all actions."""

    name: str
    machine: Machine
    formula: str | None
    mask: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.mask is not None:
            object.__setattr__(self, "mask", tuple(self.mask))


@dataclasses.dataclass(frozen=True)
class Sequence:
    children: tuple
    memory: bool = False
    name: str = "Sequence"

    def __post_init__(self):
        object.__setattr__(self, "children", tuple(self.children))
        if not self.children:
            raise ValueError(f"{self.name}: a Sequence needs at least one child")


@dataclasses.dataclass(frozen=True)
class Fallback:
    children: tuple
    memory: bool = False
    name: str = "Fallback"

    def __post_init__(self):
        object.__setattr__(self, "children", tuple(self.children))
        if not self.children:
            raise ValueError(f"{self.name}: a Fallback needs at least one child")


Node = Leaf | Sequence | Fallback


def leaves(node: Node) -> list[Leaf]:
    """Leaves in depth-first, left-to-right order (the order a tick visits them)."""
    if isinstance(node, Leaf):
        return [node]
    out: list[Leaf] = []
    for c in node.children:
        out += leaves(c)
    return out


def walk(node: Node, depth: int = 0):
    yield node, depth
    if not isinstance(node, Leaf):
        for c in node.children:
            yield from walk(c, depth + 1)
