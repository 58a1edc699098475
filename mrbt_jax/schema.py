"""Predicate schemas and task spaces: declared once per environment family.

A `Schema` names every predicate an MRBT formula may read, with its shape, element kind, range
and sentinel. The same declaration feeds the formula validator (mrbt_jax.logic), the JAX
labelling view of each environment, the Z3 variables of the symbolic models (verify/) and the
text that describes the state to an LLM (llm/). Nothing else may restate these facts.

Dimensions of a predicate are either a *domain name* (an enumeration such as "color", indexed by
task variables or domain constants) or an *int length* (indexed by integer literals, e.g. the
x/y components of a position).
"""

from __future__ import annotations

import dataclasses
from typing import Literal, Mapping, Sequence

Kind = Literal["bool", "int", "float", "enum"]
Dim = str | int

#: value of a predicate that is missing (object absent, carried) or occluded (agent on its cell)
SENTINEL = -1


@dataclasses.dataclass(frozen=True)
class Domain:
    """A finite enumeration; value i is the i-th name (e.g. color 0 == "red")."""

    name: str
    values: tuple[str, ...]

    def index(self, value: str) -> int:
        try:
            return self.values.index(value)
        except ValueError:
            raise KeyError(f"{value!r} is not a {self.name}; valid: {', '.join(self.values)}") from None


@dataclasses.dataclass(frozen=True)
class Predicate:
    """One named predicate of the state.

    kind: element kind. "enum" elements hold indices into `domain` (or the sentinel).
    dims: one entry per array dimension: a domain name or a fixed length.
    low/high: inclusive value range of valid (non-sentinel) elements, None if unbounded.
    sentinel: True if an element may equal SENTINEL (missing or occluded).
    """

    name: str
    kind: Kind
    dims: tuple[Dim, ...] = ()
    doc: str = ""
    low: float | None = None
    high: float | None = None
    sentinel: bool = False
    domain: str | None = None  # for kind == "enum": the value domain

    def __post_init__(self):
        if self.kind == "enum" and self.domain is None:
            raise ValueError(f"predicate {self.name}: enum predicates need a value domain")


@dataclasses.dataclass(frozen=True)
class Schema:
    """Predicates, the domains they are indexed by, and named integer constants."""

    predicates: tuple[Predicate, ...]
    domains: tuple[Domain, ...] = ()
    #: named integer constants usable in formulas (e.g. OPEN = 0); domain values are added as
    #: upper-case constants of their domain automatically (RED, GREEN, ...).
    constants: Mapping[str, int] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        names = [p.name for p in self.predicates]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate predicates: {sorted(dup)}")
        doms = {d.name for d in self.domains}
        for p in self.predicates:
            for d in p.dims:
                if isinstance(d, str) and d not in doms:
                    raise ValueError(f"predicate {p.name}: unknown dimension domain {d!r}")
            if p.domain is not None and p.domain not in doms:
                raise ValueError(f"predicate {p.name}: unknown value domain {p.domain!r}")

    def predicate(self, name: str) -> Predicate:
        for p in self.predicates:
            if p.name == name:
                return p
        raise KeyError(name)

    def domain(self, name: str) -> Domain:
        for d in self.domains:
            if d.name == name:
                return d
        raise KeyError(name)

    def shape(self, p: Predicate) -> tuple[int, ...]:
        return tuple(len(self.domain(d).values) if isinstance(d, str) else d for d in p.dims)

    def domain_constants(self) -> dict[str, tuple[str, int]]:
        """Upper-case domain value names -> (domain, index), e.g. RED -> ("color", 0)."""
        out = {}
        for d in self.domains:
            for i, v in enumerate(d.values):
                out[v.upper()] = (d.name, i)
        return out

    def describe(self) -> str:
        """Plain-text description of the predicates, for prompts and docs."""
        lines = []
        for p in self.predicates:
            dims = "".join(f"[{d}]" for d in p.dims)
            kind = f"{p.domain} index" if p.kind == "enum" else p.kind
            rng = ""
            if p.low is not None or p.high is not None:
                rng = f", range [{p.low}, {p.high}]"
            sent = ", -1 if missing or occluded" if p.sentinel else ""
            lines.append(f"- {p.name}{dims}: {kind}{rng}{sent}. {p.doc}".rstrip())
        for d in self.domains:
            lines.append(f"- domain {d.name}: " + ", ".join(f"{v.upper()}={i}" for i, v in enumerate(d.values)))
        if self.constants:
            lines.append("- constants: " + ", ".join(f"{k}={v}" for k, v in self.constants.items()))
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class TaskSpace:
    """The paper's M = <template, variables, goal formulas> bound to an environment's schema.

    task_vars maps each task variable to the domain of its values; the labelling function reads
    them from the environment state as int32 indices.
    """

    name: str
    template: str
    task_vars: Mapping[str, str]
    schema: Schema
    actions: tuple[str, ...]
    goal: str  # formula text of the task goal g
    description: str = ""

    def __post_init__(self):
        for v, d in self.task_vars.items():
            self.schema.domain(d)  # raises KeyError on unknown domains
        if len(set(self.actions)) != len(self.actions):
            raise ValueError(f"task space {self.name}: duplicate action names")

    @property
    def num_actions(self) -> int:
        return len(self.actions)

    def action_index(self, name: str) -> int:
        try:
            return self.actions.index(name)
        except ValueError:
            raise KeyError(f"unknown action {name!r}; valid actions: {', '.join(self.actions)}") from None


#: task spaces by name. mrbt_jax defines none of its own: environment packages register theirs
#: when they are imported (the project's: `import envs`), so this layer never imports them.
_REGISTRY: dict[str, TaskSpace] = {}


def register_task_space(ts: TaskSpace) -> TaskSpace:
    _REGISTRY[ts.name] = ts
    return ts


def get_task_space(name: str) -> TaskSpace:
    """A registered task space by name (`envs.task_space(name)` registers the project's first)."""
    if name not in _REGISTRY:
        known = ", ".join(sorted(_REGISTRY)) or "none"
        raise KeyError(f"unknown task space {name!r}; registered: {known} (the project's task spaces "
                       f"register when the envs package is imported)")
    return _REGISTRY[name]


def task_space_names() -> list[str]:
    """Names of the registered task spaces."""
    return sorted(_REGISTRY)


def make_schema(predicates: Sequence[Predicate], domains: Sequence[Domain], constants=None) -> Schema:
    return Schema(tuple(predicates), tuple(domains), dict(constants or {}))
