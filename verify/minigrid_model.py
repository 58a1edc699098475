"""Symbolic MiniGrid (E^sym): reset distributions and exact step rules as Z3 constraints.

One unrolling of H states s_0 .. s_{H-1} and H-1 actions. Everything is a bit-vector (signed,
`PW` bits: positions, colours, door states) or a Bool, so Z3's finite-domain solver (QF_FD) bit-
blasts the whole problem (docs/reference.md "Z3 encoding lessons").

Dynamics follow Farama minigrid 3.x `MiniGridEnv.step` (the reference the JAX environment must
equal), for every action:
- left / right: direction -1 / +1 modulo 4 (2-bit arithmetic wraps);
- forward: move onto the front cell if it can be overlapped (empty, goal, open door);
- pickup: take the key in front if nothing is carried (the only pickable object here:
  DroneSupplier boxes cannot be picked up, DoorKey/LockedRoom have none);
- drop: put the carried key on the front cell if that cell is empty (no wall, door, key, box
  or goal);
- toggle: a door in front opens/closes; a locked door opens only for a carried key of its
  colour; a box in front is replaced by its contents (the key, or nothing);
- done: no effect.
The episode terminates when the task goal g holds at the new state; a terminated episode stays
frozen (no further steps happen), so g_{H-1} holds iff the goal was reached within the horizon.

Predicates (the labelling view; schema in envs/minigrid/schema.py): key_pos is -1 while the key
is carried or inside a box; door_pos / door_state of a door, and goal_pos, are -1 while the agent
stands on that cell (occlusion); box_pos / box_contains are -1 once the box was opened;
box_contains is KEY for the box holding the key and -1 for an empty box.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Callable

import z3

from envs.minigrid import schema as mg
from envs.minigrid.dronesupplier_layout import LAYOUT_PATH
from mrbt_jax.schema import SENTINEL, TaskSpace, get_task_space
from verify.z3_backend import encode

PW = 6  # signed bits of every state integer: -32 .. 31 holds all coordinates up to 24
NCOL = len(mg.COLORS)
OPEN, CLOSED, LOCKED = 0, 1, 2
KEY = mg.CONSTANTS["KEY"]
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)
DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))
DRONE_LAYOUT = LAYOUT_PATH  # the layout the env itself reads


def bv(v: int, w: int = PW):
    return z3.BitVecVal(v, w)


def in_range(x, lo: int, hi: int):
    return z3.And(x >= bv(lo, x.size()), x <= bv(hi, x.size()))


@dataclasses.dataclass
class DoorSlot:
    x: z3.BitVecRef
    y: z3.BitVecRef
    color: z3.BitVecRef
    init_state: z3.BitVecRef


@dataclasses.dataclass
class BoxSlot:
    x: int
    y: int
    color: int


@dataclasses.dataclass
class StepVars:
    """Dynamic state at one time step."""

    ax: z3.BitVecRef
    ay: z3.BitVecRef
    dir: z3.BitVecRef  # 2 bits
    kx: z3.BitVecRef
    ky: z3.BitVecRef
    carried: z3.BoolRef
    inbox: z3.BoolRef
    door: list  # 2-bit state per door slot
    box: list  # Bool "still there" per box slot
    done: z3.BoolRef


class StepView:
    """The labelling view of one time step: `pred(name)` / `task(name)` for the Z3 backend."""

    def __init__(self, model: "MiniGridModel", t: int):
        self.m, self.t, self.s = model, t, model.states[t]
        self._cache: dict[str, object] = {}

    def task(self, name: str):
        return self.m.task_vars[name]

    def pred(self, name: str):
        if name not in self._cache:
            self._cache[name] = getattr(self, "p_" + name)()
        return self._cache[name]

    def _occupies(self, x, y):
        return z3.And(self.s.ax == x, self.s.ay == y)

    def p_agent_pos(self):
        return [self.s.ax, self.s.ay]

    def p_agent_dir(self):
        return z3.ZeroExt(PW - 2, self.s.dir)

    def p_front_pos(self):
        return list(self.m.front(self.s))

    def p_carrying_type(self):
        return z3.If(self.s.carried, bv(KEY), bv(SENTINEL))

    def p_carrying_color(self):
        return z3.If(self.s.carried, self.m.key_color, bv(SENTINEL))

    def p_key_pos(self):
        m, s = self.m, self.s
        if m.key_color is None:
            return [[bv(SENTINEL), bv(SENTINEL)] for _ in range(NCOL)]
        on_grid = z3.And(z3.Not(s.carried), z3.Not(s.inbox))
        out = []
        for c in range(NCOL):
            here = z3.And(on_grid, m.key_color == bv(c))
            out.append([z3.If(here, s.kx, bv(SENTINEL)), z3.If(here, s.ky, bv(SENTINEL))])
        return out

    def _door_chain(self, value_of):
        out = []
        for c in range(NCOL):
            v = None
            for j, d in enumerate(self.m.doors):
                visible = z3.And(d.color == bv(c), z3.Not(self._occupies(d.x, d.y)))
                val = value_of(j, d)
                if v is None:
                    v = [bv(SENTINEL)] * len(val) if isinstance(val, list) else bv(SENTINEL)
                v = [z3.If(visible, a, b) for a, b in zip(val, v)] if isinstance(val, list) else z3.If(visible, val, v)
            if v is None:
                v = bv(SENTINEL)
            out.append(v)
        return out

    def p_door_pos(self):
        if not self.m.doors:
            return [[bv(SENTINEL), bv(SENTINEL)] for _ in range(NCOL)]
        return self._door_chain(lambda j, d: [d.x, d.y])

    def p_door_state(self):
        return self._door_chain(lambda j, d: z3.ZeroExt(PW - 2, self.s.door[j]))

    def p_box_pos(self):
        out = [[bv(SENTINEL), bv(SENTINEL)] for _ in range(NCOL)]
        for b, box in enumerate(self.m.boxes):
            out[box.color] = [z3.If(self.s.box[b], bv(box.x), bv(SENTINEL)),
                              z3.If(self.s.box[b], bv(box.y), bv(SENTINEL))]
        return out

    def p_box_contains(self):
        out = [bv(SENTINEL) for _ in range(NCOL)]
        for b, box in enumerate(self.m.boxes):
            holds_key = z3.And(self.s.box[b], self.m.key_box == bv(b))
            out[box.color] = z3.If(holds_key, bv(KEY), bv(SENTINEL))
        return out

    def p_goal_pos(self):
        g = self.m.goal
        if g is None:
            return [bv(SENTINEL), bv(SENTINEL)]
        occ = self._occupies(*g)
        return [z3.If(occ, bv(SENTINEL), g[0]), z3.If(occ, bv(SENTINEL), g[1])]


class MiniGridModel:
    """Base symbolic model; subclasses declare the layout and the reset distribution."""

    name = "minigrid"

    def __init__(self, space: TaskSpace, size: int, horizon: int = 25, free_start: bool = False,
                 lemmas: bool = True):
        """free_start: s_0 is any state satisfying `invariant` (an over-approximation of every
        reachable state, proven inductive by tests/verify/test_invariant.py) instead of a reset
        state; used for one-step (inductive) checks. lemmas: also assert the invariant and the
        one-cell-per-step movement bound at every step; both are implied by the dynamics, they
        only help the solver prune."""
        if horizon < 2:
            raise ValueError("horizon must be at least 2")
        self.space, self.size, self.H = space, size, horizon
        self.free_start, self.lemmas = free_start, lemmas
        self.task_vars = {v: z3.BitVec(f"task_{v}", PW) for v in space.task_vars}
        self.doors: list[DoorSlot] = []
        self.boxes: list[BoxSlot] = []
        self.goal: tuple | None = None
        self.key_color = None  # BV, None if the layout has no key
        self.key_box = bv(-1)  # index of the box holding the key (-1: none)
        self.key_init: tuple | None = None  # (x, y, inbox) at reset
        self.static: list = []  # decision variables of the reset distribution
        self.init: list = []  # constraints on the reset distribution
        self._declare_layout()
        self.states = [self._new_state(t) for t in range(horizon)]
        self.actions = [z3.BitVec(f"a_{t}", 3) for t in range(horizon - 1)]
        self.views = [StepView(self, t) for t in range(horizon)]
        self._goal_formula = None
        from mrbt_jax.logic import parse_formula

        self._goal_formula = parse_formula(space.goal, space)
        self.goal_at = [encode(self._goal_formula, v, space) for v in self.views]
        self.constraints = self._initial_constraints() + self._transitions()
        # history monitors (ghost state: the dynamics never read them) for the history lemmas
        self.monitors = [self._new_monitors(t) for t in range(horizon)]
        self.constraints += self._monitor_definitions()
        if lemmas:
            self.constraints += self._lemmas()

    # -- layout hooks --------------------------------------------------------------------------
    def _declare_layout(self):
        raise NotImplementedError

    def walls(self, x, y):
        """Bool: a wall stands at (x, y) (symbolic coordinates)."""
        raise NotImplementedError

    def agent_start(self, s: StepVars) -> list:
        raise NotImplementedError

    # -- unrolling -----------------------------------------------------------------------------
    def _new_state(self, t: int) -> StepVars:
        return StepVars(
            ax=z3.BitVec(f"ax_{t}", PW), ay=z3.BitVec(f"ay_{t}", PW), dir=z3.BitVec(f"dir_{t}", 2),
            kx=z3.BitVec(f"kx_{t}", PW), ky=z3.BitVec(f"ky_{t}", PW),
            carried=z3.Bool(f"carried_{t}"), inbox=z3.Bool(f"inbox_{t}"),
            door=[z3.BitVec(f"door{j}_{t}", 2) for j in range(self.num_door_slots)],
            box=[z3.Bool(f"box{b}_{t}") for b in range(self.num_box_slots)],
            done=z3.Bool(f"done_{t}"),
        )

    @property
    def num_door_slots(self) -> int:
        return len(self.doors)

    @property
    def num_box_slots(self) -> int:
        return len(self.boxes)

    def decision_vars(self) -> list:
        """The variables that fix an initial state and task (blocking clauses use them)."""
        s0 = self.states[0]
        out = list(self.static) + list(self.task_vars.values()) + [s0.ax, s0.ay, s0.dir]
        if self.key_color is not None:
            out += [s0.kx, s0.ky]
        return out

    def neighbour_vars(self) -> list:
        """The reset variables a next solution is first asked to share with the last one (see
        `neighbour_hints`): the whole layout, so that only the agent's start differs."""
        return list(self.static)

    #: the reset fixes the agent's start (DroneSupplier): no other solution starts mid-plan
    fixed_start = False

    def neighbour_hints(self, model: z3.ModelRef) -> list[list]:
        """Search hints for the next of N distinct solutions after `model` (verify/properties.py
        tries them first, in order, as assumptions, each with a fraction of the budget):
        1. `model`'s plan one step later: its layout, the agent starting where `model`'s agent is
           after one step, and `model`'s actions shifted by one (all but the last one fixed), a
           near-propositional query whenever that start is a reset state;
        2. `model`'s layout with any agent start (a new plan, but no new layout).
        A new 25-step plan costs Z3 0.1-2 s on LockedRoom, most of an N-distinct search. A hint
        only restricts the search: a solution under it is a solution, and once it is unsatisfiable
        the unrestricted query runs, so verdicts and the number of solutions are those of the
        unrestricted search; only which initial states are the witnesses changes (often starts
        along one plan: distinct initial states, as the specifications count them)."""
        ev = lambda v: model.eval(v, model_completion=True)  # noqa: E731
        layout = [v == ev(v) for v in self.neighbour_vars()]
        out = []
        if not self.fixed_start and self.H > 2:
            s0, s1 = self.states[0], self.states[1]
            shifted = layout + [s0.ax == ev(s1.ax), s0.ay == ev(s1.ay), s0.dir == ev(s1.dir)]
            shifted += [a == ev(b) for a, b in zip(self.actions, self.actions[1:])]
            out.append(shifted)
        if layout:
            out.append(layout)
        return out

    def front(self, s: StepVars):
        d = s.dir
        fx = z3.If(d == bv(0, 2), s.ax + 1, z3.If(d == bv(2, 2), s.ax - 1, s.ax))
        fy = z3.If(d == bv(1, 2), s.ay + 1, z3.If(d == bv(3, 2), s.ay - 1, s.ay))
        return fx, fy

    def invariant(self, s: StepVars) -> list:
        """Facts true in every reachable state (checked inductive by the tests)."""
        n = self.size
        c = [in_range(s.ax, 1, n - 2), in_range(s.ay, 1, n - 2), z3.Not(self.walls(s.ax, s.ay))]
        for j, d in enumerate(self.doors):
            c.append(z3.ULE(s.door[j], bv(LOCKED, 2)))
            c.append(z3.Implies(z3.And(d.x == s.ax, d.y == s.ay), s.door[j] == bv(OPEN, 2)))
            c.append(z3.Implies(s.door[j] == bv(LOCKED, 2), z3.Extract(1, 0, d.init_state) == bv(LOCKED, 2)))
        for b, bx in enumerate(self.boxes):
            c.append(z3.Not(z3.And(s.box[b], s.ax == bv(bx.x), s.ay == bv(bx.y))))
        if self.key_color is None:
            c += [z3.Not(s.carried), z3.Not(s.inbox)]
            return c
        kx0, ky0, inbox0 = self.key_init
        c.append(z3.Not(z3.And(s.carried, s.inbox)))
        if self.boxes:
            holder = z3.Or([z3.And(self.key_box == bv(b), s.box[b]) for b in range(len(self.boxes))])
            c.append(z3.Implies(s.inbox, z3.And(s.kx == kx0, s.ky == ky0, holder)))
        else:
            c.append(z3.Not(s.inbox))
        on_grid = z3.And(z3.Not(s.carried), z3.Not(s.inbox))
        ok = [in_range(s.kx, 1, n - 2), in_range(s.ky, 1, n - 2), z3.Not(self.walls(s.kx, s.ky)),
              z3.Not(z3.And(s.kx == s.ax, s.ky == s.ay))]
        ok += [z3.Not(z3.And(d.x == s.kx, d.y == s.ky)) for d in self.doors]
        ok += [z3.Not(z3.And(s.box[b], s.kx == bv(bx.x), s.ky == bv(bx.y))) for b, bx in enumerate(self.boxes)]
        if self.goal is not None:
            ok.append(z3.Not(z3.And(s.kx == self.goal[0], s.ky == self.goal[1])))
        c.append(z3.Implies(on_grid, z3.And(ok)))
        return c + self.layout_invariant(s)

    def layout_invariant(self, s: StepVars) -> list:
        """Task-space-specific facts of every reachable state (subclasses)."""
        return []

    # -- history monitors and lemmas ------------------------------------------------------------
    def regions(self) -> list:
        """(inside(x, y) -> Bool, door slot j): areas the agent does not start in and can only
        enter through door j (subclasses)."""
        return []

    def key_region(self):
        """Bool over the region list: index of the region the key starts in, or None."""
        return None

    def _new_monitors(self, t: int) -> dict:
        return {"opened": [z3.Bool(f"opened{j}_{t}") for j in range(len(self.doors))],
                "visited": [z3.Bool(f"visited{j}_{t}") for j in range(len(self.doors))],
                "held": z3.Bool(f"held_{t}")}

    def _monitor_definitions(self) -> list:
        out = []
        for t in range(self.H):
            s, mo = self.states[t], self.monitors[t]
            now_open = [s.door[j] == bv(OPEN, 2) for j in range(len(self.doors))]
            now_on = [z3.And(s.ax == d.x, s.ay == d.y) for d in self.doors]
            if t == 0:
                if self.free_start:
                    continue  # free ghosts, constrained only by the lemmas at step 0
                out += [mo["opened"][j] == now_open[j] for j in range(len(self.doors))]
                out += [mo["visited"][j] == now_on[j] for j in range(len(self.doors))]
                out.append(mo["held"] == s.carried)
            else:
                pm = self.monitors[t - 1]
                out += [mo["opened"][j] == z3.Or(pm["opened"][j], now_open[j]) for j in range(len(self.doors))]
                out += [mo["visited"][j] == z3.Or(pm["visited"][j], now_on[j]) for j in range(len(self.doors))]
                out.append(mo["held"] == z3.Or(pm["held"], s.carried))
        return out

    def history_lemmas(self, t: int) -> list:
        """Facts about (state, monitors) true at every step of every run (the tests prove them
        inductive): a door was open before it was walked through; the agent was in a doorway
        before it is in the area behind it; the key was held before a locked door opened; the key
        lies where it started until first picked up, and is picked up from its own room."""
        s, mo = self.states[t], self.monitors[t]
        out = []
        for j, d in enumerate(self.doors):
            out.append(z3.Implies(s.door[j] == bv(OPEN, 2), mo["opened"][j]))
            out.append(z3.Implies(z3.And(s.ax == d.x, s.ay == d.y), mo["visited"][j]))
            out.append(z3.Implies(mo["visited"][j], mo["opened"][j]))
            if self.key_color is not None:
                was_locked = z3.Extract(1, 0, d.init_state) == bv(LOCKED, 2)
                out.append(z3.Implies(z3.And(was_locked, s.door[j] != bv(LOCKED, 2)), mo["held"]))
        for inside, j in self.regions():
            out.append(z3.Implies(inside(s.ax, s.ay), mo["visited"][j]))
        if self.key_color is not None:
            kx0, ky0, inbox0 = self.key_init
            out.append(z3.Implies(s.carried, mo["held"]))
            out.append(z3.Implies(z3.Not(mo["held"]), z3.And(s.kx == kx0, s.ky == ky0, z3.Not(s.carried))))
            kr = self.key_region()
            if kr is not None:
                for r, (inside, j) in enumerate(self.regions()):
                    out.append(z3.Implies(z3.And(kr == bv(r), mo["held"]), mo["visited"][j]))
        return out

    def _lemmas(self) -> list:
        out = []
        s0 = self.states[0]
        if self.free_start:
            out += self.history_lemmas(0)
        for t in range(1, self.H):
            s = self.states[t]
            out += self.invariant(s) + self.history_lemmas(t)
            if not self.free_start:
                # the agent moves at most one cell per step
                dx = z3.If(s.ax > s0.ax, s.ax - s0.ax, s0.ax - s.ax)
                dy = z3.If(s.ay > s0.ay, s.ay - s0.ay, s0.ay - s.ay)
                out.append(z3.ZeroExt(2, dx) + z3.ZeroExt(2, dy) <= bv(t, PW + 2))
        return out

    def _initial_constraints(self) -> list:
        s0 = self.states[0]
        c = list(self.init)
        for a in self.actions:
            c.append(z3.ULT(a, bv(7, 3)))
        if self.free_start:
            # an episode is frozen from the step its goal first holds (done_t = done_{t-1} or g(s_t))
            return c + self.invariant(s0) + [z3.Implies(self.goal_at[0], s0.done)]
        c += self.agent_start(s0)
        c += [s0.done == False]  # noqa: E712  (goal is never true at reset: asserted below)
        c.append(z3.Not(self.goal_at[0]))
        for j, d in enumerate(self.doors):
            c.append(s0.door[j] == z3.Extract(1, 0, d.init_state))
        for b in range(self.num_box_slots):
            c.append(s0.box[b])
        if self.key_color is None:
            c += [s0.carried == False, s0.inbox == False, s0.kx == bv(0), s0.ky == bv(0)]  # noqa: E712
        else:
            kx, ky, inbox = self.key_init
            c += [s0.kx == kx, s0.ky == ky, s0.inbox == inbox, s0.carried == False]  # noqa: E712
        return c

    def _transitions(self) -> list:
        out = []
        for t in range(self.H - 1):
            out += self.step_constraints(self.states[t], self.actions[t], self.states[t + 1])
            out.append(self.states[t + 1].done == z3.Or(self.states[t].done, self.goal_at[t + 1]))
        return out

    def cell_has(self, s: StepVars, x, y):
        """(key here, [door j here], [box b here], goal here, wall here) for symbolic (x, y)."""
        key_here = z3.BoolVal(False)
        if self.key_color is not None:
            key_here = z3.And(z3.Not(s.carried), z3.Not(s.inbox), s.kx == x, s.ky == y)
        doors = [z3.And(d.x == x, d.y == y) for d in self.doors]
        boxes = [z3.And(s.box[b], bv(bx.x) == x, bv(bx.y) == y) for b, bx in enumerate(self.boxes)]
        goal = z3.And(self.goal[0] == x, self.goal[1] == y) if self.goal is not None else z3.BoolVal(False)
        return key_here, doors, boxes, goal, self.walls(x, y)

    def step_constraints(self, s: StepVars, a, n: StepVars) -> list:
        """s --a--> n (frozen once the episode is done)."""
        fx, fy = self.front(s)
        key_f, doors_f, boxes_f, goal_f, wall_f = self.cell_has(s, fx, fy)
        closed_door_f = z3.Or([z3.And(df, s.door[j] != bv(OPEN, 2)) for j, df in enumerate(doors_f)] or [False])
        can_overlap = z3.And(z3.Not(wall_f), z3.Not(closed_door_f), z3.Not(key_f),
                             z3.Not(z3.Or(boxes_f or [False])))
        empty_f = z3.And(z3.Not(wall_f), z3.Not(z3.Or(doors_f or [False])), z3.Not(key_f),
                         z3.Not(z3.Or(boxes_f or [False])), z3.Not(goal_f))
        act = lambda k: a == bv(k, 3)  # noqa: E731
        live = z3.Not(s.done)

        move = z3.And(live, act(FORWARD), can_overlap)
        ndir = z3.If(act(LEFT), s.dir - 1, z3.If(act(RIGHT), s.dir + 1, s.dir))
        c = [
            n.dir == z3.If(live, ndir, s.dir),
            n.ax == z3.If(move, fx, s.ax),
            n.ay == z3.If(move, fy, s.ay),
        ]
        pick = z3.And(live, act(PICKUP), key_f)  # key_f implies nothing is carried
        drop = z3.And(live, act(DROP), s.carried, empty_f)
        c += [
            n.carried == z3.If(pick, True, z3.If(drop, False, s.carried)),
            n.kx == z3.If(drop, fx, s.kx),
            n.ky == z3.If(drop, fy, s.ky),
        ]
        toggle = z3.And(live, act(TOGGLE))
        for j, d in enumerate(self.doors):
            st = s.door[j]
            has_key = z3.And(s.carried, self.key_color == d.color) if self.key_color is not None else False
            toggled = z3.If(st == bv(LOCKED, 2), z3.If(has_key, bv(OPEN, 2), bv(LOCKED, 2)),
                            z3.If(st == bv(OPEN, 2), bv(CLOSED, 2), bv(OPEN, 2)))
            c.append(n.door[j] == z3.If(z3.And(toggle, doors_f[j]), toggled, st))
        opened_key_box = z3.BoolVal(False)
        for b in range(self.num_box_slots):
            hit = z3.And(toggle, boxes_f[b])
            c.append(n.box[b] == z3.And(s.box[b], z3.Not(hit)))
            opened_key_box = z3.Or(opened_key_box, z3.And(hit, self.key_box == bv(b)))
        c.append(n.inbox == z3.And(s.inbox, z3.Not(opened_key_box)))
        return c

    # -- decoding ------------------------------------------------------------------------------
    def wall_grid(self, model: z3.ModelRef) -> list[list[bool]]:
        n = self.size
        return [[z3.is_true(model.eval(self.walls(bv(x), bv(y)), model_completion=True)) for x in range(n)]
                for y in range(n)]


def _val(model, e) -> int:
    v = model.eval(e, model_completion=True)
    if z3.is_true(v):
        return 1
    if z3.is_false(v):
        return 0
    x = v.as_long()
    if z3.is_bv(e) and e.size() == PW and x >= 1 << (PW - 1):
        x -= 1 << PW
    return x


# -- the three task spaces ----------------------------------------------------------------------

class DoorKeyModel(MiniGridModel):
    """MiniGrid-DoorKey-<size>: vertical wall at split in [2, size-3], locked yellow door in it at
    row [1, size-3], agent (any direction) and yellow key on distinct free cells left of the wall,
    goal at (size-2, size-2)."""

    name = "doorkey"

    def __init__(self, size: int = 16, horizon: int = 25, space: TaskSpace | None = None, **kw):
        if size < 5:
            raise ValueError("DoorKey needs size >= 5")
        super().__init__(space or get_task_space("doorkey"), size, horizon, **kw)

    def _declare_layout(self):
        n = self.size
        self.split = z3.BitVec("split", PW)
        door_y = z3.BitVec("door_y", PW)
        yellow = mg.COLORS.index("yellow")
        self.doors = [DoorSlot(self.split, door_y, bv(yellow), bv(LOCKED))]
        self.goal = (bv(n - 2), bv(n - 2))
        self.key_color = bv(yellow)
        kx, ky = z3.BitVec("key_x", PW), z3.BitVec("key_y", PW)
        self.key_init = (kx, ky, z3.BoolVal(False))
        self.static = [self.split, door_y, kx, ky]
        self.init = [in_range(self.split, 2, n - 3), in_range(door_y, 1, n - 3),
                     z3.ULT(kx, self.split), in_range(kx, 1, n - 2), in_range(ky, 1, n - 2)]

    def walls(self, x, y):
        n = self.size
        border = z3.Or(x == bv(0), y == bv(0), x == bv(n - 1), y == bv(n - 1))
        return z3.Or(border, z3.And(x == self.split, y != self.doors[0].y))

    def regions(self):
        return [(lambda x, y: x > self.split, 0)]

    def agent_start(self, s):
        n = self.size
        kx, ky, _ = self.key_init
        return [in_range(s.ax, 1, n - 2), s.ax < self.split, in_range(s.ay, 1, n - 2),
                z3.Not(z3.And(s.ax == kx, s.ay == ky))]


class LockedRoomModel(MiniGridModel):
    """MiniGrid-LockedRoom (19x19): six rooms (3 rows x left/right) with doors of six distinct
    colours on the hallway walls; the locked room holds the goal, another room the key of the
    locked door's colour; the agent starts anywhere in the hallway, any direction."""

    name = "lockedroom"

    def __init__(self, size: int = 19, horizon: int = 25, space: TaskSpace | None = None,
                 fix_colors: bool = False, **kw):
        """fix_colors: room r's door has colour r. Sound only for formulas that never name a colour
        constant (then renaming colours maps every trajectory to one with this colouring: the
        layout of LockedRoom carries colours only on doors and the key); verify_spec decides."""
        if size != 19:
            raise ValueError("LockedRoom is modelled at its only size, 19")
        self.fix_colors = fix_colors
        super().__init__(space or get_task_space("lockedroom"), size, horizon, **kw)

    def room_geometry(self):
        n = self.size
        lw, rw = n // 2 - 2, n // 2 + 2
        rooms = []  # (door x, door y, interior x lo, x hi, y lo, y hi) in minigrid's room order
        for k in range(3):
            j = k * (n // 3)
            rooms.append((lw, j + 3, 1, lw - 1, j + 1, j + 5))
            rooms.append((rw, j + 3, rw + 1, n - 2, j + 1, j + 5))
        return lw, rw, rooms

    def _declare_layout(self):
        _, _, rooms = self.room_geometry()
        self.room_color = [z3.BitVec(f"room{r}_color", PW) for r in range(6)]
        self.locked_room = z3.BitVec("locked_room", PW)
        self.key_room = z3.BitVec("key_room", PW)
        lr = self.locked_room
        self.doors = [DoorSlot(bv(dx), bv(dy), self.room_color[r],
                               z3.If(lr == bv(r), bv(LOCKED), bv(CLOSED)))
                      for r, (dx, dy, *_r) in enumerate(rooms)]
        gx, gy = z3.BitVec("goal_x", PW), z3.BitVec("goal_y", PW)
        kx, ky = z3.BitVec("key_x", PW), z3.BitVec("key_y", PW)
        self.goal = (gx, gy)
        locked_color = self._select(self.room_color, lr)
        self.key_color = locked_color
        self.key_init = (kx, ky, z3.BoolVal(False))
        self.static = self.room_color + [lr, self.key_room, gx, gy, kx, ky]
        inside = lambda r, x, y: z3.And(in_range(x, rooms[r][2], rooms[r][3]),  # noqa: E731
                                        in_range(y, rooms[r][4], rooms[r][5]))
        tv = self.task_vars
        if self.fix_colors:
            self.init_colors = [self.room_color[r] == bv(r) for r in range(6)]
        else:
            self.init_colors = [z3.Distinct(self.room_color)] + [in_range(c, 0, 5) for c in self.room_color]
        self.init = self.init_colors + [
            in_range(lr, 0, 5), in_range(self.key_room, 0, 5), self.key_room != lr,
            z3.Or([z3.And(lr == bv(r), inside(r, gx, gy)) for r in range(6)]),
            z3.Or([z3.And(self.key_room == bv(r), inside(r, kx, ky)) for r in range(6)]),
            tv["door_color"] == locked_color, tv["key_color"] == locked_color,
            tv["room_color"] == self._select(self.room_color, self.key_room),
        ]

    @staticmethod
    def _select(values, index):
        out = values[-1]
        for r in range(len(values) - 2, -1, -1):
            out = z3.If(index == bv(r), values[r], out)
        return out

    def walls(self, x, y):
        n = self.size
        lw, rw, rooms = self.room_geometry()
        border = z3.Or(x == bv(0), y == bv(0), x == bv(n - 1), y == bv(n - 1))
        door_rows = [bv(r[1]) for r in rooms[::2]]
        hall = z3.And(z3.Or(x == bv(lw), x == bv(rw)), z3.And([y != d for d in door_rows]))
        splits = z3.And(z3.Or(x < bv(lw), x > bv(rw)),
                        z3.Or([y == bv(k * (n // 3)) for k in range(3)]))
        return z3.Or(border, hall, splits)

    def regions(self):
        _, _, rooms = self.room_geometry()
        return [(lambda x, y, g=g: z3.And(in_range(x, g[2], g[3]), in_range(y, g[4], g[5])), r)
                for r, g in enumerate(rooms)]

    def key_region(self):
        return self.key_room

    def agent_start(self, s):
        n = self.size
        lw, rw, _ = self.room_geometry()
        return [in_range(s.ax, lw + 1, rw - 1), in_range(s.ay, 1, n - 2)]


class DroneSupplierModel(MiniGridModel):
    """DroneSupplier (24x24, envs/minigrid/drone_supplier.json): fixed obstacles and six fixed
    boxes (region r holds the box of colour r); one free-standing closed door per region, on a free
    cell of the region's placement rectangle, colours a permutation; the mission region's door is
    locked and its box holds the key of that door's colour; agent at (12, 12) facing east."""

    name = "dronesupplier"

    def __init__(self, horizon: int = 25, layout_path: Path | str = DRONE_LAYOUT, space: TaskSpace | None = None,
                 **kw):
        self.layout = json.loads(Path(layout_path).read_text())
        super().__init__(space or get_task_space("dronesupplier"), int(self.layout["size"]), horizon, **kw)

    def door_rects(self):
        """Per region: inclusive (x lo, x hi, y lo, y hi) of minigrid's place_obj rectangle."""
        n = self.size
        reg = self.layout["regions"]
        rows, cols = reg["rows"], reg["cols"]
        cw, ch = (n - 2) / cols, (n - 2) / rows
        out = []
        for r in range(rows * cols):
            row, col = divmod(r, cols)
            tx, ty = int(col * cw) + 2, int(row * ch) + 2
            # minigrid's place_obj draws np_random.integers(top, top + size); numpy truncates a float
            # upper bound, so the largest value drawn is int(top + size) - 1
            hx = min(tx + (cw - 2), n)
            hy = min(ty + (ch - 2), n)
            out.append((tx, int(hx) - 1, ty, int(hy) - 1))
        return out

    def _declare_layout(self):
        lay = self.layout
        self.obstacles = [tuple(c) for c in lay["obstacle_cells_xy"]]
        colours = [c for c in lay["colour_order"]]
        self.boxes = [BoxSlot(b["cell_xy"][0], b["cell_xy"][1], colours.index(b["colour"])) for b in lay["boxes"]]
        self.boxes.sort(key=lambda b: b.color)
        for r, b in enumerate(lay["boxes"]):
            if b["region"] != r or colours.index(b["colour"]) != r:
                raise ValueError("drone_supplier.json: expected region r to hold the box of colour r")
        start = lay["agent_start"]
        self.start = (tuple(start["cell_xy"]), int(start["direction"]))
        mission = z3.BitVec("mission_region", PW)
        self.key_box = mission
        door_col = [z3.BitVec(f"door{r}_color", PW) for r in range(6)]
        dxy = [(z3.BitVec(f"door{r}_x", PW), z3.BitVec(f"door{r}_y", PW)) for r in range(6)]
        self.doors = [DoorSlot(dxy[r][0], dxy[r][1], door_col[r], z3.If(mission == bv(r), bv(LOCKED), bv(CLOSED)))
                      for r in range(6)]
        self.key_color = LockedRoomModel._select(door_col, mission)
        bxs = [bv(b.x) for b in self.boxes]
        bys = [bv(b.y) for b in self.boxes]
        self.key_init = (LockedRoomModel._select(bxs, mission), LockedRoomModel._select(bys, mission),
                         z3.BoolVal(True))
        self.static = [mission] + door_col + [v for p in dxy for v in p]
        tv = self.task_vars
        blocked = set(self.obstacles) | {(b.x, b.y) for b in self.boxes} | {self.start[0]}
        init = [z3.Distinct(door_col), in_range(mission, 0, 5)] + [in_range(c, 0, 5) for c in door_col]
        for r, (x0, x1, y0, y1) in enumerate(self.door_rects()):
            x, y = dxy[r]
            init += [in_range(x, x0, x1), in_range(y, y0, y1)]
            init += [z3.Not(z3.And(x == bv(bx), y == bv(by)))
                     for bx, by in blocked if x0 <= bx <= x1 and y0 <= by <= y1]
        init += [tv["box_color"] == mission, tv["door_color"] == self.key_color, tv["key_color"] == self.key_color]
        self.init = init

    def walls(self, x, y):
        n = self.size
        border = z3.Or(x == bv(0), y == bv(0), x == bv(n - 1), y == bv(n - 1))
        return z3.Or([border] + [z3.And(x == bv(ox), y == bv(oy)) for ox, oy in self.obstacles])

    fixed_start = True

    def neighbour_vars(self) -> list:
        # no hints here: the agent always starts at the same cell and direction, so no plan can be
        # shifted, and the layout hint (mission and colours kept, doors moved) bought nothing on
        # the shipped spec and cost 1.4x on a failing mutant (ds interact1 without pickup:
        # 10.5, 9.6 s without, 12.4, 15.0 s with; docs/performance.md)
        return []

    def layout_invariant(self, s):
        # unlocking the mission door is the goal (the agent faces it then, so it is not occluded):
        # a live episode still has it locked
        return [z3.Implies(z3.Not(s.done), z3.And([z3.Implies(self.key_box == bv(r), s.door[r] == bv(LOCKED, 2))
                                                   for r in range(6)]))]

    def agent_start(self, s):
        (x, y), d = self.start
        return [s.ax == bv(x), s.ay == bv(y), s.dir == bv(d, 2)]


MODELS: dict[str, Callable[..., MiniGridModel]] = {
    "doorkey": DoorKeyModel,
    "lockedroom": LockedRoomModel,
    "dronesupplier": DroneSupplierModel,
}


def doorkey_size(task_space: str) -> int | None:
    """The grid size of a DoorKey task space ('doorkey' is 16x16, 'doorkey-<n>x<n>' the smaller
    ones envs.minigrid.doorkey registers), None for any other name."""
    if task_space == "doorkey":
        return 16
    head, _, dims = task_space.partition("-")
    a, _, b = dims.partition("x")
    if head == "doorkey" and a.isdigit() and a == b and 5 <= int(a) <= 16:
        return int(a)
    return None


def has_model(task_space: str) -> bool:
    return task_space in MODELS or doorkey_size(task_space) is not None


def make_model(task_space: str, horizon: int = 25, **kw) -> MiniGridModel:
    size = doorkey_size(task_space)
    if size is not None and task_space != "doorkey":
        # the smaller DoorKey grids share the 16x16 layout rules; only the size (and so the task
        # space's predicate ranges, which fix the formulas' bit-widths) differs
        return DoorKeyModel(size=size, horizon=horizon, space=get_task_space(task_space), **kw)
    try:
        ctor = MODELS[task_space]
    except KeyError:
        raise KeyError(f"no symbolic MiniGrid model for {task_space!r}; known: {', '.join(MODELS)}, "
                       f"doorkey-<n>x<n> (n = 5..15)") from None
    return ctor(horizon=horizon, **kw)
