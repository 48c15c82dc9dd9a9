"""Nonlinear, difference-of-convex tube and hybrid MPC.

NonlinearMPC, NonlinearSolution   multiple-shooting MPC by SQP, real-time iterations or LTV
DCTubeMPC, DCTubeResult           difference-of-convex tube MPC
HybridMPC, HybridSolution         MPC of MLD/PWA systems as a MIQP or MILP
"""

from ._dc_tube_mpc import DCTubeMPC, DCTubeResult
from ._hybrid import HybridMPC, HybridSolution
from ._nonlinear import NonlinearMPC, NonlinearSolution

__all__ = ["NonlinearMPC", "NonlinearSolution", "DCTubeMPC", "DCTubeResult", "HybridMPC", "HybridSolution"]
