"""`key=value` command lines, parsed the same way by every CLI of the project.

Every tool (`python -m experiments.run`, `verify.run`, `llm.generate`, ...) takes `key=value`
arguments. A bad command line raises `UsageError`, whose message names the bad argument, key or
value and lists what is valid; `run(main)` prints it as one `error: ...` line and exits with
status 2, the usual status of a usage error. A bad input file or folder (a spec that does not
parse, a run folder without a checkpoint) raises `InputError`, which prints and exits the same way.
Other outcomes (a failing verification, an inconclusive one) are the tools' own exit statuses.

    def main(argv=None):
        args = key_values(argv, {"run", "episodes"}, required=("run",), usage=USAGE)
        episodes = parse_int("episodes", args.get("episodes", "100"), minimum=1)
        ...

    if __name__ == "__main__":
        raise SystemExit(run(main, doc=__doc__))
"""

from __future__ import annotations

import math
import sys
from typing import Callable, Iterable, Sequence

from mrbt_jax.safe_yaml import quote

HELP_FLAGS = ("-h", "--help")


class UsageError(SystemExit):
    """A bad command line. A SystemExit with status 2, so that a tool called without `run` still
    exits with the right status; `str()` is the one-line message `run` prints."""

    def __init__(self, message: str):
        super().__init__(2)
        self.message = message

    def __str__(self) -> str:
        return f"error: {self.message}"


class InputError(UsageError):
    """A bad input file or folder named on a valid command line (a spec that does not parse, a run
    folder without its checkpoint): the same one `error: ...` line and status 2 as a usage error,
    so that every tool exits 0 (done), 1 (the work itself failed) or 2 (bad usage or input)."""


def _listing(valid: Iterable[str]) -> str:
    return ", ".join(valid)


def key_value_pairs(argv: Sequence[str], valid: Iterable[str] | None = None, usage: str | None = None,
                    ) -> list[tuple[str, str]]:
    """`key=value` arguments as (key, value) pairs in command-line order; a key given twice is an
    error. With `valid`, a key not in it is an error listing the valid keys; without, the caller
    checks the keys (dotted keys such as `ppo.lr`)."""
    valid = None if valid is None else list(valid)
    hint = f"; valid keys: {_listing(valid)}" if valid else ""
    tail = f"\n{usage}" if usage else ""
    pairs = []
    for arg in argv:
        key, eq, value = arg.partition("=")
        key = key.strip()
        if not eq or not key:
            raise UsageError(f"argument {arg!r} is not key=value{hint}{tail}")
        if valid is not None and key not in valid:
            raise UsageError(f"unknown key {key!r}{hint}{tail}")
        first = next((v for k, v in pairs if k == key), None)
        if first is not None:  # which of the two was meant is not ours to guess
            raise UsageError(f"{key}= given twice ({quote(first)} and {quote(value.strip())}); give it once")
        pairs.append((key, value.strip()))
    return pairs


def key_values(argv: Sequence[str], valid: Iterable[str], required: Sequence[str] = (), usage: str | None = None,
               ) -> dict[str, str]:
    """`key=value` arguments as a dict, every key checked against `valid` and every key of
    `required` present."""
    valid = list(valid)
    args = dict(key_value_pairs(argv, valid, usage))
    missing = [k for k in required if k not in args]
    if missing:
        raise UsageError(f"missing {', '.join(f'{k}=' for k in missing)}; valid keys: {_listing(valid)}"
                         + (f"\n{usage}" if usage else ""))
    return args


def wants_help(argv: Sequence[str]) -> bool:
    return any(a in HELP_FLAGS for a in argv)


_TRUE, _FALSE = ("true", "1", "yes"), ("false", "0", "no")


def parse_bool(key: str, text: str) -> bool:
    low = str(text).strip().lower()
    if low in _TRUE or low in _FALSE:
        return low in _TRUE
    raise UsageError(f"{key} must be true or false, got {text!r}")


def parse_int(key: str, text: str, minimum: int | None = None) -> int:
    try:
        value = int(str(text).strip())
    except ValueError:
        value = None
    if value is None or (minimum is not None and value < minimum):
        wanted = "an int" if minimum is None else ("a positive int" if minimum == 1 else f"an int >= {minimum}")
        raise UsageError(f"{key} must be {wanted}, got {text!r}")
    return value


def parse_float(key: str, text: str) -> float:
    """A finite number: float() reads "nan" and "inf", which no setting of the project means."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise UsageError(f"{key} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"{key} must be a finite number, got {text!r}")
    return value


def parse_path(key: str, text: str) -> str:
    """A file or folder to write to: an empty value would write into the working directory."""
    if not str(text).strip():
        raise UsageError(f"{key} is empty; give the path to write to")
    return str(text).strip()


def parse_choice(key: str, text: str, choices: Sequence[str]) -> str:
    if text not in choices:
        raise UsageError(f"{key}={text!r}; valid: {_listing(choices)}")
    return text


def parse_list(text: str) -> list[str]:
    """A comma list; empty items dropped."""
    return [x.strip() for x in str(text).split(",") if x.strip()]


def parse_int_list(key: str, text: str, minimum: int | None = None) -> list[int]:
    items = parse_list(text)
    try:
        values = [int(x) for x in items]
    except ValueError:
        values = None
    if values is None or (minimum is not None and any(v < minimum for v in values)):
        wanted = "a comma list of ints" + ("" if minimum is None else f" >= {minimum}")
        raise UsageError(f"{key} must be {wanted}, got {text!r}")
    return values


def run(main: Callable, argv: Sequence[str] | None = None, doc: str | None = None) -> int:
    """Call `main(argv)` (argv defaults to sys.argv[1:]), the way every `python -m` tool starts:
    `-h` / `--help` prints `doc` (the tool's module docstring) and returns 0; a UsageError
    becomes its `error: ...` line on stderr and status 2. The status of a main that returns an
    int is that int, of one that returns anything else 0."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if doc and wants_help(argv):
        print(doc.strip())
        return 0
    try:
        result = main(argv)
    except UsageError as e:
        print(str(e), file=sys.stderr)
        return 2
    return result if isinstance(result, int) and not isinstance(result, bool) else 0
