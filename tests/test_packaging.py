"""pyproject.toml and constraints.txt agree: every declared dependency is pinned in the constraints
at a version its specifier accepts, and the constraints pin nothing that the dependencies (with the
dev extra) do not pull in."""

import importlib.metadata as md
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent


def _declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    # what README's install commands take: the dependencies and the dev extra (the other extras,
    # sb3, tb, wandb, brax, are for users who want them and are not pinned)
    extras = project.get("optional-dependencies", {}).get("dev", [])
    return [Requirement(r) for r in project["dependencies"] + extras]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not name==version"
            pins[canonicalize_name(name)] = version
    return pins


def test_every_dependency_is_pinned_within_its_range():
    pins = _pins()
    for req in _declared():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is a dependency but constraints.txt does not pin it"
        assert req.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {req.name}=={pins[name]}, outside pyproject's {req.specifier}"


def _closure(roots: list[Requirement]) -> set[str]:
    """Names of the installed distributions that `roots` need, following each one's metadata."""
    seen: set[str] = set()
    todo = list(roots)
    while todo:
        req = todo.pop()
        name = canonicalize_name(req.name)
        if name in seen or (req.marker is not None and not req.marker.evaluate({"extra": ""})):
            continue
        seen.add(name)
        try:
            dist = md.distribution(req.name)
        except md.PackageNotFoundError:
            pytest.skip(f"{req.name} is not installed here; the closure needs every dependency's metadata")
        for sub in map(Requirement, dist.requires or []):
            wanted_by_extra = any(sub.marker is not None and sub.marker.evaluate({"extra": e}) for e in req.extras)
            if sub.marker is None or sub.marker.evaluate({"extra": ""}) or wanted_by_extra:
                todo.append(Requirement(str(sub).split(";")[0]) if wanted_by_extra else sub)
    return seen


def test_constraints_pin_only_what_the_dependencies_pull_in():
    unused = sorted(set(_pins()) - _closure(_declared()))
    assert not unused, f"constraints.txt pins packages no dependency needs: {', '.join(unused)}"
