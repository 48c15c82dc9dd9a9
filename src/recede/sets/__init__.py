"""Convex sets, and the invariant and reachable sets MPC is built on.

Polytope                     ``{x : A x <= b}``: Minkowski sum ``+``, Pontryagin difference ``-``, ``M @ P``,
                             ``&``, support, containment, vertices, volume, projection, plotting
Box                          axis-aligned box (a Polytope with closed forms)
Zonotope                     ``c + G [-1, 1]^ng``: exact sums and linear maps
Ellipsoid                    ``{x : (x-c)' S^-1 (x-c) <= 1}``
ConvexSet                    the protocol all four follow (dim, support, contains, affine_map, volume, plot);
                             a Pontryagin difference or an inclusion needs only ``dim`` and ``support``
hull                         convex hull of several bounded polytopes
pre_set                      (robust) pre-set, closed loop or with inputs
maximal_invariant_set        maximal (robust) positively invariant set (pre-set iteration)
minimal_invariant_set        epsilon outer approximation of the minimal RPI set (Rakovic et al. 2005)
control_invariant_set        maximal (robust) control invariant set
controllable_set             N-step controllable set to a target
disturbance_reachable_sets   E_0..E_k of an autonomous loop driven by W
is_invariant                 LP certificate of (robust) invariance
InvarianceCertificate        what ``is_invariant`` returns
feasible_set                 states where a regulation LinearMPC's QP is feasible
search_tree, SearchTree      a binary search tree over the facets of a polytopic partition (point location
                             for explicit laws, in Python and in generated C)

Tolerances: every yes/no check (``x in P``, ``contains``, ``P <= Q``, ``is_subset``, ``is_empty``,
``is_invariant``) compares unit-normal margins with ``-tol * scale``, ``scale`` the size of the data it
reads and ``tol`` relative (default 1e-7); ``InvarianceCertificate`` reports the margins, the scale and the
relative margin found (``recede.sets._tolerance``).
"""

from ._convex import ConvexSet
from ._ellipsoid import Ellipsoid
from ._invariance import (
    InvarianceCertificate,
    control_invariant_set,
    controllable_set,
    disturbance_reachable_sets,
    feasible_set,
    is_invariant,
    maximal_invariant_set,
    minimal_invariant_set,
    pre_set,
)
from ._polytope import Box, Polytope, hull
from ._search_tree import SearchTree, search_tree
from ._zonotope import Zonotope

__all__ = [
    "Polytope", "Box", "Zonotope", "Ellipsoid", "ConvexSet", "hull", "pre_set", "maximal_invariant_set",
    "minimal_invariant_set", "control_invariant_set", "controllable_set", "disturbance_reachable_sets",
    "is_invariant", "InvarianceCertificate", "feasible_set", "SearchTree", "search_tree",
]
