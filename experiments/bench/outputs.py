"""What every sweep benchmark writes: <stem>.json (the data), <stem>.md (its table) and
<stem>.png (its figure, where matplotlib is there), and the median its tables report."""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Callable


def median(xs) -> float:
    return statistics.median(xs)


def write_outputs(data: dict, out: Path, stem: str, markdown: Callable[[dict], str],
                  plot: Callable[[dict, Path], bool]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(data, indent=1))
    (out / f"{stem}.md").write_text(markdown(data))
    drawn = plot(data, out / f"{stem}.png")
    print(f"wrote {out / (stem + '.json')}, {stem}.md" + (f", {stem}.png" if drawn else ""))
