"""Symbolic Fetch PickAndPlace / PickAndPlace2 (E^sym): an over-approximating abstraction of the
MJX / C-engine environment (envs/fetch) as linear real arithmetic over one unrolling.

State per step t (reals in metres unless noted): grip g[3], block b[3], finger gap w, the
persistent gripper command `closed` (Bool), velocities (free reals, bounded), `done` (Bool).
Actions a_t are 3-bit vectors in the order of envs/fetch/schema.ACTIONS. No Euclidean distances,
no products of variables (REFERENCE.md "Z3 encoding lessons", and the paper's advice for Fetch).

Assumptions (each constant is in TOL below; tests/verify/test_fetch_model.py checks every rule on
trajectories of the C-engine path, scripted expert and an expert with random actions mixed in):
1. Reset (covers core.FetchCore.sample): grip at GRIP_HOME exactly, gripper OPEN (closed = False,
   w = 0.10), block resting (z = 0.425) with x, y in home +- 0.15; targets x, y in home +- 0.15 and
   z in [0.425, 0.875] (on the table or lifted by U(0, 0.45)), one per target colour; for
   PickAndPlace2 the mission colour is free. The sampler's Euclidean exclusions (block >= 0.1 m
   from the grip in x, y and >= 0.1 m from every target in 3-D) are over-approximated by their
   inscribed boxes (Chebyshev distance >= 0.1/sqrt(2) resp. 0.1/sqrt(3)), so every real reset is a
   model reset (and still no episode starts solved, 0.0577 > 0.05).
2. Gripper command: open sets closed = False, close sets it True, moves keep it (deterministic
   variant; the stochastic open replacement is not modelled, as the paper verifies deterministic
   dynamics).
3. Grip motion: a move along axis i with sign s displaces the grip by s*d, d in [D_LO, D_HI]
   (measured: 0.0154 m first move from rest, 0.0166 m steady, grip_step.json; reversals and coasting
   widen it, see TOL), unless the grip ends within TOL_BOUND of the workspace bound in that
   direction (the mocap target is clipped); the other axes move by at most E_OFF. Open / close move
   every axis by at most E_IDLE (coast after a run of moves). The grip stays within the workspace
   (core.WORKSPACE_LOW/HIGH) +- TOL_BOUND.
4. Fingers: while closed, the gap w never grows by more than EPS_W per step; while open, it never
   shrinks by more than EPS_W; 0 <= w <= 0.1.
5. block_held is geometric, exactly as envs/fetch/core.py: closed and |b - g| <= 0.02 on each axis
   and 0.04 <= w <= 0.06.
6. Carry: if held at t and the gripper stays closed, the block moves with the grip: |(b' - b) -
   (g' - g)| <= E_CARRY on each axis.
7. Free block (not held at t, or released by open): it never rises by more than EPS_RISE (gravity; no
   upward force without a grasp), never sinks below the table (z >= 0.425 - EPS_TABLE), and moves
   in x, y by at most E_REST unless the grip is within PUSH_ZONE of it on each axis (then the open
   or closing fingers can push it, by at most PUSH_MAX per axis). A released block in the air falls
   by at least FALL_MIN per step until it is within EPS_TABLE of the table, unless the grip is in
   the push zone (it may rest on a finger): it lands within a few steps (0.45 m in about 8).
8. Success (the task goal formula) terminates the episode; a terminated episode is frozen, so
   g_{H-1} holds iff the goal was reached within the horizon. Truncation (100 actions) is above H.
9. Velocity predicates (grip_vel, block_vel) are free within +-V_MAX: formulas over velocities are
   verified against every velocity (sound for universal specs, weak for existential ones).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import z3

from envs.fetch import core as C
from envs.fetch import model as FM
from envs.fetch.schema import ACTIONS, CLOSE, OPEN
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
    "EPS_W": 0.004,  # finger gap moving against the command (measured max 0.0030)
    "E_CARRY": 0.01,  # held block vs grip displacement, per axis (measured max 0.0067)
    "EPS_RISE": 0.004,  # free block rising above max(z, table) (bounce after impact; measured max 0.0024)
    "E_RELEASE": 0.008,  # released block (open while held) rising (measured max 0.0051)
    "EPS_TABLE": 0.002,  # block within this of its resting height counts as on the table
    "SINK": 0.025,  # block centre below its resting height on impact (soft contact; measured 0.016)
    "E_REST": 0.001,  # block on the table sliding outside the push zone (measured 1e-7)
    "E_FLY": 0.025,  # airborne free block drifting in x, y outside the push zone (measured max 0.0132)
    "PUSH_ZONE": 0.08,  # grip-block offset per axis within which the fingers can touch the block
    "PUSH_MAX": 0.06,  # free block displacement per axis in the push zone (measured max 0.041)
    "FALL_MIN": 0.0,  # minimum fall per step of a free airborne block outside the push zone (see the test)
    "V_MAX": 5.0,  # |velocity| bound (m/s); 0.45 m free fall ends at 3 m/s
}
HOME = [float(x) for x in FM.GRIP_HOME]
LOW = [float(x) for x in C.WORKSPACE_LOW]
HIGH = [float(x) for x in C.WORKSPACE_HIGH]
REST_Z = C.BLOCK_REST_Z
W_OPEN = 2 * C.FINGER_OPEN_CTRL
TASK_W = 4  # bits of the task variable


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
            c += [s.b[i] >= 0, s.b[i] <= R(1.6)]
            c += [rabs(s.gv[i]) <= R(self.tol["V_MAX"]), rabs(s.bv[i]) <= R(self.tol["V_MAX"])]
        c += [s.b[2] >= R(REST_Z - self.tol["SINK"]), s.w >= 0, s.w <= R(W_OPEN + 0.001)]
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
        bt = C.MIN_BLOCK_TARGET_DIST / math.sqrt(3)  # inscribed cube of the excluded ball
        for tg in self.targets:
            c.append(z3.Or([rabs(s0.b[i] - tg[i]) >= R(bt) for i in range(3)]))
        return c

    def _transitions(self) -> list:
        out = []
        for t in range(self.H - 1):
            s, n = self.states[t], self.states[t + 1]
            frozen = [n.g[i] == s.g[i] for i in range(3)] + [n.b[i] == s.b[i] for i in range(3)]
            frozen += [n.w == s.w, n.closed == s.closed]
            out.append(z3.Implies(s.done, z3.And(frozen)))
            out.append(z3.Implies(z3.Not(s.done), z3.And(self.step_constraints(s, self.actions[t], n))))
            out.append(n.done == z3.Or(s.done, self.goal_at[t + 1]))
        return out

    def step_constraints(self, s: FetchStep, a, n: FetchStep) -> list:
        """s --a--> n for a live (not terminated) episode: assumptions 2-7."""
        T = self.tol
        act = lambda k: a == z3.BitVecVal(k, 3)  # noqa: E731
        c = [n.closed == z3.If(act(OPEN), False, z3.If(act(CLOSE), True, s.closed))]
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
        # block
        db = [n.b[i] - s.b[i] for i in range(3)]
        carried = z3.And(s.held, n.closed)
        released = z3.And(s.held, z3.Not(n.closed))
        c.append(z3.Implies(carried, z3.And([rabs(db[i] - dg[i]) <= R(T["E_CARRY"]) for i in range(3)])))
        zone = R(T["PUSH_ZONE"])
        in_zone = z3.Or(z3.And([rabs(s.b[i] - s.g[i]) <= zone for i in range(3)]),
                        z3.And([rabs(n.b[i] - n.g[i]) <= zone for i in range(3)]))
        free = z3.Not(carried)
        near_table = lambda x: x <= R(REST_Z + T["EPS_TABLE"])  # noqa: E731  (sunk in on impact counts too)
        on_table = z3.And(near_table(s.b[2]), near_table(n.b[2]))
        # gravity: a free block rises only by bouncing back up to the table or while fingers touch it
        top = z3.If(s.b[2] > R(REST_Z), s.b[2], R(REST_Z - T["EPS_RISE"] + T["EPS_TABLE"]))
        rise = z3.If(in_zone, R(T["PUSH_MAX"]), z3.If(released, R(T["E_RELEASE"]), R(T["EPS_RISE"])))
        c.append(z3.Implies(free, n.b[2] <= top + rise))
        slide = z3.If(in_zone, R(T["PUSH_MAX"]), z3.If(on_table, R(T["E_REST"]), R(T["E_FLY"])))
        c += [z3.Implies(free, rabs(db[i]) <= slide) for i in range(2)]
        c.append(z3.Implies(free, rabs(db[2]) <= R(T["V_MAX"] * C.DT)))
        airborne = s.b[2] > R(REST_Z + T["EPS_TABLE"])
        c.append(z3.Implies(z3.And(free, z3.Not(s.held), airborne, z3.Not(in_zone)),
                            z3.Or(db[2] <= R(-T["FALL_MIN"]), near_table(n.b[2]))))
        return c

    # -- decoding ------------------------------------------------------------------------------
    def facts(self) -> dict:
        return {"family": "fetch", "task_space": self.space.name, "horizon": self.H,
                "dynamics": "over-approximating abstraction of envs/fetch (linear real arithmetic): measured grip "
                            "displacement intervals, persistent open/close, geometric grasp, carry, gravity for a "
                            "free block, workspace bounds; an episode freezes once the task goal holds",
                "tolerances": dict(self.tol), "reset": (__doc__ or "").split("Assumptions")[1].split("2.")[0].strip()}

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

    def violations(self, pre: dict, action: int, post: dict) -> list[str]:
        """Rules of `s --action--> n` (assumptions 2-7) that the concrete step breaks (text)."""
        s, n = self.m.states
        sub = _concrete(s, pre) + _concrete(n, post) + [(self.m.actions[0], z3.BitVecVal(int(action), 3))]
        out = []
        for rule in self.rules:
            v = z3.simplify(z3.substitute(rule, *sub))
            if not z3.is_true(v):
                out.append(str(rule))
        return out

    def state_violations(self, p: dict) -> list[str]:
        """Bounds and the block_held definition on one concrete state."""
        s = self.m.states[0]
        sub = _concrete(s, p)
        rules = [c for c in self.m.state_bounds(s) if not any(z3.eq(x, y) for x in s.gv + s.bv
                                                                for y in [c])]
        rules = [r for r in rules if not any(str(v) in str(r) for v in s.gv + s.bv)]
        rules.append(s.held == self.m.held_expr(s))
        return [str(r) for r in rules if not z3.is_true(z3.simplify(z3.substitute(r, *sub)))]
