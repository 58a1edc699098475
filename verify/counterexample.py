"""Decoding Z3 models into trajectories: per-step predicate values, labels, text grid frames,
and the debug prompt text that the LLM loop feeds back."""

from __future__ import annotations

from typing import Sequence

import z3

from envs.minigrid import schema as mg
from mrbt_jax.schema import SENTINEL
from verify import minigrid_model as mm

SPEC_TITLES = {
    "completion_correctness": "completion correctness",
    "completion_nontriviality": "completion non-triviality",
    "proximity_correctness": "object proximity correctness",
    "proximity_nontriviality": "object proximity non-triviality",
    "maximal_reward": "non-regressive maximal reward",
    "mask_liveness": "mask liveness",
    "subtask_order": "subtask order",
    "mask_traps": "mask trap freedom",
    "mask_progress": "navigation mask progress",
}

SPEC_MEANING = {
    "completion_correctness": "whenever the task goal holds at the last step H-1, the completion formula psi must "
                              "have been true at some step of the trajectory",
    "completion_nontriviality": "there must be N distinct initial states/tasks with a trajectory on which psi is "
                                "never true (psi must not be trivially true)",
    "proximity_correctness": "whenever psi switches from false at step t to true at step t+1, the proximity formula "
                             "phi must be true at step t (the agent is at the subtask object just before completing "
                             "it)",
    "proximity_nontriviality": "there must be N distinct initial states/tasks with a trajectory on which phi is never "
                               "true (phi must not be trivially true)",
    "maximal_reward": "there must be N distinct initial states/tasks with a trajectory that completes the task by the "
                      "last step H-1 while every completion formula, once true, stays true at the next step "
                      "(non-regressive subtasks, so the MRBT can pay its maximal reward)",
    "mask_liveness": "there must be N distinct initial states/tasks with a trajectory that takes only the actions "
                     "the MRBT's masks allow (the navigation mask while phi is false, the interaction mask while phi "
                     "is true, for the subtask the tree ticks: the first one whose psi is false) on which this subtask "
                     "is ticked and its completion formula psi turns true",
    "subtask_order": "there must be N distinct initial states/tasks with a trajectory that takes only the actions the "
                     "MRBT's masks allow and completes the task by the last step H-1 (the subtasks, in their order, "
                     "can be executed one after another)",
    "mask_traps": "from every state that an agent reaches from the checked reset states by taking only the actions "
                  "the MRBT's masks allow, some mask-obeying path must still reach the task goal (no state where "
                  "the masks leave the agent stuck)",
    "mask_progress": "from every state in which the subtask is the one the MRBT ticks and its proximity formula phi "
                     "is false, some action of the navigation mask must bring phi closer (make it true, or reduce "
                     "how far its comparisons are from holding)",
}

ACTION_NAMES = mg.ACTIONS


def _val(model: z3.ModelRef, e) -> int | bool:
    v = model.eval(e, model_completion=True)
    if z3.is_true(v):
        return True
    if z3.is_false(v):
        return False
    x = v.as_long()
    if z3.is_bv(e) and x >= 1 << (e.size() - 1) and e.size() > 3:
        x -= 1 << e.size()
    return x


def _nested(model, v):
    if isinstance(v, (list, tuple)):
        return [_nested(model, x) for x in v]
    return _val(model, v)


def decode_predicates(m: mm.MiniGridModel, model: z3.ModelRef, t: int) -> dict:
    view = m.views[t]
    return {p.name: _nested(model, view.pred(p.name)) for p in m.space.schema.predicates}


def decode_trajectory(m: mm.MiniGridModel, model: z3.ModelRef, labels: dict[str, Sequence] | None = None) -> dict:
    """The whole witness: task, reset parameters, actions, per-step state, predicates, labels, frames."""
    if hasattr(m, "decode_trajectory"):  # non-grid models (Fetch) decode themselves
        return m.decode_trajectory(model, labels)
    space = m.space
    task = {}
    for v, term in m.task_vars.items():
        i = _val(model, term)
        dom = space.schema.domain(space.task_vars[v]).values
        task[v] = dom[i] if 0 <= i < len(dom) else i
    walls = m.wall_grid(model)
    steps, frames = [], []
    for t in range(m.H):
        st = _state(m, model, t)
        preds = decode_predicates(m, model, t)
        row = {"t": t, "state": st, "predicates": preds, "goal": bool(_val(model, m.goal_at[t]))}
        if t < m.H - 1:
            row["action"] = ACTION_NAMES[_val(model, m.actions[t])]
        if labels:
            row["labels"] = {name: bool(_val(model, terms[t])) for name, terms in labels.items()}
        steps.append(row)
        frames.append(render_frame(m, walls, st))
    static = {str(v): _val(model, v) for v in m.static}
    wall_cells = [[x, y] for y in range(m.size) for x in range(m.size) if walls[y][x]]
    return {"task_space": space.name, "size": m.size, "horizon": m.H, "task": task, "reset": static,
            "walls": wall_cells,
            "actions": [s["action"] for s in steps[:-1]], "steps": steps, "frames": frames}


def _state(m: mm.MiniGridModel, model, t: int) -> dict:
    s = m.states[t]
    doors = []
    for j, d in enumerate(m.doors):
        doors.append({"pos": [_val(model, d.x), _val(model, d.y)], "color": mg.COLORS[_val(model, d.color)],
                      "state": mg.DOOR_STATES[_val(model, s.door[j])]})
    out = {"agent_pos": [_val(model, s.ax), _val(model, s.ay)], "agent_dir": _val(model, s.dir),
           "doors": doors, "done": bool(_val(model, s.done))}
    if m.key_color is not None:
        out["key"] = {"pos": [_val(model, s.kx), _val(model, s.ky)], "color": mg.COLORS[_val(model, m.key_color)],
                      "carried": bool(_val(model, s.carried)), "in_box": bool(_val(model, s.inbox))}
    if m.boxes:
        out["boxes"] = [{"pos": [b.x, b.y], "color": mg.COLORS[b.color], "present": bool(_val(model, s.box[i]))}
                        for i, b in enumerate(m.boxes)]
    if m.goal is not None:
        out["goal"] = [_val(model, m.goal[0]), _val(model, m.goal[1])]
    return out


AGENT_CHARS = (">", "v", "<", "^")


def render_frame(m: mm.MiniGridModel, walls: list[list[bool]], st: dict) -> str:
    """Text grid, two characters per cell: '##' wall, 'D'/'L'/'_' + colour initial for a
    closed/locked/open door, 'K'+c key, 'B'+c box, 'G ' goal, '>>' 'vv' '<<' '^^' agent,
    ' .' empty. The agent's line notes what it carries."""
    n = m.size
    grid = [[" ." for _ in range(n)] for _ in range(n)]
    for y in range(n):
        for x in range(n):
            if walls[y][x]:
                grid[y][x] = "##"
    if "goal" in st:
        gx, gy = st["goal"]
        grid[gy][gx] = "G "
    for b in st.get("boxes", []):
        if b["present"]:
            grid[b["pos"][1]][b["pos"][0]] = "B" + b["color"][0]
    for d in st["doors"]:
        ch = {"open": "_", "closed": "D", "locked": "L"}[d["state"]]
        grid[d["pos"][1]][d["pos"][0]] = ch + d["color"][0]
    k = st.get("key")
    if k and not k["carried"] and not k["in_box"]:
        grid[k["pos"][1]][k["pos"][0]] = "K" + k["color"][0]
    ax, ay = st["agent_pos"]
    grid[ay][ax] = AGENT_CHARS[st["agent_dir"]] * 2
    carry = f"carrying {k['color']} key" if k and k["carried"] else "carrying nothing"
    return "\n".join("".join(r) for r in grid) + f"\n(agent at {ax},{ay} facing {'ESWN'[st['agent_dir']]}, {carry})"


def _fmt(v) -> str:
    if isinstance(v, list):
        return "(" + ",".join(_fmt(x) for x in v) + ")"
    if isinstance(v, bool):
        return "T" if v else "F"
    return str(v)


def _fmt_pred(space, name: str, v) -> str:
    p = space.schema.predicate(name)
    if p.dims and isinstance(p.dims[0], str):  # colour-indexed: list only the present entries
        dom = space.schema.domain(p.dims[0]).values
        items = [f"{dom[i]}:{_fmt(x)}" for i, x in enumerate(v)
                 if not (x == SENTINEL or (isinstance(x, list) and all(y == SENTINEL for y in x)))]
        return "{" + " ".join(items) + "}" if items else "all -1"
    return _fmt(v)


def trajectory_table(traj: dict, space, preds: Sequence[str], labels: Sequence[str]) -> str:
    lines = []
    for s in traj["steps"]:
        cells = [f"t={s['t']:2d}"]
        cells += [f"{n}={_fmt_pred(space, n, s['predicates'][n])}" for n in preds]
        cells += [f"{n}={_fmt(s['labels'][n])}" for n in labels if "labels" in s]
        cells.append(f"goal={_fmt(s['goal'])}")
        if "action" in s:
            cells.append(f"-> {s['action']}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def debug_prompt(spec: str, subtask: int | None, subtask_name: str | None, formulas: dict[str, str],
                 what_happened: str, traj: dict | None, space, preds: Sequence[str], labels: Sequence[str],
                 focus_steps: Sequence[int] = ()) -> str:
    """Text for the LLM: which formula, which specification, what happened, the trajectory."""
    title = SPEC_TITLES[spec]
    who = f" for subtask {subtask} ({subtask_name!r})" if subtask is not None else ""
    out = [f"Verification failed: the {title} specification does not hold{who}.", ""]
    out += [f"{k}: {v}" for k, v in formulas.items()]
    out += ["", f"The specification requires: {SPEC_MEANING[spec]}.", f"What happened: {what_happened}"]
    if traj is not None:
        grid = "size" in traj  # MiniGrid witnesses carry the grid size; Fetch ones a one-line state
        task = ", ".join(f"{k}={v}" for k, v in traj["task"].items()) or "(no task variables)"
        out += ["", f"Counterexample task: {task}; horizon H={traj['horizon']}.",
                "Per-step predicate values (-1 = missing or occluded) and formula values:" if grid
                else "Per-step predicate values (metres) and formula values:",
                trajectory_table(traj, space, preds, labels)]
        shown = sorted({0, *[t for t in focus_steps if 0 <= t < len(traj["frames"])]})
        for t in shown:
            out += ["", f"{'Grid' if grid else 'State'} at step {t}:", traj["frames"][t]]
    return "\n".join(out)
