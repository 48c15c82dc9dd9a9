"""A speed limit held with probability 0.9: stochastic, scenario and nominal MPC on a noisy double integrator."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import as_int, checked_keywords
from ..mpc import Constraints, Gaussian, LinearMPC, ScenarioMPC, StochasticMPC, Weights
from ..systems import LinearSystem
from ._example import Example, frozen_map, frozen_vector

__all__ = ["chance_constrained", "chance_constrained_controllers"]

SPEED, RISK, HORIZON = 0.5, 0.1, 8  # the limit on x2, its allowed violation probability, N


def chance_constrained_controllers() -> tuple[LinearSystem, Gaussian, dict[str, Any]]:
    """The plant, the noise law and the four controllers of the case (see :func:`chance_constrained`).

    Returns
    -------
    (LinearSystem, Gaussian, dict)
        ``x+ = [[1, 1], [0, 1]] x + [[0.5], [1]] u + w``; ``w ~ N(0, diag(0.02^2, 0.05^2))``; controllers
        ``"indirect"`` and ``"reset"`` (StochasticMPC's two initialisations), ``"scenario"`` (ScenarioMPC)
        and ``"nominal"`` (LinearMPC with the bound soft and untightened).
    """
    plant = LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0,
                         names={"x": ("position", "speed"), "u": ("u",), "y": ("position", "speed")})
    noise = Gaussian([0.0, 0.0], np.diag([0.02**2, 0.05**2]))
    bounds = dict(u=(-1.0, 1.0), x=([-10.0, -10.0], [10.0, SPEED]))
    weights = Weights(x=[1.0, 1.0], u=1.0, terminal="lqr")
    cons = Constraints(**bounds)
    controllers = {
        "indirect": StochasticMPC(plant, noise, HORIZON, risk=RISK, constraints=cons, weights=weights),
        "reset": StochasticMPC(plant, noise, HORIZON, risk=RISK, constraints=cons, weights=weights,
                               initialization="reset"),
        "scenario": ScenarioMPC(plant, noise, HORIZON, risk=RISK, constraints=cons, weights=weights,
                                on_failure="fallback"),
        "nominal": LinearMPC(plant, HORIZON, weights=weights, constraints=Constraints(**bounds, soft={"x": 1e4})),
    }
    return plant, noise, controllers


@checked_keywords
def chance_constrained(steps: int = 10, seed: int = 1) -> Example:
    """Drive the noisy double integrator from ``x0 = (-3, 0)`` to the origin under ``P[x2 <= 0.5] >= 0.9``.

    One closed loop per controller, all under the same noise sequence drawn from ``seed``; the violation
    rates need many loops (``examples/stochastic_mpc.py`` runs 10^4 with ``monte_carlo``).

    Parameters
    ----------
    steps : int, default 10
        Simulated steps.
    seed : int, default 1
        Seed of the Gaussian noise sequence.

    Returns
    -------
    Example
        Main controller ``"indirect"``; comparisons ``"reset"``, ``"scenario"``, ``"nominal"``.
    """
    n = as_int(steps, "steps", owner="chance_constrained", minimum=1)
    plant, noise, controllers = chance_constrained_controllers()
    w = noise.sample(np.random.default_rng(as_int(seed, "seed", owner="chance_constrained", minimum=0)), n)
    main = controllers.pop("indirect")
    return Example(name="chance_constrained", description="Noisy double integrator with the chance constraint "
                   "P[x2 <= 0.5] >= 0.9: stochastic, scenario and nominal MPC", plant=plant, controller=main,
                   x0=frozen_vector([-3.0, 0.0]), steps=n, label="indirect", comparisons=frozen_map(controllers),
                   w=w)
