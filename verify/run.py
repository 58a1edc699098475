"""CLI: verify an MRBT spec file with Z3 and write a JSON report.

    python -m verify.run config=lockedroom            # experiments/specs/lockedroom.yaml
    python -m verify.run config=doorkey_stochastic    # the spec that experiment config trains with
    python -m verify.run spec=path/to/spec.yaml [horizon=25 n_distinct=10 timeout_s=60
                         inconclusive=accept|reject distinct=initial|trajectory induction=true
                         symmetry=auto|off seed=0 only=completion_correctness:0,maximal_reward
                         out=results/verify/<name>.json]

Prints one line per check as it finishes (progress), then the table (spec, subtask, verdict,
seconds). Exit status: 0 verified (or inconclusive=accept and no check failed: the report then says
"not verified (inconclusive accepted)"), 1 a check failed, 2 usage or input error, 3 inconclusive
(under the default inconclusive=reject).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from verify.api import VerifyConfig, verify_spec

SPECS_DIR = Path(__file__).resolve().parent.parent / "experiments" / "specs"
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


def parse_args(argv: list[str]) -> dict:
    out = {}
    for a in argv:
        if "=" not in a:
            raise SystemExit(f"arguments are key=value, got {a!r}; see `python -m verify.run --help`")
        k, v = a.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def config_from(args: dict) -> VerifyConfig:
    fields = {f.name: f for f in dataclasses.fields(VerifyConfig)}
    kw = {}
    for k, v in args.items():
        if k in ("config", "spec", "out", "only"):
            continue
        if k not in fields:
            valid = ", ".join(["config", "spec", "out", "only", *fields])
            raise SystemExit(f"unknown key {k!r}; valid keys: {valid}")
        default = fields[k].default
        if isinstance(default, bool):
            if v.lower() not in _BOOL:
                raise SystemExit(f"{k} must be true or false, got {v!r}")
            kw[k] = _BOOL[v.lower()]
        elif isinstance(default, (int, float)):
            kind = type(default)
            try:
                kw[k] = kind(v)
            except ValueError:
                raise SystemExit(f"{k} must be {'an int' if kind is int else 'a number'}, got {v!r}") from None
        else:
            kw[k] = v
    try:
        return VerifyConfig(**kw)
    except ValueError as e:
        raise SystemExit(str(e)) from None


def spec_for_config(name: str) -> tuple[Path, str | None]:
    """config=<name>: the shipped spec of that task space, or else the spec an experiment config
    of that name trains with (its `spec:` key or its env's shipped spec), with a note when that
    config's dynamics are stochastic (the Z3 model is deterministic)."""
    shipped = SPECS_DIR / f"{name}.yaml"
    if shipped.exists():
        return shipped, None
    from experiments.config import CONFIG_DIR, resolve_config
    from experiments.study import run_spec_path

    if not (CONFIG_DIR / f"{name}.yaml").exists():
        known = sorted({p.stem for p in SPECS_DIR.glob("*.yaml")} | {p.stem for p in CONFIG_DIR.glob("*.yaml")})
        raise SystemExit(f"no spec or experiment config named {name!r}; known: {', '.join(known)}")

    cfg = resolve_config([f"config={name}"])
    path = run_spec_path(cfg, cfg["env"])  # the configs' env names are their task spaces' names
    note = None
    if cfg.get("stochastic"):
        note = (f"note: config {name} has stochastic dynamics; Z3 checks the deterministic ones. For the key "
                f"drops run: python -m verify.stochastic_search env={cfg['env']} spec={path}")
    return path, note


def parse_only(text: str | None):
    if not text:
        return None
    out = []
    for item in text.split(","):
        name, _, idx = item.partition(":")
        out.append((name, int(idx) if idx else None))
    return out


EXIT_VERIFIED, EXIT_FAILED, EXIT_USAGE, EXIT_INCONCLUSIVE = 0, 1, 2, 3


def exit_code(argv: list[str] | None = None) -> int:
    """main() as a process exit status: usage and input errors (raised by main as
    SystemExit(message)) print their message and give EXIT_USAGE."""
    try:
        return main(argv)
    except SystemExit as e:
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return EXIT_USAGE
        raise


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    args = parse_args(argv)
    config = config_from(args)  # unknown keys and bad values first
    if ("spec" in args) == ("config" in args):
        raise SystemExit("give exactly one of config=<task space> or spec=<file>")
    if "spec" in args:
        path = Path(args["spec"])
    else:
        path, note = spec_for_config(args["config"])
        if note:
            print(note, flush=True)
    if not path.exists():
        raise SystemExit(f"spec file not found: {path}")
    from mrbt_jax.spec import SpecError, load_spec

    try:
        spec = load_spec(path)
    except SpecError as e:
        raise SystemExit(f"error: {e}") from None
    print(f"verifying {path} ({spec.task_space}, {len(spec.subtasks)} subtasks) with H={config.horizon}, "
          f"N={config.n_distinct}, timeout {config.timeout_s:g} s per check", flush=True)

    def progress(k, n, r):
        sub = "" if r.subtask is None else f"[{r.subtask}]"
        print(f"  [{k}/{n}] {r.spec}{sub}: {r.verdict} ({r.seconds:.2f} s)", flush=True)

    try:
        checks = parse_only(args.get("only"))
    except ValueError as e:
        raise SystemExit(f"only: {e}") from None
    try:
        report = verify_spec(spec, config, checks=checks, progress=progress)
    except ValueError as e:  # an unknown specification or subtask in only=
        raise SystemExit(f"error: {e}") from None
    print()
    print(report.table())
    for w in report.warnings:
        print("warning:", w)
    for r in report.failures:
        if r.debug_prompt:
            print("\n--- debug prompt:", r.spec, "" if r.subtask is None else r.subtask, "---")
            print(r.debug_prompt)
    out = Path(args.get("out") or Path("results") / "verify" / f"{path.stem}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report.to_json())
    print(f"\nreport written to {out}")
    if report.status == "failed":
        return EXIT_FAILED
    if report.status == "inconclusive":
        return EXIT_INCONCLUSIVE
    return EXIT_VERIFIED


if __name__ == "__main__":
    sys.exit(exit_code())
