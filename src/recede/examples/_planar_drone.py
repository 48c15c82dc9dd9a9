"""The notes' "planar drone on a windy day": adaptive robust MPC against tube MPC under unknown wind drag.

Physical model (SI units). A planar quadrotor of mass ``m = 1.0 kg``, two rotors at arm length ``l = 0.2 m``
either side of the centre, pitch inertia ``J = 0.01 kg m^2``, ``g = 9.81 m/s^2``. State
``x = (p_x, p_z, theta, v_x, v_z, omega)`` (m, m, rad, m/s, m/s, rad/s; ``theta`` counter-clockwise), input
``u = (u_1, u_2)``, the thrusts of the right and left rotor minus their hover value ``m g / 2`` (N). Linearised
about hover::

    p_x' = v_x,  p_z' = v_z,  theta' = omega,
    v_x' = -g theta + f_x,  v_z' = (u_1 + u_2) / m + f_z,  omega' = l (u_1 - u_2) / J,

with the wind-drag acceleration ``f = (k_d / m) (V_wind - v)``: drag linear in the air-relative velocity (the
first-order rotor drag of a quadrotor), coefficient ``k_d = 0.2 N s/m``. Discretised with a zero-order hold at
``dt = 0.1 s`` for the inputs and for ``f`` (held over the step like the inputs, evaluated at the sampled state):
``x+ = A x + B u + E f(x) + v``, with ``v`` a small uniform process noise (the Box V). The unknown dynamics are

    g(x) = E f(x) = Phi(x) a,   Phi(x) = E [[1, 0, -v_x], [0, 1, -v_z]],
    a = (k_d V_x / m, k_d V_z / m, k_d / m)     (m/s^2, m/s^2, 1/s),

linear in the parameters (the wind components and the drag coefficient are all unknown). A priori the wind is at
most 4 m/s in each direction and ``k_d / m`` lies in [0.1, 0.3] 1/s: ``Theta_0 = [-0.8, 0.8]^2 x [0.1, 0.3]``.
Vertical forces are matched (``E``'s second column is ``B``'s thrust column over m); horizontal ones are not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_choice, as_float, as_int, checked_keywords
from ..estimation import SetMembershipEstimator
from ..mpc import AdaptiveRobustMPC, AdaptiveTighteningMPC, Constraints, TubeMPC, Weights
from ..sets import Box
from ..sim import SimulationResult, simulate
from ..systems import LinearSystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["planar_drone", "planar_drone_plant", "PlanarDrone", "DragFeatures", "windy_planar_drone"]

FloatArray = NDArray[np.float64]

#: Physical parameters (SI): mass, arm length, pitch inertia, gravity, drag coefficient, sample time.
PARAMETERS = {"mass": 1.0, "arm": 0.2, "inertia": 0.01, "gravity": 9.81, "drag": 0.2, "dt": 0.1}
_V_MAX = 1.0           # |v_x|, |v_z| <= 1 m/s (state constraint; the feature bound relies on it)
_WIND_MAX = 4.0        # a priori |V_x|, |V_z| <= 4 m/s
_DRAG_RANGE = (0.1, 0.3)  # a priori k_d / m in 1/s


def _discretise() -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, E)`` of the ZOH model at dt (E maps the drag accelerations (f_x, f_z))."""
    import scipy.linalg

    m, l, J, g, dt = (PARAMETERS[k] for k in ("mass", "arm", "inertia", "gravity", "dt"))
    Ac = np.zeros((6, 6))
    Ac[0, 3] = Ac[1, 4] = Ac[2, 5] = 1.0
    Ac[3, 2] = -g
    Bc = np.zeros((6, 2))
    Bc[4] = [1.0 / m, 1.0 / m]
    Bc[5] = [l / J, -l / J]
    Ec = np.zeros((6, 2))
    Ec[3, 0] = Ec[4, 1] = 1.0
    n, k = 6, 4
    big = np.zeros((n + k, n + k))
    big[:n, :n] = Ac
    big[:n, n:] = np.hstack([Bc, Ec])
    Phi = scipy.linalg.expm(big * dt)
    return Phi[:n, :n], Phi[:n, n:n + 2], Phi[:n, n + 2:]


@dataclass(frozen=True, eq=False)
class DragFeatures:
    """``Phi(x) = E [[1, 0, -v_x], [0, 1, -v_z]]`` (shape (6, 3)); picklable."""

    E: FloatArray

    def __call__(self, x: Any, u: Any = None) -> FloatArray:
        v = np.asarray(x, dtype=np.float64)
        F = np.array([[1.0, 0.0, -v[3]], [0.0, 1.0, -v[4]]])
        return np.asarray(self.E @ F)


def planar_drone_plant() -> LinearSystem:
    """The nominal (wind-free) discrete model ``x+ = A x + B u`` of the module docstring.

    Returns
    -------
    LinearSystem
        Six states (p_x, p_z, theta, v_x, v_z, omega), two inputs (rotor thrusts), all states measured.
    """
    A, B, _ = _discretise()
    return LinearSystem(A, B, dt=PARAMETERS["dt"],
                        names={"x": ("p_x", "p_z", "theta", "v_x", "v_z", "omega"), "u": ("u_1", "u_2"),
                               "y": ("p_x", "p_z", "theta", "v_x", "v_z", "omega")})


@dataclass(frozen=True, eq=False)
class PlanarDrone:
    """The windy-day experiment: the plant, the learned-drag structure and the two controllers.

    Attributes
    ----------
    plant : LinearSystem
        The nominal model (also both controllers' model).
    features : DragFeatures
        ``Phi(x)`` of the module docstring.
    feature_bound : ndarray, shape (6, 3)
        ``M`` with ``|Phi_ij(x)| <= M_ij`` over the state constraints.
    parameter_set : Box
        ``Theta_0``.
    noise : Box
        The process-noise set V.
    controllers : mapping
        ``{"adaptive": AdaptiveRobustMPC, "learned": AdaptiveTighteningMPC, "tube": TubeMPC}``. The tube MPC's
        and the constraint-tightening MPC's disturbance set is ``G + V``, the whole a priori range of
        ``g(x) + v``; the latter learns ``a`` by set membership for its cost only.
    x0 : ndarray, shape (6,)
        Initial state.
    steps : int
        Simulated steps.
    parameters : mapping
        The physical parameters (``PARAMETERS``).
    """

    plant: LinearSystem
    features: DragFeatures
    feature_bound: FloatArray
    parameter_set: Box
    noise: Box
    controllers: Any
    x0: FloatArray
    steps: int
    parameters: Any = field(default_factory=lambda: frozen_map(PARAMETERS))

    def true_parameters(self, wind_speed: float = 3.0, angle: float = 0.0, drag: float | None = None) -> FloatArray:
        """The true parameters ``a = (k V_x / m, k V_z / m, k / m)`` of a given wind.

        Parameters
        ----------
        wind_speed : float, default 3.0
            Wind speed in m/s (>= 0).
        angle : float, default 0.0
            Degrees from straight down; a positive angle blows towards +x.
        drag : float, optional
            Drag coefficient k in N s/m; default the nominal 0.2.

        Returns
        -------
        ndarray, shape (3,)
        """
        speed = as_float(wind_speed, "wind_speed", owner="PlanarDrone.true_parameters", minimum=0.0)
        psi = np.deg2rad(as_float(angle, "angle", owner="PlanarDrone.true_parameters"))
        k = PARAMETERS["drag"] if drag is None else as_float(drag, "drag", owner="PlanarDrone.true_parameters",
                                                             minimum=0.0)
        m = PARAMETERS["mass"]
        return np.array([k * speed * np.sin(psi) / m, -k * speed * np.cos(psi) / m, k / m])

    @checked_keywords
    def simulate(self, name: str = "adaptive", *, wind_speed: float = 3.0, angle: float = 0.0, seed: int = 0,
                 steps: int | None = None, noise: str = "uniform") -> SimulationResult:
        """Run one controller (a fresh copy) against the windy plant ``x+ = A x + B u + Phi(x) a + v``.

        Parameters
        ----------
        name : {"adaptive", "learned", "tube"}
            Which controller.
        wind_speed, angle : float
            The wind (m/s, degrees from straight down), see :meth:`true_parameters`.
        seed : int
            Seed of the process noise.
        steps : int, optional
            Steps (default ``self.steps``).
        noise : {"uniform", "vertex"}
            ``v_t`` uniform in V, or a random vertex of V at every step.

        Returns
        -------
        SimulationResult
        """
        key = as_choice(name, "name", owner="PlanarDrone.simulate", choices=tuple(self.controllers))
        n = self.steps if steps is None else as_int(steps, "steps", owner="PlanarDrone.simulate", minimum=1)
        w = self.wind(wind_speed=wind_speed, angle=angle, seed=seed, steps=n, noise=noise)
        return simulate(self.plant, self.controllers[key].replace(), self.x0, n, w=w)

    @checked_keywords
    def wind(self, *, wind_speed: float = 3.0, angle: float = 0.0, seed: int = 0, steps: int | None = None,
             noise: str = "uniform") -> Any:
        """The disturbance ``w(t, x) = Phi(x) a + v_t`` of a windy run, in the form ``simulate`` takes for ``w``.

        Parameters
        ----------
        wind_speed, angle : float
            The wind (m/s, degrees from straight down), see :meth:`true_parameters`.
        seed : int
            Seed of the process noise.
        steps : int, optional
            Rows of noise drawn (default ``self.steps``).
        noise : {"uniform", "vertex"}
            ``v_t`` uniform in V, or a random vertex of V at every step.
        """
        mode = as_choice(noise, "noise", owner="PlanarDrone.wind", choices=("uniform", "vertex"))
        n = self.steps if steps is None else as_int(steps, "steps", owner="PlanarDrone.wind", minimum=1)
        a = self.true_parameters(wind_speed, angle)
        rng = np.random.default_rng(as_int(seed, "seed", owner="PlanarDrone.wind", minimum=0))
        lo, hi = np.asarray(self.noise.lo), np.asarray(self.noise.hi)
        if mode == "uniform":
            v = rng.uniform(lo, hi, size=(n, lo.size))
        else:
            v = np.where(rng.integers(0, 2, size=(n, lo.size)) == 1, hi, lo)
        features = self.features
        return lambda t, x: features(x) @ a + v[t]


@checked_keywords
def windy_planar_drone(wind_speed: float = 3.0, angle: float = 0.0, seed: int = 0) -> Example:
    """The windy-day comparison as an :class:`Example`: adaptive robust MPC (main), adaptive tightening MPC and
    tube MPC.

    Parameters
    ----------
    wind_speed : float, default 3.0
        Wind speed (m/s).
    angle : float, default 0.0
        Degrees from straight down (22.5 in the notes' second case).
    seed : int, default 0
        Seed of the uniform process noise.

    Returns
    -------
    Example
        ``w`` is the wind drag plus the noise, ``comparisons`` holds the other two controllers.
    """
    drone = planar_drone()
    w = drone.wind(wind_speed=wind_speed, angle=angle, seed=seed)
    return Example(name="planar_drone", description=f"Planar drone in a {float(wind_speed):g} m/s wind at "
                   f"{float(angle):g} degrees from straight down: adaptive robust MPC, adaptive tightening MPC "
                   "and tube MPC",
                   plant=drone.plant, controller=drone.controllers["adaptive"], x0=drone.x0, steps=drone.steps,
                   label="adaptive", comparisons=frozen_map({name: drone.controllers[name] for name in ("learned", "tube")}), w=w)


def planar_drone(horizon: int = 10) -> PlanarDrone:
    """The planar drone of the module docstring, with adaptive robust MPC, adaptive tightening MPC and tube MPC.

    Both regulate the drone from ``x0 = (0.6, -0.3, 0, 0, 0, 0)`` to hover at the origin with
    ``Weights(x=(10, 10, 1, 1, 1, 0.1), u=(0.1, 0.1))``, under ``|p| <= 2 m``, ``|theta| <= 0.5 rad``,
    ``|v| <= 1 m/s``, ``|omega| <= 3 rad/s`` and ``|u_i| <= 3 N``. The process noise V is
    ``|v| <= (1e-4, 1e-4, 1e-4, 2e-3, 2e-3, 2e-3)``.

    Parameters
    ----------
    horizon : int, default 10
        Prediction horizon of both controllers (1 s).

    Returns
    -------
    PlanarDrone
    """
    N = as_int(horizon, "horizon", owner="planar_drone", minimum=1)
    plant = planar_drone_plant()
    _, _, E = _discretise()
    features = DragFeatures(frozen_vector(E))
    M = np.abs(E) @ np.array([[1.0, 0.0, _V_MAX], [0.0, 1.0, _V_MAX]])
    lo = np.array([-_WIND_MAX, -_WIND_MAX, 0.0]) * np.array([PARAMETERS["drag"] / PARAMETERS["mass"]] * 2 + [0.0])
    theta0 = Box(lo + np.array([0.0, 0.0, _DRAG_RANGE[0]]),
                 -lo + np.array([0.0, 0.0, _DRAG_RANGE[1]]))
    v_max = np.array([1e-4, 1e-4, 1e-4, 2e-3, 2e-3, 2e-3])
    V = Box(-v_max, v_max)
    weights = Weights(x=[10.0, 10.0, 1.0, 1.0, 1.0, 0.1], u=[0.1, 0.1], terminal="lqr")
    x_max = np.array([2.0, 2.0, 0.5, _V_MAX, _V_MAX, 3.0])
    constraints = Constraints(x=(-x_max, x_max), u=(-3.0, 3.0))
    estimator = SetMembershipEstimator(theta0, V)
    adaptive = AdaptiveRobustMPC(plant, N, features=features, estimator=estimator, feature_bound=M,
                                 weights=weights, constraints=constraints, on_failure="fallback")
    a_max = np.maximum(np.abs(np.asarray(theta0.lo)), np.abs(np.asarray(theta0.hi)))
    g_max = M @ a_max
    prior = Box(-g_max - v_max, g_max + v_max)  # the whole a priori range of g(x) + v
    tube = TubeMPC(plant, prior, N, weights=weights, constraints=constraints, on_failure="fallback")
    learned = AdaptiveTighteningMPC(plant, prior, N, features=features, estimator=SetMembershipEstimator(theta0, V),
                                    weights=weights, constraints=constraints, on_failure="fallback")
    return PlanarDrone(plant=plant, features=features, feature_bound=frozen_vector(M), parameter_set=theta0,
                       noise=V, controllers=frozen_map({"adaptive": adaptive, "learned": learned, "tube": tube}),
                       x0=frozen_vector([0.6, -0.3, 0.0, 0.0, 0.0, 0.0]), steps=60)
