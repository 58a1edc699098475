"""Configuration of `python -m llm.generate`: defaults, config files, `key=value` overrides.

`config=NAME` reads `llm/configs/NAME.yaml` (or a path to a YAML file); overrides are dotted
keys (`llm.mode=replay`, `pipeline.max_rounds=3`). Values are read with `mrbt_jax.safe_yaml`, which
turns text into plain scalars and lists and runs nothing. An unknown key or a value of the wrong
type is an error that names the key and lists the valid ones.
"""

from __future__ import annotations

import copy
import math
import pathlib

from mrbt_jax.cli import UsageError, key_value_pairs
from mrbt_jax.safe_yaml import InputFileError, load_yaml_text, quote, read_data_file

CONFIG_DIR = pathlib.Path(__file__).parent / "configs"
MODES = ("live", "record", "replay")

_NUM = (int, float)
_OPT_STR = (str, type(None))
_OPT_INT = (int, type(None))
_OPT_NUM = (int, float, type(None))

# key -> (default, allowed types)
SCHEMA: dict[str, tuple] = {
    "task_space": (None, _OPT_STR),
    "out": (None, _OPT_STR),
    "llm.mode": ("live", (str,)),
    "llm.model": (None, _OPT_STR),
    "llm.base_url": (None, _OPT_STR),
    "llm.api_key_env": (None, _OPT_STR),
    "llm.timeout_s": (120.0, _NUM),
    "llm.max_retries": (3, (int,)),
    "llm.backoff_s": (2.0, _NUM),
    "llm.transcript": (None, _OPT_STR),
    # the server plays replies written by people (tests, demos): the spec is then hand-written
    "llm.scripted": (False, (bool,)),
    # attach counterexample pictures (PNG, base64 data URLs) to debug prompts: for multimodal models
    "llm.images": (False, (bool,)),
    "llm.max_images": (4, (int,)),
    "pipeline.prompt_version": ("v1", (str,)),
    "pipeline.max_subtasks": (8, (int,)),
    "pipeline.max_corrections": (3, (int,)),
    "pipeline.max_rounds": (5, (int,)),
    "pipeline.require_task_vars": (True, (bool,)),
    "pipeline.completion_checks": (["completion_correctness", "completion_nontriviality", "maximal_reward"], (list,)),
    "pipeline.proximity_checks": (["proximity_correctness", "proximity_nontriviality"], (list,)),
    "pipeline.final_check": (True, (bool,)),
    "pipeline.temperature": (0.0, _OPT_NUM),
    "pipeline.seed": (0, _OPT_INT),
    "pipeline.max_tokens": (None, _OPT_INT),
    "pipeline.json_mode": (False, (bool,)),
    "verify.enabled": (True, (bool,)),
    "verify.horizon": (25, (int,)),
    "verify.n_distinct": (10, (int,)),
    "verify.timeout_s": (60.0, _NUM),
    "verify.inconclusive": ("reject", (str,)),
    "verify.distinct": ("initial", (str,)),
    "verify.induction": (True, (bool,)),
    "verify.symmetry": ("auto", (str,)),
    "verify.seed": (0, (int,)),
}


class ConfigError(ValueError):
    pass


def _flatten(tree, prefix="") -> dict:
    out = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def keys_listing(key: str | None = None) -> str:
    """The valid keys, short enough for one line: sections as `llm.<key>`, and the keys of the
    section that `key` names."""
    top = [k for k in SCHEMA if "." not in k]
    sections = list(dict.fromkeys(k.split(".")[0] for k in SCHEMA if "." in k))
    out = "valid keys: " + ", ".join(top + [f"{s}.<key>" for s in sections])
    section = key.split(".")[0] if key and "." in key else None
    if section in sections:
        out += f"; {section}. keys: " + ", ".join(k.split(".", 1)[1] for k in SCHEMA if k.startswith(section + "."))
    return out


def _set(flat: dict, key: str, value, origin: str) -> None:
    if key not in SCHEMA:
        import difflib

        close = difflib.get_close_matches(key, list(SCHEMA), n=1)
        mean = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"{origin}: unknown key {quote(key)}{mean}; {keys_listing(key)}")
    types = SCHEMA[key][1]
    if isinstance(value, bool) and bool not in types:
        raise ConfigError(f"{origin}: {key} must be {_type_names(types)}, got a boolean")
    if not isinstance(value, types):
        raise ConfigError(f"{origin}: {key} must be {_type_names(types)}, got {quote(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{origin}: {key} must be a finite number, got {value!r}")
    flat[key] = value


def _type_names(types) -> str:
    return " or ".join({int: "an integer", float: "a number", str: "a string", bool: "true/false",
                        list: "a list", type(None): "null"}[t] for t in types)


def load_config(args: list[str]) -> dict:
    """Resolved flat config from CLI arguments `config=NAME` and `key=value`."""
    flat = {k: copy.deepcopy(v[0]) for k, v in SCHEMA.items()}
    overrides = []
    name = None
    try:
        pairs = key_value_pairs(args)
    except UsageError as e:
        raise ConfigError(f"{e.message}; config=<name>, {keys_listing()}") from None
    for k, v in pairs:
        if k == "config":
            name = v
        else:
            overrides.append((k, v))
    if name is not None:
        path = pathlib.Path(name) if name.endswith((".yaml", ".yml")) else CONFIG_DIR / f"{name}.yaml"
        if not path.is_file():
            have = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")))
            what = "is a directory, not a file" if path.is_dir() else "not found"
            raise ConfigError(f"config {name!r}: {path} {what}; configs: {have}")
        try:
            data = read_data_file(path, "config file") or {}
        except InputFileError as e:
            raise ConfigError(str(e)) from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping at the top level")
        for k, v in _flatten(data).items():
            _set(flat, k, v, str(path))
    for k, v in overrides:
        try:
            value = load_yaml_text(v, f"command line {k}") if v != "" else None
        except InputFileError as e:
            raise ConfigError(str(e)) from None
        _set(flat, k, value, "command line")
    if not flat["task_space"]:
        raise ConfigError("no task space: give config=<name> (llm/configs/) or task_space=<name>")
    if flat["llm.mode"] not in MODES:
        raise ConfigError(f"llm.mode must be one of {', '.join(MODES)}, got {flat['llm.mode']!r}")
    return flat
