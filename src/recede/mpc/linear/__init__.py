"""Linear MPC: DESIGN.md's problem and the controllers built on it.

LinearMPC      the linear MPC problem, condensed or sparse, on DAQP or OSQP
LPMPC          the same problem with 1-norm, inf-norm and convex PWA costs, one LP on HiGHS
OffsetFreeMPC  offset-free output feedback: disturbance model, steady-state Kalman filter, LinearMPC
IntegralMPC    offset-free by integrals of the measured outputs (Kwakernaak), optional observer
ScaledMPC, scaled_mpc   the same LinearMPC solved in scaled units
"""

from ._integral import IntegralMPC
from ._linear import LinearMPC
from ._lp import LPMPC
from ._offset_free import OffsetFreeMPC
from ._scaling import ScaledMPC, scaled_mpc

__all__ = ["LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", "ScaledMPC", "scaled_mpc"]
