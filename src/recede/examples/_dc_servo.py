"""Position control of a DC servomotor through a flexible shaft with a torque limit (the notes' example)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docstrings import shared_doc
from .._validate import as_choice
from ..mpc import Constraints, LinearMPC, Weights
from ..systems import LinearSystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["dc_servo", "dc_servo_plant", "dc_servo_matrices"]

#: The notes' parameter table (MKS units).
PARAMETERS = {
    "L_S": 1.0,        # shaft length [m]
    "d_S": 0.02,       # shaft diameter [m]
    "J_M": 0.5,        # motor inertia [kg m^2]
    "beta_M": 0.1,     # motor viscous friction [N m s/rad]
    "R": 20.0,         # armature resistance [ohm]
    "K_T": 10.0,       # motor constant [N m/A]
    "rho": 20.0,       # gear ratio
    "k_theta": 1280.2,  # torsional rigidity [N m/rad]
    "J_L": 10.0,       # load inertia, 20 J_M [kg m^2]
    "beta_L": 25.0,    # load viscous friction [N m s/rad]
}
TORQUE_LIMIT = 78.5398  # |T| [N m]: the steel shaft's admissible shear stress of 50 N/mm^2
VOLTAGE_LIMIT = 220.0   # |V| [V]
_NAMES = {"x": ("theta_L", "omega_L", "theta_M", "omega_M"), "u": ("V",), "y": ("theta_L", "T")}
_UNITS = {"x": ("rad", "rad/s", "rad", "rad/s"), "u": ("V",), "y": ("rad", "N m")}
_REFERENCES = ("step", "sine")


def dc_servo_matrices() -> tuple[Any, Any, Any]:
    """Continuous-time ``(A, B, C)`` of the servo, from :data:`PARAMETERS`.

    Returns
    -------
    tuple of ndarray
        ``A`` (4, 4), ``B`` (4, 1), ``C`` (2, 4) for the state ``[theta_L, omega_L, theta_M,
        omega_M]`` (load and motor angles [rad] and speeds [rad/s]), the input voltage ``V`` and
        the outputs ``theta_L`` and the shaft torque ``T = k_theta (theta_M / rho - theta_L)``.
    """
    p = PARAMETERS
    k, rho, J_L, J_M = p["k_theta"], p["rho"], p["J_L"], p["J_M"]
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-k / J_L, -p["beta_L"] / J_L, k / (rho * J_L), 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [k / (rho * J_M), 0.0, -k / (rho**2 * J_M), -(p["beta_M"] + p["K_T"] ** 2 / p["R"]) / J_M],
    ])
    B = np.array([[0.0], [0.0], [0.0], [p["K_T"] / (p["R"] * J_M)]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [-k, 0.0, k / rho, 0.0]])
    return A, B, C


def dc_servo_plant() -> LinearSystem:
    """The servo sampled with a zero-order hold at 0.1 s.

    Returns
    -------
    LinearSystem
        States ``theta_L, omega_L, theta_M, omega_M``; input ``V`` [V]; outputs ``theta_L``
        [rad] and the shaft torque ``T`` [N m].
    """
    A, B, C = dc_servo_matrices()
    return LinearSystem.from_continuous(A, B, C, dt=0.1, names=_NAMES)


def _sine(t: float) -> Any:
    return np.array([np.pi * np.sin(0.4 * t), 0.0])


@shared_doc
def dc_servo(reference: str = "step") -> Example:
    """Turn the load to a set angle within the voltage and shaft-torque limits.

    ``N = 10``, ``Nu = 3``, toolbox weights ``w_y = {10, 0}`` and ``w_du = 0.05`` (so
    ``Qy = diag(100, 0)``, ``Rdu = 0.0025``, ``Ru = 0``), ``|V| <= 220`` V and
    ``|T| <= 78.5398`` N m on output 2, hard. The state starts at rest.

    Parameters
    ----------
    reference : {"step", "sine"}, default "step"
        ``"step"``: ``theta_L`` to 90 deg (pi/2 rad), 60 steps (6 s). ``"sine"``:
        ``theta_L = 180 sin(0.4 t)`` deg (pi sin(0.4 t) rad), 200 steps (20 s), causal (the
        reference is held over the horizon). The torque output's reference is 0 (unweighted).

    Returns
    -------
    Example
        The plant, the controller, ``x0 = 0`` and the reference.

    .. shared:: example_raises
    """
    reference = as_choice(reference, "reference", owner="dc_servo", choices=_REFERENCES)
    plant = dc_servo_plant()
    controller = LinearMPC(
        plant, 10, control_horizon=3, weights=Weights(y=[100.0, 0.0], du=0.0025),
        constraints=Constraints(u=(-VOLTAGE_LIMIT, VOLTAGE_LIMIT),
                                y=([-np.inf, -TORQUE_LIMIT], [np.inf, TORQUE_LIMIT])),
    )
    if reference == "step":
        return Example(name="dc_servo-step", description="DC servo: load angle step to 90 deg "
                       "with |V| <= 220 V and shaft torque |T| <= 78.5 N m", plant=plant,
                       controller=controller, x0=frozen_vector(np.zeros(4)), steps=60,
                       r=frozen_vector([np.pi / 2, 0.0]), label="step", units=frozen_map(_UNITS))
    return Example(name="dc_servo-sine", description="DC servo: load angle follows 180 sin(0.4 t) "
                   "deg with |V| <= 220 V and |T| <= 78.5 N m", plant=plant, controller=controller,
                   x0=frozen_vector(np.zeros(4)), steps=200, r=_sine, label="sine",
                   units=frozen_map(_UNITS))
