"""Stand-in modules for import-time dependencies the benchmark never calls.

Farama minigrid imports pygame at module level for its renderer; NAVIX imports wandb, distrax,
rlax and matplotlib at package import for its agents, experiment runner and plots. None of them
is touched when stepping an environment, and some (wandb, pygame) are large wheels that the
GPU machine, which has no network, does not carry. `import_with_placeholders` imports a module;
for each named dependency that is really missing it first registers a placeholder whose
attributes are inert classes, so `import x`, `from x import Y`, `class Z(x.Y)` and annotations
work, while calling anything raises a clear ImportError. Real packages are never shadowed.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


class PlaceholderError(ImportError):
    pass


def _inert(modname: str, attr: str):
    def fail(*_a, **_k):
        raise PlaceholderError(f"{modname}.{attr} is a benchmark placeholder: install {modname.split('.')[0]!r} "
                               "to use it")

    return type(attr, (), {"__init__": fail, "__call__": fail, "__init_subclass__": classmethod(lambda cls, **k: None),
                           "__class_getitem__": classmethod(lambda cls, item: cls)})


class _PlaceholderModule(types.ModuleType):
    __placeholder__ = True

    def __getattr__(self, attr):
        if attr.startswith("__") and attr.endswith("__"):
            raise AttributeError(attr)
        sub = f"{self.__name__}.{attr}"
        if sub in sys.modules:
            return sys.modules[sub]
        value = _inert(self.__name__, attr)
        setattr(self, attr, value)
        return value


def _missing(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is None
    except (ImportError, ValueError):
        return True


def install(names) -> list[str]:
    """Register placeholders for those of `names` (dotted names allowed: 'wandb.util') whose
    top-level package is not installed. Returns the top-level names that got placeholders."""
    placed = []
    for name in names:
        top = name.split(".")[0]
        if top in sys.modules and not getattr(sys.modules[top], "__placeholder__", False):
            continue  # the real package is already imported
        if top not in sys.modules and not _missing(top):
            continue
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            mod = ".".join(parts[:i])
            if mod not in sys.modules:
                m = _PlaceholderModule(mod)
                m.__path__ = []  # a package, so submodules resolve
                sys.modules[mod] = m
                if i > 1:
                    setattr(sys.modules[".".join(parts[:i - 1])], parts[i - 1], m)
        if top not in placed:
            placed.append(top)
    return placed


def import_with_placeholders(module: str, placeholders) -> tuple[types.ModuleType, list[str]]:
    """Import `module` (ImportError if it is itself missing), with placeholders for the missing
    ones among `placeholders`. Returns (module, placeholder names used)."""
    if _missing(module.split(".")[0]):
        raise ImportError(f"{module.split('.')[0]} is not installed")
    placed = install(placeholders)
    return importlib.import_module(module), placed


def placeholders_in_use() -> list[str]:
    return sorted(n for n, m in sys.modules.items() if getattr(m, "__placeholder__", False) and "." not in n)
