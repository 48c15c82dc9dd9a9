"""Exceptions and warnings raised by recede.

Every error subclasses :class:`RecedeError` and, where it fits, the matching built-in, so that
``except ValueError`` keeps working for callers who do not know recede's types.

RecedeError               base of everything recede raises on purpose
InvalidParameterError     a value is outside what the parameter accepts (also a ValueError)
DimensionError            an array has the wrong shape for the system (also a ValueError)
UnknownParameterError     a keyword the function does not take (also a TypeError)
MissingParameterError     a required argument was not given (also a TypeError)
InfeasibleError           the optimisation problem has no solution (also a RuntimeError)
SolverError               the solver failed for another reason (also a RuntimeError)
BackendNotInstalledError  an optional package is missing (also an ImportError)
SpecError                 a TOML spec has a bad or missing key (also a ValueError)
RecedeWarning             a legal but risky choice
"""

from __future__ import annotations

__all__ = [
    "RecedeError",
    "InvalidParameterError",
    "DimensionError",
    "UnknownParameterError",
    "MissingParameterError",
    "InfeasibleError",
    "SolverError",
    "BackendNotInstalledError",
    "SpecError",
    "RecedeWarning",
]


class RecedeError(Exception):
    """Base class of the errors recede raises on purpose."""


class InvalidParameterError(RecedeError, ValueError):
    """A parameter value is not one the function accepts."""


class DimensionError(RecedeError, ValueError):
    """An array does not have the shape the system's dimensions require."""


class UnknownParameterError(RecedeError, TypeError):
    """A keyword argument the function does not take."""


class MissingParameterError(RecedeError, TypeError):
    """A required argument was not given."""


class InfeasibleError(RecedeError, RuntimeError):
    """The optimisation problem has no feasible point."""


class SolverError(RecedeError, RuntimeError):
    """The solver stopped without an answer for a reason other than infeasibility."""


class BackendNotInstalledError(RecedeError, ImportError):
    """An optional dependency needed for this call is not installed."""


class SpecError(RecedeError, ValueError):
    """A simulation spec (TOML) has a missing, unknown or ill-typed key."""


class RecedeWarning(UserWarning):
    """A legal but risky choice (for example a weight that makes the QP Hessian singular)."""
