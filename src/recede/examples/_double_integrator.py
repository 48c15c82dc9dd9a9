"""The double integrator of the notes: the smallest constrained MPC, with H and F printed there."""

from __future__ import annotations

import numpy as np

from .._docstrings import shared_doc
from .._validate import as_choice
from ..mpc import Constraints, LinearMPC, Weights
from ..systems import LinearSystem
from ._example import Example, frozen_vector

__all__ = ["double_integrator", "double_integrator_plant"]

_VARIANTS = ("notes", "state_constraint", "lqr")
_DESCRIPTIONS = {
    "notes": "Double integrator, N = 2, |u| <= 1 (the notes' H = [[4.2, 2], [2, 2.2]])",
    "state_constraint": "Double integrator, N = 2, |u| <= 1 and velocity x2 >= -1",
    "lqr": "Double integrator, N = 2, |u| <= 1, Ru = 0.1 and the LQR (DARE) terminal weight",
}


def double_integrator_plant() -> LinearSystem:
    """``x+ = [[1, 1], [0, 1]] x + [0, 1]' u``, ``y = x1``, sampled at 1 s (1/s^2 with ZOH).

    Returns
    -------
    LinearSystem
        States (position, velocity), input u (acceleration), output position.
    """
    return LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0,
                        names={"x": ("position", "velocity"), "u": ("u",), "y": ("position",)})


@shared_doc
def double_integrator(variant: str = "notes") -> Example:
    """Regulate the double integrator from ``x0 = [10, 0]`` to the origin in 30 steps.

    The notes minimise ``sum_{k=0..1} y_k^2 + 0.1 u_k^2 + x_2' x_2``. In DESIGN.md's form
    (outputs weighed at k = 1..N plus a terminal term) that is ``N = 2``, ``Qy = 1``,
    ``Ru = 0.1`` and terminal ``P = I - C'C`` (y_0 is fixed and drops out), giving the notes'
    condensed ``H = [[4.2, 2], [2, 2.2]]``.

    Parameters
    ----------
    variant : {"notes", "state_constraint", "lqr"}, default "notes"
        ``"notes"``: ``|u| <= 1``. ``"state_constraint"``: also the velocity ``x2 >= -1`` at
        k = 1..N. ``"lqr"``: ``Ru = 0.1`` and ``terminal="lqr"``, so the total weight on
        ``x_N`` solves the DARE; unconstrained, the law is LQR. The notes' slide writes the
        objective with ``1/100 u^2``, but every number it prints (the terminal matrix
        [[2.1429, 1.2246], [1.2246, 1.3998]] and the normalised H and F) is that of
        ``Ru = 0.1``, which is what this variant uses.

    Returns
    -------
    Example
        The plant, the controller, ``x0 = [10, 0]`` and 30 steps, no reference.

    .. shared:: example_raises
    """
    variant = as_choice(variant, "variant", owner="double_integrator", choices=_VARIANTS)
    plant = double_integrator_plant()
    C = plant.C
    if variant == "lqr":
        weights = Weights(y=1.0, u=0.1, terminal="lqr")
    else:
        weights = Weights(y=1.0, u=0.1, terminal=np.eye(2) - C.T @ C)
    if variant == "state_constraint":
        constraints = Constraints(u=(-1.0, 1.0), x=([-np.inf, -1.0], [np.inf, np.inf]))
    else:
        constraints = Constraints(u=(-1.0, 1.0))
    controller = LinearMPC(plant, 2, weights=weights, constraints=constraints)
    name = "double_integrator" if variant == "notes" else f"double_integrator-{variant}"
    return Example(name=name, description=_DESCRIPTIONS[variant], plant=plant, controller=controller,
                   x0=frozen_vector([10.0, 0.0]), steps=30, label=variant)
