"""Every benchmark refuses an empty output path before measuring anything: `out=` would otherwise
write its files into the working directory."""

from __future__ import annotations

import importlib

import pytest

from mrbt_jax.cli import run

#: (module, the arguments besides the empty path, the key left empty)
CASES = [
    ("experiments.bench.suite", ["suite=train", "device=cpu"], "out"),
    ("experiments.bench.env", [], "out"),
    ("experiments.bench.kernels", [], "out"),
    ("experiments.bench.profile_env", [], "out"),
    ("experiments.bench.scaling", [], "out"),
    ("experiments.bench.tick", [], "out"),
    ("experiments.bench.tree_compile", [], "out"),
    ("experiments.bench.verify", [], "out"),
    ("experiments.bench.fetch", ["engine=c"], "out"),
    ("experiments.bench.fetch", ["engine=mjx"], "trace"),
    ("experiments.bench.fetch", ["engine=mjx"], "out"),
]


@pytest.mark.parametrize("module, argv, key", CASES, ids=[f"{m.rsplit('.', 1)[1]}-{k}" for m, _, k in CASES])
def test_an_empty_path_is_refused_with_its_key(module, argv, key, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(module).main
    for empty in ("", "  "):
        assert run(main, [*argv, f"{key}={empty}"]) == 2
        assert capsys.readouterr().err.strip() == f"error: {key} is empty; give the path to write to"
    assert list(tmp_path.iterdir()) == []  # nothing written where the command ran
