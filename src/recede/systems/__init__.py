"""Dynamical system models.

LinearSystem   discrete-time LTI model ``x+ = A x + B u + Bv v + w``, ``y = C x + D u + Dv v``;
               ``LinearSystem.from_continuous`` (zero-order hold; exact for input and output delays of any
               length in seconds), ``.from_transfer_function``, ``.from_control`` (python-control StateSpace
               or TransferFunction, SISO or MIMO; a transfer matrix realised at minimal order) and
               ``.to_control()``; augmentations ``.with_input_delay(steps)`` and ``.with_input_increments()``
as_linear_system  the one check of a model argument: a LinearSystem as it is, a discrete-time python-control
               model converted, anything else refused with the owner's name; is_control_model tells
               whether an object reads as a python-control LTI model
scale          the system in scaled units ``x = Sx x_s``, ``u = Su u_s``, ``y = Sy y_s`` (diagonal factors)
Scaling        the frozen result of scale: the scaled system and its factors
PWASystem      piecewise affine ``x+ = A_i x + B_i u + f_i`` on polyhedral regions; ``.to_mld(bounds)``
MLDSystem      mixed logical dynamical system (Bemporad & Morari 1999)
LogicRows, implication, equivalence, exactly_one, product, domain_rows
               HYSDEL-style logic as big-M inequality rows (LP-derived constants)
NonlinearSystem  ``x+ = F(x, u)``, ``y = h(x, u)`` from callables or CasADi (RK4, collocation or discrete);
               CasADi Jacobians, ``linearize`` about a point or a trajectory; casadi_function (a callable
               traced into a CasADi Function, checked, else wrapped with finite differences)
DCModel        what DCTubeMPC needs of a model ``f = g - h`` (g, h convex): value, parts, Jacobians;
               DCDynamics, DCCombination, DCStack, ParametricDC, QuadraticOverLinear compose them;
               check_dc_model (is it one, with these sizes), dc_parts (its parts and Jacobians on a batch)
PolynomialDC   a fitted polynomial split into convex parts by SDP (fit_dc_polynomial, dc_split, monomials)
DCNetwork      a difference-of-convex ReLU network trained by L-BFGS-B (fit_dc_network)
"""

from typing import TYPE_CHECKING

from .._lazy import attach

__getattr__, __dir__ = attach(__name__, {
    "._control_interop": ("as_linear_system", "is_control_model"),
    "._dc": ("DCCombination", "DCDynamics", "DCModel", "DCStack", "ParametricDC", "QuadraticOverLinear",
             "check_dc_model", "dc_parts"),
    "._dc_fit": ("DCNetwork", "PolynomialDC", "dc_split", "fit_dc_network", "fit_dc_polynomial", "monomials"),
    "._hybrid": ("MLDSystem", "PWASystem"),
    "._linear": ("LinearSystem",),
    "._logic": ("LogicRows", "domain_rows", "equivalence", "exactly_one", "implication", "product"),
    "._nonlinear": ("NonlinearSystem", "casadi_function"),
    "._scaling": ("Scaling", "scale"),
})

if TYPE_CHECKING:  # what mypy and editors see; at run time each name loads on first use
    from ._control_interop import as_linear_system, is_control_model
    from ._dc import (DCCombination, DCDynamics, DCModel, DCStack, ParametricDC, QuadraticOverLinear, check_dc_model,
                      dc_parts)
    from ._dc_fit import DCNetwork, PolynomialDC, dc_split, fit_dc_network, fit_dc_polynomial, monomials
    from ._hybrid import MLDSystem, PWASystem
    from ._linear import LinearSystem
    from ._logic import LogicRows, domain_rows, equivalence, exactly_one, implication, product
    from ._nonlinear import NonlinearSystem, casadi_function
    from ._scaling import Scaling, scale

__all__ = [
    "LinearSystem", "as_linear_system", "is_control_model", "scale", "Scaling", "NonlinearSystem",
    "PWASystem", "MLDSystem", "LogicRows", "implication", "equivalence", "exactly_one", "product", "domain_rows",
    "DCModel", "DCDynamics", "DCCombination", "DCStack", "ParametricDC", "QuadraticOverLinear", "check_dc_model",
    "dc_parts", "casadi_function",
    "PolynomialDC", "fit_dc_polynomial", "dc_split", "monomials", "DCNetwork", "fit_dc_network",
]
