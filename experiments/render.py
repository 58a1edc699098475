"""Render a spec's MRBT as text, Graphviz or BehaviorTree.CPP XML.

    python -m experiments.render spec=<file | shipped spec | experiment config> [format=ascii|dot|xml]
                                 [memory=false]
    python -m experiments.render spec=lockedroom format=png|svg out=<file> [engine=auto|dot|matplotlib]

`spec=lockedroom` is the shipped spec of that task space, `spec=doorkey_stochastic` the spec that
experiment config trains with (mrbt_jax.spec_files.spec_for_name); `memory=true` renders the
Procedure ablation's memory Sequences; `format=png|svg` draws a picture (mrbt_jax.tree.picture:
Graphviz when installed, else matplotlib). The renderers are mrbt_jax.tree.render; this CLI sits in
experiments because naming a shipped spec needs the project's task spaces (envs).
"""

from __future__ import annotations

import envs  # noqa: F401  (registers the task spaces the specs name)
from mrbt_jax.cli import InputError, UsageError, key_values, parse_bool, parse_choice, parse_path, run
from mrbt_jax.spec import SpecError, load_spec
from mrbt_jax.spec_files import spec_for_name
from mrbt_jax.tree import build_template
from mrbt_jax.tree.render import render_ascii, render_btcpp_xml, render_dot

FORMATS = {"ascii": render_ascii, "dot": render_dot, "xml": render_btcpp_xml}
PICTURES = ("png", "svg")
KEYS = ("spec", "format", "memory", "out", "engine")


def main(argv: list[str]) -> int:
    args = key_values(argv, KEYS, required=("spec",))
    fmt = parse_choice("format", args.get("format", "ascii"), (*FORMATS, *PICTURES))
    memory = parse_bool("memory", args.get("memory", "false"))
    if fmt in PICTURES and "out" not in args:
        raise UsageError(f"format={fmt} needs out=<file.{fmt}>")
    try:
        path, _ = spec_for_name(args["spec"])
    except FileNotFoundError as e:
        raise UsageError(str(e)) from None
    try:
        spec = load_spec(path)
    except SpecError as e:
        raise InputError(str(e)) from None
    tree = build_template(spec.subtasks, memory=memory)
    if fmt in PICTURES:
        from pathlib import Path

        from mrbt_jax.tree.picture import draw

        out = Path(parse_path("out", args["out"]))
        if out.suffix.lstrip(".").lower() != fmt:
            out = out.with_suffix("." + fmt)
        try:
            written, engine = draw(tree, out, engine=args.get("engine", "auto"), title=f"{spec.task_space}: MRBT")
        except (ValueError, RuntimeError) as e:
            raise UsageError(str(e)) from None
        print(f"wrote {written} ({engine})")
        return 0
    print(FORMATS[fmt](tree))
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
