"""Random points of a bounded convex set: exactly uniform, or random vertices.

``SetSampler`` is built once per Monte Carlo batch from a ``Box``, ``Polytope`` or ``Zonotope`` and
then draws rows from a ``numpy.random.Generator``:

- a ``Box`` is sampled per coordinate (uniform: ``lo + (hi - lo) U``; vertex: ``lo`` or ``hi`` with
  probability 1/2 each, which is a uniformly random corner);
- any other set is reduced to its vertices, then to its affine hull (so a lower-dimensional set,
  such as a disturbance acting on one state only, is handled exactly), and the hull is cut into
  simplices by a Delaunay triangulation; a uniform point picks a simplex with probability
  proportional to its volume and then a point of that simplex with flat Dirichlet barycentric
  weights. This is exactly uniform (no rejection, no Markov chain), at a one-off cost that grows
  with the number of simplices, which is fine for the low dimensions of disturbance sets;
- a vertex draw picks one row of the vertex list with equal probability.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError

from .._validate import describe
from ..errors import DimensionError, InvalidParameterError
from ..sets import Box, Polytope, Zonotope

__all__ = ["SetSampler", "MODES"]

FloatArray = NDArray[np.float64]

#: Disturbance modes: uniform in the set at every step, a random vertex at every step, one random
#: vertex held over the whole run.
MODES = ("uniform", "vertex", "constant")

_RANK_TOL = 1e-10  # relative singular-value threshold for the affine hull of the vertices


class SetSampler:
    """Draws points of one bounded, nonempty set ``S`` of dimension ``dim``.

    Parameters
    ----------
    S : Box, Polytope or Zonotope
        The set.
    name : str
        Argument name for error messages (``"disturbance"``, ``"noise"``).
    owner : str
        Function name for error messages.
    dim : int
        Required dimension of the set.
    """

    __slots__ = ("dim", "kind", "lo", "hi", "vertices", "_origin", "_basis", "_simplices", "_cumulative",
                 "_rank", "_law")

    def __init__(self, S: Any, name: str, owner: str, dim: int) -> None:
        self._law = None
        if not isinstance(S, (Polytope, Zonotope)) and callable(getattr(S, "sample", None)):
            # a distribution (recede.mpc.Gaussian, Empirical): w_t drawn i.i.d. by S.sample(rng, n)
            if getattr(S, "dim", None) != dim:
                raise DimensionError(f"{name} of {owner} has dimension {getattr(S, 'dim', None)} but must have "
                                     f"dimension {dim}.")
            self.dim, self.kind, self._law, self.vertices = dim, "distribution", S, np.zeros((0, dim))
            return
        if not isinstance(S, (Polytope, Zonotope)):
            raise InvalidParameterError(
                f"The '{name}' parameter of {owner} must be a Box, Polytope or Zonotope (or None); "
                f"got {describe(S)}.")
        if S.dim != dim:
            raise DimensionError(f"{name} of {owner} has dimension {S.dim} but must have dimension {dim}.")
        if isinstance(S, Polytope):
            if S.is_empty():
                raise InvalidParameterError(f"The '{name}' parameter of {owner} must be a nonempty set; "
                                            f"got {S!r}, which is empty.")
            if not S.is_bounded():
                raise InvalidParameterError(f"The '{name}' parameter of {owner} must be a bounded set; "
                                            f"got {S!r}, which is unbounded.")
        self.dim = dim
        self._rank = 0
        empty = np.zeros((0, dim))
        self._origin, self._basis = np.zeros(dim), np.zeros((dim, 0))
        self._simplices, self._cumulative = np.zeros((0, 1, 0)), np.zeros(0)
        if isinstance(S, Box):
            self.kind = "box"
            self.lo, self.hi = np.array(S.lo, dtype=np.float64), np.array(S.hi, dtype=np.float64)
            self.vertices = empty
            return
        self.kind = "hull"
        self.lo = self.hi = np.zeros(0)
        V = np.array(S.vertices(), dtype=np.float64)
        if V.shape[0] == 0:
            raise InvalidParameterError(f"The '{name}' parameter of {owner} must be a nonempty set; got {S!r}.")
        self.vertices = V
        self._triangulate(V, name, owner)

    def _triangulate(self, V: FloatArray, name: str, owner: str) -> None:
        """Affine hull of the vertices, then Delaunay simplices of the hull with their volumes."""
        origin = V.mean(axis=0)
        D = V - origin
        scale = max(1.0, float(np.abs(V).max()))
        _, sv, Vt = np.linalg.svd(D, full_matrices=False)
        rank = int(np.count_nonzero(sv > _RANK_TOL * scale * max(1.0, math.sqrt(V.shape[0]))))
        self._origin, self._rank = origin, rank
        if rank == 0:
            return
        basis = Vt[:rank].T  # (dim, rank), orthonormal columns
        self._basis = basis
        local = D @ basis  # (nv, rank)
        if rank == 1:
            lo, hi = float(local.min()), float(local.max())
            self._simplices = np.array([[[lo], [hi]]])
            self._cumulative = np.array([1.0])
            return
        try:
            tri = Delaunay(local)
        except QhullError as exc:  # pragma: no cover - degenerate input the rank test should have caught
            raise InvalidParameterError(f"{name} of {owner}: could not triangulate the set ({exc}).") from exc
        simplices = local[tri.simplices]  # (ns, rank + 1, rank)
        edges = simplices[:, 1:, :] - simplices[:, :1, :]
        volumes = np.abs(np.linalg.det(edges)) / math.factorial(rank)
        keep = volumes > 0.0
        if not keep.any():  # pragma: no cover
            raise DimensionError(f"{name} of {owner}: the triangulation of the set has zero volume.")
        simplices, volumes = simplices[keep], volumes[keep]
        self._simplices = simplices
        cumulative = np.cumsum(volumes)
        self._cumulative = cumulative / cumulative[-1]

    @property
    def hull_volume(self) -> float:
        """Volume of the set within its affine hull (sum of the simplex volumes; 1-D: the length)."""
        if self.kind == "box":
            width = self.hi - self.lo
            return float(np.prod(width[width > 0]))
        if self._rank == 0:
            return 0.0
        if self._rank == 1:
            return float(self._simplices[0, 1, 0] - self._simplices[0, 0, 0])
        edges = self._simplices[:, 1:, :] - self._simplices[:, :1, :]
        return float(np.sum(np.abs(np.linalg.det(edges))) / math.factorial(self._rank))

    def uniform(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` points uniformly distributed in the set, shape (n, dim)."""
        if self.kind == "box":
            lo, hi = self.lo, self.hi
            return lo + (hi - lo) * rng.random((n, self.dim))
        origin = self._origin
        if self._rank == 0:
            return np.repeat(origin[None, :], n, axis=0)
        simplices = self._simplices
        which = np.searchsorted(self._cumulative, rng.random(n), side="right")
        np.minimum(which, simplices.shape[0] - 1, out=which)
        weights = rng.exponential(size=(n, self._rank + 1))  # flat Dirichlet = normalised exponentials
        weights /= weights.sum(axis=1, keepdims=True)
        local = np.einsum("nk,nkr->nr", weights, simplices[which])
        out: FloatArray = origin + local @ self._basis.T
        return out

    def vertex(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` independent uniformly random vertices of the set, shape (n, dim)."""
        if self.kind == "box":
            pick = rng.random((n, self.dim)) < 0.5
            return np.where(pick, self.hi, self.lo)
        V = self.vertices
        return V[rng.integers(V.shape[0], size=n)]

    def draw(self, mode: str, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` rows for a run in ``mode`` (one of :data:`MODES`); a distribution: i.i.d. draws
        (``"uniform"``) or one draw held (``"constant"``)."""
        if self._law is not None:
            if mode == "vertex":
                raise InvalidParameterError("mode 'vertex' needs a set; a distribution is drawn in mode "
                                            "'uniform' (i.i.d.) or 'constant' (one draw held).")
            rows = self._law.sample(rng, n if mode == "uniform" else 1)
            return np.asarray(rows if mode == "uniform" else np.repeat(rows, n, axis=0), dtype=np.float64)
        if mode == "uniform":
            return self.uniform(rng, n)
        if mode == "vertex":
            return self.vertex(rng, n)
        return np.repeat(self.vertex(rng, 1), n, axis=0)

    def is_vertex(self, points: FloatArray, tol: float = 1e-12) -> NDArray[np.bool_]:
        """Whether each row of ``points`` is (to ``tol``, relative) one of the set's vertices."""
        if self.kind == "box":
            lo, hi = self.lo, self.hi
            margin = tol * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
            at = (np.abs(points - lo) <= margin) | (np.abs(points - hi) <= margin)
            result: NDArray[np.bool_] = np.all(at, axis=1)
            return result
        V = self.vertices
        scale = tol * max(1.0, float(np.abs(V).max()))
        distance = np.abs(points[:, None, :] - V[None, :, :]).max(axis=2)
        return np.any(distance <= scale, axis=1)
