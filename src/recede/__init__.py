"""recede: model predictive control in Python.

Systems     LinearSystem
Control     dlqr, dare
Sets        Polytope, Box (``recede.sets``)
MPC         LinearMPC, ExplicitMPC, LPMPC (1- and inf-norm costs), OffsetFreeMPC (observer + disturbance model),
            IntegralMPC (integrals of the measured outputs), Weights, Constraints, Solution, Status
Adaptive    AdaptiveRobustMPC (uncertainty cancellation), AdaptiveTighteningMPC (learned cost)
Robust MPC  TubeMPC, RobustMPC, ConstraintTighteningMPC, DisturbanceFeedbackMPC, OutputFeedbackTubeMPC
Nonlinear   NonlinearMPC (SQP / RTI / LTV), NonlinearSystem
Hybrid      HybridMPC; PWASystem, MLDSystem (``recede.systems``); MIQP (``recede.qp``)
Stochastic  StochasticMPC, ScenarioMPC, Gaussian, Empirical (disturbance laws)
Estimation  Kalman filters, observers, disturbance models (``recede.estimation``)
Simulation  simulate, SimulationResult
Monte Carlo monte_carlo (closed loops under random disturbances, serial / processes / Dask)
Examples    the lecture notes' plants and controllers (``recede.examples``)
Codegen     generate_c, compile (library-free C99 of a LinearMPC; a ctypes drop-in controller)
Errors      RecedeError and its subclasses (``recede.errors``)
"""

from . import errors, estimation, examples, sets
from .codegen import compile, generate_c
from .control import dare, dlqr
from .errors import RecedeError
from .mpc import Empirical, Gaussian, ScenarioMPC, StochasticMPC
from .mpc import HybridMPC
from .systems import MLDSystem, PWASystem
from .mpc import AdaptiveRobustMPC, AdaptiveTighteningMPC
from .mpc import (LPMPC, Constraints, ConstraintTighteningMPC, DisturbanceFeedbackMPC, ExplicitMPC, IntegralMPC,
                  LinearMPC, OffsetFreeMPC, OutputFeedbackTubeMPC, RobustMPC, Solution, Status, TubeMPC, Weights)
from .sets import Box, Polytope
from .sim import SimulationResult, monte_carlo, simulate
from .systems import LinearSystem
from .mpc import NonlinearMPC
from .systems import NonlinearSystem

__version__ = "0.1.0"

__all__ = [
    "AdaptiveRobustMPC", "AdaptiveTighteningMPC",
    "TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC",
    "StochasticMPC", "ScenarioMPC", "Gaussian", "Empirical",
    "HybridMPC", "PWASystem", "MLDSystem",
    "LinearSystem", "dlqr", "dare", "Polytope", "Box", "LinearMPC", "ExplicitMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", "Weights",
    "Constraints", "Solution", "Status", "simulate", "SimulationResult", "monte_carlo", "RecedeError", "errors", "sets",
    "estimation", "examples",
    "generate_c", "compile",
    "NonlinearMPC", "NonlinearSystem",
    "__version__",
]
