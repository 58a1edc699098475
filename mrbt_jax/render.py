"""Render a spec's MRBT: `python -m mrbt_jax.render spec=<file|task space> [format=ascii|dot|xml] [memory=false]`;
`format=png|svg out=<file> [engine=auto|dot|matplotlib]` draws a picture (mrbt_jax.tree.picture)."""

from __future__ import annotations

import sys
from pathlib import Path

from mrbt_jax.spec import load_spec, shipped_spec_path
from mrbt_jax.tree import build_template
from mrbt_jax.tree.render import render_ascii, render_btcpp_xml, render_dot

FORMATS = {"ascii": render_ascii, "dot": render_dot, "xml": render_btcpp_xml}
PICTURES = ("png", "svg")


def main(argv: list[str]) -> int:
    opts = {"spec": None, "format": "ascii", "memory": "false", "out": None, "engine": "auto"}
    for a in argv:
        k, sep, v = a.partition("=")
        if not sep or k not in opts:
            print(f"unknown argument {a!r}; valid: {', '.join(f'{k}=...' for k in opts)}", file=sys.stderr)
            return 2
        opts[k] = v
    if opts["spec"] is None:
        print("spec=<file or task space name> is required", file=sys.stderr)
        return 2
    if opts["format"] not in (*FORMATS, *PICTURES):
        print(f"format must be one of {', '.join((*FORMATS, *PICTURES))}", file=sys.stderr)
        return 2
    if opts["format"] in PICTURES and opts["out"] is None:
        print(f"format={opts['format']} needs out=<file.{opts['format']}>", file=sys.stderr)
        return 2
    path = Path(opts["spec"])
    spec = load_spec(path if path.exists() else shipped_spec_path(opts["spec"]))
    tree = build_template(spec.subtasks, memory=opts["memory"].lower() in ("1", "true", "yes"))
    if opts["format"] in PICTURES:
        from mrbt_jax.tree.picture import draw

        out = Path(opts["out"])
        if out.suffix.lstrip(".").lower() != opts["format"]:
            out = out.with_suffix("." + opts["format"])
        try:
            path, engine = draw(tree, out, engine=opts["engine"], title=f"{spec.task_space}: MRBT")
        except (ValueError, RuntimeError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {path} ({engine})")
        return 0
    print(FORMATS[opts["format"]](tree))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
