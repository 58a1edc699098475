"""The generated tables of README.md and docs/results.md are what docs/results/runs.csv gives now:
a run added to the data set without `python -m experiments.report docs=...` fails here."""

from pathlib import Path

import pytest

from experiments.report import fill_blocks, read_table

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("page", ["README.md", "docs/results.md"])
def test_generated_tables_match_the_data_set(page):
    rows = read_table(ROOT / "docs/results/runs.csv")
    text = (ROOT / page).read_text()
    assert "<!-- report:" in text
    assert fill_blocks(text, rows, page) == text, f"{page} is stale: run python -m experiments.report docs={page}"
