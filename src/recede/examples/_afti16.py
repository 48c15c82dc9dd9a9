"""AFTI-16 aircraft: the notes' open-loop unstable MIMO example, with and without constraint-aware MPC."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docstrings import shared_doc
from .._validate import as_choice
from ..mpc import Constraints, LinearMPC, Weights
from ..systems import LinearSystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["afti16", "afti16_plant"]

_A = [[-0.0151, -60.5651, 0.0, -32.174],
      [-0.0001, -1.3411, 0.9929, 0.0],
      [0.00018, 43.2541, -0.86939, 0.0],
      [0.0, 0.0, 1.0, 0.0]]
_B = [[-2.516, -13.136],
      [-0.1689, -0.2514],
      [-17.251, -1.5766],
      [0.0, 0.0]]
_C = [[0.0, 1.0, 0.0, 0.0],
      [0.0, 0.0, 0.0, 1.0]]
_NAMES = {"x": ("speed", "attack", "pitch_rate", "pitch"), "u": ("elevator", "flaperon"),
          "y": ("attack", "pitch")}
_UNITS = {"x": (None, "deg", "deg/s", "deg"), "u": ("deg", "deg"), "y": ("deg", "deg")}
_LIMIT = 25.0
_VARIANTS = ("constrained", "wy100", "attack_limit", "saturated")


def afti16_plant() -> LinearSystem:
    """The notes' linearised AFTI-16 model, zero-order-hold sampled at 0.05 s.

    Returns
    -------
    LinearSystem
        States (speed, angle of attack [deg], pitch rate [deg/s], pitch angle [deg]); inputs
        elevator and flaperon angles [deg]; outputs attack and pitch angles [deg]. Open-loop
        unstable (continuous poles -7.66, -0.0075 +- 0.0556j, 5.45).
    """
    return LinearSystem.from_continuous(_A, _B, _C, dt=0.05, names=_NAMES)


@shared_doc
def afti16(variant: str = "constrained") -> Example:
    """The AFTI-16 pitch step of the notes: 10 deg of pitch at zero angle of attack.

    All variants use ``N = 10``, ``Nu = 3`` and the toolbox weights ``w_y = {10, 10}``,
    ``w_du = {0.01, 0.01}`` (so ``Qy = diag(100, 100)``, ``Rdu = 1e-4 I``), start at rest and
    track ``r = [0, 10]`` deg for 80 steps (4 s).

    Parameters
    ----------
    variant : {"constrained", "wy100", "attack_limit", "saturated"}, default "constrained"
        ``"constrained"``: ``|u| <= 25`` deg in the MPC, compared with ``"saturated"``, the
        unconstrained MPC (a linear controller) behind a +-25 deg actuator saturation, which
        goes unstable. ``"wy100"``: ``w_y = {100, 10}`` (``Qy = diag(1e4, 100)``).
        ``"attack_limit"``: also ``|attack| <= 0.5`` deg, softened with ``rho = 1e5``.
        ``"saturated"``: the unstable loop alone.

    Returns
    -------
    Example
        With ``comparisons={"saturated": ...}`` for the default variant.

    .. shared:: example_raises
    """
    variant = as_choice(variant, "variant", owner="afti16", choices=_VARIANTS)
    plant = afti16_plant()
    weights = Weights(y=[100.0, 100.0], du=[1e-4, 1e-4])
    inputs = Constraints(u=(-_LIMIT, _LIMIT))
    unconstrained = LinearMPC(plant, 10, control_horizon=3, weights=weights)
    saturation = frozen_map({"saturated": (-_LIMIT, _LIMIT)})

    def example(name: str, description: str, controller: LinearMPC, label: str,
                **extra: Any) -> Example:
        return Example(name=name, description=description, plant=plant, controller=controller,
                       x0=frozen_vector(np.zeros(4)), steps=80, r=frozen_vector([0.0, 10.0]),
                       label=label, units=frozen_map(_UNITS), **extra)

    if variant == "constrained":
        return example(
            "afti16", "AFTI-16 pitch step: MPC with |u| <= 25 deg vs unconstrained MPC behind a "
            "+-25 deg actuator saturation (unstable)",
            LinearMPC(plant, 10, control_horizon=3, weights=weights, constraints=inputs),
            "constrained", comparisons=frozen_map({"saturated": unconstrained}),
            actuator_limits=saturation)
    if variant == "wy100":
        return example(
            "afti16-wy100", "AFTI-16 pitch step, w_y = {100, 10}: tighter angle of attack",
            LinearMPC(plant, 10, control_horizon=3, constraints=inputs,
                      weights=Weights(y=[1e4, 100.0], du=[1e-4, 1e-4])), "wy100")
    if variant == "attack_limit":
        limits = Constraints(u=(-_LIMIT, _LIMIT), y=([-0.5, -np.inf], [0.5, np.inf]),
                             soft={"y": 1e5})
        return example(
            "afti16-attack-limit", "AFTI-16 pitch step with |attack| <= 0.5 deg (soft, rho = 1e5)",
            LinearMPC(plant, 10, control_horizon=3, weights=weights, constraints=limits),
            "attack_limit")
    return example(
        "afti16-saturated", "AFTI-16 pitch step: unconstrained MPC behind a +-25 deg actuator "
        "saturation diverges", unconstrained, "saturated", actuator_limits=saturation)
