"""The notes' planar quadcopter (dc-tube-mpc.md): regulate the velocities and the pitch to zero by nonlinear MPC."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docstrings import shared_doc
from .._validate import as_choice, as_float, as_int, checked_keywords
from ..mpc import Constraints, NonlinearMPC, Weights
from ..systems import NonlinearSystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["quadcopter", "quadcopter_system", "GRAVITY"]

#: Gravitational acceleration [m/s^2] of the model.
GRAVITY = 9.81
_NAMES = {"x": ("y", "z", "pitch", "y_rate", "z_rate", "pitch_rate"), "u": ("thrust", "torque"),
          "y": ("y", "z", "pitch", "y_rate", "z_rate", "pitch_rate")}
_UNITS = {"x": ("m", "m", "rad", "m/s", "m/s", "rad/s"), "u": ("m/s^2", "rad/s^2"),
          "y": ("m", "m", "rad", "m/s", "m/s", "rad/s")}
_X_LIMIT = np.array([np.inf, np.inf, 3.0, 30.0, 10.0, 1.0])
_U_LIMIT = 10.0
_MODES = ("sqp", "rti", "ltv")
#: The experiment's initial state (y, z, pitch, y', z', pitch'): 12 m/s sideways, sinking at 4 m/s, pitched 0.3 rad.
X0 = (0.0, 0.0, 0.3, 12.0, -4.0, 0.0)


def _vector_field(x: Any, u: Any) -> Any:
    """``dx/dt`` of the quadcopter for ``x = (y, z, a, y', z', a')``, ``u = (u1, u2)`` (traceable by CasADi)."""
    thrust = u[0] + GRAVITY
    return np.array([x[3], x[4], x[5], thrust * np.sin(x[2]), thrust * np.cos(x[2]) - GRAVITY, u[1]])


@checked_keywords
def quadcopter_system(dt: float = 0.1, substeps: int = 1) -> NonlinearSystem:
    """The notes' planar quadcopter ``y'' = (u1 + g) sin a``, ``z'' = (u1 + g) cos a - g``, ``a'' = u2``.

    Parameters
    ----------
    dt : float, default 0.1
        Sample time in seconds (the input is held over each sample).
    substeps : int, default 1
        RK4 steps per sample.

    Returns
    -------
    NonlinearSystem
        State ``(y, z, a, y', z', a')`` (horizontal and vertical position [m], pitch [rad] and their
        rates), input ``(u1, u2)``: thrust per unit mass above hover [m/s^2] and pitch acceleration
        [rad/s^2]; output the full state. ``u = 0`` at ``a = 0`` hovers (``g = 9.81``).
    """
    dt = as_float(dt, "dt", owner="quadcopter_system", minimum=0.0, strict=True)
    substeps = as_int(substeps, "substeps", owner="quadcopter_system", minimum=1)
    return NonlinearSystem(_vector_field, 6, 2, dt=dt, substeps=substeps, names=_NAMES)


def _controller(system: NonlinearSystem, mode: str) -> NonlinearMPC:
    return NonlinearMPC(
        system, 20, mode=mode,
        weights=Weights(x=[0.0, 0.0, 10.0, 1.0, 1.0, 0.1], u=[0.1, 0.1]),
        constraints=Constraints(u=(-_U_LIMIT, _U_LIMIT), x=(-_X_LIMIT, _X_LIMIT)),
    )


@shared_doc
@checked_keywords
def quadcopter(mode: str = "sqp") -> Example:
    """Regulate the quadcopter's velocities and pitch to zero from ``X0`` (the notes' quadcopter MPC task).

    The constraints are the notes': ``|u1|, |u2| <= 10``, ``|a| <= 3``, ``|a'| <= 1``, ``|y'| <= 30``,
    ``|z'| <= 10``. Choices the notes leave open (documented in docs/nonlinear_mpc.md): ``dt = 0.1`` s
    with one RK4 step per sample, horizon ``N = 20`` (2 s), weights ``Qx = diag(0, 0, 10, 1, 1, 0.1)``
    (positions free), ``Ru = diag(0.1, 0.1)``, no terminal term, 60 steps (6 s) from
    ``X0 = (0, 0, 0.3, 12, -4, 0)``. The plant is the model itself.

    Parameters
    ----------
    mode : {"sqp", "rti", "ltv"}, default "sqp"
        The main controller's NonlinearMPC mode; the other two modes are the comparisons.

    Returns
    -------
    Example
        ``plant`` a NonlinearSystem, ``controller`` a NonlinearMPC, ``comparisons`` the other modes.

    .. shared:: example_raises
    """
    mode = as_choice(mode, "mode", owner="quadcopter", choices=_MODES)
    system = quadcopter_system()
    fields: dict[str, Any] = dict(
        name="quadcopter" if mode == "sqp" else f"quadcopter-{mode}",
        description="Planar quadcopter: regulate y', z' and pitch to zero with nonlinear MPC "
                    f"({mode.upper()}; |u| <= 10, |a| <= 3, |a'| <= 1, |y'| <= 30, |z'| <= 10)",
        plant=system, controller=_controller(system, mode), x0=frozen_vector(X0), steps=60, label=mode,
        comparisons=frozen_map({other: _controller(system, other) for other in _MODES if other != mode}),
        units=frozen_map(_UNITS),
    )
    return Example(**fields)
