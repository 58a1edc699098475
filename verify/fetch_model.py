"""Symbolic Fetch PickAndPlace / PickAndPlace2 (E^sym): an over-approximating abstraction of the
MJX / C-engine environment (envs/fetch) as linear real arithmetic over one unrolling, plus a nominal
deterministic sub-model for fast witness and counterexample search.

State per step t (reals in metres unless noted): grip g[3], block b[3], finger gap w, the
persistent gripper command `closed` (Bool), velocities (free reals, bounded), `done` (Bool).
Actions a_t are 3-bit vectors in the order of envs/fetch/schema.ACTIONS. No Euclidean distances,
no products of variables (docs/reference.md "Z3 encoding lessons").

Assumptions of the over-approximation (constants in TOL; tests/verify/test_fetch_model.py checks
every rule on every consecutive state pair of C-engine trajectories of the scripted expert and of
an expert with 30 % pseudo-random actions, which push, drop, throw and knock blocks off the table):
1. Reset (covers core.FetchCore.sample): grip at GRIP_HOME exactly, gripper OPEN (closed = False,
   w = 0.10), block resting (z = 0.425) with x, y in home +- 0.15; targets x, y in home +- 0.15 and
   z in [0.425, 0.875], one per target colour; for PickAndPlace2 the mission colour is free. The
   sampler's Euclidean exclusions (block >= 0.1 m from the grip in x, y and >= 0.1 m from every
   target in 3-D) are over-approximated by their inscribed boxes (Chebyshev distance >= 0.1/sqrt(2)
   resp. 0.1/sqrt(3)), so every real reset is a model reset (and no episode starts solved).
2. Gripper command: open sets closed = False, close sets it True, moves keep it (deterministic
   variant; the stochastic open replacement is not modelled: the paper verifies deterministic
   dynamics).
3. Grip motion: a move along axis i with sign s displaces the grip by s*d, d in [D_LO, D_HI]
   (measured 0.0154 m first move, 0.0166 m steady, grip_step.json; reversals and coasting widen
   it), unless the grip ends within TOL_BOUND of the workspace bound (the mocap target is
   clipped); the other axes move by at most E_OFF. Open / close move every axis by at most E_IDLE.
   The grip stays within the workspace (core.WORKSPACE_LOW/HIGH) +- TOL_BOUND.
4. Fingers: while closed the gap never grows by more than EPS_W per step, while open it never
   shrinks by more than EPS_W; 0 <= w <= 0.10 + W_OVER. Closed at t and t+1: w' <= max(w - CLOSE_MIN,
   W_PINCH) (closing fingers keep closing until they pinch the block).
5. block_held is geometric, exactly as envs/fetch/core.py: closed, |b - g| <= 0.02 on each axis,
   0.04 <= w <= 0.06.
6. Carry: held at t and still closed at t+1: |(b' - b) - (g' - g)| <= E_CARRY on each axis.
   Grasp start (not held at t, held at t+1): |(b' - b) - (g' - g)| <= E_GRASP on each axis (a grasp
   closes on a block that moves with the fingers, it does not catch a flying one).
7. Free block (not carried): x, y move by at most E_XY per step when the grip is within TOUCH_ZONE
   of it on every axis (pushing fingers) or it is off the table band, else by at most E_REST
   (landing slide). Gravity: it rises by at most RISE_SQ per step while squeezed by closed /
   closing / opening fingers (grip within SQUEEZE_ZONE on every axis); otherwise it rises only
   inside the table band [0.425 - SINK, 0.425 + BOUNCE] (impact and rebound), by at most EPS_AIR
   above it, and never beyond FLOOR_TOP off the table; it falls by at most FALL_MAX per step. It
   is never below the table band unless its centre is beyond the workspace in x or y (a superset
   of "beyond the table edge"), where it can fall to the floor.
8. Success (the task goal formula) terminates the episode; a terminated episode is frozen, so
   g_{H-1} holds iff the goal was reached within the horizon. Truncation (100 actions) is above H.
9. Velocity predicates (grip_vel, block_vel) are free within +-V_MAX.

The nominal sub-model (`nominal_step`, `existential_constraints`, NOMINAL) fixes one value inside
every interval (exact steady grip step, block static or moving with the grip, gap 0.10 / 0.07 /
0.05 / 0, a released block falling 0.08 m per step). Its reachable states satisfy
`nominal_invariant`, and from such a state every nominal step is a step of the over-approximation
(proved with Z3 in tests/verify/test_fetch_specs.py), so its witnesses and counterexamples are the
model's. verify/properties.py runs existential specs on it and tries it first for counterexamples;
"pass" of a universal spec always comes from the full over-approximation.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import z3

from envs.fetch import core as C
from envs.fetch import model as FM
from envs.fetch.schema import ACTIONS, CLOSE, OPEN, TARGET_COLORS, fetch_schema
from mrbt_jax.schema import TaskSpace, get_task_space
from verify.z3_backend import encode

GRIP_STEP_JSON = Path(__file__).resolve().parent.parent / "envs" / "fetch" / "grip_step.json"
_G = json.loads(GRIP_STEP_JSON.read_text())

#: tolerances of the abstraction (m per action unless noted); calibrated on C-engine trajectories
#: with margin (tests/verify/test_fetch_model.py); the measured base values come from grip_step.json
TOL = {
    "D_LO": 0.003,  # smallest along-axis displacement of a move (measured min 0.0038: -z pressing on the block)
    "D_HI": round(_G["steady_max"] + 0.002, 5),  # largest (measured max 0.0171 incl. coast; steady 0.0166)
    "E_OFF": 0.0025,  # off-axis drift of a move (measured max 0.0016)
    "E_IDLE": 0.0025,  # any-axis drift of open / close, coast after moves (measured max 0.0016)
    "TOL_BOUND": 0.003,  # grip beyond / short of the clipped workspace bound (measured 0.0003 below z 0.42)
    "W_OVER": 0.008,  # finger gap above the open 0.10 (block pressing the fingers apart; measured 0.104)
    "EPS_W": 0.006,  # finger gap moving against the command (measured max 0.0045, lifting the block)
    "CLOSE_MIN": 0.008,  # gap decrease per step while closed and wider than W_PINCH (measured min 0.0101)
    "W_PINCH": 0.066,  # gap bound from the second closed state on (measured max 0.0628)
    "E_CARRY": 0.015,  # held block vs grip displacement while carried, per axis (measured max 0.0100)
    "E_GRASP": 0.02,  # block vs grip displacement in the step a grasp starts, per axis (measured max 0.0153)
    "TOUCH_ZONE": 0.08,  # grip-block offset per axis within which the fingers can touch the block
    "E_XY": 0.025,  # free block x / y displacement when touched or off the table band (measured max 0.0155)
    "E_REST": 0.012,  # block in the table band inside the workspace, untouched: landing slide (measured max 0.0081)
    "SINK": 0.025,  # block centre below its resting height on impact (soft contact; measured 0.012)
    "BOUNCE": 0.012,  # top of the table band: a landing block rebounds to at most this above rest (measured 0.0084)
    "SQUEEZE_ZONE": 0.03,  # grip-block offset per axis for a squeezing lift (measured max 0.0137)
    "RISE_SQ": 0.02,  # free block rise per step squeezed by closed / closing / opening fingers (measured 0.0122)
    "EPS_AIR": 0.0005,  # free block rise above the band, untouched or open fingers (measured 0: only releases rise)
    "FLOOR_TOP": 0.05,  # a block fallen off the table stays below this on the floor (measured 0.024)
    "FALL_MAX": 0.15,  # free block fall per step (free fall from the workspace top ends at 0.13 m per step)
    "V_MAX": 5.0,  # |velocity| bound (m/s); 0.45 m free fall ends at 3 m/s
}
#: the nominal sub-model (FetchModel.nominal_step): one value inside each tolerance interval
NOMINAL = {
    "STEP": _G["grip_step"],  # grip displacement of a move (measured steady step, grip_step.json)
    "W_CLOSING": 0.07,  # finger gap one step after "close" from open (measured 0.068)
    "W_HELD": sum(C.HELD_WIDTH) / 2,  # gap closed on the block (measured 0.049-0.054)
    "FALL": 0.08,  # fall per step of a released block (free fall reaches it after 0.2 m)
    "PUSH_LEVEL": 0.03,  # open fingers push a resting block when the grip is this close to its height,
    "PUSH_REACH": 0.05,  # within this of it on both horizontal axes,
    "PUSH_AHEAD": 0.01,  # and the block is at least this far ahead in the direction of the move
}
HOME = [float(x) for x in FM.GRIP_HOME]
LOW = [float(x) for x in C.WORKSPACE_LOW]
HIGH = [float(x) for x in C.WORKSPACE_HIGH]
REST_Z = C.BLOCK_REST_Z
W_OPEN = 2 * C.FINGER_OPEN_CTRL
TASK_W = 4  # bits of the task variable
#: the schema's position range (a block knocked off the table edge rolls past the workspace)
BLOCK_POS_MAX = fetch_schema(TARGET_COLORS).predicate("block_pos").high


def R(x: float):
    return z3.RealVal(repr(float(x)))


def rabs(x):
    return z3.If(x >= 0, x, -x)


@dataclasses.dataclass
class FetchStep:
    g: list  # 3 reals
    b: list  # 3 reals
    w: z3.ArithRef
    closed: z3.BoolRef
    gv: list
    bv: list
    done: z3.BoolRef
    held: z3.BoolRef


class FetchView:
    """The labelling view of one time step for the Z3 backend."""

    def __init__(self, model: "FetchModel", t: int):
        self.m, self.t, self.s = model, t, model.states[t]

    def task(self, name: str):
        return self.m.task_vars[name]

    def pred(self, name: str):
        s = self.s
        table = {"grip_pos": s.g, "grip_vel": s.gv, "finger_width": s.w, "gripper_closed": s.closed,
                 "block_pos": s.b, "block_vel": s.bv, "block_held": s.held,
                 "target_pos": self.m.targets}
        if name not in table:
            raise KeyError(f"Fetch model has no predicate {name!r}")
        return table[name]


class FetchModel:
    """Symbolic PickAndPlace (one target) / PickAndPlace2 (two targets, mission colour free)."""

    logic = None  # mixed reals and bit-vectors: Z3's default solver (no QF_FD)
    family = "fetch"

    def __init__(self, space: TaskSpace, horizon: int = 25, free_start: bool = False, tol: dict | None = None):
        if horizon < 2:
            raise ValueError("horizon must be at least 2")
        if space.name not in ("pickandplace", "pickandplace2"):
            raise ValueError(f"not a Fetch task space: {space.name!r}")
        self.space, self.H, self.free_start = space, horizon, free_start
        self.tol = dict(TOL, **(tol or {}))
        unknown = set(self.tol) - set(TOL)
        if unknown:
            raise ValueError(f"unknown tolerance(s) {sorted(unknown)}; known: {sorted(TOL)}")
        self.num_targets = len(space.schema.domain("target").values)
        self.task_vars = {v: z3.BitVec(f"task_{v}", TASK_W) for v in space.task_vars}
        self.targets = [[z3.Real(f"target{k}_{i}") for i in range(3)] for k in range(self.num_targets)]
        self.static = [x for tg in self.targets for x in tg]
        self.states = [self._new_state(t) for t in range(horizon)]
        self.actions = [z3.BitVec(f"a_{t}", 3) for t in range(horizon - 1)]
        self.views = [FetchView(self, t) for t in range(horizon)]
        from mrbt_jax.logic import parse_formula

        self._goal_formula = parse_formula(space.goal, space)
        self.goal_at = [encode(self._goal_formula, v, space) for v in self.views]
        self.constraints = self._definitions() + self._initial() + self._transitions()

    # -- variables -----------------------------------------------------------------------------
    def _new_state(self, t: int) -> FetchStep:
        vec = lambda n: [z3.Real(f"{n}{i}_{t}") for i in range(3)]  # noqa: E731
        return FetchStep(g=vec("g"), b=vec("b"), w=z3.Real(f"w_{t}"), closed=z3.Bool(f"closed_{t}"),
                         gv=vec("gv"), bv=vec("bv"), done=z3.Bool(f"done_{t}"), held=z3.Bool(f"held_{t}"))

    def decision_vars(self) -> list:
        s0 = self.states[0]
        return list(self.static) + list(self.task_vars.values()) + s0.b[:2]

    # -- constraints ---------------------------------------------------------------------------
    def held_expr(self, s: FetchStep):
        near = z3.And([rabs(s.b[i] - s.g[i]) <= R(C.HELD_OFFSET) for i in range(3)])
        return z3.And(s.closed, near, s.w >= R(C.HELD_WIDTH[0]), s.w <= R(C.HELD_WIDTH[1]))

    def state_bounds(self, s: FetchStep) -> list:
        tb = self.tol["TOL_BOUND"]
        c = []
        for i in range(3):
            c += [s.g[i] >= R(LOW[i] - tb), s.g[i] <= R(HIGH[i] + tb)]
            c += [s.b[i] >= 0, s.b[i] <= R(BLOCK_POS_MAX)]
            c += [rabs(s.gv[i]) <= R(self.tol["V_MAX"]), rabs(s.bv[i]) <= R(self.tol["V_MAX"])]
        # the block is on (or sunk into) the table, or airborne, unless its centre is beyond the grip's
        # workspace in x or y, a superset of "beyond the table edge" (x 1.05-1.55, y 0.40-1.10), where it
        # can fall to the floor
        off_table = z3.Or(s.b[0] < R(LOW[0]), s.b[0] > R(HIGH[0]), s.b[1] < R(LOW[1]), s.b[1] > R(HIGH[1]))
        c += [z3.Or(s.b[2] >= R(REST_Z - self.tol["SINK"]), off_table), s.w >= 0, s.w <= R(W_OPEN + self.tol["W_OVER"])]
        return c

    def _definitions(self) -> list:
        out = []
        for s in self.states:
            out.append(s.held == self.held_expr(s))
            out += self.state_bounds(s)
        assert len(ACTIONS) == 8  # every 3-bit action value is an action
        return out

    def _initial(self) -> list:
        s0 = self.states[0]
        c = []
        for tg in self.targets:  # reset distribution of the targets (also in free-start models)
            c += [tg[0] >= R(HOME[0] - C.SAMPLE_RANGE), tg[0] <= R(HOME[0] + C.SAMPLE_RANGE),
                  tg[1] >= R(HOME[1] - C.SAMPLE_RANGE), tg[1] <= R(HOME[1] + C.SAMPLE_RANGE),
                  tg[2] >= R(REST_Z), tg[2] <= R(REST_Z + C.TARGET_LIFT_MAX)]
        for v in self.task_vars.values():
            c.append(z3.ULT(v, z3.BitVecVal(self.num_targets, TASK_W)))
        if self.free_start:
            # s_0: any state within the bounds (the one-step induction model); done iff goal there
            return c + [s0.done == self.goal_at[0]]
        c += [s0.g[i] == R(HOME[i]) for i in range(3)]
        c += [s0.w == R(W_OPEN), z3.Not(s0.closed), z3.Not(s0.done), z3.Not(self.goal_at[0])]
        r = C.SAMPLE_RANGE
        c += [s0.b[0] >= R(HOME[0] - r), s0.b[0] <= R(HOME[0] + r),
              s0.b[1] >= R(HOME[1] - r), s0.b[1] <= R(HOME[1] + r), s0.b[2] == R(REST_Z)]
        gxy = C.MIN_BLOCK_GRIP_DIST / math.sqrt(2)  # inscribed square of the excluded disc
        c.append(z3.Or(rabs(s0.b[0] - R(HOME[0])) >= R(gxy), rabs(s0.b[1] - R(HOME[1])) >= R(gxy)))
        bt = C.MIN_BLOCK_TARGET_DIST / math.sqrt(2)  # inscribed square of the excluded disc (xy)
        for tg in self.targets:
            c.append(z3.Or([rabs(s0.b[i] - tg[i]) >= R(bt) for i in range(2)]))
        return c

    def _transitions(self, live_step=None) -> list:
        live_step = live_step or self.step_constraints
        out = []
        for t in range(self.H - 1):
            s, n = self.states[t], self.states[t + 1]
            frozen = [n.g[i] == s.g[i] for i in range(3)] + [n.b[i] == s.b[i] for i in range(3)]
            frozen += [n.w == s.w, n.closed == s.closed]
            out.append(z3.Implies(s.done, z3.And(frozen)))
            out.append(z3.Implies(z3.Not(s.done), z3.And(live_step(s, self.actions[t], n))))
            out.append(n.done == z3.Or(s.done, self.goal_at[t + 1]))
        return out

    def command_rule(self, s: FetchStep, a, n: FetchStep):
        """Assumption 2: open / close set the persistent command, moves keep it."""
        act = lambda k: a == z3.BitVecVal(k, 3)  # noqa: E731
        return n.closed == z3.If(act(OPEN), False, z3.If(act(CLOSE), True, s.closed))

    def step_constraints(self, s: FetchStep, a, n: FetchStep) -> list:
        """s --a--> n for a live (not terminated) episode: assumptions 2-7."""
        T = self.tol
        act = lambda k: a == z3.BitVecVal(k, 3)  # noqa: E731
        c = [self.command_rule(s, a, n)]
        # grip
        dg = [n.g[i] - s.g[i] for i in range(3)]
        for i in range(3):
            along = []
            for sign in (1, -1):
                k = 2 * i + (0 if sign == 1 else 1)
                d = dg[i] if sign == 1 else -dg[i]
                at_bound = n.g[i] >= R(HIGH[i] - T["TOL_BOUND"]) if sign == 1 else n.g[i] <= R(LOW[i] + T["TOL_BOUND"])
                along.append(z3.Implies(act(k), z3.And(d <= R(T["D_HI"]), z3.Or(d >= R(T["D_LO"]), at_bound))))
            moves_i = z3.Or(act(2 * i), act(2 * i + 1))
            c += along
            c.append(z3.Implies(z3.Not(moves_i), rabs(dg[i]) <= z3.If(z3.ULT(a, z3.BitVecVal(OPEN, 3)),
                                                                        R(T["E_OFF"]), R(T["E_IDLE"]))))
        # fingers
        c.append(z3.Implies(n.closed, n.w <= s.w + R(T["EPS_W"])))
        c.append(z3.Implies(z3.Not(n.closed), n.w >= s.w - R(T["EPS_W"])))
        # closed fingers keep closing until they pinch the block (or meet): the gap is at most W_PINCH
        # from the second closed state on
        shrunk = s.w - R(T["CLOSE_MIN"])
        c.append(z3.Implies(z3.And(s.closed, n.closed),
                            n.w <= z3.If(shrunk > R(T["W_PINCH"]), shrunk, R(T["W_PINCH"]))))
        # block
        db = [n.b[i] - s.b[i] for i in range(3)]
        carried = z3.And(s.held, n.closed)
        c.append(z3.Implies(carried, z3.And([rabs(db[i] - dg[i]) <= R(T["E_CARRY"]) for i in range(3)])))
        # a grasp starts only on a block that moves (almost) with the grip during that step
        grasp_start = z3.And(z3.Not(s.held), n.held)
        c.append(z3.Implies(grasp_start, z3.And([rabs(db[i] - dg[i]) <= R(T["E_GRASP"]) for i in range(3)])))
        free = z3.Not(carried)
        zone = R(T["TOUCH_ZONE"])
        touch = z3.Or(z3.And([rabs(s.b[i] - s.g[i]) <= zone for i in range(3)]),
                      z3.And([rabs(n.b[i] - n.g[i]) <= zone for i in range(3)]))
        band_lo, band_hi = R(REST_Z - T["SINK"]), R(REST_Z + T["BOUNCE"])
        inside = z3.And([z3.And(s.b[i] >= R(LOW[i]), s.b[i] <= R(HIGH[i])) for i in range(2)])  # not tipping off
        on_table = z3.And(inside, s.b[2] >= band_lo, s.b[2] <= band_hi, n.b[2] >= band_lo, n.b[2] <= band_hi)
        # x, y: pushed by the fingers, flying, or sliding on landing; no velocity state, so per-step bounds
        slide = z3.If(z3.Or(touch, z3.Not(on_table)), R(T["E_XY"]), R(T["E_REST"]))
        c += [z3.Implies(free, rabs(db[i]) <= slide) for i in range(2)]
        # z: gravity. A free block rises only squeezed by closed / closing / opening fingers (RISE_SQ),
        # or bouncing inside the table band; otherwise it stays or falls (at most FALL_MAX per step)
        sq = R(T["SQUEEZE_ZONE"])
        squeeze = z3.And(z3.Or(s.closed, n.closed),
                         z3.Or(z3.And([rabs(s.b[i] - s.g[i]) <= sq for i in range(3)]),
                               z3.And([rabs(n.b[i] - n.g[i]) <= sq for i in range(3)])))
        in_band = z3.And(s.b[2] >= band_lo, s.b[2] <= band_hi)
        floor_top = R(T["FLOOR_TOP"])  # off the table: it lands on the floor and may bounce there
        top = z3.If(squeeze, s.b[2] + R(T["RISE_SQ"]),
                    z3.If(in_band, band_hi,
                          z3.If(z3.And(s.b[2] < band_lo, s.b[2] < floor_top), floor_top, s.b[2] + R(T["EPS_AIR"]))))
        c.append(z3.Implies(free, n.b[2] <= top))
        c.append(z3.Implies(free, db[2] >= R(-T["FALL_MAX"])))
        return c

    def nominal_step(self, s: FetchStep, a, n: FetchStep) -> list:
        """The nominal, deterministic sub-model of one live step (existential checks, and the first
        counterexample search of universal ones).

        Every nominal step from a state of `nominal_invariant` is a step of the over-approximation
        (each nominal value lies inside the corresponding tolerance interval;
        tests/verify/test_fetch_specs.py proves the inclusion with Z3), so a witness or counterexample
        of the nominal model is one of the model. Nominal (NOMINAL): a move shifts the grip by exactly
        the measured steady step along its axis and nothing else, open / close leave it in place;
        the finger gap is 0.10 open; closing takes it to 0.07 in the first step (measured 0.068),
        then to 0.05 if the block is between the fingers, else to 0 (closed on nothing, and it stays
        shut); a carried block moves exactly with the grip; open fingers at block height moving
        towards a resting block close by push it along by the same step; a free block otherwise stays
        where it is on the table, and one in the air (released) falls FALL m per step until it rests on the table (a
        falling block is not caught); velocities are 0.
        """
        N = NOMINAL
        step = R(N["STEP"])
        act = lambda k: a == z3.BitVecVal(k, 3)  # noqa: E731
        near = z3.And([rabs(n.b[i] - n.g[i]) <= R(C.HELD_OFFSET) for i in range(3)])
        gap = z3.If(s.w >= R(W_OPEN), R(N["W_CLOSING"]),
                    z3.If(z3.And(near, s.w >= R(C.HELD_WIDTH[0])), R(N["W_HELD"]), R(0)))
        c = [self.command_rule(s, a, n), n.w == z3.If(n.closed, gap, R(W_OPEN))]
        c += [v == 0 for v in n.gv + n.bv]
        carried = z3.And(s.held, n.closed)
        # push: open fingers at block height, within PUSH_REACH of a resting block on both horizontal
        # axes and moving towards it, shove it along by the grip's step
        level = z3.And(z3.Not(s.closed), z3.Not(n.closed), s.b[2] == R(REST_Z),
                       rabs(s.g[2] - s.b[2]) <= R(N["PUSH_LEVEL"]),
                       rabs(s.g[0] - s.b[0]) <= R(N["PUSH_REACH"]), rabs(s.g[1] - s.b[1]) <= R(N["PUSH_REACH"]))
        for i in range(3):
            move = z3.If(act(2 * i), step, z3.If(act(2 * i + 1), -step, R(0)))
            c.append(n.g[i] == s.g[i] + move)
            if i < 2:
                ahead = z3.Or(z3.And(act(2 * i), s.b[i] - s.g[i] >= R(N["PUSH_AHEAD"])),
                              z3.And(act(2 * i + 1), s.g[i] - s.b[i] >= R(N["PUSH_AHEAD"])))
                c.append(n.b[i] == s.b[i] + z3.If(z3.Or(carried, z3.And(level, ahead)), move, R(0)))
        fall = z3.If(s.b[2] - R(N["FALL"]) > R(REST_Z), s.b[2] - R(N["FALL"]),
                     z3.If(s.b[2] > R(REST_Z), R(REST_Z), s.b[2]))
        c.append(n.b[2] == z3.If(carried, s.b[2] + z3.If(act(4), step, z3.If(act(5), -step, R(0))), fall))
        c.append(z3.Implies(z3.And(z3.Not(s.held), n.held), n.b[2] == s.b[2]))  # no catching a falling block
        return c

    def nominal_invariant(self, s: FetchStep):
        """Holds at every state of the nominal model (reset: open, gap 0.10; kept by nominal steps):
        open with the gap 0.10, or closed with the gap 0, 0.05 or 0.07. The inclusion proof needs it."""
        N = NOMINAL
        return z3.Or(z3.And(z3.Not(s.closed), s.w == R(W_OPEN)),
                     z3.And(s.closed, z3.Or(s.w == 0, s.w == R(N["W_HELD"]), s.w == R(N["W_CLOSING"]))))

    def existential_constraints(self) -> list:
        """The nominal model over the whole unrolling: same variables, reset and termination as
        `constraints`, nominal steps instead of the tolerance rules. verify/properties.py runs the
        existential specifications (non-triviality, maximal reward) on it: a far smaller search
        (about 10x faster) whose every witness is a trajectory of the over-approximation."""
        s0 = self.states[0]
        return (self._definitions() + self._initial() + [v == 0 for v in s0.gv + s0.bv]
                + self._transitions(self.nominal_step))

    def existential_hints(self) -> list[list]:
        """Search hints for existential checks, in the order verify/properties.py tries them as
        assumptions: witnesses in which the gripper stays put (every action "open"; most
        non-triviality witnesses), the scripted pick-and-place plans (`existential_plans`), then
        witnesses in which it never closes (a push). They restrict the search, never extend it."""
        return ([[a == z3.BitVecVal(OPEN, 3) for a in self.actions]] + self.existential_plans()
                + [[a != z3.BitVecVal(CLOSE, 3) for a in self.actions]])

    def existential_plans(self) -> list[list]:
        """Scripted pick-and-place witnesses, tried before any search (verify/properties.py): each
        fixes the reset (block, targets, mission) and every action, so the nominal model leaves
        nothing to solve and Z3 answers at once whether it is a solution (the first mask-obeying
        goal-reaching witness otherwise takes a 25-step plan search, 7-10 s). From a block a whole
        number of grip steps in +x of the home position: move over it, descend, close twice (the
        nominal gap reaches the held width on the second), optionally lift, carry it in +y onto
        the mission target; the other target lies as far in -y. One plan per mission and lift;
        a plan the horizon cannot hold is left out. They are among `existential_hints`, and tried
        first together with a query's preference. Like the hints they only restrict the search."""
        step = R(NOMINAL["STEP"])
        # 5 steps clear the inscribed grip exclusion (0.083 >= 0.071 m); 6 end 0.010 m above the block
        reach, down = 5, 6
        act = {name: z3.BitVecVal(ACTIONS.index(name), 3) for name in ("+x", "-z", "+z", "+y", "close")}
        s0 = self.states[0]
        bx, by = R(HOME[0]) + reach * step, R(HOME[1])
        plans = []
        for lift in (0, 3):
            script = ["+x"] * reach + ["-z"] * down + ["close"] * 2 + ["+z"] * lift
            if len(script) + 3 > len(self.actions):  # the carry needs 3 moves to bring the block within 0.05 m
                continue
            script += ["+y"] * (len(self.actions) - len(script))  # the episode freezes at the goal
            for mission in range(self.num_targets):
                c = [s0.b[0] == bx, s0.b[1] == by]
                c += [a == act[name] for a, name in zip(self.actions, script)]
                for k, tg in enumerate(self.targets):
                    dy = reach * step if k == mission else -reach * step
                    c += [tg[0] == bx, tg[1] == by + dy, tg[2] == R(REST_Z) + lift * step]
                c += [v == z3.BitVecVal(mission, TASK_W) for v in self.task_vars.values()]
                plans.append(c)
        return plans

    # -- decoding ------------------------------------------------------------------------------
    def facts(self) -> dict:
        return {"family": "fetch", "task_space": self.space.name, "horizon": self.H,
                "dynamics": "over-approximating abstraction of envs/fetch (linear real arithmetic): measured grip "
                            "displacement intervals, persistent open/close, geometric grasp, carry, gravity for a "
                            "free block, workspace bounds; an episode freezes once the task goal holds. Existential "
                            "specs (and the first counterexample search) run on the nominal deterministic "
                            "sub-model, whose trajectories are trajectories of the abstraction",
                "tolerances": dict(self.tol), "nominal": dict(NOMINAL),
                "reset": " ".join((__doc__ or "").split("1. Reset")[1].split("\n2. ")[0].split())}

    def decode_trajectory(self, model: z3.ModelRef, labels: dict | None = None) -> dict:
        ev = lambda e: model.eval(e, model_completion=True)  # noqa: E731

        def num(e):
            v = ev(e)
            if z3.is_true(v):
                return True
            if z3.is_false(v):
                return False
            if z3.is_bv_value(v):
                return v.as_long()
            return round(float(v.as_fraction()), 5)

        dom = self.space.schema.domain("target").values
        task = {k: dom[num(v)] if 0 <= num(v) < len(dom) else num(v) for k, v in self.task_vars.items()}
        steps, frames = [], []
        for t in range(self.H):
            view = self.views[t]
            preds = {}
            for p in self.space.schema.predicates:
                v = view.pred(p.name)
                preds[p.name] = ([[num(x) for x in row] for row in v] if p.name == "target_pos"
                                 else [num(x) for x in v] if isinstance(v, list) else num(v))
            row = {"t": t, "predicates": preds, "goal": bool(num(self.goal_at[t]))}
            if t < self.H - 1:
                row["action"] = ACTIONS[num(self.actions[t])]
            if labels:
                row["labels"] = {k: bool(num(terms[t])) for k, terms in labels.items()}
            steps.append(row)
            p = preds
            frames.append(f"grip {tuple(p['grip_pos'])} block {tuple(p['block_pos'])} gap {p['finger_width']} "
                          f"{'closed' if p['gripper_closed'] else 'open'}{' HELD' if p['block_held'] else ''}")
        return {"task_space": self.space.name, "horizon": self.H, "task": task,
                "reset": {"targets": steps[0]["predicates"]["target_pos"]},
                "actions": [s["action"] for s in steps[:-1]], "steps": steps, "frames": frames}


def make_model(task_space: str, horizon: int = 25, **kw) -> FetchModel:
    import envs.fetch  # noqa: F401  (registers the task spaces)

    return FetchModel(get_task_space(task_space), horizon=horizon, **kw)


MODELS = ("pickandplace", "pickandplace2")


def _concrete(s: FetchStep, p: dict) -> list:
    pairs = []
    for i in range(3):
        pairs += [(s.g[i], R(float(p["grip_pos"][i]))), (s.b[i], R(float(p["block_pos"][i])))]
    pairs += [(s.w, R(float(p["finger_width"]))), (s.closed, z3.BoolVal(bool(p["gripper_closed"]))),
              (s.held, z3.BoolVal(bool(p["block_held"])))]
    return pairs


class StepChecker:
    """Evaluates the model's one-step rules on concrete predicate values (simulated trajectories)."""

    def __init__(self, task_space: str = "pickandplace2", tol: dict | None = None):
        self.m = make_model(task_space, horizon=2, free_start=True, tol=tol)
        s, n = self.m.states
        self.rules = self.m.step_constraints(s, self.m.actions[0], n)
        self._all_rules = z3.And(self.rules)
        vel = {str(v) for v in s.gv + s.bv}
        self.state_rules = [r for r in self.m.state_bounds(s) if not any(x in str(r) for x in vel)]
        self.state_rules.append(s.held == self.m.held_expr(s))
        self._all_state_rules = z3.And(self.state_rules)

    def violations(self, pre: dict, action: int, post: dict) -> list[str]:
        """Rules of `s --action--> n` (assumptions 2-7) that the concrete step breaks (text)."""
        s, n = self.m.states
        sub = _concrete(s, pre) + _concrete(n, post) + [(self.m.actions[0], z3.BitVecVal(int(action), 3))]
        if z3.is_true(z3.simplify(z3.substitute(self._all_rules, *sub))):  # the common case, one call
            return []
        return [str(r) for r in self.rules if not z3.is_true(z3.simplify(z3.substitute(r, *sub)))]

    def state_violations(self, p: dict) -> list[str]:
        """Bounds (velocities excluded: the trajectories carry no velocity predicates here) and the
        block_held definition on one concrete state."""
        sub = _concrete(self.m.states[0], p)
        if z3.is_true(z3.simplify(z3.substitute(self._all_state_rules, *sub))):
            return []
        return [str(r) for r in self.state_rules if not z3.is_true(z3.simplify(z3.substitute(r, *sub)))]
