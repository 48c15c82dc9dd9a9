"""The frozen result of one controller solve (defined with the controller contract, in recede._controller)."""

from .._controller import Solution

__all__ = ["Solution"]
