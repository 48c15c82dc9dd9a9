"""python-control models in and out: ``LinearSystem.from_control``, ``.to_control`` and ``as_linear_system``.

python-control is a peer tool (DESIGN.md): its models are read by duck typing (a state-space model has
``.A .B .C .D .dt``, a transfer function ``.num .den .dt``; both have ``input_labels`` and ``output_labels``), and
``control`` is imported only by ``to_control``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._validate import as_float, checked_keywords, describe
from ..errors import BackendNotInstalledError, InvalidParameterError
from ._linear import LinearSystem, _check_matrices, _discretised

__all__ = ["as_linear_system", "is_control_model", "read_control", "to_control"]

_STATE_SPACE = ("A", "B", "C", "D", "dt")
_TRANSFER = ("num", "den", "dt")
_GENERATED = {key: re.compile(rf"^{key}\[(\d+)\]$") for key in ("x", "u", "y")}


def _is_state_space(obj: Any) -> bool:
    return all(hasattr(obj, attr) for attr in _STATE_SPACE)


def _is_transfer(obj: Any) -> bool:
    return all(hasattr(obj, attr) for attr in _TRANSFER)


def is_control_model(obj: Any) -> bool:
    """Whether ``obj`` reads as a python-control LTI model.

    Parameters
    ----------
    obj : object
        Anything.

    Returns
    -------
    bool
        True if ``obj`` has ``.A .B .C .D .dt`` (a state-space model) or ``.num .den .dt`` (a transfer
        function), is not a LinearSystem and has no ``step`` method of its own (a simulated plant).
    """
    if isinstance(obj, LinearSystem) or hasattr(obj, "step"):
        return False
    return _is_state_space(obj) or _is_transfer(obj)


def _labels(sys: Any, attr: str, key: str, size: int) -> tuple[str, ...] | None:
    """``sys.<attr>`` as names (python-control's ``u[0]`` as ``u1``), or None if absent or of another size."""
    raw = getattr(sys, attr, None)
    if raw is None or isinstance(raw, str):
        return None
    try:
        labels = [str(label) for label in raw]
    except TypeError:
        return None
    if len(labels) != size:
        return None
    out = []
    for label in labels:
        match = _GENERATED[key].match(label)
        out.append(f"{key}{int(match.group(1)) + 1}" if match else label)
    return tuple(out)


def _names(sys: Any, sizes: Mapping[str, int], names: Any, with_states: bool) -> Any:
    """The names read from ``sys``, overridden per key by ``names`` (a malformed ``names`` is passed on for
    LinearSystem's check to refuse)."""
    found: dict[str, Any] = {}
    for key, attr in (("u", "input_labels"), ("y", "output_labels")) + ((("x", "state_labels"),) if with_states
                                                                          else ()):
        labels = _labels(sys, attr, key, sizes[key])
        if labels is not None:
            found[key] = labels
    if names is None:
        return found
    if not isinstance(names, Mapping):
        return names
    return {**found, **names}


def _timebase(sys: Any, dt: float | None, owner: str) -> tuple[float, bool]:
    """The sample time of the result and whether ``sys`` is continuous (then discretised at it)."""
    if dt is not None:
        dt = as_float(dt, "dt", owner=owner, minimum=0.0, strict=True)
    sys_dt = sys.dt
    is_flag = isinstance(sys_dt, (bool, np.bool_))
    if sys_dt is None or (is_flag and not sys_dt):
        raise InvalidParameterError(
            f"sys of {owner} has an unspecified timebase (sys.dt is {sys_dt}), so it may be continuous or "
            "discrete; set it first, e.g. control.ss(sys, dt=0) or control.ss(sys, dt=0.1).")
    if is_flag:
        if dt is None:
            raise InvalidParameterError(
                f"sys of {owner} is discrete with an unspecified sample time (sys.dt is True); pass dt=.")
        return dt, False
    sys_dt = as_float(sys_dt, "sys.dt", owner=owner, minimum=0.0)
    if sys_dt == 0.0:
        if dt is None:
            raise InvalidParameterError(
                f"sys of {owner} is continuous-time (sys.dt == 0); pass dt= to discretise it with a "
                "zero-order hold.")
        return dt, True
    if dt is not None and not np.isclose(dt, sys_dt, rtol=1e-12, atol=0.0):
        raise InvalidParameterError(
            f"The 'dt' parameter of {owner} ({dt:g}) differs from the sample time of sys ({sys_dt:g}); "
            "resampling a discrete system is not supported. Omit dt.")
    return sys_dt, False


def _transfer_matrices(sys: Any, owner: str) -> tuple[Any, ...]:
    from ._realisation import transfer_matrix_realisation

    num, den = sys.num, sys.den
    try:
        rows = len(num)
        ok = rows >= 1 and len(den) == rows and all(len(num[i]) == len(den[i]) == len(num[0]) >= 1
                                                     for i in range(rows))
    except TypeError:
        ok = False
    if not ok:
        raise InvalidParameterError(
            f"sys of {owner} must be a python-control TransferFunction whose num and den are ny x nu nested "
            f"lists of coefficient arrays; got num {describe(num)}.")
    A, B, C, D = transfer_matrix_realisation(num, den, owner)
    if A.shape[0] == 0:
        raise InvalidParameterError(
            f"The transfer function given to {owner} is a static gain (its McMillan degree is 0); "
            "LinearSystem needs at least one state.")
    return A, B, C, D


def read_control(cls: type[LinearSystem], sys: Any, dt: float | None, names: Any, input_delay: Any,
                 output_delay: Any) -> LinearSystem:
    """``LinearSystem.from_control`` (see its docstring)."""
    owner = "LinearSystem.from_control"
    if _is_state_space(sys):
        A, B, C, D = (np.asarray(getattr(sys, attr)) for attr in ("A", "B", "C", "D"))
        with_states = True
    elif _is_transfer(sys):
        A, B, C, D = _transfer_matrices(sys, owner)
        with_states = False
    else:
        raise InvalidParameterError(
            f"sys of {owner} must be a python-control StateSpace (with .A, .B, .C, .D and .dt) or "
            f"TransferFunction (with .num, .den and .dt); got {type(sys).__name__}.")
    dt_, continuous = _timebase(sys, dt, owner)
    matrices = _check_matrices(A, B, C, D, None, None, owner)
    sizes = {"x": matrices[0].shape[0], "u": matrices[1].shape[1], "y": matrices[2].shape[0], "v": 0}
    labels = _names(sys, sizes, names, with_states)
    delayed = input_delay is not None or output_delay is not None
    if delayed and not continuous:
        raise InvalidParameterError(
            f"input_delay and output_delay of {owner} sample a continuous-time sys exactly; this sys is "
            f"discrete (dt={dt_:g}). Delay a discrete system by whole samples with .with_input_delay(steps).")
    if delayed:
        return cls._delayed(matrices, dt_, labels, input_delay, output_delay, owner)
    if continuous:
        return cls._trusted(_discretised(*matrices, dt_, owner), dt_, labels, owner)
    return cls._trusted(matrices, dt_, labels, owner)


def to_control(system: LinearSystem) -> Any:
    """``LinearSystem.to_control`` (see its docstring)."""
    try:
        import control
    except ImportError:
        raise BackendNotInstalledError(
            "LinearSystem.to_control needs python-control: pip install control.") from None
    names = system.names
    return control.ss(system.A, np.hstack([system.B, system.Bv]), system.C, np.hstack([system.D, system.Dv]),
                      system.dt, inputs=list(names["u"] + names["v"]), outputs=list(names["y"]),
                      states=list(names["x"]))


@checked_keywords
def as_linear_system(model: Any, name: str, owner: str) -> LinearSystem:
    """``model`` as a LinearSystem: a LinearSystem as it is, a discrete-time python-control model converted.

    Parameters
    ----------
    model : LinearSystem or control.StateSpace or control.TransferFunction
        The model; a python-control model must be discrete (``dt > 0``), read by
        :meth:`LinearSystem.from_control`.
    name : str
        The parameter's name, for messages (``"model"``, ``"plant"``, ``"system"``).
    owner : str
        The function or class taking it, for messages.

    Returns
    -------
    LinearSystem

    Raises
    ------
    InvalidParameterError
        ``model`` is neither, or it is a continuous-time (or unspecified-timebase) python-control model:
        discretise it with ``LinearSystem.from_control(sys, dt=...)``.
    """
    if isinstance(model, LinearSystem):
        return model
    if is_control_model(model):
        sys_dt = getattr(model, "dt", None)
        is_flag = isinstance(sys_dt, (bool, np.bool_))
        if sys_dt is None or is_flag or (isinstance(sys_dt, (int, float, np.integer, np.floating))
                                         and float(sys_dt) == 0.0):
            what = ("a continuous-time python-control model (dt = 0)" if sys_dt is not None and not is_flag
                    else f"a python-control model of unspecified sample time (dt = {sys_dt})")
            raise InvalidParameterError(
                f"The '{name}' parameter of {owner} is {what}; {owner} needs a discrete-time model. Pass "
                "LinearSystem.from_control(sys, dt=...) (a zero-order hold at dt).")
        return LinearSystem.from_control(model)
    raise InvalidParameterError(
        f"The '{name}' parameter of {owner} must be a LinearSystem (or a discrete-time python-control "
        f"StateSpace or TransferFunction); got {describe(model)}.")
