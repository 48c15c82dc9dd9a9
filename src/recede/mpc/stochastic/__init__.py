"""Stochastic MPC: chance constraints and scenarios.

StochasticMPC      chance constraints by tightening with the error law of A + B K
ScenarioMPC        scenario MPC, the count from the Campi-Garatti bound (scenario_count)
Gaussian, Empirical  disturbance laws with sample(rng, n)
"""

from ._distributions import Empirical, Gaussian
from ._scenario import ScenarioMPC, scenario_count
from ._stochastic import StochasticMPC

__all__ = ["StochasticMPC", "ScenarioMPC", "scenario_count", "Gaussian", "Empirical"]
