"""Public names of a package resolved on first use (PEP 562).

``import recede`` then loads no solver, plotting or symbolic library (casadi, matplotlib, clarabel, the
scipy submodules) until a name that needs one is touched; ``from recede import LinearMPC``, ``rc.sets`` and
``dir(rc)`` work as with eager imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["attach"]


def attach(package: str, exports: Mapping[str, tuple[str, ...]],
           submodules: tuple[str, ...] = ()) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps a relative module (``".mpc"``) to the
    names it provides, ``submodules`` names subpackages reachable as attributes. Each name is imported once,
    then kept in the package's namespace."""
    where = {name: module for module, names in exports.items() for name in names}
    if len(where) != sum(len(names) for names in exports.values()):
        raise ValueError(f"{package}: a public name is listed under two modules")

    def __getattr__(name: str) -> Any:
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where) | set(submodules))

    return __getattr__, __dir__
