"""Dynamical system models.

LinearSystem   discrete-time LTI model ``x+ = A x + B u + Bv v + w``, ``y = C x + D u + Dv v``;
               ``LinearSystem.from_continuous`` (zero-order hold), ``.from_transfer_function``,
               ``.from_control`` (python-control StateSpace); augmentations
               ``.with_input_delay(steps)`` and ``.with_input_increments()``
scale          the system in scaled units ``x = Sx x_s``, ``u = Su u_s``, ``y = Sy y_s`` (diagonal factors)
Scaling        the frozen result of scale: the scaled system and its factors
PWASystem      piecewise affine ``x+ = A_i x + B_i u + f_i`` on polyhedral regions; ``.to_mld(bounds)``
MLDSystem      mixed logical dynamical system (Bemporad & Morari 1999)
LogicRows, implication, equivalence, exactly_one, product, domain_rows
               HYSDEL-style logic as big-M inequality rows (LP-derived constants)
NonlinearSystem  ``x+ = F(x, u)``, ``y = h(x, u)`` from callables or CasADi (RK4, collocation or discrete);
               CasADi Jacobians, ``linearize`` about a point or a trajectory
"""

from ._linear import LinearSystem
from ._nonlinear import NonlinearSystem
from ._scaling import Scaling, scale
from ._hybrid import MLDSystem, PWASystem
from ._logic import LogicRows, domain_rows, equivalence, exactly_one, implication, product

__all__ = ["LinearSystem", "scale", "Scaling", "PWASystem", "MLDSystem", "LogicRows", "implication", "equivalence",
           "exactly_one", "product", "domain_rows", "NonlinearSystem"]
