"""Closed-loop simulation and its performance metrics.

simulate          run a controller against a linear plant (references, measured and process
                  disturbances, preview, actuator saturation) and record everything
SimulationResult  the frozen record: trajectories, statuses, timings; ``.metrics()``,
                  ``.plot()``, ``.to_csv(path)``
monte_carlo       many closed loops under random disturbances from a set (uniform, vertex,
                  constant-vertex modes), serial, in local processes or on a Dask cluster
MonteCarloResult  its frozen record: statuses, violations per constraint row, cost statistics,
                  trajectories; ``.summary()``, ``.to_dict()``, ``.plot()``
SetSampler        random points of a bounded set: exactly uniform, or random vertices (the modes above)
SampledController a continuous-time adaptive controller (MRAC, L1) sampled with the measurement held
"""

from __future__ import annotations

from ._constraint_rows import ConstraintRows
from ._monte_carlo import monte_carlo
from ._monte_carlo_result import MonteCarloResult
from ._result import SimulationResult
from ._sampled import SampledController
from ._sampling import SetSampler
from ._simulate import simulate

__all__ = ["simulate", "SimulationResult", "monte_carlo", "MonteCarloResult", "ConstraintRows", "SetSampler",
           "SampledController"]
