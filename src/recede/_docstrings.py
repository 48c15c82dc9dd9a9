"""Parameter descriptions that several functions and classes share, written once.

A docstring names a shared block on a line of its own, ``.. shared:: name``; :func:`shared_doc` replaces that
line with the block of ``SHARED[name]``, indented like the line. The blocks are numpydoc ``Parameters`` entries
(SciPy's ``doccer`` and matplotlib's ``_docstring`` do the same). Under ``python -OO`` there are no docstrings
and nothing is done.
"""

from __future__ import annotations

from typing import TypeVar

__all__ = ["SHARED", "shared_doc"]

T = TypeVar("T")

_MARK = ".. shared:: "

SHARED: dict[str, str] = {
    # a new matplotlib figure or one given (plot functions and the results' plot methods)
    "figure": """\
title : str, optional
    Figure title.
figure : matplotlib.figure.Figure, optional
    An empty figure to draw into.
figsize : (float, float), optional
    Size in inches of a new figure.""",
    # the robust controllers' nominal model
    "robust_model": """\
model : LinearSystem
    Nominal model (``D = 0``, no measured disturbance); ``C`` maps output constraints into X. A discrete-time
    python-control model is read as one.""",
    # ... and their design arguments after the disturbance set
    "robust_design": """\
horizon : int
    N >= 1.
weights : Weights, optional
    ``x``, ``u`` (positive definite), ``y`` (as ``C' Qy C``) and ``terminal``; default
    ``Weights(x=1, u=1, terminal="lqr")`` (identity matrices).
constraints : Constraints, optional
    ``x``, ``y`` and ``u`` bounds or polytopes (hard; no ``du``, no ``soft``) and ``terminal_set``.
K : array_like, shape (nu, nx), optional
    Stabilising gain (``u = K x``); default the LQR gain of ``(A, B, Qt, R)``.""",
    # the build options of the compiled controllers (CompiledMPC, CompiledExplicitMPC, compile)
    "c_build": """\
prefix : str, default "mpc"
    Symbol and file prefix of the generated code.
float_type : {"double", "float"}, default "double"
    The C number type.
max_iter : int, optional
    Iteration cap of the C QP solver (as in :func:`generate_c`; unused by an explicit law).""",
    # the plant and horizon of the offset-free controllers (OffsetFreeMPC, IntegralMPC)
    "plant_horizon": """\
model : LinearSystem
    Plant model (``D`` must be zero); a discrete-time python-control model is read as one.
horizon : int
    Prediction horizon N >= 1.""",
    # the example builders' choice of variant
    "example_raises": """\
Raises
------
InvalidParameterError
    If the variant chosen is not one of those above.""",
}
# what the robust controllers that plan for every w in W take alike (RobustMPC, ConstraintTighteningMPC,
# DisturbanceFeedbackMPC)
SHARED["robust_common"] = "\n".join([
    SHARED["robust_model"], "disturbance : Polytope, Box or Zonotope", "    W: bounded, containing the origin.",
    SHARED["robust_design"], 'on_failure : {"raise", "fallback"}',
    "    With \"fallback\", a failed solve applies the last optimal plan's policy at the current state."])


def shared_doc(obj: T) -> T:
    """``obj`` with each ``.. shared:: name`` line of its docstring replaced by ``SHARED[name]``.

    Raises
    ------
    KeyError
        For a name that ``SHARED`` does not hold (at import: a typo never reaches a user).
    """
    doc = getattr(obj, "__doc__", None)
    if not doc or _MARK not in doc:
        return obj
    lines: list[str] = []
    for line in doc.splitlines():
        text = line.strip()
        if text.startswith(_MARK):
            indent = line[: len(line) - len(line.lstrip())]
            lines += [indent + part if part else "" for part in SHARED[text[len(_MARK):]].splitlines()]
        else:
            lines.append(line)
    obj.__doc__ = "\n".join(lines)
    return obj
