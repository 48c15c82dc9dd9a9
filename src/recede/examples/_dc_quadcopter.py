"""The notes' quadcopter with a DC polynomial model of its velocity and pitch dynamics (DC-TMPC).

Planar quadcopter ``y'' = (u1 + g) sin(a)``, ``z'' = (u1 + g) cos(a) - g``, ``a'' = u2`` (u1 thrust above
hover and u2 torque, per unit mass and inertia). Positions y, z enter nothing else and have no bounds, so
the controller works on ``x = (a, y', z', a')``; the task is the notes': regulate the velocities and the
pitch to zero under ``|u1|, |u2| <= 10``, ``|a'| <= 1``, ``|y'| <= 30``, ``|z'| <= 10`` and ``|a| <= 3``.

The model samples at ``dt = 0.1 s``: the pitch as the exact zero-order-hold double integrator, the
velocities by the midpoint rule, ``v+ = v + dt phi(a_mid, u1)`` with ``a_mid = a + dt a'/2 + dt^2 u2/8``
and ``phi = ((u1 + g) sin a, (u1 + g) cos a)`` replaced by degree-4 polynomials in ``(a, u1)`` fitted on
``|a| <= 1``, ``|u1| <= 10`` and split by the SDP (``fit_dc_polynomial``). Since the fit holds only there, the controller also keeps ``|a| <= 1`` (tighter than
the notes' 3 rad). The plant is the continuous model integrated by RK4 (10 substeps); the worst one-step
mismatch between plant and model on samples of the operating region goes into the disturbance set W, so
the tubes are robust to it (up to that sampling).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_int, checked_keywords
from ..control import dlqr
from ..mpc import Constraints, DCTubeMPC, Weights
from ..sets import Box, Polytope
from ..systems import DCDynamics, PolynomialDC, fit_dc_polynomial

FloatArray = NDArray[np.float64]

__all__ = ["quadcopter_dc", "QuadcopterDCExample", "QuadcopterPlant"]

GRAVITY = 9.81
_DT = 0.1


def _terms(Z: FloatArray) -> FloatArray:
    a, u1 = Z[:, 0], Z[:, 1]
    return np.column_stack([(u1 + GRAVITY) * np.sin(a), (u1 + GRAVITY) * np.cos(a)])


class QuadcopterPlant:
    """The continuous quadcopter on ``x = (a, y', z', a')``, RK4 over one sample: ``step(x, u, w=None)``."""

    nx, nu, ny, nv = 4, 2, 4, 0
    dt = _DT
    names = {"x": ("pitch", "vy", "vz", "pitch rate"), "u": ("thrust", "torque"),
             "y": ("pitch", "vy", "vz", "pitch rate")}

    @staticmethod
    def _rhs(x: FloatArray, u: FloatArray) -> FloatArray:
        a, _, _, da = x
        return np.array([da, (u[0] + GRAVITY) * np.sin(a), (u[0] + GRAVITY) * np.cos(a) - GRAVITY, u[1]])

    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """One sample (RK4, 10 substeps) plus w."""
        xs, ua = np.array(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
        h = self.dt / 10
        for _ in range(10):
            k1 = self._rhs(xs, ua)
            k2 = self._rhs(xs + 0.5 * h * k1, ua)
            k3 = self._rhs(xs + 0.5 * h * k2, ua)
            k4 = self._rhs(xs + h * k3, ua)
            xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return xs if w is None else xs + np.asarray(w, dtype=np.float64)

    def output(self, x: Any, v: Any = None) -> FloatArray:
        return np.asarray(x, dtype=np.float64).copy()


@dataclass(frozen=True, eq=False)
class QuadcopterDCExample:
    """Plant, DC model, controller, initial state and the measured model error."""

    plant: QuadcopterPlant
    model: DCDynamics
    polynomial: PolynomialDC
    controller: DCTubeMPC
    x0: FloatArray
    steps: int
    disturbance: Polytope
    fit_error: FloatArray


@checked_keywords
def quadcopter_dc(*, horizon: int = 10, steps: int = 25, tube: str = "box", samples: int = 400,
                  seed: int = 0) -> QuadcopterDCExample:
    """The notes' quadcopter regulation with DC-TMPC on a DC polynomial model.

    Parameters
    ----------
    horizon : int, default 10
        N (1 s).
    steps : int, default 25
        Closed-loop samples (2.5 s).
    tube : {"box", "simplex"}, default "box"
        Cross-section shape.
    samples : int, default 400
        Samples of the fit and of the model-error estimate.
    seed : int, default 0

    Returns
    -------
    QuadcopterDCExample
        From ``x0 = (a, y', z', a') = (0.1, 2, -1, 0)``.
    """
    rng = np.random.default_rng(seed)
    region = (np.array([-1.0, -10.0]), np.array([1.0, 10.0]))
    Z = rng.uniform(*region, (samples, 2))
    poly = fit_dc_polynomial(Z, _terms(Z), 4, domain=region)
    dt = _DT
    A = np.eye(4)
    A[0, 3] = dt
    B = np.zeros((4, 2))
    B[0, 1], B[3, 1] = dt ** 2 / 2, dt   # pitch: the exact (zero-order hold) double integrator
    c = np.array([0.0, 0.0, -dt * GRAVITY, 0.0])
    S = np.zeros((2, 6))
    S[0, 0], S[0, 3], S[0, 5] = 1.0, dt / 2, dt ** 2 / 8   # the pitch at mid-sample
    S[1, 4] = 1.0   # u1
    E = np.zeros((4, 2))
    E[1, 0] = dt
    E[2, 1] = dt
    model = DCDynamics(A, B, phi=poly, S=S, E=E, c=c)
    # model error on samples of the operating region (one step)
    plant = QuadcopterPlant()
    lo = np.array([-1.0, -30.0, -10.0, -1.0, -10.0, -10.0])
    X = rng.uniform(lo, -lo, (samples, 6))
    err = np.array([plant.step(z[:4], z[4:]) - model.step(z[:4], z[4:]) for z in X])
    fit_error = np.abs(err).max(axis=0)
    W = Box(-1.1 * fit_error - 1e-6, 1.1 * fit_error + 1e-6)
    Alin = A.copy()
    Alin[1, 0] = dt * GRAVITY
    Blin = B.copy()
    Blin[2, 0] = dt
    Blin[1, 1] = dt * GRAVITY * dt ** 2 / 8
    Q, R = np.diag([10.0, 1.0, 1.0, 1.0]), 0.1 * np.eye(2)
    K, P = dlqr(Alin, Blin, Q, R)
    ctrl = DCTubeMPC(model, as_int(horizon, "horizon", owner="quadcopter_dc", minimum=1), nu=2,
                     weights=Weights(x=Q, u=R, terminal=P),
                     constraints=Constraints(x=([-1.0, -30.0, -10.0, -1.0], [1.0, 30.0, 10.0, 1.0]), u=(-10.0, 10.0)),
                     gain=K, tube=tube, disturbance=W, max_iterations=4, tolerance=1e-4, dt=dt)
    return QuadcopterDCExample(plant, model, poly, ctrl, np.array([0.1, 2.0, -1.0, 0.0]),
                               as_int(steps, "steps", owner="quadcopter_dc", minimum=1), W, fit_error)
