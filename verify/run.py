"""CLI: verify an MRBT spec file with Z3 and write a JSON report.

    python -m verify.run config=lockedroom            # experiments/specs/lockedroom.yaml
    python -m verify.run config=doorkey_stochastic    # the spec that experiment config trains with
    python -m verify.run spec=path/to/spec.yaml [horizon=25 n_distinct=10 timeout_s=60
                         inconclusive=accept|reject distinct=initial|trajectory induction=true
                         symmetry=auto|off seed=0 trap_seeds=4 trap_max_states=200000
                         only=completion_correctness:0,maximal_reward,mask_traps
                         out=results/verify/<name>.json pictures=false]

The checks: the paper's five, mask liveness and subtask order (Z3); on MiniGrid mask_traps, the
explicit-state search from reset seeds 0..trap_seeds-1 (trap_seeds=0 leaves it out); on Fetch
mask_progress per subtask (Z3, universal over the one-step model); docs/verification.md says what
each guarantees.

Prints one line per check as it finishes (progress), then the table (spec, subtask, verdict,
seconds). pictures=true draws each counterexample as a PNG strip and a GIF next to the report
(<out stem>.<spec>[.<subtask>].png/.gif; verify/pictures.py).

Exit status: 0 verified (or inconclusive=accept and no check failed: the report then says
"not verified (inconclusive accepted)"), 1 a check failed, 2 usage or input error, 3 inconclusive
(under the default inconclusive=reject).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

from mrbt_jax.cli import (
    InputError,
    UsageError,
    key_values,
    parse_bool,
    parse_float,
    parse_int,
    parse_list,
    parse_path,
    run,
)
from mrbt_jax.spec_files import spec_for_name
from verify.api import VerifyConfig, verify_spec

OWN_KEYS = ("config", "spec", "out", "only", "pictures")


def valid_keys() -> list[str]:
    return [*OWN_KEYS, *(f.name for f in dataclasses.fields(VerifyConfig))]


def parse_args(argv: list[str]) -> dict:
    return key_values(argv, valid_keys())


def config_from(args: dict) -> VerifyConfig:
    """The VerifyConfig of the command line: each value read as its field's type."""
    kw = {}
    for f in dataclasses.fields(VerifyConfig):
        if f.name not in args:
            continue
        text, default = args[f.name], f.default
        if isinstance(default, bool):
            kw[f.name] = parse_bool(f.name, text)
        elif isinstance(default, int):
            kw[f.name] = parse_int(f.name, text)
        elif isinstance(default, float):
            kw[f.name] = parse_float(f.name, text)
        else:
            kw[f.name] = text
    try:
        return VerifyConfig(**kw)
    except ValueError as e:
        raise UsageError(str(e)) from None


def spec_for_config(name: str) -> tuple[Path, str | None]:
    """config=<name>: the shipped spec of that name, or else the spec an experiment config of that
    name trains with (mrbt_jax.spec_files.spec_for_name), with a note when that config's dynamics
    are stochastic (the Z3 model is deterministic)."""
    try:
        path, config = spec_for_name(name)
    except (FileNotFoundError, ValueError) as e:
        raise UsageError(str(e)) from None
    note = None
    if config is not None and config.stochastic:
        note = (f"note: config {name} has stochastic dynamics; Z3 checks the deterministic ones. For the key "
                f"drops run: python -m verify.stochastic_search env={config.env} spec={path}")
    return path, note


def parse_only(text: str | None):
    """only=completion_correctness:0,maximal_reward: (spec name, subtask index or None) pairs."""
    if not text:
        return None
    out = []
    for item in parse_list(text):
        name, _, idx = item.partition(":")
        out.append((name, parse_int(f"only={item}: the subtask index", idx, minimum=0) if idx else None))
    return out


def writable_out(out: Path) -> Path:
    """`out` checked before any check runs (a long verification must not end in a crash for want
    of a folder): its folder is made and a file created in it and removed again."""
    import tempfile

    if out.is_dir():
        raise UsageError(f"out={out} is a directory; give the report's file name, e.g. out={out / 'report.json'}")
    folder = next((p for p in (out.parent, *out.parent.parents) if p.exists()), None)
    if folder is not None and not folder.is_dir():
        raise UsageError(f"out={out}: {folder} is not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out.parent, prefix=".write-test-"):
            pass
        if out.exists() and not os.access(out, os.W_OK):
            raise PermissionError(13, "permission denied")
    except OSError as e:
        raise UsageError(f"out={out}: cannot write there: {e.strerror or e}") from None
    return out


EXIT_VERIFIED, EXIT_FAILED, EXIT_USAGE, EXIT_INCONCLUSIVE = 0, 1, 2, 3


def exit_code(argv: list[str] | None = None) -> int:
    """main() as a process exit status: --help, then EXIT_USAGE for a UsageError or InputError
    (mrbt_jax.cli.run prints its one line), else the verdict's status."""
    return run(main, argv, doc=__doc__)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    config = config_from(args)  # unknown keys and bad values first
    pictures = parse_bool("pictures", args.get("pictures", "false"))
    if ("spec" in args) == ("config" in args):
        raise UsageError("give exactly one of config=<task space or experiment config> or spec=<file>")
    if "spec" in args:
        path = Path(args["spec"])
    else:
        path, note = spec_for_config(args["config"])
        if note:
            print(note, flush=True)
    if not path.exists():
        raise UsageError(f"spec file not found: {path}")
    try:
        checks = parse_only(args.get("only"))
    except ValueError as e:
        raise UsageError(f"only={args['only']}: {e}") from None
    if checks == []:  # `only=,`: nothing to check must not read as verified
        raise UsageError(f"only={args['only']!r} names no check; give spec names such as "
                         "only=completion_correctness:0,maximal_reward")
    default_out = Path("results") / "verify" / f"{path.stem}.json"
    out = writable_out(Path(parse_path("out", args["out"])) if "out" in args else default_out)
    from mrbt_jax.spec import SpecError, load_spec

    try:
        spec = load_spec(path)
    except SpecError as e:
        raise InputError(str(e)) from None
    print(f"verifying {path} ({spec.task_space}, {len(spec.subtasks)} subtasks) with H={config.horizon}, "
          f"N={config.n_distinct}, timeout {config.timeout_s:g} s per check", flush=True)

    def progress(k, n, r):
        sub = "" if r.subtask is None else f"[{r.subtask}]"
        print(f"  [{k}/{n}] {r.spec}{sub}: {r.verdict} ({r.seconds:.2f} s)", flush=True)

    try:
        report = verify_spec(spec, config, checks=checks, progress=progress)
    except ValueError as e:  # an unknown specification or subtask in only=
        raise UsageError(str(e)) from None
    print()
    print(report.table())
    for w in report.warnings:
        print("warning:", w)
    for r in report.failures:
        if r.debug_prompt:
            print("\n--- debug prompt:", r.spec, "" if r.subtask is None else r.subtask, "---")
            print(r.debug_prompt)
    if pictures:
        from verify.pictures import report_pictures

        drawn = report_pictures(report, out.with_suffix(""))
        for p in drawn:
            print(f"pictures ({p['renderer']}, {p['frames']} frames): {p['png']} {p['gif']}")
        if not drawn:
            print("pictures: no counterexample to draw")
    try:
        out.write_text(report.to_json())
    except OSError as e:  # writable when checked, not any more (disk full, removed folder)
        raise UsageError(f"out={out}: cannot write the report: {e.strerror or e}") from None
    print(f"\nreport written to {out}")
    if report.status == "failed":
        return EXIT_FAILED
    if report.status == "inconclusive":
        return EXIT_INCONCLUSIVE
    return EXIT_VERIFIED


if __name__ == "__main__":
    sys.exit(exit_code())
