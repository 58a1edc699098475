"""Where the repository keeps its spec files, and which one a task space or a config trains with.

The one resolver of spec files for every CLI and layer (training, verification, rendering,
benchmarks). Shipped specs and experiment configs are data files of the repository
(`experiments/specs/`, `experiments/configs/`), read here by path, so that layers below
`experiments` can resolve them without importing it.

    spec_for_task_space("doorkey-6x6")            # experiments/specs/doorkey.yaml (the family's)
    spec_for_config(cfg["spec"], "lockedroom")    # an explicit spec file, else the task space's
    spec_for_name("doorkey_stochastic")           # a file, a shipped spec or an experiment config
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mrbt_jax.safe_yaml import read_data_file

#: the repository root: explicit spec paths given relative to it resolve from any directory
REPO_ROOT = Path(__file__).resolve().parent.parent
#: the shipped MRBT specs, <task space>.yaml and variants such as <task space>_drop_safe.yaml
SPEC_DIR = REPO_ROOT / "experiments" / "specs"
#: the experiment configs of `python -m experiments.run config=<name>`
CONFIG_DIR = REPO_ROOT / "experiments" / "configs"


def shipped_spec_path(name: str) -> Path:
    """The shipped spec file called `name` (a task space or a variant); it may not exist."""
    return SPEC_DIR / f"{name}.yaml"


def resolve_spec_file(path: str | Path) -> Path:
    """A spec path as given when it exists (relative to the working directory), else relative to
    the repository root when it exists there (configs name repo-relative paths), else as given, so
    that the loader reports the path the user wrote."""
    given = Path(path)
    if given.exists() or given.is_absolute() or not (REPO_ROOT / given).exists():
        return given
    return REPO_ROOT / given


def spec_for_task_space(task_space: str) -> Path:
    """The shipped spec of a task space, else its family's (doorkey for doorkey-6x6)."""
    family = task_space.split("-")[0]
    candidates = [shipped_spec_path(task_space)] + ([shipped_spec_path(family)] if family != task_space else [])
    for path in candidates:
        if path.exists():
            return path
    raise FileNotFoundError(f"no MRBT spec for task space {task_space!r}: looked for "
                            f"{', '.join(map(str, candidates))}; pass spec=<file>")


def spec_for_config(spec: str | Path | None, task_space: str) -> Path:
    """The spec a config trains with: its `spec` when set, else the task space's shipped one."""
    return resolve_spec_file(spec) if spec is not None else spec_for_task_space(task_space)


@dataclasses.dataclass(frozen=True)
class ConfigSpec:
    """What an experiment config file says about its spec: enough to verify what it trains."""
    config: str  # the config's name
    env: str  # its task space (the configs' env names are task-space names)
    stochastic: bool
    spec: Path  # the spec file it trains with


def load_spec_for(spec: str | Path | None, task_space: str):
    """(spec, path) that a run of `task_space` trains with (`spec_for_config`), loaded. A spec
    written for a family name (doorkey) is re-targeted at a resized variant (doorkey-6x6) and
    validated again. The task spaces must be registered (import envs first)."""
    from mrbt_jax.spec import load_spec, spec_from_dict

    path = spec_for_config(spec, task_space)
    loaded = load_spec(str(path))
    if loaded.task_space != task_space:
        data = loaded.to_dict()
        data["task_space"] = task_space
        loaded = spec_from_dict(data, origin=f"{path} (re-targeted at {task_space})")
    return loaded, str(path)


def read_config_file(path: Path) -> dict:
    """The mapping of a YAML config file (experiments.config validates its keys); an unreadable
    file raises InputFileError, a ValueError."""
    data = read_data_file(path, "config file") or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a config file must be a mapping")
    return data


def config_spec(name: str) -> ConfigSpec | None:
    """The spec of experiment config `name` (None when there is no such config)."""
    path = CONFIG_DIR / f"{name}.yaml"
    if not path.exists():
        return None
    data = read_config_file(path)
    env = str(data.get("env") or "")
    if not env:
        raise ValueError(f"{path}: no env, so no task space to find a spec for")
    return ConfigSpec(name, env, bool(data.get("stochastic", False)), spec_for_config(data.get("spec"), env))


def known_names() -> list[str]:
    """Every name `spec_for_name` accepts besides file paths: shipped specs and experiment configs."""
    return sorted({p.stem for p in SPEC_DIR.glob("*.yaml")} | {p.stem for p in CONFIG_DIR.glob("*.yaml")})


def spec_for_name(name: str) -> tuple[Path, ConfigSpec | None]:
    """For a CLI's `spec=` or `config=`: an existing spec file; else the shipped spec of that name
    (a task space, or a variant such as doorkey_drop_safe); else the spec an experiment config of
    that name trains with (returned with what the config says, e.g. that it is stochastic)."""
    as_file = resolve_spec_file(name)
    if as_file.suffix in (".yaml", ".yml", ".json") and as_file.exists():
        return as_file, None
    if shipped_spec_path(name).exists():
        return shipped_spec_path(name), None
    found = config_spec(name)
    if found is not None:
        return found.spec, found
    raise FileNotFoundError(f"no spec file, shipped spec or experiment config named {name!r}; "
                            f"known: {', '.join(known_names())}")
