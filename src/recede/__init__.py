"""recede: model predictive control in Python.

Systems     LinearSystem, NonlinearSystem, PWASystem, MLDSystem (DC models in ``recede.systems``)
Control     dlqr, dare (MRAC, L1 adaptive control, controller matching in ``recede.control``)
Sets        Polytope, Box (``recede.sets``)
MPC         LinearMPC, ExplicitMPC, LPMPC (1-norm, inf-norm and convex PWA costs: NormWeights, PWACost),
            OffsetFreeMPC (observer + disturbance model), IntegralMPC (integrals of the measured outputs), Weights,
            Constraints, Solution, Status
Robust MPC  TubeMPC, RobustMPC, ConstraintTighteningMPC, DisturbanceFeedbackMPC, OutputFeedbackTubeMPC
Adaptive    AdaptiveRobustMPC (uncertainty cancellation), AdaptiveTighteningMPC (learned cost)
Stochastic  StochasticMPC, ScenarioMPC, Gaussian, Empirical (disturbance laws)
Nonlinear   NonlinearMPC (SQP / RTI / LTV), DCTubeMPC (difference-of-convex tube MPC)
Hybrid      HybridMPC (MIQP / MILP; ``recede.qp.MIQP``)
Estimation  Kalman filters, observers, disturbance models, RLS, set membership (``recede.estimation``)
Simulation  simulate, SimulationResult
Monte Carlo monte_carlo (closed loops under random disturbances, serial / processes / Dask)
Examples    the lecture notes' plants and controllers (``recede.examples``)
Codegen     generate_c, compile (library-free C99 of a LinearMPC, an OffsetFreeMPC or an ExplicitMPC;
            a ctypes drop-in controller)
Errors      RecedeError and its subclasses (``recede.errors``)
"""

from typing import TYPE_CHECKING

from . import errors
from ._lazy import attach
from .errors import RecedeError

__version__ = "0.1.0"

_EXPORTS = {
    ".codegen": ("compile", "generate_c"),
    ".control": ("dare", "dlqr"),
    ".mpc": ("LPMPC", "AdaptiveRobustMPC", "AdaptiveTighteningMPC", "Constraints", "ConstraintTighteningMPC",
             "DCTubeMPC", "DisturbanceFeedbackMPC", "Empirical", "ExplicitMPC", "Gaussian", "HybridMPC",
             "IntegralMPC", "LinearMPC", "NonlinearMPC", "NormWeights", "OffsetFreeMPC", "OutputFeedbackTubeMPC",
             "PWACost", "RobustMPC", "ScenarioMPC", "Solution", "Status", "StochasticMPC", "TubeMPC", "Weights"),
    ".sets": ("Box", "Polytope"),
    ".sim": ("SimulationResult", "monte_carlo", "simulate"),
    ".systems": ("LinearSystem", "MLDSystem", "NonlinearSystem", "PWASystem"),
}
__getattr__, __dir__ = attach(__name__, _EXPORTS, submodules=(
    "sets", "estimation", "examples", "mpc", "sim", "systems", "control", "codegen", "qp", "plot", "cli"))

if TYPE_CHECKING:  # the names as mypy and editors see them; at run time they load on first use
    from . import estimation, examples, sets
    from .codegen import compile, generate_c
    from .control import dare, dlqr
    from .mpc import (LPMPC, AdaptiveRobustMPC, AdaptiveTighteningMPC, Constraints, ConstraintTighteningMPC,
                      DCTubeMPC, DisturbanceFeedbackMPC, Empirical, ExplicitMPC, Gaussian, HybridMPC,
                      IntegralMPC, LinearMPC, NonlinearMPC, NormWeights, OffsetFreeMPC, OutputFeedbackTubeMPC,
                      PWACost, RobustMPC, ScenarioMPC, Solution, Status, StochasticMPC, TubeMPC, Weights)
    from .sets import Box, Polytope
    from .sim import SimulationResult, monte_carlo, simulate
    from .systems import LinearSystem, MLDSystem, NonlinearSystem, PWASystem

__all__ = [
    "LinearSystem", "NonlinearSystem", "PWASystem", "MLDSystem", "dlqr", "dare", "Polytope", "Box",
    "LinearMPC", "ExplicitMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", "Weights", "NormWeights", "PWACost",
    "Constraints", "Solution", "Status",
    "TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC",
    "AdaptiveRobustMPC", "AdaptiveTighteningMPC", "StochasticMPC", "ScenarioMPC", "Gaussian", "Empirical",
    "NonlinearMPC", "DCTubeMPC", "HybridMPC",
    "simulate", "SimulationResult", "monte_carlo", "generate_c", "compile",
    "RecedeError", "errors", "sets", "estimation", "examples",
    "__version__",
]
