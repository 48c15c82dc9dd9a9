"""Input checks used by every public entry point: shapes, finiteness, weights, bounds, options.

One place for the message templates, so that every error reads the same way:
``"<name> of <owner> must be <expected>; got <given>."``
"""

from __future__ import annotations

import difflib
import functools
import inspect
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NoReturn, ParamSpec, TypeVar

import numpy as np
from numpy.typing import NDArray

from .errors import DimensionError, InvalidParameterError, MissingParameterError, UnknownParameterError

__all__ = [
    "describe",
    "as_matrix",
    "as_vector",
    "as_weight",
    "as_int",
    "as_float",
    "as_choice",
    "as_bounds",
    "check_psd",
    "checked_keywords",
    "reject_unknown_keywords",
    "reject_missing",
    "check_measured",
    "format_mode",
    "as_factors",
]

FloatArray = NDArray[np.float64]
P = ParamSpec("P")
R = TypeVar("R")

_PSD_TOL = 1e-10
_SYM_TOL = 1e-9


def describe(value: Any) -> str:
    """A short description of a given value for error messages."""
    if isinstance(value, np.ndarray):
        if value.size <= 6:
            return f"{np.array2string(value, precision=4, separator=', ')} (shape {value.shape})"
        return f"an array of shape {value.shape}"
    if isinstance(value, (list, tuple)) and len(value) > 6:
        return f"a {type(value).__name__} of length {len(value)}"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _where(name: str, owner: str | None) -> str:
    return f"{name} of {owner}" if owner else name


def _to_float_array(value: Any, name: str, owner: str | None) -> FloatArray:
    if isinstance(value, (str, bytes)) or value is None:
        raise InvalidParameterError(f"{_where(name, owner)} must be numeric; got {describe(value)}.")
    dtype = getattr(value, "dtype", None)
    if isinstance(value, complex) or (isinstance(dtype, np.dtype) and dtype.kind == "c"):
        raise InvalidParameterError(f"{_where(name, owner)} must be real; got the complex {describe(value)}.")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"{_where(name, owner)} must be numeric (a number, a nested list or an array); "
            f"got {describe(value)}."
        ) from exc
    return arr


def _check_finite(arr: FloatArray, name: str, owner: str | None, allow_inf: bool) -> None:
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        kind = "NaN" if allow_inf else "NaN or infinite values"
        raise InvalidParameterError(
            f"{_where(name, owner)} must not contain {kind}; found {arr[where]} at index {where}."
        )


def _shape_text(shape: Sequence[int | None], labels: Sequence[str] | None) -> str:
    dims = ", ".join("any" if s is None else str(s) for s in shape)
    if labels:
        return f"({', '.join(labels)}) = ({dims})"
    return f"({dims})"


def as_matrix(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    shape: tuple[int | None, int | None] | None = None,
    labels: tuple[str, str] | None = None,
    allow_inf: bool = False,
) -> FloatArray:
    """A finite float64 2-D array; a 1-D input is read as one row, a scalar as 1x1."""
    arr = _to_float_array(value, name, owner)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1)
    elif arr.ndim != 2:
        raise DimensionError(f"{_where(name, owner)} must be a matrix (2-D); got shape {arr.shape}.")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and arr.shape[axis] != want:
                raise DimensionError(
                    f"{_where(name, owner)} must have shape {_shape_text(shape, labels)}; "
                    f"got shape {arr.shape}."
                )
    _check_finite(arr, name, owner, allow_inf)
    return arr


def as_vector(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    size: int | None = None,
    label: str | None = None,
    broadcast: bool = True,
    allow_inf: bool = False,
) -> FloatArray:
    """A finite float64 1-D array of ``size`` entries; a scalar broadcasts when ``broadcast``."""
    arr = _to_float_array(value, name, owner)
    if arr.ndim == 0 and size is not None and broadcast:
        arr = np.full(size, float(arr))
    elif arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim != 1:
        raise DimensionError(f"{_where(name, owner)} must be a vector (1-D); got shape {arr.shape}.")
    if size is not None and arr.shape[0] != size:
        what = f"{label}={size}" if label else str(size)
        raise DimensionError(
            f"{_where(name, owner)} must have {what} entries; got {arr.shape[0]} ({describe(value)})."
        )
    _check_finite(arr, name, owner, allow_inf)
    return arr


def check_psd(
    matrix: FloatArray, name: str, *, owner: str | None = None, definite: bool = False
) -> None:
    """Raise unless ``matrix`` is symmetric positive semidefinite (definite if asked)."""
    scale = max(1.0, float(np.max(np.abs(matrix)))) if matrix.size else 1.0
    if not np.allclose(matrix, matrix.T, rtol=0.0, atol=_SYM_TOL * scale):
        asym = float(np.max(np.abs(matrix - matrix.T)))
        raise InvalidParameterError(
            f"{_where(name, owner)} must be symmetric; max |M - M'| is {asym:.3g}."
        )
    if matrix.size == 0:
        return
    min_eig = float(np.linalg.eigvalsh(0.5 * (matrix + matrix.T)).min())
    if definite and min_eig <= _PSD_TOL * scale:
        raise InvalidParameterError(
            f"{_where(name, owner)} must be symmetric positive definite (min eigenvalue {min_eig:.3g})."
        )
    if min_eig < -_PSD_TOL * scale:
        raise InvalidParameterError(
            f"{_where(name, owner)} must be symmetric positive semidefinite "
            f"(min eigenvalue {min_eig:.3g})."
        )


def as_weight(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    size: int | None = None,
    label: str | None = None,
    definite: bool = False,
) -> FloatArray:
    """A symmetric PSD weight matrix: a scalar is s*I, a vector a diagonal, a matrix itself."""
    arr = _to_float_array(value, name, owner)
    if arr.ndim == 0:
        if size is None:
            raise DimensionError(f"{_where(name, owner)}: a scalar weight needs a known size.")
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        arr = np.diag(arr)
    elif arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        staged = " (one matrix per stage: per-stage weights are taken by LinearMPC only)" if arr.ndim == 3 else ""
        raise DimensionError(
            f"{_where(name, owner)} must be a scalar, a vector (diagonal) or a square matrix; "
            f"got shape {arr.shape}{staged}."
        )
    if size is not None and arr.shape[0] != size:
        what = f"{label}={size}" if label else str(size)
        raise DimensionError(
            f"{_where(name, owner)} must be {what}x{size} (or a vector of {size}); "
            f"got shape {arr.shape}."
        )
    _check_finite(arr, name, owner, allow_inf=False)
    check_psd(arr, name, owner=owner, definite=definite)
    return 0.5 * (arr + arr.T)


def as_int(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    minimum: int | None = None,
    maximum: int | None = None,
) -> int:
    """An int (bool rejected) within [minimum, maximum]."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    lo = "" if minimum is None else f" >= {minimum}"
    hi = "" if maximum is None else f" <= {maximum}"
    both = " and" if lo and hi else ""
    if not ok or (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner or 'this function'} must be an int{lo}{both}{hi}. "
            f"Got {describe(value)} instead."
        )
    return int(value)


def as_float(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    minimum: float | None = None,
    strict: bool = False,
) -> float:
    """A finite float, at least ``minimum`` (strictly above it if ``strict``)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    val = float(value) if ok else float("nan")
    bad = not ok or not np.isfinite(val)
    if not bad and minimum is not None:
        bad = val <= minimum if strict else val < minimum
    if bad:
        bound = "" if minimum is None else (f" > {minimum}" if strict else f" >= {minimum}")
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner or 'this function'} must be a finite number{bound}. "
            f"Got {describe(value)} instead."
        )
    return val


def as_choice(value: Any, name: str, *, owner: str | None = None, choices: Iterable[str]) -> str:
    """One of the allowed option strings."""
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        hint = ""
        if isinstance(value, str):
            close = difflib.get_close_matches(value, options, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner or 'this function'} must be one of "
            f"{', '.join(repr(c) for c in options)}. Got {describe(value)} instead.{hint}"
        )
    return value


def as_bounds(
    value: Any,
    name: str,
    *,
    owner: str | None = None,
    size: int,
    label: str | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Bounds ``(lo, hi)`` of ``size`` entries each, infinities allowed, NaN and lo > hi not.

    Accepted forms: a pair ``(lo, hi)`` (a tuple or list of two entries, each a scalar, a vector
    or None for unbounded); or a scalar ``c`` or an array ``c``, read as ``(-c, c)``.
    """
    if isinstance(value, (tuple, list)):
        if len(value) != 2:
            raise InvalidParameterError(
                f"{_where(name, owner)} must be a pair (lo, hi), a scalar c or an array c "
                f"(meaning -c..c); got a {type(value).__name__} of length {len(value)}."
            )
        lo_raw, hi_raw = value
        lo = (
            np.full(size, -np.inf)
            if lo_raw is None
            else as_vector(lo_raw, f"{name} (lower bound)", owner=owner, size=size, label=label,
                           allow_inf=True)
        )
        hi = (
            np.full(size, np.inf)
            if hi_raw is None
            else as_vector(hi_raw, f"{name} (upper bound)", owner=owner, size=size, label=label,
                           allow_inf=True)
        )
    else:
        mag = as_vector(value, name, owner=owner, size=size, label=label, allow_inf=True)
        if (mag < 0).any():
            raise InvalidParameterError(
                f"{_where(name, owner)} given as a magnitude c (meaning -c..c) must be >= 0; "
                f"got {describe(mag)}. Pass a pair (lo, hi) for asymmetric bounds."
            )
        lo, hi = -mag, mag.copy()
    if (lo > hi).any():
        i = int(np.argmax(lo > hi))
        raise InvalidParameterError(
            f"{_where(name, owner)} has lo > hi at entry {i} (lo={lo[i]:g}, hi={hi[i]:g}); "
            "each lower bound must not exceed its upper bound."
        )
    if (lo == np.inf).any() or (hi == -np.inf).any():
        raise InvalidParameterError(
            f"{_where(name, owner)} has a lower bound of +inf or an upper bound of -inf, "
            "which no value satisfies."
        )
    return lo, hi


def checked_keywords(func: Callable[P, R]) -> Callable[P, R]:
    """Make unknown keyword arguments raise UnknownParameterError with a suggestion.

    Cheap enough for per-step paths: one set difference per call.
    """
    signature = inspect.signature(func)
    allowed = frozenset(
        p.name
        for p in signature.parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    )
    accepts_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
    owner = func.__qualname__.removesuffix(".__init__")

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        if not accepts_any and not allowed.issuperset(kwargs):
            reject_unknown_keywords(owner, {k: v for k, v in kwargs.items() if k not in allowed},
                                    allowed - {"self", "cls"})
        try:
            return func(*args, **kwargs)
        except TypeError:
            reject_missing(owner, signature, args, kwargs)  # a binding error becomes a RecedeError
            raise

    return wrapper


# what the commonly required arguments mean, for the "missing argument" message
_MEANINGS = {"dt": "the sample time in seconds", "horizon": "the prediction horizon N >= 1",
             "model": "the prediction model", "x0": "the initial state"}


def reject_missing(owner: str, signature: inspect.Signature, args: Any, kwargs: Any) -> None:
    """Raise MissingParameterError when ``args, kwargs`` leave a required parameter unbound; else return."""
    try:
        signature.bind(*args, **kwargs)
    except TypeError:
        bound = signature.bind_partial(*args, **kwargs).arguments
        missing = [p.name for p in signature.parameters.values()
                   if p.default is p.empty and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
                   and p.name not in bound]
        if not missing:
            return
        parts = [f"{name!r} ({_MEANINGS[name]})" if name in _MEANINGS else repr(name) for name in missing]
        raise MissingParameterError(f"{owner} needs the argument(s) {', '.join(parts)}, which "
                                    f"{'was' if len(missing) == 1 else 'were'} not given.") from None


def reject_unknown_keywords(owner: str, unknown: Mapping[str, Any], allowed: Iterable[str]) -> NoReturn:
    """Raise UnknownParameterError for ``unknown`` keywords, suggesting the closest allowed one."""
    names = sorted(unknown)
    options = sorted(allowed)
    close = difflib.get_close_matches(names[0], options, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise UnknownParameterError(
        f"{owner} got unknown keyword argument(s) {', '.join(repr(u) for u in names)}; "
        f"it takes {', '.join(options)}.{hint}"
    )


def check_measured(measured: Any, ny: int, owner: str) -> tuple[int, ...]:
    """Indices of the measured outputs: distinct ints in 0..ny-1 (all outputs when None)."""
    if measured is None:
        return tuple(range(ny))
    if isinstance(measured, (int, np.integer)) and not isinstance(measured, bool):
        measured = [measured]
    if isinstance(measured, (str, bytes)) or not isinstance(measured, (Sequence, np.ndarray)):
        raise InvalidParameterError(
            f"The 'measured' parameter of {owner} must be a sequence of output indices in 0..{ny - 1}. "
            f"Got {describe(measured)} instead."
        )
    indices: list[int] = []
    for item in measured:
        if not isinstance(item, (int, np.integer)) or isinstance(item, (bool, np.bool_)):
            raise InvalidParameterError(
                f"The 'measured' parameter of {owner} must contain int output indices; got {describe(item)}."
            )
        if not 0 <= int(item) < ny:
            raise InvalidParameterError(
                f"The 'measured' parameter of {owner} has index {int(item)}, but the system has ny={ny} "
                f"outputs (indices 0..{ny - 1})."
            )
        if int(item) in indices:
            raise InvalidParameterError(
                f"The 'measured' parameter of {owner} lists output {int(item)} twice; give each index once."
            )
        indices.append(int(item))
    if not indices:
        raise InvalidParameterError(f"The 'measured' parameter of {owner} must name at least one output; got none.")
    return tuple(indices)


def format_mode(lam: complex) -> str:
    """An eigenvalue as text for messages: real part only when it is real."""
    if abs(lam.imag) < 1e-12:
        return f"{lam.real:.4g}"
    return f"{lam.real:.4g}{lam.imag:+.4g}j"


def as_factors(value: Any, name: str, size: int, label: str, owner: str) -> FloatArray:
    """Positive finite factors of ``size`` entries: None means ones, a scalar broadcasts."""
    if value is None:
        return np.ones(size)
    arr = as_vector(value, name, owner=owner, size=size, label=label)
    if (arr <= 0).any():
        raise InvalidParameterError(
            f"{name} of {owner} must hold positive scale factors (physical = factor * scaled); "
            f"got {describe(arr)}.")
    return arr
