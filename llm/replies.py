"""Reading model replies without executing them.

A reply is text. We look for one JSON object in it (bare, or inside a ```json fence), then check
each stage's fields: formulas go through the foundation's `parse_formula` (an `ast` whitelist,
never evaluated), names are checked against the task space's schema and actions, lists against
their bounds. Every problem is collected into a `ReplyError` whose messages are written for the
model: the pipeline sends them back as a correction request.
"""

from __future__ import annotations

import json
import re

from mrbt_jax.logic import FormulaError, ir, parse_formula
from mrbt_jax.logic.ir import predicates_used
from mrbt_jax.schema import TaskSpace

MAX_REPLY_CHARS = 100_000
MAX_NAME_CHARS = 80
MAX_DESCRIPTION_CHARS = 500

_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_-]*)[ \t]*\n(.*?)```", re.DOTALL)


class ReplyError(ValueError):
    """A reply the pipeline cannot use; `problems` are sentences for a correction request."""

    def __init__(self, stage: str, problems: list[str]):
        self.stage = stage
        self.problems = list(problems)
        super().__init__(f"{stage} reply rejected: " + "; ".join(self.problems))


def extract_json(text: str, finish_reason: str | None = None) -> dict:
    """The first JSON object of a reply; ReplyError('json', ...) when there is none."""
    cut = " (the reply was cut off: finish_reason=length; answer more briefly)" if finish_reason == "length" else ""
    if not isinstance(text, str) or not text.strip():
        raise ReplyError("json", ["the reply was empty; answer with one JSON object" + cut])
    if len(text) > MAX_REPLY_CHARS:
        raise ReplyError("json", [f"the reply is {len(text)} characters long; answer with one short JSON object"])
    candidates = [m.group(2) for m in _FENCE.finditer(text)] + [text]
    first_error = None
    for cand in candidates:
        cand = cand.strip()
        try:
            value = json.loads(cand)
        except json.JSONDecodeError as e:
            value, err = _scan_for_object(cand)
            first_error = first_error or err or e
        if isinstance(value, dict):
            return value
        if value is not None and first_error is None:
            first_error = f"the reply's JSON is a {type(value).__name__}, not an object"
    if isinstance(first_error, str):  # valid JSON, but not an object
        raise ReplyError("json", [first_error + "; answer with one JSON object" + cut])
    if "{" not in text:
        raise ReplyError("json", ["no JSON object found in the reply; answer with one JSON object and no prose" + cut])
    if isinstance(first_error, json.JSONDecodeError):
        msg = f"the JSON object is malformed or incomplete: {first_error.msg} at line {first_error.lineno} " \
              f"column {first_error.colno}"
    else:
        msg = str(first_error or "no complete JSON object found in the reply")
    raise ReplyError("json", [msg + cut])


def _scan_for_object(text: str):
    """The first decodable JSON object starting at some '{' of `text`, else (None, first error)."""
    dec = json.JSONDecoder()
    first_err = None
    for i, ch in enumerate(text):
        if ch != "{":
            continue
        try:
            value, _ = dec.raw_decode(text, i)
        except json.JSONDecodeError as e:
            first_err = first_err or e
            continue
        if isinstance(value, dict):
            return value, None
    return None, first_err


def _check_keys(obj: dict, expected: tuple[str, ...], problems: list[str]) -> None:
    missing = [k for k in expected if k not in obj]
    extra = [k for k in obj if k not in expected]
    if missing:
        problems.append("missing key" + ("s " if len(missing) > 1 else " ") + ", ".join(repr(k) for k in missing))
    if extra:
        problems.append("unexpected key" + ("s " if len(extra) > 1 else " ") + ", ".join(repr(k) for k in extra[:10])
                        + f"; the object must have exactly the key(s) {', '.join(repr(k) for k in expected)}")


# -- stages ----------------------------------------------------------------------------------------
def parse_subtasks(text: str, max_subtasks: int, finish_reason: str | None = None) -> list[tuple[str, str]]:
    """[(name, description)] of the subtask list reply."""
    obj = _object("subtasks", text, finish_reason)
    problems: list[str] = []
    _check_keys(obj, ("subtasks",), problems)
    items = obj.get("subtasks")
    out: list[tuple[str, str]] = []
    if "subtasks" in obj:
        if not isinstance(items, list):
            problems.append(f"'subtasks' must be a list, got {_json_type(items)}")
        elif not 1 <= len(items) <= max_subtasks:
            problems.append(f"'subtasks' has {len(items)} entries; give between 1 and {max_subtasks}")
        else:
            seen = set()
            for i, item in enumerate(items):
                where = f"subtasks[{i}]"
                if not isinstance(item, dict):
                    problems.append(f"{where} must be an object with 'name' and 'description', got {_json_type(item)}")
                    continue
                name, desc = item.get("name"), item.get("description", "")
                bad = [k for k in item if k not in ("name", "description")]
                if bad:
                    problems.append(f"{where} has unexpected key(s) {', '.join(repr(k) for k in bad)}")
                if not isinstance(name, str) or not name.strip():
                    problems.append(f"{where}.name must be a non-empty string")
                    continue
                name = " ".join(name.split())
                if len(name) > MAX_NAME_CHARS:
                    problems.append(f"{where}.name is longer than {MAX_NAME_CHARS} characters")
                if name.lower() in seen:
                    problems.append(f"{where}.name {name!r} repeats an earlier subtask name")
                seen.add(name.lower())
                if not isinstance(desc, str):
                    problems.append(f"{where}.description must be a string, got {_json_type(desc)}")
                    desc = ""
                elif len(desc) > MAX_DESCRIPTION_CHARS:
                    problems.append(f"{where}.description is longer than {MAX_DESCRIPTION_CHARS} characters")
                out.append((name, " ".join(desc.split())))
    if problems:
        raise ReplyError("subtasks", problems)
    return out


def parse_formula_reply(text: str, field: str, space: TaskSpace, require_task_vars: bool = True,
                        finish_reason: str | None = None) -> str:
    """The validated formula text of a completion or proximity reply."""
    obj = _object(field, text, finish_reason)
    problems: list[str] = []
    _check_keys(obj, (field,), problems)
    source = obj.get(field)
    if field in obj:
        problems += formula_problems(source, field, space, require_task_vars)
    if problems:
        raise ReplyError(field, problems)
    return " ".join(source.split())


def formula_problems(source, field: str, space: TaskSpace, require_task_vars: bool = True) -> list[str]:
    if not isinstance(source, str):
        return [f"'{field}' must be a string holding one formula, got {_json_type(source)}"]
    try:
        formula = parse_formula(source, space)
    except FormulaError as e:
        return [f"the {field} formula is not valid: {e.render()}"]
    problems = []
    if not predicates_used(formula.expr):
        problems.append(f"the {field} formula reads no state predicate, so it is constant; it must depend on the state")
    fixed = _fixed_objects(formula.expr, space) if require_task_vars else []
    if fixed:
        dom = space.schema.domain(fixed[0].type.domain)
        tv = ", ".join(f"task.{v}" for v, d in space.task_vars.items() if d == dom.name)
        names = ", ".join(sorted({dom.values[c.value].upper() for c in fixed}))
        problems.append(f"the {field} formula names a fixed {dom.name} ({names}); name the task's objects through "
                        f"the task variables ({tv}) so that it holds for every task of the task space")
    return problems


def _fixed_objects(e: ir.Expr, space: TaskSpace) -> list[ir.Const]:
    """Domain constants of a domain the task variables range over (e.g. GREEN where task.room_color
    exists): a formula naming one fixed object only works for some tasks of the space."""
    task_domains = set(space.task_vars.values())
    out = [e] if isinstance(e, ir.Const) and e.type.kind == "enum" and e.type.domain in task_domains else []
    for c in ir.children(e):
        out += _fixed_objects(c, space)
    return out


def parse_masks(text: str, space: TaskSpace, finish_reason: str | None = None) -> tuple[list[str], list[str]]:
    """(navigate_mask, interact_mask) as action-name lists in the task space's action order."""
    obj = _object("masks", text, finish_reason)
    problems: list[str] = []
    keys = ("navigate_mask", "interact_mask")
    _check_keys(obj, keys, problems)
    masks = []
    for key in keys:
        if key in obj:
            masks.append(_mask(obj[key], key, space, problems))
    if problems:
        raise ReplyError("masks", problems)
    return masks[0], masks[1]


def _mask(value, key: str, space: TaskSpace, problems: list[str]) -> list[str]:
    actions = space.actions
    valid = ", ".join(actions)
    if not isinstance(value, list):
        problems.append(f"'{key}' must be a list of action names ({valid}), got {_json_type(value)}")
        return []
    if value and all(isinstance(v, bool) or (isinstance(v, int) and v in (0, 1)) for v in value) \
            and not any(isinstance(v, str) for v in value):
        # a 0/1 vector over the action space, as in the paper's prompts
        if len(value) != len(actions):
            problems.append(f"'{key}' is a 0/1 vector of length {len(value)}, but there are {len(actions)} actions "
                            f"({valid}); give a list of action names instead")
            return []
        chosen = [a for a, v in zip(actions, value) if v]
        if not chosen:
            problems.append(f"'{key}' allows no action; allow at least one")
        return chosen
    if len(value) > len(actions):
        problems.append(f"'{key}' has {len(value)} entries, but there are only {len(actions)} actions ({valid})")
        return []
    names = []
    for i, v in enumerate(value):
        if not isinstance(v, str):
            problems.append(f"{key}[{i}] must be an action name, got {_json_type(v)}")
        elif v not in actions:
            import unicodedata

            from mrbt_jax.safe_yaml import quote

            # NFKC folds lookalikes (fullwidth letters) into the ASCII name they imitate
            low = unicodedata.normalize("NFKC", v).strip().lower()
            lookalike = " written with non-ASCII characters" if not v.isascii() else ""
            hint = f" (did you mean {low!r}{lookalike}?)" if low in actions else ""
            problems.append(f"{key}[{i}] is the unknown action {quote(v)}{hint}; valid actions: {valid}")
        elif v in names:
            problems.append(f"{key}[{i}] repeats the action {v!r}")
        else:
            names.append(v)
    if not value:
        problems.append(f"'{key}' is empty; allow at least one action")
    return sorted(names, key=actions.index)


def _object(stage: str, text: str, finish_reason: str | None) -> dict:
    try:
        return extract_json(text, finish_reason)
    except ReplyError as e:
        raise ReplyError(stage, e.problems) from None


def _json_type(v) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", int: "a number", float: "a number", str: "a string", list: "a list",
            dict: "an object"}.get(type(v), type(v).__name__)
