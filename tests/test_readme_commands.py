"""Every `python -m` command that README.md lists works on a fresh clone, in a dry or tiny form:
the module exists and prints its help, a bad key is a usage error that names the valid keys, and
the cheap commands run (the LLM replay from the shipped transcript, the tree renderer). The help
and bad-key checks also cover every other command of the project (benchmarks, plots)."""

from __future__ import annotations

import ast
import importlib
import re
import runpy
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from mrbt_jax.cli import run

ROOT = Path(__file__).resolve().parent.parent


def readme_commands() -> list[tuple[str, list[str]]]:
    """(module, arguments) of every `python -m <module> ...` in README's shell blocks."""
    text = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            for part in line.split("&&"):
                m = re.search(r"python -m (\S+)(.*)", part.split("#")[0])
                if m and m.group(1) != "pytest":
                    commands.append((m.group(1), m.group(2).split()))
    return commands


MODULES = sorted({module for module, _ in readme_commands()})


def starts_through_cli_run(path: Path) -> bool:
    """Whether the module's `if __name__ == "__main__":` block calls mrbt_jax.cli's `run`."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test):
            return any(isinstance(n, ast.Call) and getattr(n.func, "id", None) == "run" for n in ast.walk(node))
    return False


def cli_modules() -> list[str]:
    """Every module of the project that starts as a command through mrbt_jax.cli.run."""
    found = []
    for pkg in ("mrbt_jax", "envs", "verify", "llm", "experiments"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if starts_through_cli_run(path):
                parts = path.relative_to(ROOT).with_suffix("").parts
                found.append(".".join(parts[:-1] if parts[-1] == "__main__" else parts))
    return found


CLI_MODULES = sorted(set(cli_modules()) | set(MODULES))


def test_readme_lists_the_commands():
    assert {"experiments.run", "verify.run", "llm.generate", "experiments.render"} <= set(MODULES)
    assert {"experiments.bench", "experiments.bench.env", "experiments.plots"} <= set(CLI_MODULES)


@pytest.mark.parametrize("module", CLI_MODULES)
def test_module_runs_as_python_m_and_prints_its_help(module, monkeypatch, capsys):
    """What `python -m <module> --help` runs, in this process (a subprocess per command would
    import JAX again each time)."""
    monkeypatch.setattr(sys, "argv", [module, "--help"])
    monkeypatch.delitem(sys.modules, module, raising=False)  # run_module executes a fresh copy
    with pytest.raises(SystemExit) as e:
        runpy.run_module(module, run_name="__main__")
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert f"python -m {module}" in out  # the tool's own usage, not some other text


@pytest.mark.parametrize("module", CLI_MODULES)
def test_a_bad_key_is_a_usage_error_naming_the_valid_keys(module, capsys):
    mod = importlib.import_module(module)  # a package's command is its __main__ module's main
    main = mod.main if hasattr(mod, "main") else importlib.import_module(f"{module}.__main__").main
    assert run(main, ["no_such_key=1"]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "no_such_key" in err and "valid keys: " in err


def test_llm_replay_from_the_shipped_transcript(tmp_path, capsys, monkeypatch):
    """README's `python -m llm.generate config=lockedroom llm.mode=replay`, with the verifier off
    (with it on, Z3 checks the same spec: about a minute on a 2-core CPU)."""
    for var in ("MRBT_LLM_BASE_URL", "OPENAI_BASE_URL", "MRBT_LLM_MODEL"):
        monkeypatch.delenv(var, raising=False)
    from llm import generate
    from tests.llm.fakes import FORMULAS

    assert ("llm.generate", ["config=lockedroom", "llm.mode=replay"]) in readme_commands()
    code = generate.main(["config=lockedroom", "llm.mode=replay", "verify.enabled=false", f"out={tmp_path}"])
    assert code == 0, capsys.readouterr().err
    spec = yaml.safe_load((tmp_path / "spec.yaml").read_text())
    assert [(s["completion"], s["proximity"], s["navigate_mask"], s["interact_mask"]) for s in spec["subtasks"]] \
        == [tuple(f) for f in FORMULAS]
    assert spec["provenance"]["source"] == "hand-written"  # scripted replies, and the spec says so


def test_render_writes_behaviortree_cpp_xml(capsys):
    module, args = next((m, a) for m, a in readme_commands() if m == "experiments.render")
    from experiments import render

    assert run(render.main, args) == 0
    root = ET.fromstring(capsys.readouterr().out)
    assert root.get("BTCPP_format") == "4" and root.find("BehaviorTree") is not None
