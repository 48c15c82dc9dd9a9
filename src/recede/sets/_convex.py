"""What every convex set of recede provides (Polytope, Box, Zonotope, Ellipsoid): the ``ConvexSet`` protocol.

Set algebra and the MPC designs read a set only through these members, so a function that takes "a set"
takes any of them: a Pontryagin difference, a tightening or a reachable set needs only ``support``.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

__all__ = ["ConvexSet"]


@runtime_checkable
class ConvexSet(Protocol):
    """A closed convex set in ``R^dim``.

    ``support(d)`` is ``h(d) = max_{x in S} d' x`` for one direction ``(dim,)`` (a float) or for the rows of a
    ``(k, dim)`` array (``(k,)``); ``+inf`` where unbounded, ``-inf`` for an empty set. ``contains(x, tol)`` is
    membership with the set's relative tolerance (``recede.sets._tolerance``); ``x in S`` the same at the
    default. ``affine_map(M, t)`` is ``{M x + t : x in S}``, of the same kind where that kind is closed under
    it. ``volume()`` is the Lebesgue measure in ``R^dim``. ``plot(ax)`` draws a 2-D set (or a projection).
    """

    @property
    def dim(self) -> int: ...

    def support(self, d: Any) -> Any: ...

    def contains(self, x: Any, tol: float | None = None) -> Any: ...

    def __contains__(self, x: Any) -> bool: ...

    def affine_map(self, M: Any, t: Any = None) -> Any: ...

    def volume(self) -> float: ...

    def plot(self, ax: Any = None, **style: Any) -> Any: ...
