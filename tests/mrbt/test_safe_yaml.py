"""mrbt_jax.safe_yaml: the limits refuse what they must and accept ordinary YAML (the bad-input
corpus, tests/test_bad_input_corpus.py, holds the refusals through every reader)."""

from __future__ import annotations

import time

import pytest

from mrbt_jax import safe_yaml
from mrbt_jax.safe_yaml import InputFileError, load_json_text, load_yaml_text, quote, read_data_file
from mrbt_jax.spec_files import CONFIG_DIR, SPEC_DIR


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def test_depth_limit_is_exact():
    assert load_yaml_text("a: " + nested(safe_yaml.MAX_DEPTH - 1)) is not None  # the mapping is one level
    with pytest.raises(InputFileError, match="nested deeper than 64 levels"):
        load_yaml_text("a: " + nested(safe_yaml.MAX_DEPTH))
    assert load_json_text(nested(safe_yaml.MAX_DEPTH)) is not None
    with pytest.raises(InputFileError, match="nested deeper than 64 levels"):
        load_json_text(nested(safe_yaml.MAX_DEPTH + 1))


def test_ordinary_aliases_and_merge_keys_are_accepted():
    data = load_yaml_text("base: &b {lr: 0.1, gamma: 0.9}\nrun: {<<: *b, lr: 0.2}\nagain: *b\n")
    assert data["run"] == {"lr": 0.2, "gamma": 0.9} and data["again"] == {"lr": 0.1, "gamma": 0.9}


def test_expansion_limit_counts_aliases_expanded():
    """10 aliases of a 10-list per level: 4 levels (about 11,000 values) pass, 5 (111,111) do not."""
    def bomb(levels):
        parts = ["&l0 [" + ", ".join(["x"] * 10) + "]"]
        parts += [f"&l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, levels)]
        return "[" + ", ".join(parts) + "]"

    assert len(load_yaml_text(bomb(4))) == 4
    t0 = time.monotonic()
    with pytest.raises(InputFileError, match="alias bomb"):
        load_yaml_text(bomb(5))
    with pytest.raises(InputFileError, match="alias bomb"):
        load_yaml_text(bomb(30))  # 10**30 values: refused without expanding them
    assert time.monotonic() - t0 < 1.0


def test_size_limit(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("a: " + "x" * 97)
    assert read_data_file(path, max_bytes=100) == {"a": "x" * 97}
    path.write_text("a: " + "x" * 98)
    with pytest.raises(InputFileError, match=r"101 bytes; at most 100 \(0.0001 MB\)"):
        read_data_file(path, max_bytes=100)


@pytest.mark.parametrize("path", sorted(SPEC_DIR.glob("*.yaml")) + sorted(CONFIG_DIR.glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_shipped_file_reads_as_plain_yaml_does(path):
    import yaml

    assert read_data_file(path) == yaml.safe_load(path.read_text())


def test_quote_bounds_huge_and_self_referencing_values():
    loop: list = []
    loop.append(loop)
    assert len(quote(["x" * 10_000] * 10_000)) <= 2 * safe_yaml.MAX_QUOTE + 3
    assert quote(loop)  # no RecursionError
