"""One-way layering of the packages: mrbt_jax <- envs <- verify <- llm <- experiments.

A package may import only the packages below it: the library (mrbt_jax) knows no environment,
environments know no verifier, the verifier no LLM pipeline, and nothing below experiments knows
the experiment tooling. Every .py file is parsed with `ast`, so imports inside functions count as
much as module-level ones; a relative import is resolved against its own package first.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: bottom to top: each package may import the ones before it, never the ones after
LAYERS = ("mrbt_jax", "envs", "verify", "llm", "experiments")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import statement in the file, at any depth."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                found.append((node.lineno, ".".join(base + ([node.module] if node.module else []))))
            else:
                found.append((node.lineno, node.module))
    return found


def package_imports() -> list[tuple[str, str, str, int]]:
    """(importing package, imported package, file, line) for every import across the layers."""
    edges = []
    for pkg in LAYERS:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for line, name in imported_modules(path):
                top = name.split(".")[0]
                if top in LAYERS and top != pkg:
                    edges.append((pkg, top, str(path.relative_to(ROOT)), line))
    return edges


def test_imports_follow_the_layering():
    upward = [f"{file}:{line}: {pkg} imports {top}" for pkg, top, file, line in package_imports()
              if LAYERS.index(top) > LAYERS.index(pkg)]
    assert not upward, "imports against the layering " + " <- ".join(LAYERS) + ":\n" + "\n".join(upward)


def test_no_import_cycle_between_packages():
    graph = {pkg: set() for pkg in LAYERS}
    for pkg, top, _, _ in package_imports():
        graph[pkg].add(top)

    def reaches(start, goal, seen=()):
        return any(nxt == goal or (nxt not in seen and reaches(nxt, goal, (*seen, nxt))) for nxt in graph[start])

    cycles = [pkg for pkg in LAYERS if reaches(pkg, pkg)]
    assert not cycles, f"packages on an import cycle: {', '.join(cycles)}; graph: {graph}"


def test_the_scan_sees_function_level_and_relative_imports(tmp_path, monkeypatch):
    """The checks above are only as good as the scan: it must find an import hidden in a function
    body and resolve a relative one."""
    pkg = tmp_path / "mrbt_jax" / "sub"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import mod\n")
    (pkg / "mod.py").write_text("def f():\n    import envs.minigrid\n    from ..logic import parser\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert imported_modules(pkg / "mod.py") == [(2, "envs.minigrid"), (3, "mrbt_jax.logic")]
    assert imported_modules(pkg / "__init__.py") == [(1, "mrbt_jax.sub")]


#: top-level packages of the optional extras (pyproject.toml [project.optional-dependencies])
OPTIONAL_EXTRAS = ("brax", "sb3_contrib", "stable_baselines3", "torch", "tensorboard", "wandb")


@pytest.mark.parametrize("layer", LAYERS[:-1])
def test_importing_a_layer_loads_nothing_above_it(layer):
    """The same rule at run time, in a fresh interpreter: importing every module of a layer
    (and so the layers below it) must not pull in a package above it."""
    modules = sorted({module_name(p) for p in (ROOT / layer).rglob("*.py")} - {f"{layer}.__main__"})
    above = LAYERS[LAYERS.index(layer) + 1:]
    # modules of an optional extra (envs.fetch.brax_env needs brax) are skipped where it is absent
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n"
            "    try:\n"
            "        importlib.import_module(m)\n"
            "    except ModuleNotFoundError as e:\n"
            f"        if (e.name or '').split('.')[0] not in {set(OPTIONAL_EXTRAS)!r}:\n"
            "            raise\n"
            f"print('ABOVE', sorted({{m.split('.')[0] for m in sys.modules}} & {set(above)!r}))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
    # third-party imports may print (MJX: "Failed to import warp"); the verdict is the last line
    verdict = [line for line in out.stdout.splitlines() if line.startswith("ABOVE ")]
    assert verdict == ["ABOVE []"], f"importing {layer} loaded {out.stdout.strip()}"


def test_the_library_names_the_envs_package_when_a_task_space_is_not_registered():
    """mrbt_jax fills no registry itself: without `import envs` a spec's task space is unknown, and
    the error says where the project's task spaces come from."""
    code = ("from mrbt_jax.spec import SpecError, load_spec\n"
            "try:\n    load_spec('experiments/specs/lockedroom.yaml')\n"
            "except SpecError as e:\n    print(e)\n"
            "import envs\nprint(load_spec('experiments/specs/lockedroom.yaml').task_space)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.returncode == 0, out.stderr[-2000:]
    first, second = out.stdout.strip().splitlines()
    assert "unknown task space 'lockedroom'" in first and "envs package is imported" in first
    assert second == "lockedroom"
