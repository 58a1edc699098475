"""MRBT spec files: the template's subtasks, formulas and masks, with provenance.

Format (YAML or JSON; `format: mrbt-spec/1`):

    format: mrbt-spec/1
    task_space: lockedroom            # a registered task space
    provenance:
      source: hand-written            # or: generated
      model: null                     # the LLM, required when generated
      date: 2026-12-13
      transcript: null                # path of the LLM transcript, if any
      verification_report: null       # path of the verifier's JSON report, if any
      notes: ""
    subtasks:                         # k >= 1, in order
      - name: open key-room door
        completion: <formula psi_i>   # the formula language of mrbt_jax.logic
        proximity: <formula phi_i>
        navigate_mask: [left, right, forward]   # eta^{i,1}, action names
        interact_mask: [left, right, toggle]    # eta^{i,2}

Loading validates everything against the task space and names the offending field.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
from pathlib import Path
from typing import Any, Mapping

import yaml

from mrbt_jax.logic import Formula, FormulaError, parse_formula
from mrbt_jax.safe_yaml import InputFileError, one_line, quote, read_data_file
from mrbt_jax.schema import TaskSpace, get_task_space

FORMAT = "mrbt-spec/1"
MAX_SUBTASKS = 16
SOURCES = ("hand-written", "generated")


class SpecError(ValueError):
    def __init__(self, field: str, message: str, origin: str | None = None):
        # one bounded line: the message may quote input (a huge or expanded value)
        message = one_line(message, 800)
        self.field, self.message, self.origin = field, message, origin
        where = f"{origin}: " if origin else ""
        super().__init__(f"{where}{field}: {message}")


@dataclasses.dataclass(frozen=True)
class Provenance:
    source: str = "hand-written"
    model: str | None = None
    date: str | None = None
    transcript: str | None = None
    verification_report: str | None = None
    notes: str = ""


@dataclasses.dataclass(frozen=True)
class SubtaskSpec:
    name: str
    completion: str
    proximity: str
    navigate_mask: tuple[str, ...]
    interact_mask: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Spec:
    task_space: str
    subtasks: tuple[SubtaskSpec, ...]
    provenance: Provenance = Provenance()

    @property
    def space(self) -> TaskSpace:
        return get_task_space(self.task_space)

    @property
    def k(self) -> int:
        return len(self.subtasks)

    def formulas(self) -> list[tuple[Formula, Formula]]:
        """(psi_i, phi_i) per subtask, parsed and type-checked."""
        ts = self.space
        return [(parse_formula(s.completion, ts), parse_formula(s.proximity, ts)) for s in self.subtasks]

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "task_space": self.task_space,
            "provenance": dataclasses.asdict(self.provenance),
            "subtasks": [
                {
                    "name": s.name,
                    "completion": s.completion,
                    "proximity": s.proximity,
                    "navigate_mask": list(s.navigate_mask),
                    "interact_mask": list(s.interact_mask),
                }
                for s in self.subtasks
            ],
        }


_TOP_KEYS = {"format", "task_space", "provenance", "subtasks"}
_SUBTASK_KEYS = {"name", "completion", "proximity", "navigate_mask", "interact_mask"}
_PROV_KEYS = {f.name for f in dataclasses.fields(Provenance)}


def _unknown(keys, allowed, field, origin):
    extra = sorted(set(keys) - allowed)
    if extra:
        raise SpecError(field or "spec", f"unknown key(s) {quote(extra)}; valid keys: {sorted(allowed)}", origin)


def _str(value, field, origin, allow_none=False) -> str | None:
    if value is None and allow_none:
        return None
    if isinstance(value, (_dt.date, _dt.datetime)):
        return value.isoformat()
    if not isinstance(value, str) or (not allow_none and not value.strip()):
        raise SpecError(field, f"expected a non-empty string, got {quote(value)}", origin)
    return value


def _mask(value, field, ts: TaskSpace, origin) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)):
        raise SpecError(field, f"expected a list of action names, got {quote(value)}", origin)
    if not value:
        raise SpecError(field, "an action mask must allow at least one action", origin)
    seen = []
    for j, a in enumerate(value):
        if a not in ts.actions:
            raise SpecError(f"{field}[{j}]", f"unknown action {quote(a)}{_lookalike_hint(a, ts.actions)}; "
                            f"valid actions: {', '.join(ts.actions)}", origin)
        if a in seen:
            raise SpecError(f"{field}[{j}]", f"action {a!r} listed twice", origin)
        seen.append(a)
    return tuple(seen)


def _lookalike_hint(name, valid) -> str:
    """For a name that is not valid as written but is after NFKC folding (fullwidth letters,
    ligatures): say so, since the two look the same in a terminal."""
    import unicodedata

    if not isinstance(name, str) or name.isascii():
        return ""
    folded = unicodedata.normalize("NFKC", name)
    bad = next(c for c in name if not c.isascii())
    same = f"; did you mean {folded!r}?" if folded in valid else ""
    return f" (non-ASCII character {bad!r} U+{ord(bad):04X}; names are ASCII{same})"


def _formula(value, field, ts, origin) -> str:
    text = _str(value, field, origin)
    try:
        parse_formula(text, ts)
    except FormulaError as e:
        raise SpecError(field, "invalid formula: " + e.one_line(), origin) from None
    return text


def spec_from_dict(data: Any, origin: str | None = None) -> Spec:
    if not isinstance(data, Mapping):
        raise SpecError("spec", f"expected a mapping at the top level, got {type(data).__name__}", origin)
    _unknown(data.keys(), _TOP_KEYS, "spec", origin)
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise SpecError("format", f"unsupported format {quote(fmt)}; this version reads {FORMAT!r}", origin)
    if "task_space" not in data:
        raise SpecError("task_space", "missing", origin)
    name = _str(data["task_space"], "task_space", origin)
    try:
        ts = get_task_space(name)
    except KeyError as e:
        raise SpecError("task_space", str(e.args[0]), origin) from None

    prov_raw = data.get("provenance", {}) or {}
    if not isinstance(prov_raw, Mapping):
        raise SpecError("provenance", "expected a mapping", origin)
    _unknown(prov_raw.keys(), _PROV_KEYS, "provenance", origin)
    prov_vals = {}
    for k in _PROV_KEYS:
        if k in prov_raw:
            prov_vals[k] = _str(prov_raw[k], f"provenance.{k}", origin, allow_none=True)
    prov = Provenance(**{k: v for k, v in prov_vals.items() if v is not None or k != "notes"})
    if prov.source not in SOURCES:
        raise SpecError("provenance.source", f"must be one of {SOURCES}, got {quote(prov.source)}", origin)
    if prov.source == "generated" and not prov.model:
        raise SpecError("provenance.model", "a generated spec must name the model that generated it", origin)

    subs = data.get("subtasks")
    if not isinstance(subs, list) or not subs:
        raise SpecError("subtasks", "expected a non-empty list of subtasks", origin)
    if len(subs) > MAX_SUBTASKS:
        raise SpecError("subtasks", f"{len(subs)} subtasks; at most {MAX_SUBTASKS} are allowed", origin)
    out = []
    for i, s in enumerate(subs):
        f = f"subtasks[{i}]"
        if not isinstance(s, Mapping):
            raise SpecError(f, "expected a mapping with keys " + ", ".join(sorted(_SUBTASK_KEYS)), origin)
        _unknown(s.keys(), _SUBTASK_KEYS, f, origin)
        for k in sorted(_SUBTASK_KEYS):
            if k not in s:
                raise SpecError(f"{f}.{k}", "missing", origin)
        sub_name = _str(s["name"], f"{f}.name", origin)
        # names identify subtasks in verification reports, traces and LLM feedback
        earlier = next((j for j, t in enumerate(out) if t.name.strip() == sub_name.strip()), None)
        if earlier is not None:
            raise SpecError(f"{f}.name", f"{quote(sub_name)} is also subtasks[{earlier}]'s name; names must differ",
                            origin)
        out.append(SubtaskSpec(
            name=sub_name,
            completion=_formula(s["completion"], f"{f}.completion", ts, origin),
            proximity=_formula(s["proximity"], f"{f}.proximity", ts, origin),
            navigate_mask=_mask(s["navigate_mask"], f"{f}.navigate_mask", ts, origin),
            interact_mask=_mask(s["interact_mask"], f"{f}.interact_mask", ts, origin),
        ))
    return Spec(name, tuple(out), prov)


def load_spec(source: str | Path | Mapping) -> Spec:
    """A spec from a YAML/JSON file path or an already-parsed mapping."""
    if isinstance(source, Mapping):
        return spec_from_dict(source)
    path = Path(source)
    if not path.exists():
        raise SpecError("spec", f"file not found: {path}")
    try:
        data = read_data_file(path, "spec file")
    except InputFileError as e:
        raise SpecError("spec", str(e)) from None
    return spec_from_dict(data, origin=str(path))


def save_spec(spec: Spec, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = spec.to_dict()
    if path.suffix == ".json":
        path.write_text(json.dumps(d, indent=2) + "\n")
    else:
        path.write_text(yaml.safe_dump(d, sort_keys=False, width=1000))
    return path

