"""Old import paths (before 0.2's subpackages) kept for one release, with a warning.

Each old module (``mjxreward.training``, ``mjxreward.env`` ...) is a stub whose module
``__getattr__`` finds the name in its new home, warns ``DeprecationWarning`` naming that
home, and returns the same object.
"""

from __future__ import annotations

import importlib
import types
import warnings
from typing import Callable, Mapping, Sequence

REMOVED_IN = "0.3"

#: The 0.1 modules that are stubs now (``mjxreward/<name>.py``).
STUBS = ("training", "offpolicy", "env", "scene", "train_toy", "checkpoint", "stats",
         "analysis", "plots", "rendering")


def _public(module: str) -> set[str]:
    """The names ``module`` offers: its ``__all__``, else what it defines itself (functions
    and classes whose ``__module__`` is ``module``, and constants), never imported modules."""
    mod = importlib.import_module(module)
    if hasattr(mod, "__all__"):
        return set(mod.__all__)
    return {n for n, v in vars(mod).items()
            if not n.startswith("_") and not isinstance(v, types.ModuleType)
            and getattr(v, "__module__", module) == module}


def _home(name: str, homes: Sequence[str]) -> str | None:
    """The first module of ``homes`` that offers ``name``."""
    return next((m for m in homes if name in _public(m)), None)


def alias(old: str, homes: Sequence[str], renamed: Mapping[str, tuple[str, str]] = {}
          ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the stub module ``old``.

    Args:
      old: the stub's own ``__name__``.
      homes: the new modules, searched in order for a public name.
      renamed: old name -> (new module, new name), for names that changed.
    """

    def __getattr__(name: str):
        if name in renamed:
            module, new = renamed[name]
        else:
            module, new = _home(name, homes), name
            if module is None:
                raise AttributeError(f"module {old!r} has no attribute {name!r} (it moved in "
                                     f"0.2; see the README's 'What is where')")
        warnings.warn(f"{old}.{name} is deprecated and goes in {REMOVED_IN}; use "
                      f"{module}.{new}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(module), new)

    def __dir__() -> list[str]:
        return sorted(set(renamed).union(*(_public(m) for m in homes)))

    return __getattr__, __dir__
