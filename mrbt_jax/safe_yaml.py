"""The one reader of YAML (and JSON) input files: spec files, experiment and LLM configs, saved
run configs, `key=value` values.

    data = read_data_file("experiments/specs/doorkey.yaml", what="spec file")
    value = load_yaml_text("[a, b]", origin="command line ppo.lr")

Files come from users and from language models, so `yaml.safe_load` alone is not enough: it
recurses once per nesting level (a file nested 5,000 deep ends in RecursionError), expands
nothing itself but hands back shared objects whose printing explodes (a 1.5 KB "billion laughs"
file prints gigabytes in an error message), silently keeps the last of two equal keys, and
reads bytes that are not UTF-8 as a traceback. Every limit here is a one-line `InputFileError`
naming the file, and where it is, the line or byte offset.
"""

from __future__ import annotations

import json
import re
import reprlib
from pathlib import Path
from typing import Any

import yaml

#: files larger than this are refused before they are read
MAX_BYTES = 1_000_000
#: deepest nesting of mappings and lists; the project's files use fewer than 6 levels
MAX_DEPTH = 64
#: nodes of the document with every alias expanded (what printing or copying it would visit)
MAX_EXPANDED_NODES = 100_000
#: a message quoting a value shows at most this much of it
MAX_QUOTE = 120

_quote = reprlib.Repr()
_quote.maxstring = MAX_QUOTE
_quote.maxother = MAX_QUOTE
_quote.maxlist = _quote.maxtuple = _quote.maxdict = _quote.maxset = 8
_quote.maxlevel = 3


def quote(value: Any) -> str:
    """`repr(value)` cut short: error messages quote input values, and an input value can be
    huge (an expanded alias) or self-referencing."""
    text = _quote.repr(value)
    return text if len(text) <= 2 * MAX_QUOTE else text[: 2 * MAX_QUOTE] + "..."


def one_line(text: str, limit: int = 400) -> str:
    """A message squeezed onto one bounded line."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


class InputFileError(ValueError):
    """An input file (or text) that cannot be read as data; the message is one line that names
    it."""


def _where(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "unknown position"


class _LimitedLoader(yaml.SafeLoader):
    """SafeLoader with a depth limit while composing (before Python's recursion limit is near),
    an expansion limit on aliases, and duplicate keys refused."""

    def __init__(self, stream, origin: str):
        super().__init__(stream)
        self._origin, self._depth = origin, 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise InputFileError(f"{self._origin}: nested deeper than {MAX_DEPTH} levels at {_where(mark)}")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # keys written beside a `<<:` merge override the merged ones, as YAML says
                try:
                    key = self.construct_object(key_node, deep=True)
                    hash(key)
                except TypeError:
                    continue  # an unhashable key: the base class names it
                if key in seen:
                    raise InputFileError(f"{self._origin}: duplicate key {quote(key)} at {_where(key_node.start_mark)} "
                                         f"(first at line {seen[key]}); each key may appear once")
                seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


def _check_expansion(node, origin: str) -> None:
    """Refuse a document whose aliases expand past MAX_EXPANDED_NODES, or refer to themselves.
    Sizes are memoised per node, so the check is linear in the file, not in its expansion."""
    sizes: dict[int, int] = {}
    stack = [(node, False)]
    open_nodes: set[int] = set()
    while stack:
        n, children_done = stack.pop()
        key = id(n)
        if children_done:
            open_nodes.discard(key)
            kids = _children(n)
            total = 1 + sum(sizes[id(c)] for c in kids)
            if total > MAX_EXPANDED_NODES:
                raise InputFileError(f"{origin}: aliases expand to more than {MAX_EXPANDED_NODES} values "
                                     f"(at {_where(n.start_mark)}); refusing an alias bomb")
            sizes[key] = total
            continue
        if key in sizes:
            continue
        if key in open_nodes:
            raise InputFileError(f"{origin}: an alias refers to the value that contains it "
                                 f"(at {_where(n.start_mark)}); recursive data is not allowed")
        open_nodes.add(key)
        stack.append((n, True))
        for c in _children(n):
            if id(c) in open_nodes:
                raise InputFileError(f"{origin}: an alias refers to the value that contains it "
                                     f"(at {_where(c.start_mark)}); recursive data is not allowed")
            if id(c) not in sizes:
                stack.append((c, False))


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [x for pair in node.value for x in pair]
    return []


def _yaml_message(e: yaml.YAMLError) -> str:
    if isinstance(e, yaml.reader.ReaderError):  # raised before any line is known: only an offset
        return one_line(f"invalid YAML: unacceptable character #x{e.character:04x} at character offset {e.position} "
                        f"({e.reason})"
                        if isinstance(e.character, int) else f"invalid YAML: {e.reason} at offset {e.position}")
    mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
    problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e)
    context = getattr(e, "context", None)
    if context and context != problem:
        cmark = getattr(e, "context_mark", None)
        problem += f" ({context}{'' if cmark is None else ' from ' + _where(cmark)})"
    return one_line(f"invalid YAML at {_where(mark)}: {problem}" if mark is not None else f"invalid YAML: {problem}")


def _too_long(text: str, origin: str, max_bytes: int) -> None:
    if len(text) > max_bytes:
        raise InputFileError(f"{origin}: {len(text)} characters; at most {max_bytes} ({_mb(max_bytes)}) are read")


def _mb(n: int) -> str:
    return f"{n / 1e6:g} MB"


def load_yaml_text(text: str, origin: str = "<text>", max_bytes: int = MAX_BYTES) -> Any:
    """One YAML document from `text`, with the limits of this module; `origin` names it in errors."""
    _too_long(text, origin, max_bytes)
    loader = None
    try:
        loader = _LimitedLoader(text, origin)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node, origin)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        raise InputFileError(f"{origin}: {_yaml_message(e)}") from None
    except RecursionError:  # a construct this module does not bound (deep flow keys)
        raise InputFileError(f"{origin}: nested too deeply to read") from None
    finally:
        if loader is not None:
            loader.dispose()


def _json_no_duplicates(origin: str):
    def hook(pairs):
        out = {}
        for k, v in pairs:
            if k in out:
                raise InputFileError(f"{origin}: duplicate key {quote(k)}; each key may appear once")
            out[k] = v
        return out
    return hook


def _json_constant(origin: str):
    def refuse(name):
        raise InputFileError(f"{origin}: {name} is not valid JSON; write numbers as numbers")
    return refuse


def load_json_text(text: str, origin: str = "<text>", max_bytes: int = MAX_BYTES) -> Any:
    _too_long(text, origin, max_bytes)
    depth = max_depth = 0
    # the decoder recurses per level: count the brackets outside strings first
    brackets = re.sub(r"[^\[\]{}]+", "", re.sub(r'"(?:[^"\\]|\\.)*"', "", text))
    for ch in brackets:
        if ch in "[{":
            depth += 1
            max_depth = max(max_depth, depth)
        elif ch in "]}":
            depth -= 1
    if max_depth > MAX_DEPTH:
        raise InputFileError(f"{origin}: nested deeper than {MAX_DEPTH} levels")
    try:
        return json.loads(text, object_pairs_hook=_json_no_duplicates(origin), parse_constant=_json_constant(origin))
    except json.JSONDecodeError as e:
        raise InputFileError(f"{origin}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except RecursionError:
        raise InputFileError(f"{origin}: nested too deeply to read") from None


def read_text_file(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES) -> str:
    """The text of an input file: it must exist, be a regular file, at most `max_bytes`, UTF-8."""
    path = Path(path)
    if path.is_dir():
        raise InputFileError(f"{what} {path} is a directory; give a file")
    if not path.exists():
        raise InputFileError(f"{what} not found: {path}")
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise InputFileError(f"{what} {path}: {size} bytes; at most {max_bytes} ({_mb(max_bytes)}) are read")
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as e:
        raise InputFileError(f"{what} {path}: cannot read: {e.strerror or e}") from None
    if len(raw) > max_bytes:  # a file that grew, or a device without a size
        raise InputFileError(f"{what} {path}: more than {max_bytes} bytes ({_mb(max_bytes)}); at most that is read")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputFileError(f"{what} {path}: not UTF-8 text: byte 0x{raw[e.start]:02x} at byte offset {e.start} "
                             f"({e.reason})") from None


def read_data_file(path: str | Path, what: str = "file", max_bytes: int = MAX_BYTES) -> Any:
    """A YAML file (JSON when the name ends in .json) as Python data, with every limit above."""
    path = Path(path)
    text = read_text_file(path, what, max_bytes)
    origin = f"{what} {path}"
    return (load_json_text(text, origin, max_bytes) if path.suffix == ".json"
            else load_yaml_text(text, origin, max_bytes))
