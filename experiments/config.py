"""Experiment configs: defaults, YAML files under experiments/configs/, `key=value` overrides.

    cfg = resolve_config(["config=lockedroom", "ablation=all", "ppo.lr=1e-3"])

A value is parsed as YAML (`1e-3`, `true`, `null`, `[a, b]`); dotted keys reach into the nested
tables `ppo.` (fields of mrbt_jax.ppo.PPOConfig) and `env_kwargs.` (keyword arguments of
envs.make). Unknown keys are errors that list the valid ones.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

from mrbt_jax.cli import UsageError, key_value_pairs
from mrbt_jax.safe_yaml import InputFileError, load_yaml_text, quote
from mrbt_jax.spec_files import CONFIG_DIR, read_config_file

DEFAULTS: dict[str, Any] = {
    "config": None,  # name of a file in experiments/configs (or a path); set by the CLI
    "env": None,  # envs.make name: doorkey | lockedroom | dronesupplier | pickandplace | pickandplace2
    "stochastic": False,
    "env_kwargs": {},  # extra keyword arguments of envs.make (e.g. size=6 for doorkey)
    "spec": None,  # MRBT spec file; default experiments/specs/<task space>.yaml
    "ablation": "mrbt",  # task | procedure | rbt | mrbt | all
    "total_steps": 2_000_000,  # env steps per run (per seed and ablation)
    "seeds": "auto",  # number of seeds; auto: gpu_seeds on an accelerator, cpu_seeds on the CPU
    "gpu_seeds": 4,
    "cpu_seeds": 1,
    "seed": 0,  # seed i of a run uses PRNG key seed + i (the same for every ablation)
    "preset": "fast",  # PPO preset: paper | fast
    "ppo": {},  # overrides of PPOConfig fields
    "eval_episodes": 100,  # final evaluation episodes per run
    "eval_greedy": False,  # evaluate with argmax actions instead of sampling
    "checkpoints": 16,  # about this many checkpoints (and progress updates) per run
    "out": "results",  # parent folder of run folders
    "name": None,  # run folder name; default <config>-<ablation>-<timestamp>
    "resume": None,  # path of a run folder to continue from its last checkpoint
    "progress": True,  # show the progress bar
    "devices": 1,  # devices to spread the runs over: a count or "all" (mrbt_jax.sharding)
    "mesh": "auto",  # auto | runs | data | runs=R,data=D: which axis the devices split
    "distributed": False,  # call jax.distributed.initialize() first (multi-host; one process per host)
    "logger": "none",  # none | tensorboard (<run>/tb event files) | wandb (offline by default): experiments.loggers
    # GPU: deterministic XLA kernels and no autotuning, so that the same command on the same card
    # gives the same metrics (CPU runs are bit-identical either way); experiments/reproducibility.py
    "reproducible": False,
    # envs the auto-reset resets per pass: auto (on a GPU every env every step up to 4096 envs per
    # group, the finished envs compacted otherwise) | a positive int | null (every env every step);
    # the same results either way, only the speed differs (mrbt_jax.autoreset.AutoReset)
    "reset_chunk": "auto",
}

ABLATION_CHOICES = ("task", "procedure", "rbt", "mrbt", "all")
#: keys that are true or false; YAML reads yes/no/on/off as such, anything else is refused, not coerced
BOOL_KEYS = ("stochastic", "eval_greedy", "progress", "distributed", "reproducible")
#: keys that are text (or unset); a number or list there is a mistake, not a name
TEXT_KEYS = ("env", "spec", "out", "name", "mesh", "resume", "preset", "ablation", "logger")
LOGGER_CHOICES = ("none", "tensorboard", "wandb")


class ConfigError(ValueError):
    pass


def _ppo_fields() -> list[str]:
    from mrbt_jax.ppo import PPOConfig

    return [f.name for f in dataclasses.fields(PPOConfig) if f.name != "total_steps"]


def valid_keys() -> list[str]:
    keys = [k for k in DEFAULTS if k not in ("ppo", "env_kwargs")]
    return keys + [f"ppo.{f}" for f in _ppo_fields()] + ["env_kwargs.<name>"]


def keys_listing(key: str | None = None) -> str:
    """The valid keys for an error about `key`, short enough for one line: the ppo. fields for a
    ppo. key, else the top-level keys (ppo. and env_kwargs. as one entry each)."""
    if key is not None and key.startswith("ppo."):
        return "valid keys: " + ", ".join(f"ppo.{f}" for f in _ppo_fields())
    top = [k for k in DEFAULTS if k not in ("ppo", "env_kwargs")]
    return "valid keys: " + ", ".join(top + ["ppo.<PPOConfig field>", "env_kwargs.<name>"])


def _unknown_key(origin: str, key: str, hint: str = "") -> ConfigError:
    import difflib

    close = difflib.get_close_matches(str(key), valid_keys(), n=1) if isinstance(key, str) else []
    mean = f" (did you mean {close[0]!r}?)" if close and not hint else ""
    return ConfigError(f"{origin}: unknown key {quote(key)}{hint}{mean}; {keys_listing(str(key))}")


def _parse_value(text: str):
    for number in (int, float):  # YAML 1.1 reads "1e-3" as a string
        try:
            return number(text)
        except ValueError:
            pass
    try:
        return load_yaml_text(text, "command-line value") if text != "" else ""
    except InputFileError:  # not YAML: the text itself (validation names the key if that is wrong)
        return text


def _set(cfg: dict, key: str, value, origin: str):
    parts = key.split(".")
    if parts[0] not in DEFAULTS:
        raise _unknown_key(origin, key)
    if len(parts) == 1:
        if parts[0] in ("ppo", "env_kwargs"):
            if not isinstance(value, dict):
                raise ConfigError(f"{origin}: {key} must be a mapping")
            for k, v in value.items():
                _set(cfg, f"{key}.{k}", v, origin)
            return
        cfg[key] = value
        return
    if len(parts) != 2 or parts[0] not in ("ppo", "env_kwargs"):
        raise _unknown_key(origin, key)
    if parts[0] == "ppo" and parts[1] not in _ppo_fields():
        hint = " (set total_steps at the top level)" if parts[1] == "total_steps" else ""
        raise _unknown_key(origin, key, hint)
    cfg[parts[0]][parts[1]] = value


def load_config_file(name_or_path: str) -> dict:
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
        raise ConfigError(f"no config {name_or_path!r} ({path}); known configs: {', '.join(known)}")
    try:
        data = read_config_file(path)
    except ValueError as e:  # not a mapping
        raise ConfigError(str(e)) from None
    return _numbers(data)


def read_run_config(run_dir) -> dict:
    """The config.yaml that experiments.run saved in a run folder, read with the input limits of
    mrbt_jax.safe_yaml (it may have been edited by hand); a bad one is a UsageError."""
    from mrbt_jax.safe_yaml import read_data_file

    path = Path(run_dir) / "config.yaml"
    try:
        data = read_data_file(path, "run config")
    except InputFileError as e:
        raise UsageError(str(e)) from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise UsageError(f"run config {path}: not a saved run config (a mapping with a 'config' mapping)")
    return data


def _numbers(value):
    """YAML 1.1 leaves "1e-3" a string; read such strings as the numbers they are."""
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    if isinstance(value, str):
        parsed = _parse_value(value)
        return parsed if isinstance(parsed, (int, float)) and not isinstance(parsed, bool) else value
    return value


def parse_overrides(argv: list[str]) -> list[tuple[str, Any]]:
    """`key=value` arguments (mrbt_jax.cli) with YAML-read values; the keys are checked by `_set`
    (dotted ones reach into `ppo.` and `env_kwargs.`)."""
    try:
        pairs = key_value_pairs(argv)
    except UsageError as e:
        raise ConfigError(f"{e.message}; {keys_listing()}") from None
    return [(k, _parse_value(v)) for k, v in pairs]


def resolve_config(argv: list[str]) -> dict:
    """Defaults <- config file (config=...) <- command-line overrides, validated."""
    cfg = copy.deepcopy(DEFAULTS)
    overrides = parse_overrides(argv)
    keys = [k for k, _ in overrides]
    if "config" in keys:
        name = dict(overrides)["config"]
        cfg["config"] = str(name)
        for k, v in load_config_file(str(name)).items():
            if k == "config":
                raise ConfigError(f"config file {name}: may not set 'config'")
            _set(cfg, k, v, f"config file {name}")
    for k, v in overrides:
        if k != "config":
            _set(cfg, k, v, "command line")
    return validate(cfg)


def validate(cfg: dict) -> dict:
    for k in BOOL_KEYS:
        if not isinstance(cfg[k], bool):
            raise ConfigError(f"{k} must be true or false, got {quote(cfg[k])}")
    for k in TEXT_KEYS:
        if cfg[k] is not None and not isinstance(cfg[k], str):
            raise ConfigError(f"{k} must be a string, got {quote(cfg[k])}")
        if isinstance(cfg[k], str) and not cfg[k].strip():  # `out=` would put run folders in the cwd
            default = "" if DEFAULTS[k] is None else f" for its default {quote(DEFAULTS[k])}"
            raise ConfigError(f"{k} is empty; leave it out{default}")
    if cfg["logger"] not in LOGGER_CHOICES:
        raise ConfigError(f"logger={quote(cfg['logger'])}; valid: {', '.join(LOGGER_CHOICES)}")
    if cfg["logger"] == "wandb":
        import importlib.util

        if importlib.util.find_spec("wandb") is None:
            raise ConfigError("logger=wandb needs the wandb package (pip install wandb)")
    from mrbt_jax.autoreset import is_reset_chunk

    if not is_reset_chunk(cfg["reset_chunk"]):
        raise ConfigError(f"reset_chunk must be 'auto', a positive int or null, got {quote(cfg['reset_chunk'])}")
    if cfg["resume"] is not None:
        return cfg
    if not cfg["env"]:
        raise ConfigError("no environment: pass config=<name> (one of "
                          f"{', '.join(sorted(p.stem for p in CONFIG_DIR.glob('*.yaml')))}) or env=<name>")
    if cfg["ablation"] not in ABLATION_CHOICES:
        raise ConfigError(f"ablation={quote(cfg['ablation'])}; valid: {', '.join(ABLATION_CHOICES)}")
    if cfg["seeds"] != "auto" and (not isinstance(cfg["seeds"], int) or isinstance(cfg["seeds"], bool)
                                   or cfg["seeds"] < 1):
        raise ConfigError(f"seeds must be a positive int or 'auto', got {quote(cfg['seeds'])}")
    for k in ("total_steps", "gpu_seeds", "cpu_seeds", "eval_episodes", "checkpoints"):
        if not isinstance(cfg[k], int) or isinstance(cfg[k], bool) or cfg[k] < 1:
            raise ConfigError(f"{k} must be a positive int, got {quote(cfg[k])}")
    if not isinstance(cfg["seed"], int) or isinstance(cfg["seed"], bool):
        raise ConfigError(f"seed must be an int, got {quote(cfg['seed'])}")
    if cfg["devices"] not in ("all",) and (isinstance(cfg["devices"], bool) or not isinstance(cfg["devices"], int)
                                           or cfg["devices"] < 1):
        raise ConfigError(f"devices must be a positive int or 'all', got {quote(cfg['devices'])}")
    if not isinstance(cfg["distributed"], bool):
        raise ConfigError(f"distributed must be true or false, got {quote(cfg['distributed'])}")
    from mrbt_jax.ppo import PRESETS, make_config

    if cfg["preset"] not in PRESETS:
        raise ConfigError(f"preset={quote(cfg['preset'])}; valid: {', '.join(PRESETS)}")
    try:
        make_config(cfg["preset"], total_steps=cfg["total_steps"], **cfg["ppo"])
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e)) from None
    return cfg


def ppo_config(cfg: dict):
    from mrbt_jax.ppo import make_config

    return make_config(cfg["preset"], total_steps=cfg["total_steps"], **cfg["ppo"])
