"""Shims for the controllers not yet on the Controller base (``recede._controller``): they go with them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NoReturn

from .._controller import rebuild
from .._validate import reject_unknown_keywords
from ._parameters import fill_preview as _fill_preview

__all__ = ["reject_keywords", "rebuild_controller", "_fill_preview"]


def rebuild_controller(cls: type, args: Mapping[str, Any]) -> Any:
    """Construct ``cls(**args)``: how every controller is unpickled (controllers travel as their arguments)."""
    return rebuild(cls, args)


def reject_keywords(owner: str, unknown: Mapping[str, Any]) -> NoReturn:
    """Raise the same error ``checked_keywords`` would, for the per-step methods' ``**unknown``."""
    reject_unknown_keywords(owner, unknown, ("x", "r", "u_prev", "v"))
