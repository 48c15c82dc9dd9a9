"""The piecewise-affine system of Bemporad and Morari (1999) under hybrid MPC."""

from __future__ import annotations

import numpy as np

from .._validate import as_int, checked_keywords
from ..mpc import Constraints, HybridMPC, Weights
from ..sets import Polytope
from ..systems import PWASystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["pwa_rotation", "pwa_rotation_plant"]


def pwa_rotation_plant() -> PWASystem:
    """``x+ = 0.8 R(a) x + [0, 1]' u`` with ``a = pi/3`` for ``x1 >= 0`` (mode 0) and ``-pi/3`` otherwise (mode 1).

    Returns
    -------
    PWASystem
        Two modes split at ``x1 = 0``; ``R(a)`` is the rotation by ``a``; dt = 1.
    """
    def rotation(a: float) -> np.ndarray:
        return 0.8 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

    B = np.array([[0.0], [1.0]])
    regions = [Polytope([[-1.0, 0.0]], [0.0]), Polytope([[1.0, 0.0]], [0.0])]
    return PWASystem([rotation(np.pi / 3), rotation(-np.pi / 3)], [B, B], regions)


def _controller(plant: PWASystem, horizon: int, norm: int | str, solver: str) -> HybridMPC:
    return HybridMPC(plant, horizon, weights=Weights(x=np.eye(2), u=0.1, terminal=np.eye(2)),
                     constraints=Constraints(u=(-1.0, 1.0), x=(-10.0, 10.0)), norm=norm, solver=solver)


@checked_keywords
def pwa_rotation(horizon: int = 8, steps: int = 20) -> Example:
    """Regulate the Bemporad-Morari system from ``x0 = (-6, 6)``: |u| <= 1, |x_i| <= 10 (also the big-M domain).

    The main controller is the MIQP of ``Q = I, R = 0.1, P = I`` on DAQP's binaries (``"miqp"``); the
    comparisons are the same MIQP on our branch-and-bound with the shifted plan as incumbent (``"bnb"``),
    and the inf-norm cost as a MILP on HiGHS (``"milp"``).

    Parameters
    ----------
    horizon : int, default 8
        Prediction horizon N.
    steps : int, default 20
        Simulated steps.

    Returns
    -------
    Example
    """
    N = as_int(horizon, "horizon", owner="pwa_rotation", minimum=1)
    plant = pwa_rotation_plant()
    return Example(name="pwa_rotation", description="The PWA system of Bemporad and Morari (1999) under hybrid MPC "
                   "(MIQP on DAQP, our branch-and-bound, inf-norm MILP on HiGHS)", plant=plant,
                   controller=_controller(plant, N, 2, "daqp"), x0=frozen_vector([-6.0, 6.0]),
                   steps=as_int(steps, "steps", owner="pwa_rotation", minimum=1), label="miqp",
                   comparisons=frozen_map({"bnb": _controller(plant, N, 2, "bnb"),
                                           "milp": _controller(plant, N, "inf", "highs")}))
