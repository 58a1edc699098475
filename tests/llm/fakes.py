"""Test doubles of the pipeline: an in-process scripted client, verifiers, and LockedRoom replies.

`TraceVerifier` is the independent truth of the refinement-story tests: it evaluates every
completion formula of a spec (with the plain-Python backend) on a hand-computed LockedRoom
trajectory in which the agent opens the green room's door and walks through it. While the agent
stands in the doorway the door's cell is occluded, so door_state[GREEN] and door_pos[GREEN] read
-1 (envs/minigrid/schema.py). A psi that is true at some step and false at a later one fails
"maximal_reward" (it does not persist), with the trajectory as the counterexample text.
"""

from __future__ import annotations

import json

import numpy as np

import envs
from llm.client import ChatReply, ChatRequest
from llm.verifier import CheckOutcome, Verification
from mrbt_jax.logic import evaluate, parse_formula

LOCKEDROOM = envs.task_space("lockedroom")
RED, GREEN, BLUE, PURPLE, YELLOW, GREY = range(6)
KEY = 5
OPEN, CLOSED, LOCKED = 0, 1, 2

SUBTASKS = [
    ("open key-room door", "open the door of the room that holds the key"),
    ("pick up key", "pick up the key of the locked door's colour"),
    ("unlock locked door", "unlock and open the locked door"),
    ("reach goal", "walk to the goal inside the locked room"),
]
PSI1_WRONG = "door_state[task.room_color] == OPEN"
PSI1_FIXED = "door_state[task.room_color] == OPEN or door_state[task.room_color] == -1"
FORMULAS = [
    (PSI1_FIXED,
     "manhattan(agent_pos, door_pos[task.room_color]) <= 1 or missing(door_pos[task.room_color])",
     ["left", "right", "forward"], ["left", "right", "toggle"]),
    ("carrying_type == KEY and carrying_color == task.key_color",
     "manhattan(agent_pos, key_pos[task.key_color]) <= 1 or missing(key_pos[task.key_color])",
     ["left", "right", "forward"], ["left", "right", "pickup"]),
    ("door_state[task.door_color] == OPEN or door_state[task.door_color] == -1",
     "manhattan(agent_pos, door_pos[task.door_color]) <= 1 or missing(door_pos[task.door_color])",
     ["left", "right", "forward"], ["left", "right", "toggle"]),
    ("agent_pos == goal_pos or missing(goal_pos)",
     "manhattan(agent_pos, goal_pos) <= 1 or missing(goal_pos)",
     ["left", "right", "forward"], ["left", "right", "forward"]),
]


def subtasks_reply(items=SUBTASKS) -> str:
    return json.dumps({"subtasks": [{"name": n, "description": d} for n, d in items]})


def completion_reply(f: str) -> str:
    return json.dumps({"completion": f})


def proximity_reply(f: str) -> str:
    return json.dumps({"proximity": f})


def masks_reply(nav, inter) -> str:
    return json.dumps({"navigate_mask": nav, "interact_mask": inter})


def good_script(psi1_first: str | None = None) -> list[str]:
    """Replies of a model that gets LockedRoom right; with psi1_first, psi_1 first comes out as
    that formula and the fix follows as the next reply."""
    out = [subtasks_reply()]
    for i, (psi, phi, nav, inter) in enumerate(FORMULAS):
        if i == 0 and psi1_first is not None:
            out.append(completion_reply(psi1_first))
        out += [completion_reply(psi), proximity_reply(phi), masks_reply(nav, inter)]
    return out


class ScriptedClient:
    """In-process ChatClient: plays replies (str or ChatReply) and keeps every request."""

    def __init__(self, replies, model: str = "scripted-in-process"):
        self.replies = list(replies)
        self.model = model
        self.requests: list[ChatRequest] = []

    def complete(self, request: ChatRequest) -> ChatReply:
        self.requests.append(request)
        if not self.replies:
            raise AssertionError(f"script exhausted at request {len(self.requests)}: {request.last_user_message[:300]}")
        r = self.replies.pop(0)
        return r if isinstance(r, ChatReply) else ChatReply(content=r, model=self.model, finish_reason="stop")


class PassingVerifier:
    """Passes every check it is asked; keeps the calls."""

    def __init__(self):
        self.calls: list[tuple[dict, list | None]] = []

    def describe(self):
        return "test verifier (passes everything)"

    def check(self, spec, checks):
        self.calls.append((json.loads(json.dumps(spec)), checks))
        names = checks or [("completion_correctness", 0)]
        return Verification(True, tuple(CheckOutcome(n, j, "pass") for n, j in names))


class RejectingVerifier(PassingVerifier):
    """Fails every check it is asked, with a fixed debug prompt."""

    def describe(self):
        return "test verifier (fails everything)"

    def check(self, spec, checks):
        self.calls.append((json.loads(json.dumps(spec)), checks))
        names = checks or [("completion_correctness", len(spec["subtasks"]) - 1)]
        return Verification(False, tuple(CheckOutcome(n, j, "fail", debug_prompt=f"{n} fails (scripted)")
                                         for n, j in names))


# -- the hand-computed LockedRoom trajectory --------------------------------------------------------
TASK = {"key_color": YELLOW, "room_color": GREEN, "door_color": YELLOW}
_DOORS = {RED: (4, 3), GREEN: (6, 7), BLUE: (4, 11), PURPLE: (14, 3), YELLOW: (12, 7), GREY: (14, 11)}


def _state(agent, direction, front, green_door_state, agent_in_green_doorway=False):
    door_pos = np.array([_DOORS[c] for c in range(6)], np.int32)
    door_state = np.array([CLOSED] * 6, np.int32)
    door_state[YELLOW] = LOCKED
    door_state[GREEN] = green_door_state
    if agent_in_green_doorway:  # occluded: the agent stands on the door's cell
        door_pos[GREEN] = (-1, -1)
        door_state[GREEN] = -1
    key_pos = np.full((6, 2), -1, np.int32)
    key_pos[YELLOW] = (9, 8)
    return {
        "agent_pos": np.array(agent, np.int32), "agent_dir": direction, "front_pos": np.array(front, np.int32),
        "carrying_type": -1, "carrying_color": -1, "key_pos": key_pos, "door_pos": door_pos,
        "door_state": door_state, "box_pos": np.full((6, 2), -1, np.int32),
        "box_contains": np.full(6, -1, np.int32), "goal_pos": np.array((15, 7), np.int32),
    }


#: (action that led to the state, state). The agent faces the green door from the west, opens it,
#: walks into the doorway (the door cell reads -1) and on into the green room.
TRACE = [
    (None, _state((5, 7), 0, (6, 7), CLOSED)),
    ("toggle", _state((5, 7), 0, (6, 7), OPEN)),
    ("forward", _state((6, 7), 0, (7, 7), OPEN, agent_in_green_doorway=True)),
    ("forward", _state((7, 7), 0, (8, 7), OPEN)),
]


def trace_text() -> str:
    lines = ["task: key_color=YELLOW, room_color=GREEN, door_color=YELLOW"]
    for t, (action, s) in enumerate(TRACE):
        lines.append(f"t={t} after {action or 'reset'}: agent_pos={tuple(int(v) for v in s['agent_pos'])}, "
                     f"door_state[GREEN]={int(s['door_state'][GREEN])}, "
                     f"door_pos[GREEN]={tuple(int(v) for v in s['door_pos'][GREEN])}")
    return "\n".join(lines)


class TraceVerifier(PassingVerifier):
    """maximal_reward = every psi persists along TRACE once true; every other check passes."""

    def describe(self):
        return "test verifier (persistence on a hand-computed LockedRoom trace)"

    def check(self, spec, checks):
        self.calls.append((json.loads(json.dumps(spec)), checks))
        names = checks if checks is not None else [("maximal_reward", None)] + [
            (n, i) for i in range(len(spec["subtasks"]))
            for n in ("completion_correctness", "completion_nontriviality", "proximity_correctness",
                      "proximity_nontriviality")]
        outcomes = []
        for name, j in names:
            if name != "maximal_reward":
                outcomes.append(CheckOutcome(name, j, "pass"))
                continue
            outcomes.append(self._persistence(spec))
        return Verification(all(o.verdict == "pass" for o in outcomes), tuple(outcomes))

    def _persistence(self, spec) -> CheckOutcome:
        for i, s in enumerate(spec["subtasks"]):
            psi = parse_formula(s["completion"], LOCKEDROOM)
            values = [bool(evaluate(psi, st, TASK)) for _, st in TRACE]
            for t in range(1, len(values)):
                if values[t - 1] and not values[t]:
                    debug = (f"Non-regressive maximal reward fails: the completion formula of subtask {i + 1}\n"
                             f"  {s['completion']}\nis true at t={t - 1} and false at t={t}, although nothing "
                             f"undid the subtask, so it does not persist.\nCounterexample trajectory:\n"
                             + trace_text() + f"\npsi_{i + 1} per step: {values}")
                    return CheckOutcome("maximal_reward", i, "fail", debug_prompt=debug)
        return CheckOutcome("maximal_reward", None, "pass")
