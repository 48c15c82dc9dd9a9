"""Set-point tracking of G(s) = 1 / (s^2 + 0.4 s + 1) with input-increment weights (the notes' example 3)."""

from __future__ import annotations

from .._docstrings import shared_doc
from .._validate import as_choice
from ..mpc import Constraints, LinearMPC, Weights
from ..systems import LinearSystem
from ._example import Example, frozen_vector

__all__ = ["tracking", "tracking_plant"]

_VARIANTS = ("unconstrained", "amplitude", "slew")
_DESCRIPTIONS = {
    "unconstrained": "Unit step on G(s) = 1/(s^2 + 0.4 s + 1), Ts = 0.5 s, N = 10, Rdu = 0.04",
    "amplitude": "Unit step on G(s) = 1/(s^2 + 0.4 s + 1) with 0.8 <= u <= 1.2",
    "slew": "Unit step on G(s) = 1/(s^2 + 0.4 s + 1) with slew rate |du| <= 0.2",
}


def tracking_plant() -> LinearSystem:
    """``G(s) = 1 / (s^2 + 0.4 s + 1)`` sampled with a zero-order hold at 0.5 s.

    Returns
    -------
    LinearSystem
        A two-state realisation (from :meth:`LinearSystem.from_transfer_function`); one input
        ``u``, one output ``y``; unit DC gain.
    """
    return LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5,
                                               names={"u": ("u",), "y": ("y",)})


@shared_doc
def tracking(variant: str = "unconstrained") -> Example:
    """Track ``r = 1`` from rest for 50 steps (25 s), weighing ``(y - r)^2 + 0.04 du^2``.

    ``N = Nu = 10``, ``Qy = 1``, ``Rdu = 0.04``; the previous input starts at 0.

    Parameters
    ----------
    variant : {"unconstrained", "amplitude", "slew"}, default "unconstrained"
        ``"amplitude"``: ``0.8 <= u <= 1.2``; ``"slew"``: ``-0.2 <= du <= 0.2``.

    Returns
    -------
    Example
        The plant, the controller, ``x0 = 0``, 50 steps and ``r = 1``.

    .. shared:: example_raises
    """
    variant = as_choice(variant, "variant", owner="tracking", choices=_VARIANTS)
    plant = tracking_plant()
    constraints = {
        "unconstrained": Constraints(),
        "amplitude": Constraints(u=(0.8, 1.2)),
        "slew": Constraints(du=(-0.2, 0.2)),
    }[variant]
    controller = LinearMPC(plant, 10, weights=Weights(y=1.0, du=0.04), constraints=constraints)
    return Example(name=f"tracking-{variant}", description=_DESCRIPTIONS[variant], plant=plant,
                   controller=controller, x0=frozen_vector([0.0, 0.0]), steps=50,
                   r=frozen_vector([1.0]), label=variant)
