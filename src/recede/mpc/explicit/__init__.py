"""Explicit MPC: a LinearMPC's piecewise-affine law by multiparametric QP, and partial enumeration.

ExplicitMPC            the exact law over a bounded parameter region, with point location
Region                 one region of the law (polytope, gain, offset, active set)
PartialEnumerationMPC  a table of the critical regions met online, the QP for the rest
"""

from ._explicit import ExplicitMPC, Region
from ._partial import PartialEnumerationMPC

__all__ = ["ExplicitMPC", "Region", "PartialEnumerationMPC"]
