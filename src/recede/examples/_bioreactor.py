"""The notes' batch-fed bioreactor: DC neural-network model, robust tube MPC and set-membership learning.

States ``x = (X, S, P, V)``: biomass, substrate and product concentrations (g/L) and the added volume
(L; the broth volume is ``V0 + V``). Input ``u``: feed rate (L/h) of substrate at concentration ``S_i``.
Haldane kinetics ``mu(S) = mu_max S / (S + K_S + S^2 / K_i)``; product formation at the constant rate
``nu`` (g product per g biomass per hour)::

    X' = mu(S) X - D X,   S' = -mu(S) X / Y_XS - nu X / Y_PS + D (S_i - S),   P' = nu X - D P,   V' = u

with ``D = u / (V0 + V)``. The notes give no numbers; we take the fed-batch penicillin case of the
dynamic-optimisation literature (mu_max = 0.02 1/h, K_S = 0.05 g/L, K_i = 5 g/L, Y_XS = 0.5, Y_PS = 1.2,
nu = 0.004 1/h, S_i = 200 g/L, V0 = 120 L, X0 = 1 g/L, S0 = 0.5 g/L, 0 <= u <= 1 L/h, X <= 3.7 g/L),
sampled with explicit Euler at ``dt = 1 h``, which makes the plant exactly ``x+ = f(x, u) + F(x, u) theta``
with the unknown ``theta = (1 / Y_XS, S_i)``. ``f`` and ``F`` are DC: their nonlinear terms (``mu(S) X``,
``D X``, ``D S``, ``D P``, ``D``) are: ``mu(S) X`` a DC ReLU network fitted to samples (``fit_dc_network``),
the dilution terms exact differences of quadratic-over-linear functions. The network's worst validation
error (plus a small process noise) goes into the disturbance set W, so the tube and the set-membership
estimator stay valid for the true plant (up to that validation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_int, checked_keywords
from ..estimation import SetMembershipEstimator
from ..mpc import Constraints, DCTubeMPC, Weights
from ..sets import Box, Polytope
from ..systems import DCCombination, DCDynamics, DCNetwork, DCStack, ParametricDC, QuadraticOverLinear, fit_dc_network
from ._example import Example, frozen_map

FloatArray = NDArray[np.float64]

__all__ = ["bioreactor", "bioreactor_comparison", "BioreactorExample", "BioreactorPlant", "BioreactorRun",
           "BIOREACTOR_PARAMETERS"]

BIOREACTOR_PARAMETERS: dict[str, float] = {
    "mu_max": 0.02, "K_S": 0.05, "K_i": 5.0, "Y_XS": 0.5, "Y_PS": 1.2, "nu": 0.004, "S_i": 200.0, "V0": 120.0,
    "dt": 1.0,
}
_REGION = (np.array([0.5, 0.05, 0.0, 0.0, 0.0]), np.array([4.0, 1.0, 1.0, 12.0, 0.2]))  # (X, S, P, V, u)


def _terms(Z: FloatArray, p: dict[str, float]) -> FloatArray:
    """The nonlinear terms (mu(S) X, D X, D S, D P, D) at rows Z = (X, S, P, V, u)."""
    X, S, P, V, u = Z.T
    mu = p["mu_max"] * S / (S + p["K_S"] + S ** 2 / p["K_i"])
    D = u / (p["V0"] + V)
    return np.column_stack([mu * X, D * X, D * S, D * P, D])


def _dc_terms(net: DCNetwork, V0: float) -> DCStack:
    """The five terms as one DC model of z = (X, S, P, V, u): the network for mu(S) X, and exact
    quadratic-over-linear splits of the dilution terms (``u c / (V0 + V) = ((u + c)^2 - (u - c)^2) / (4 (V0 + V))``,
    ``u / (V0 + V) = ((u + 1)^2 - u^2 - 1) / (2 (V0 + V))``)."""
    e = np.eye(5)
    b = e[3]

    def ratio(i: int) -> DCCombination:
        return DCCombination([QuadraticOverLinear(e[4] + e[i], 0.0, b, V0), QuadraticOverLinear(e[4] - e[i], 0.0, b, V0)],
                             [0.25, -0.25])

    dilution = DCCombination([QuadraticOverLinear(e[4], 1.0, b, V0), QuadraticOverLinear(e[4], 0.0, b, V0),
                              QuadraticOverLinear(np.zeros(5), 1.0, b, V0)], [0.5, -0.5, -0.5])
    return DCStack([net, ratio(0), ratio(1), ratio(2), dilution], 5,
                   [(e[:2], np.zeros(2)), None, None, None, None])


def _structure(p: dict[str, float]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """x+ = x + dt (E_terms terms + B u + lin x) + dt (F columns) theta, as matrices on the terms."""
    dt = p["dt"]
    # rows X, S, P, V; columns mu X, D X, D S, D P, D
    E = dt * np.array([[1.0, -1.0, 0.0, 0.0, 0.0],
                       [0.0, 0.0, -1.0, 0.0, 0.0],
                       [0.0, 0.0, 0.0, -1.0, 0.0],
                       [0.0, 0.0, 0.0, 0.0, 0.0]])
    A = np.eye(4)
    A[1, 0] = -dt * p["nu"] / p["Y_PS"]
    A[2, 0] = dt * p["nu"]
    B = np.array([[0.0], [0.0], [0.0], [dt]])
    F1 = np.zeros((4, 5))
    F1[1, 0] = -dt       # theta_1 = 1 / Y_XS multiplies -mu(S) X
    F2 = np.zeros((4, 5))
    F2[1, 4] = dt        # theta_2 = S_i multiplies D
    return A, B, E, np.stack([F1, F2])


class BioreactorPlant:
    """The Euler-sampled bioreactor at the true parameters: ``step(x, u, w=None)`` and ``output(x) = x``."""

    nx, nu, ny, nv = 4, 1, 4, 0
    names = {"x": ("X", "S", "P", "V"), "u": ("feed",), "y": ("X", "S", "P", "V")}

    def __init__(self, parameters: dict[str, float] | None = None) -> None:
        self.p = dict(BIOREACTOR_PARAMETERS if parameters is None else parameters)
        self.dt = float(self.p["dt"])
        self._A, self._B, self._E, self._F = _structure(self.p)
        self.theta = np.array([1.0 / self.p["Y_XS"], self.p["S_i"]])

    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """One sample of the true plant (plus w)."""
        xa, ua = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64).reshape(1)
        t = _terms(np.concatenate([xa, ua])[None, :], self.p)[0]
        out = self._A @ xa + self._B @ ua + self._E @ t + np.einsum("kij,j->ki", self._F, t).T @ self.theta
        return np.asarray(out if w is None else out + np.asarray(w, dtype=np.float64))

    def output(self, x: Any, v: Any = None) -> FloatArray:
        return np.asarray(x, dtype=np.float64).copy()


@dataclass(frozen=True, eq=False)
class BioreactorRun:
    """A closed loop of :meth:`BioreactorExample.run`: states (T+1, 4), moves (T, 1), tubes, parameter sets."""

    x: FloatArray
    u: FloatArray
    lower: tuple[FloatArray, ...]
    upper: tuple[FloatArray, ...]
    parameter_boxes: tuple[tuple[FloatArray, FloatArray], ...]
    statuses: tuple[Any, ...]
    inside: tuple[bool, ...]
    violations: int


@dataclass(frozen=True, eq=False)
class BioreactorExample:
    """The bioreactor experiment: plant, DC-TMPC (adaptive or not), network, W and Theta_0."""

    plant: BioreactorPlant
    controller: DCTubeMPC
    network: DCNetwork
    disturbance: Polytope
    parameter_set: Polytope
    x0: FloatArray
    steps: int
    fit_error: FloatArray = field(default_factory=lambda: np.zeros(4))

    def run(self, steps: int | None = None, *, seed: int = 0) -> BioreactorRun:
        """Simulate the closed loop with a process noise uniform in 10% of W (seeded)."""
        T = self.steps if steps is None else as_int(steps, "steps", owner="BioreactorExample.run", minimum=1)
        ctrl = self.controller.replace()
        rng = np.random.default_rng(seed)
        noise = 0.1 * (np.asarray(self.disturbance.support(np.eye(4)), dtype=np.float64))
        x = np.array(self.x0)
        xs, us, lows, ups, boxes, stats, inside = [x.copy()], [], [], [], [], [], []
        violations = 0
        lo_u, hi_u = ctrl.bounds["u"]
        lo_x, hi_x = ctrl.bounds["x"]
        for _ in range(T):
            res = ctrl.solve_tube(x)
            sol = res.solution
            stats.append(sol.status)
            if not sol.usable:
                break
            u = np.clip(sol.u, lo_u, hi_u)
            x_next = self.plant.step(x, u, rng.uniform(-noise, noise))
            if res.lower.shape[0] > 1 and np.isfinite(res.lower).all():
                inside.append(res.contains(1, x_next, tol=1e-6))
                lows.append(res.lower)
                ups.append(res.upper)
            if res.parameter_set is not None:
                box = res.parameter_set.support(np.vstack([np.eye(2), -np.eye(2)]))
                boxes.append((-box[2:], box[:2]))
            violations += int(np.any(x_next < lo_x - 1e-9) or np.any(x_next > hi_x + 1e-9))
            x = x_next
            xs.append(x.copy())
            us.append(u.copy())
        return BioreactorRun(np.asarray(xs), np.asarray(us).reshape(-1, 1), tuple(lows), tuple(ups), tuple(boxes),
                             tuple(stats), tuple(inside), violations)


@checked_keywords
def bioreactor(*, adaptive: bool = True, horizon: int = 6, steps: int = 30, samples: int = 600,
               hidden: tuple[int, ...] = (16, 16), seed: int = 0) -> BioreactorExample:
    """The batch-fed bioreactor of the notes with DC-TMPC maximising the product (simplex tubes).

    Parameters
    ----------
    adaptive : bool, default True
        Learn Theta_t = {theta : consistent with the data} by set-membership estimation; otherwise
        the tube covers Theta_0 throughout.
    horizon : int, default 6
        Prediction horizon N (hours).
    steps : int, default 30
        Closed-loop length (hours).
    samples : int, default 600
        Training samples of the DC network for ``mu(S) X`` (uniform on the operating region).
    hidden : tuple of int, default (16, 16)
        Hidden widths of the DC network.
    seed : int, default 0
        Seed of the samples and of the network's initial weights.

    Returns
    -------
    BioreactorExample
        ``Theta_0 = [1/0.6, 1/0.4] x [150, 250]`` (Y_XS in [0.4, 0.6], S_i in [150, 250] g/L).
    """
    p = dict(BIOREACTOR_PARAMETERS)
    rng = np.random.default_rng(seed)
    lo, hi = _REGION
    Z = rng.uniform(lo[:2], hi[:2], (samples, 2))
    net = fit_dc_network(Z, _terms(np.column_stack([Z, np.zeros((samples, 3))]), p)[:, :1], hidden,
                         domain=(lo[:2], hi[:2]), seed=seed, max_iterations=2000)
    phi = _dc_terms(net, p["V0"])
    Zv = rng.uniform(lo, hi, (4000, 5))
    err_terms = np.abs(phi.value(Zv) - _terms(Zv, p)).max(axis=0)
    A, B, E, F = _structure(p)
    theta_hi = np.array([1.0 / 0.4, 250.0])
    # the worst state error of the fitted terms: |E| err + |F_i| err theta_i (theta at its largest)
    fit_error = np.abs(E) @ err_terms + sum(np.abs(F[i]) @ err_terms * theta_hi[i] for i in range(2))
    noise = np.array([1e-4, 1e-4, 1e-5, 1e-6])
    w = 1.05 * fit_error + noise
    W = Box(-w, w)
    nominal = DCDynamics(A, B, phi=phi, E=E)
    zero = np.zeros((4, 4)), np.zeros((4, 1))
    columns = [DCDynamics(*zero, phi=phi, E=F[i]) for i in range(2)]
    model = ParametricDC(nominal, columns)
    Theta0 = Box([1.0 / 0.6, 150.0], [1.0 / 0.4, 250.0])
    estimator = SetMembershipEstimator(Theta0, W) if adaptive else None
    scale = np.array([1.0, 1.0, 1.0, 0.1])
    ctrl = DCTubeMPC(
        model, as_int(horizon, "horizon", owner="bioreactor", minimum=1), nu=1,
        weights=Weights(u=1e-2), linear_cost={"terminal": np.array([0.0, 0.0, -1.0, 0.0])},
        constraints=Constraints(x=([0.5, 0.1, 0.0, 0.0], [3.7, 0.8, 1.0, 12.0]), u=(0.0, 0.2)),
        tube="simplex", transform=np.diag(scale), disturbance=W, parameter_set=Theta0, estimator=estimator,
        initial_inputs=0.02, max_iterations=4, tolerance=1e-4, on_failure="fallback", dt=p["dt"])
    return BioreactorExample(BioreactorPlant(p), ctrl, net, W, Theta0, np.array([1.0, 0.5, 0.0, 0.0]),
                             as_int(steps, "steps", owner="bioreactor", minimum=1), fit_error)


@checked_keywords
def bioreactor_comparison(*, steps: int = 30, seed: int = 0) -> Example:
    """The bioreactor as an :class:`Example` for ``simulate`` and specs: adaptive DC-TMPC against a fixed one.

    The main controller learns the parameters by set membership (``bioreactor()``'s); the comparison
    ``"fixed"`` is the same DC-TMPC whose tube covers Theta_0 throughout. The plant's process noise is
    uniform in 10% of W, drawn once from ``seed`` (the same for both).

    Parameters
    ----------
    steps : int, default 30
        Closed-loop length (hours).
    seed : int, default 0
        Seed of the DC network fit and of the process noise.

    Returns
    -------
    Example
    """
    n = as_int(steps, "steps", owner="bioreactor_comparison", minimum=1)
    ex = bioreactor(steps=n, seed=as_int(seed, "seed", owner="bioreactor_comparison", minimum=0))
    half = 0.1 * np.asarray(ex.disturbance.support(np.eye(4)), dtype=np.float64)
    noise = np.random.default_rng(seed).uniform(-half, half, size=(n, 4))
    return Example(name="bioreactor", description="Fed-batch bioreactor maximising product with DC-TMPC: "
                   "set-membership adaptation against a fixed parameter set", plant=ex.plant,
                   controller=ex.controller, x0=ex.x0, steps=n, label="adaptive",
                   comparisons=frozen_map({"fixed": ex.controller.replace(estimator=None)}), w=noise)
