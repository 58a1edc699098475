"""Kernels per step: how many device kernels one step of each bench workload launches, counted in
XLA's optimised HLO, and which source line each comes from.

    python -m experiments.bench.kernels out=DIR [tasks=lockedroom,doorkey] [log2s=10]
        [workloads=ours,ours+mrbt,xminigrid,navix] [steps=256] [repeats=3]

At small batches a GPU step costs about the same per kernel whatever the kernel's work
(docs/performance.md, "Environments on one GPU"), so this count predicts the rate there and says
what to fuse next. The workloads are experiments.bench's (`experiments.bench.suite.make_rollout`,
auto-reset on). Counting: in the body of the rollout's scan loop (the largest while loop of the
entry computation or of one it calls) every instruction that launches work counts one; parameters, constants,
tuples, element reads and bitcasts count nothing; a nested while counts its body and condition
once (one pass) plus itself, a conditional its largest branch plus itself, a call its callee.
The program counted is the one experiments.bench compiles and times (its carry donated), and each
row is timed as there (best of `repeats` calls after a first call). On a CPU the counts are
XLA:CPU's fusions, which differ from a GPU's (threefry hashes run as loops there): compare them only
between code versions on the same backend.

Writes <out>/kernels.json (per task, workload and batch: kernels per step, steps/s, us per step,
and the kernels grouped by HLO op, JAX op and source line) and <out>/kernels.md.
"""

from __future__ import annotations

import collections
import json
import os
import re
from pathlib import Path

import jax

from experiments.bench.env import device_description
from mrbt_jax.cli import UsageError, key_values, parse_choice, parse_int, parse_int_list, parse_list, parse_path, run

WORKLOADS = ("ours", "ours+mrbt", "xminigrid", "navix")
TASKS = ("doorkey", "lockedroom")
#: HLO instructions that launch nothing
FREE_OPS = frozenset({"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "opt-barrier",
                      "after-all", "partition-id", "replica-id", "add-dependency"})
_HEADER = re.compile(r"^(ENTRY\s+)?%?([\w.\-]+)\s.*\{\s*$")
_CALLED = re.compile(r"\b(?:calls|body|condition|to_apply|true_computation|false_computation)=%?([\w.\-]+)")
_BRANCHES = re.compile(r"branch_computations=\{([^}]*)\}")
_SECTIONS = ("FileNames", "FunctionNames", "FileLocations", "StackFrames")


def _op_of(rhs: str) -> str:
    """The opcode of an instruction's right-hand side `TYPE op(operands), attributes`."""
    rhs = rhs.strip()
    if rhs.startswith("("):  # a tuple type: skip to its closing parenthesis
        depth = 0
        for i, ch in enumerate(rhs):
            depth += (ch == "(") - (ch == ")")
            if depth == 0:
                break
        rhs = rhs[i + 1:].strip()
    else:
        rhs = rhs.split(" ", 1)[1] if " " in rhs else ""
    return rhs.split("(", 1)[0].strip()


def parse_hlo(text: str):
    """(computations, entry name): computations maps each name to its instructions, each a dict
    with name, op, called (computation names), kind (a fusion's kind), jax_op (the last part of
    its op_name metadata) and frame (its stack_frame_id, or None)."""
    comps, current, entry = {}, None, None
    for line in text.splitlines():
        if not line.startswith(" "):
            m = _HEADER.match(line)
            if m:
                current = m.group(2)
                comps[current] = []
                entry = current if m.group(1) else entry
                continue
            if line.startswith("}"):
                current = None
            continue
        if current is None or "=" not in line:
            continue
        body = line.strip()
        body = body[5:] if body.startswith("ROOT ") else body
        name, rhs = body.split("=", 1)
        called = _CALLED.findall(rhs)
        for m in _BRANCHES.finditer(rhs):
            called += [c.strip().lstrip("%") for c in m.group(1).split(",")]
        op_name = re.search(r'op_name="([^"]*)"', rhs)
        kind = re.search(r"\bkind=(\w+)", rhs)
        frame = re.search(r"\bstack_frame_id=(\d+)", rhs)
        comps[current].append({
            "name": name.strip().lstrip("%"), "op": _op_of(rhs), "called": called,
            "kind": kind.group(1) if kind else "",
            "jax_op": op_name.group(1).rsplit("/", 1)[-1] if op_name else "",
            "frame": int(frame.group(1)) if frame else None})
    if entry is None:
        raise ValueError("no ENTRY computation in the HLO text")
    return comps, entry


def source_lines(text: str):
    """A function frame id -> 'file.py:line < caller.py:line < ...' (innermost first, at most
    four frames), from the HLO module's stack-frame tables; '' where unknown."""
    tables = {s: {} for s in _SECTIONS}
    section = None
    for line in text.splitlines():
        if line in _SECTIONS:
            section = line
            continue
        m = re.match(r"^(\d+) (.*)$", line)
        if section is None or not m:
            if line.strip():
                section = None
            continue
        i, rest = int(m.group(1)), m.group(2)
        if section in ("FileNames", "FunctionNames"):
            tables[section][i] = rest.strip('"')
        else:
            tables[section][i] = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", rest)}
    files, locations, frames = tables["FileNames"], tables["FileLocations"], tables["StackFrames"]

    def where(frame):
        out = []
        while frame in frames and len(out) < 4:
            f = frames[frame]
            loc = locations.get(f.get("file_location_id"), {})
            out.append(f"{os.path.basename(files.get(loc.get('file_name_id'), '?'))}:{loc.get('line', '?')}")
            parent = f.get("parent_frame_id")
            if parent in (None, frame):
                break
            frame = parent
        return " < ".join(out)

    return where


def count_kernels(comps, name: str, inventory: collections.Counter, where=lambda frame: "") -> int:
    """Kernels one pass of computation `name` launches (module docstring); each counted instruction
    adds one to inventory[(op, jax_op, source)]."""
    total = 0
    for ins in comps.get(name, []):
        op = ins["op"]
        if op in FREE_OPS:
            continue
        if op == "while":
            total += 1 + sum(count_kernels(comps, c, inventory, where) for c in ins["called"] if c in comps)
        elif op == "conditional":
            branches = []
            for c in ins["called"]:
                sub = collections.Counter()
                branches.append((count_kernels(comps, c, sub, where), sub))
            most, sub = max(branches, key=lambda b: b[0]) if branches else (0, collections.Counter())
            inventory.update(sub)
            total += 1 + most
        elif op == "call":
            total += sum(count_kernels(comps, c, inventory, where) for c in ins["called"] if c in comps)
        else:
            total += 1
            label = op + (f"/{ins['kind']}" if ins["kind"] else "")
            inventory[(label, ins["jax_op"], where(ins["frame"]))] += 1
    return total


def scan_body(comps, entry: str) -> str:
    """The body of the largest while loop of the entry computation, or of a computation it calls
    (XLA:CPU wraps the loop in a call): the rollout's scan."""
    best, todo, seen = None, [entry], set()
    while todo:
        name = todo.pop()
        seen.add(name)
        for ins in comps.get(name, []):
            if ins["op"] == "while":
                for c in ins["called"]:
                    if c in comps and (best is None or len(comps[c]) > len(comps[best])):
                        best = c
            elif ins["op"] == "call":
                todo += [c for c in ins["called"] if c in comps and c not in seen]
    if best is None:
        raise ValueError(f"the entry computation {entry!r} has no while loop")
    return best


def kernels_per_step(hlo_text: str):
    """(kernels per scan step, Counter of (op, jax_op, source) -> kernels) of a compiled rollout."""
    comps, entry = parse_hlo(hlo_text)
    inventory = collections.Counter()
    return count_kernels(comps, scan_body(comps, entry), inventory, source_lines(hlo_text)), inventory


def measure(workload: str, task: str, n: int, steps: int, repeats: int) -> dict:
    """Kernels per step of the program experiments.bench times (the same compile), and its time."""
    from experiments.bench.suite import compile_rollout, make_rollout, time_call

    carry, compiled, _, compile_s = compile_rollout(make_rollout(workload, task, n, steps, autoreset=True))
    count, inventory = kernels_per_step(compiled.as_text())
    _, _, times, _ = time_call(compiled, carry, jax.random.PRNGKey(1), repeats)
    best = min(times)
    return {"task": task, "workload": workload, "envs": n, "steps": steps, "kernels_per_step": count,
            "steps_per_s": n * steps / best, "us_per_step": 1e6 * best / steps, "compile_s": compile_s,
            "kernels": [{"op": op, "jax_op": jop, "source": src, "count": c}
                        for (op, jop, src), c in inventory.most_common()]}


def to_markdown(res) -> str:
    dev = res["device"]
    lines = [f"# Kernels per step ({dev['backend']}: {dev['device']}, jax {dev['jax']})", "",
             f"Command: `{res['command']}`", "",
             "| task | workload | envs | kernels / step | us / step | steps/s |", "|---|---|---:|---:|---:|---:|"]
    for r in res["rows"]:
        lines.append(f"| {r['task']} | {r['workload']} | {r['envs']} | {r['kernels_per_step']} | "
                     f"{r['us_per_step']:.1f} | {r['steps_per_s']:.3g} |")
    for r in res["rows"]:
        lines += ["", f"## {r['task']} {r['workload']}, {r['envs']} envs", "",
                  "| kernels | HLO op | JAX op | source |", "|---:|---|---|---|"]
        lines += [f"| {k['count']} | {k['op']} | {k['jax_op']} | {k['source']} |" for k in r["kernels"]]
    return "\n".join(lines) + "\n"


KEYS = ("out", "tasks", "log2s", "workloads", "steps", "repeats")


def main(argv=None):
    argv = list(os.sys.argv[1:] if argv is None else argv)
    a = key_values(argv, KEYS, required=("out",))
    parse_path("out", a["out"])
    tasks = [parse_choice("tasks", t, TASKS) for t in parse_list(a.get("tasks", "lockedroom,doorkey"))]
    workloads = [parse_choice("workloads", w, WORKLOADS) for w in parse_list(a.get("workloads", ",".join(WORKLOADS)))]
    log2s = parse_int_list("log2s", a.get("log2s", "10"))
    if not tasks or not workloads or not log2s or any(not 0 <= x <= 24 for x in log2s):
        raise UsageError("tasks, workloads and log2s must be non-empty, log2s in 0..24")
    steps = parse_int("steps", a.get("steps", "256"), minimum=1)
    repeats = parse_int("repeats", a.get("repeats", "3"), minimum=1)
    out = Path(a["out"])
    out.mkdir(parents=True, exist_ok=True)
    res = {"device": device_description(), "command": "python -m experiments.bench.kernels " + " ".join(argv),
           "xla_flags": os.environ.get("XLA_FLAGS", ""), "rows": [], "skipped": []}
    for task in tasks:
        for log2 in log2s:
            for workload in workloads:
                try:
                    row = measure(workload, task, 1 << log2, steps, repeats)
                except ImportError as e:  # a peer library that is not installed
                    print(f"skipped {workload}: {e}", flush=True)
                    res["skipped"].append({"task": task, "workload": workload, "envs": 1 << log2, "why": str(e)})
                    continue
                res["rows"].append(row)
                print(f"{task} {workload} 2^{log2}: {row['kernels_per_step']} kernels/step, "
                      f"{row['us_per_step']:.1f} us/step, {row['steps_per_s']:.3e} steps/s", flush=True)
                (out / "kernels.json").write_text(json.dumps(res, indent=1))
    (out / "kernels.json").write_text(json.dumps(res, indent=1))
    (out / "kernels.md").write_text(to_markdown(res))


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
