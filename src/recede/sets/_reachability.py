"""Set computations on halfspace and vertex arrays, and disturbance reachable sets.

The private helpers here work on plain arrays (``A x <= b`` rows, vertex lists) so that the invariant-set
iterations in :mod:`._invariance` can run many small LPs on one reused HiGHS model without building a
Polytope per step:

support_program     one :class:`recede.qp.LinearProgram` of ``{x : A x <= b}`` (own HiGHS model, feasibility
                    tolerance 1e-10) reused for many support LPs; rows are added in place (``add_rows``).
                    This replaces the HiGHS wrapper class these set iterations used to keep here: one LP
                    concept in one place (``recede.qp``); on the LP route of ``maximal_invariant_set`` it
                    measured no slower (docs/benchmarks.md, "Sets")
maximize            its support values ``max d' x`` for many directions (and the maximisers)
support_function    ``h_W`` of a disturbance set as a plain function of a direction array (closed form for
                    boxes and zonotopes, vertices for bounded polytopes, LPs otherwise)
support_of          the set's support values for many directions (``S.support``)
vertices_of         the set's vertices (``S.vertices()``)
hull_hrep           H-representation of the convex hull of points (Qhull up to 4-D, coplanar facets merged;
                    from 5-D the checked ``_enumeration.facet_enumeration``)
minkowski_vertices  vertices of the Minkowski sum of two vertex lists
project             exact projection of a bounded polytope onto its leading coordinates (convex-hull method)
minimal_rows        ``Polytope(A, b).minimal()`` as arrays

Public: ``minimal_invariant_set`` (Rakovic et al. 2005) and ``disturbance_reachable_sets``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from .._validate import as_choice, as_float, as_int, as_matrix, checked_keywords
from ..errors import DimensionError, InvalidParameterError, SolverError
from ..qp import LinearProgram, Status
from ._enumeration import facet_enumeration
from ._polytope import MAX_VERTEX_DIM, Box, Polytope
from ._polytope_ops import QHULL_HULL_DIM, EmptySetError

FloatArray = NDArray[np.float64]
SupportFunction = Callable[[FloatArray], FloatArray]

__all__ = ["minimal_invariant_set", "disturbance_reachable_sets"]

MAX_PROJECTION_DIM = 4
LP_TOLERANCE = 1e-10  # primal/dual feasibility tolerance of the set LPs: support values exact to about this


# ----------------------------------------------------------------------------------------- LPs
def support_program(A: FloatArray, b: FloatArray) -> LinearProgram:
    """A LinearProgram of ``{x : A x <= b}`` with its own HiGHS model, for many support LPs."""
    return LinearProgram(A, b, tolerance=LP_TOLERANCE)


def maximize(lp: LinearProgram, D: FloatArray, *, points: bool = False) -> Any:
    """Support values ``max d'x`` over the program's set for each row ``d`` of D (and the maximisers).

    Values are ``+inf`` for unbounded directions; an infeasible set raises :class:`EmptySetError`.
    """
    D = np.atleast_2d(np.asarray(D, dtype=np.float64))
    values, statuses, X = lp.minimize_many(-D, return_x=True)
    for status in statuses:
        if status is Status.INFEASIBLE:
            raise EmptySetError
        if status not in (Status.OPTIMAL, Status.UNBOUNDED):
            raise SolverError(f"HiGHS stopped with status {status.name} in a support LP.")
    return (-values, X) if points else -values


def lp_is_empty(lp: LinearProgram) -> bool:
    """True when no point satisfies the program's rows."""
    try:
        maximize(lp, np.zeros((1, lp.n)))
    except EmptySetError:
        return True
    return False


# ------------------------------------------------------------------------ set-type dispatch
def hrep(S: Any, name: str, owner: str, dim: int | None = None) -> tuple[FloatArray, FloatArray]:
    """The finite rows ``(A, b)`` of a Polytope (or of ``S.to_polytope()`` for a Zonotope-like set)."""
    if not isinstance(S, Polytope) and hasattr(S, "to_polytope"):
        S = S.to_polytope()
    if not isinstance(S, Polytope):
        raise InvalidParameterError(f"{name} of {owner} must be a Polytope, Box or Zonotope; got {type(S).__name__}.")
    if dim is not None and S.dim != dim:
        raise DimensionError(f"{name} has dimension {S.dim} but {owner} needs dimension {dim}.")
    keep = np.isfinite(S.b)
    return np.array(S.A[keep]), np.array(S.b[keep])


def set_dim(S: Any) -> int:
    """Ambient dimension of a set (``.dim``)."""
    return int(S.dim)


def support_of(S: Any, D: FloatArray) -> FloatArray:
    """Support values ``h_S(d)`` for each row of D (the set's own ``support``: closed form for Box/Zonotope)."""
    return np.asarray(S.support(np.atleast_2d(np.asarray(D, dtype=np.float64))), dtype=np.float64)


def vertices_of(S: Any) -> FloatArray:
    """Vertices of a bounded set (the set's own ``vertices()``), shape (nv, dim)."""
    return np.asarray(S.vertices(), dtype=np.float64)


def unique_rows(V: FloatArray, tol: float = 1e-9) -> FloatArray:
    """Rows of V with near-duplicates (within ``tol`` relative to the spread) merged."""
    if V.shape[0] <= 1:
        return V
    scale = max(1.0, float(np.abs(V).max()))
    keys = np.round(V / (tol * scale * 10))
    _, idx = np.unique(keys, axis=0, return_index=True)
    return V[np.sort(idx)]


# ------------------------------------------------------------------------------ hulls, sums
def hull_hrep(V: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, b, vertices)`` of the convex hull of the points V (full-dimensional; coplanar facets merged)."""
    V = np.asarray(V, dtype=np.float64)
    n = V.shape[1]
    if n == 1:
        lo, hi = float(V.min()), float(V.max())
        return np.array([[1.0], [-1.0]]), np.array([hi, -lo]), np.array([[lo], [hi]])
    if n > QHULL_HULL_DIM:  # 5-D and up: Qhull's merged facets are proposals, refitted and checked
        if np.linalg.matrix_rank(V - V.mean(axis=0)) < n:
            raise InvalidParameterError("The point set is lower-dimensional; its hull has no interior.")
        return facet_enumeration(V)
    try:
        hull = ConvexHull(V)
    except QhullError as exc:
        raise InvalidParameterError("The point set is lower-dimensional; its hull has no interior.") from exc
    eq = hull.equations
    A, b = eq[:, :-1], -eq[:, -1]
    scale = max(1.0, float(np.abs(b).max()))
    # merge only the copies Qhull makes of one facet when it triangulates it (equal up to rounding)
    keys = np.round(np.hstack([A, b[:, None] / scale]) * 1e11)
    _, idx = np.unique(keys, axis=0, return_index=True)
    idx = np.sort(idx)
    return A[idx], b[idx], V[hull.vertices]


def hull_vertices(V: FloatArray) -> FloatArray:
    """The extreme points of the point set V."""
    if V.shape[1] == 1:
        return np.array([[V.min()], [V.max()]])
    if V.shape[0] <= V.shape[1] + 1:
        return V
    try:
        return V[ConvexHull(V).vertices]
    except QhullError:
        return unique_rows(V)


def minkowski_vertices(V1: FloatArray, V2: FloatArray) -> FloatArray:
    """Vertices of the Minkowski sum of the hulls of V1 and V2 (all pairwise sums, then the hull)."""
    S = (V1[:, None, :] + V2[None, :, :]).reshape(-1, V1.shape[1])
    return hull_vertices(unique_rows(S))


def polytope_from_points(V: FloatArray) -> Polytope:
    """The Polytope hull of a point set (``Polytope.from_vertices``; lower-dimensional sets are exact)."""
    return Polytope.from_vertices(V)


# ----------------------------------------------------------------------- redundancy, projection
def normalize_rows(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, bool]:
    """Rows scaled to unit 2-norm, zero rows dropped; the flag is False if a zero row is ``0 <= negative``."""
    norms = np.linalg.norm(A, axis=1)
    zero = norms <= 1e-14 * max(1.0, float(norms.max(initial=0.0)))
    feasible = bool(np.all(b[zero] >= -1e-12))
    keep = ~zero & np.isfinite(b)
    return A[keep] / norms[keep, None], b[keep] / norms[keep], feasible


def minimal_rows(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rows of ``Polytope(A, b).minimal()``; raises EmptySetError when the set is empty."""
    P = Polytope(A, b).minimal()
    if P.is_empty():
        raise EmptySetError
    return np.asarray(P.A), np.asarray(P.b)


def project(A: FloatArray, b: FloatArray, k: int, tol: float = 1e-9) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact projection of the bounded polytope ``{y : A y <= b}`` onto its first ``k`` coordinates.

    The convex-hull method (Lassez; Kamenev): start from support points in the coordinate directions, then
    repeatedly take the hull of the points found and solve one LP per unconfirmed hull facet; a facet whose
    support value exceeds its offset yields a new vertex, otherwise it is a facet of the projection. Each
    vertex of the projection is found by an LP, so the result is exact up to LP tolerance. Works for
    ``k <= 4`` (Qhull); raises InvalidParameterError for an unbounded or lower-dimensional projection and
    EmptySetError for an empty polytope. Returns ``(A_proj, b_proj, vertices)``.
    """
    n = A.shape[1]
    if k > MAX_PROJECTION_DIM:
        raise InvalidParameterError(f"Exact projection is implemented for at most {MAX_PROJECTION_DIM} "
                                    f"dimensions; got {k}.")
    lp = support_program(A, b)

    def lift(D: FloatArray) -> FloatArray:
        return np.hstack([D, np.zeros((D.shape[0], n - k))])

    eye = np.eye(k)
    vals, pts = maximize(lp, lift(np.vstack([eye, -eye])), points=True)
    if not np.isfinite(vals).all():
        raise InvalidParameterError("The projection is unbounded; intersect with a bounded region first.")
    P = unique_rows(pts[:, :k])
    spread = float(np.ptp(P, axis=0).max()) if P.shape[0] > 1 else 0.0
    if k == 1:
        return np.array([[1.0], [-1.0]]), np.array([vals[0], vals[1]]), np.array([[-vals[1]], [vals[0]]])
    # make the point set full-dimensional: add support points normal to the current affine hull
    for _ in range(k):
        centred = P - P.mean(axis=0)
        _, sv, Vt = np.linalg.svd(centred)
        rank = int(np.sum(sv > 1e-9 * max(1.0, spread)))
        if rank >= k:
            break
        normals = Vt[rank:]
        v2, p2 = maximize(lp, lift(np.vstack([normals, -normals])), points=True)
        newP = unique_rows(np.vstack([P, p2[:, :k]]))
        if newP.shape[0] == P.shape[0]:
            break
        P = newP
    if np.linalg.matrix_rank(P - P.mean(axis=0), tol=1e-9 * max(1.0, spread)) < k:
        raise InvalidParameterError("The projection is lower-dimensional (no interior); exact H-representation "
                                    "of lower-dimensional projections is not implemented.")
    confirmed: set[tuple[float, ...]] = set()
    scale = max(1.0, float(np.abs(P).max()))
    for _ in range(10_000):
        Ah, bh, _ = hull_hrep(P)
        todo = [i for i in range(Ah.shape[0])
                if tuple(np.round(np.append(Ah[i], bh[i] / scale) * 1e11)) not in confirmed]
        if not todo:
            return Ah, bh, hull_vertices(P)
        v, pts = maximize(lp, lift(Ah[todo]), points=True)
        new = []
        for j, i in enumerate(todo):
            if not np.isfinite(v[j]):
                raise InvalidParameterError("The projection is unbounded; intersect with a bounded region first.")
            if v[j] > bh[i] + tol * (scale + abs(bh[i])) * 10:
                new.append(pts[j, :k])
            else:
                confirmed.add(tuple(np.round(np.append(Ah[i], bh[i] / scale) * 1e11)))
        if new:
            P = hull_vertices(unique_rows(np.vstack([P, np.array(new)])))
    raise SolverError("The projection did not converge in 10000 hull refinements.")


# -------------------------------------------------------------------------------- the mRPI
def _check_square(A_cl: Any, owner: str, dim: int | None = None) -> FloatArray:
    A = as_matrix(A_cl, "A_cl", owner=owner)
    if A.shape[0] != A.shape[1]:
        raise DimensionError(f"A_cl of {owner} must be square; got shape {A.shape}.")
    if dim is not None and A.shape[0] != dim:
        raise DimensionError(f"A_cl of {owner} is {A.shape[0]}x{A.shape[0]} but the set has dimension {dim}.")
    return A


def support_function(W: Any) -> SupportFunction:
    """``h_W`` as a function of a (k, n) direction array, without per-call validation.

    Closed form for a bounded Box or a Zonotope (``D c + |D G| 1``), the maximum over the vertices for a
    bounded Polytope of dimension <= 10 (vertices by Qhull once), and ``W.support`` otherwise.
    """
    zono = _generator_form(W)
    if zono is not None:
        c, G = zono
        return lambda D: D @ c + np.abs(D @ G).sum(axis=1)
    if isinstance(W, Polytope) and W.dim <= MAX_VERTEX_DIM and not W.is_empty() and W.is_bounded():
        V = np.asarray(W.vertices(), dtype=np.float64)
        return lambda D: np.max(D @ V.T, axis=1)
    return lambda D: support_of(W, D)


def _generator_form(W: Any) -> tuple[FloatArray, FloatArray] | None:
    """``(c, G)`` with ``W = c + G [-1, 1]^k`` for a bounded Box or a Zonotope; None otherwise."""
    if isinstance(W, Box):
        lo, hi = np.asarray(W.lo), np.asarray(W.hi)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            return None
        half = (hi - lo) / 2
        return (lo + hi) / 2, np.diag(half)[:, half > 0]
    if not isinstance(W, Polytope) and hasattr(W, "generators") and hasattr(W, "center"):
        return np.asarray(W.center, dtype=np.float64), np.asarray(W.generators, dtype=np.float64)
    return None


def rakovic_parameters(A: FloatArray, W: Any, epsilon: float, max_s: int = 10_000) -> tuple[int, float]:
    """The smallest ``s`` and ``alpha = alpha_o(s)`` with ``alpha <= epsilon / (epsilon + M(s))`` (RKKM 2005).

    ``alpha_o(s) = max_i h_W((A^s)' f_i) / g_i`` over the rows ``f_i' w <= g_i`` of W (so ``A^s W <= alpha W``),
    and ``M(s) = max_j max(h_{F_s}(e_j), h_{F_s}(-e_j))`` with ``F_s = sum_{i<s} A^i W``.
    """
    n = A.shape[0]
    F, g = hrep(W, "W", "minimal_invariant_set", n)
    if np.any(g <= 0):
        raise InvalidParameterError("W of minimal_invariant_set must contain the origin in its interior "
                                    "(every offset b_i > 0).")
    h_W = support_function(W)
    E = np.vstack([np.eye(n), -np.eye(n)])
    sums = np.zeros(2 * n)
    power = np.eye(n)
    for s in range(1, max_s + 1):
        sums += h_W(E @ power)                        # adds h_W((A^{s-1})' (+-e_j))
        power = power @ A                              # A^s
        alpha = float(np.max(h_W(F @ power) / g))
        M = float(sums.max())
        if alpha <= epsilon / (epsilon + M):
            return s, alpha
    raise SolverError(f"minimal_invariant_set found no s <= {max_s} with alpha(s) <= epsilon/(epsilon+M(s)); "
                      "A_cl is too close to instability for this epsilon.")


def partial_sum_vertices(A: FloatArray, W: Any, s: int) -> FloatArray:
    """Vertices of ``F_s = W + A W + ... + A^{s-1} W`` (vertex-based Minkowski sums)."""
    VW = vertices_of(W)
    V = np.zeros((1, A.shape[0]))
    power = np.eye(A.shape[0])
    for _ in range(s):
        V = minkowski_vertices(V, VW @ power.T)
        power = power @ A
    return V


def _powers(A: FloatArray, s: int) -> FloatArray:
    """``[A^0, A^1, ..., A^{s-1}]``, shape (s, n, n)."""
    out = np.empty((s, A.shape[0], A.shape[0]))
    out[0] = np.eye(A.shape[0])
    for i in range(1, s):
        out[i] = A @ out[i - 1]
    return out


def partial_sum_zonotope(A: FloatArray, c: FloatArray, G: FloatArray, s: int, scale: float) -> Polytope:
    """``scale * F_s`` for the zonotope ``W = c + G [-1, 1]^k``: the zonotope with centre ``scale sum A^i c``
    and generators ``scale [G, A G, ..., A^{s-1} G]``, in its exact H-representation (one facet pair per
    independent (n-1)-subset of generators; raises InvalidParameterError when there are too many)."""
    from ._zonotope import Zonotope

    P = _powers(A, s)
    centre = scale * (P @ c).sum(axis=0)
    gens = scale * np.concatenate(list(P @ G), axis=1) if G.shape[1] else np.zeros((A.shape[0], 0))
    Z = Zonotope(centre, gens).to_polytope()
    return Polytope._irredundant(np.asarray(Z.A), np.asarray(Z.b))


def partial_sum_polygon(A: FloatArray, W: Polytope, s: int, scale: float) -> Polytope:
    """``scale * F_s`` in 2-D for a bounded polygon W: every edge of a Minkowski sum of polygons is parallel to
    an edge of a summand, so the facet normals are the outward edge normals of the ``A^i W`` and the offsets
    are the exact support values ``scale * sum_i h_W((A^i)' d)`` (vertex maxima)."""
    VW = np.asarray(W.vertices(), dtype=np.float64)
    VW = VW[ConvexHull(VW).vertices]                   # counter-clockwise
    edges = np.roll(VW, -1, axis=0) - VW
    P = _powers(A, s)
    det = float(np.linalg.det(A))
    images = np.einsum("sij,kj->ski", P, edges)        # A^i e_k
    normals = np.stack([images[..., 1], -images[..., 0]], axis=-1)  # outward for counter-clockwise images
    if abs(det) > 1e-12 * max(1.0, float(np.abs(A).max())) ** 2:
        normals *= np.sign(det) ** np.arange(s)[:, None, None]     # orientation flips with det < 0
        D = normals.reshape(-1, 2)
    else:  # singular A: the images are segments or points; take both normals of every edge
        D = np.vstack([normals.reshape(-1, 2), -normals.reshape(-1, 2)])
    size = np.linalg.norm(D, axis=1)
    D = D[size > 1e-14 * max(1.0, float(size.max(initial=0.0)))]
    D = D / np.linalg.norm(D, axis=1, keepdims=True)
    _, first = np.unique(np.round(D, 10), axis=0, return_index=True)
    D = D[np.sort(first)]
    pts = np.einsum("sij,kj->ski", P, VW)              # vertices of A^i W
    h = scale * np.max(np.einsum("md,skd->msk", D, pts), axis=2).sum(axis=1)
    return Polytope._irredundant(D, h)


@checked_keywords
def minimal_invariant_set(A_cl: Any, W: Any, epsilon: float = 1e-4, *, max_s: int = 10_000,
                          form: str = "polytope") -> Any:
    """An epsilon outer approximation of the minimal robust positively invariant set (mRPI).

    For ``x+ = A_cl x + w``, ``w in W``, the mRPI is ``F_inf = sum_{i>=0} A_cl^i W``. Following Rakovic,
    Kerrigan, Kouramas and Mayne (2005), choose the smallest ``s`` and ``alpha = alpha_o(s)`` (the least
    alpha with ``A_cl^s W <= alpha W``) such that ``alpha <= epsilon / (epsilon + M(s))``, where
    ``M(s) = max_j h_{F_s}(+-e_j)``; then ``F(alpha, s) = (1 - alpha)^{-1} F_s`` is robustly positively
    invariant, contains ``F_inf`` and lies inside ``F_inf + epsilon * B_inf``.

    Parameters
    ----------
    A_cl : array_like, shape (n, n)
        Strictly stable closed-loop matrix (spectral radius < 1).
    W : Polytope, Box or Zonotope
        Disturbance set, bounded, containing the origin in its interior.
    epsilon : float, default 1e-4
        Accuracy in the infinity norm, > 0.
    max_s : int, default 10000
        Bound on the number of terms.
    form : {"polytope", "zonotope"}
        ``"zonotope"`` (W a Box or Zonotope) returns the same set as a Zonotope with ``s k`` generators: no
        facet enumeration, which beyond three dimensions yields tens of thousands of facets.

    Returns
    -------
    Polytope or Zonotope
        ``(1 - alpha)^{-1} F_s`` in exact, irredundant halfspace form (or as a Zonotope). How ``F_s`` is built: for a Box or
        Zonotope W it is a zonotope (generators ``A^i G``) whose facets are enumerated directly (one pair per
        independent (n-1)-subset of the ``s k`` generators, ``C(s k, n-1)`` subsets); for another 2-D polygon
        the facet normals are the edge normals of the ``A^i W`` with support-value offsets; otherwise
        pairwise Minkowski sums of vertex lists and a Qhull hull (vertex counts grow with ``s`` in 3-4 D).

    Raises
    ------
    InvalidParameterError
        A_cl is not strictly stable, epsilon <= 0, or W does not contain the origin in its interior.
    DimensionError
        A_cl is not square or does not match W.
    SolverError
        No admissible ``s <= max_s``.
    """
    owner = "minimal_invariant_set"
    A = _check_square(A_cl, owner, set_dim(W))
    eps = as_float(epsilon, "epsilon", owner=owner, minimum=0.0, strict=True)
    max_s = as_int(max_s, "max_s", owner=owner, minimum=1)
    form = as_choice(form, "form", owner=owner, choices=("polytope", "zonotope"))
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if rho >= 1.0:
        raise InvalidParameterError(f"A_cl of {owner} must be strictly stable; its spectral radius is {rho:.6g}.")
    zono = _generator_form(W)
    if form == "zonotope" and zono is None:
        raise InvalidParameterError(f"form='zonotope' of {owner} needs W to be a Box or a Zonotope; got "
                                    f"{type(W).__name__}.")
    s, alpha = rakovic_parameters(A, W, eps, max_s)
    scale = 1.0 / (1.0 - alpha)
    if form == "zonotope":
        from ._zonotope import Zonotope
        assert zono is not None
        P = _powers(A, s)
        gens = np.concatenate(list(P @ zono[1]), axis=1) if zono[1].shape[1] else np.zeros((A.shape[0], 0))
        return Zonotope(scale * (P @ zono[0]).sum(axis=0), scale * gens)
    if zono is not None:
        try:
            return partial_sum_zonotope(A, zono[0], zono[1], s, scale)
        except InvalidParameterError:  # too many generator subsets: fall back to vertex sums
            pass
    if A.shape[0] == 2 and isinstance(W, Polytope):
        return partial_sum_polygon(A, W, s, scale)
    V = partial_sum_vertices(A, W, s) * scale
    H, h, _ = hull_hrep(V)           # full-dimensional (W has the origin inside): Qhull facets directly
    return Polytope(H, h)


@checked_keywords
def disturbance_reachable_sets(A_cl: Any, W: Any, steps: int) -> list[Any]:
    """The disturbance reachable sets ``E_0 = {0}``, ``E_{k+1} = A_cl E_k + W``, for ``k = 0..steps``.

    Parameters
    ----------
    A_cl : array_like, shape (n, n)
        Closed-loop (error) matrix; need not be stable.
    W : Polytope, Box or Zonotope
        Disturbance set (bounded).
    steps : int
        Last index k; the list has ``steps + 1`` sets.

    Returns
    -------
    list
        ``[E_0, ..., E_steps]``. Zonotopes (exact, generators ``[G, A G, ...]``) when W is a Box or a
        Zonotope and the Zonotope class is available; otherwise Polytopes built from exact vertex sums
        (W must then be full-dimensional). ``E_0`` is the singleton ``{0}``.
    """
    owner = "disturbance_reachable_sets"
    A = _check_square(A_cl, owner, set_dim(W))
    k = as_int(steps, "steps", owner=owner, minimum=0)
    n = A.shape[0]
    zono = _zonotope_generators(W)
    if zono is not None:
        try:
            from ._zonotope import Zonotope
        except ImportError:  # pragma: no cover - the Zonotope module lands separately
            Zonotope = None  # type: ignore[assignment,misc]
        if Zonotope is not None:
            c, G = zono
            out: list[Any] = [Zonotope(np.zeros(n), np.zeros((n, 0)))]
            centre, gens = np.zeros(n), np.zeros((n, 0))
            for _ in range(k):
                centre, gens = A @ centre + c, np.hstack([A @ gens, G])
                out.append(Zonotope(centre, gens))
            return out
    VW = vertices_of(W)
    sets: list[Any] = [Polytope.from_vertices(np.zeros((1, n)))]
    V = np.zeros((1, n))
    for _ in range(k):
        V = minkowski_vertices(V @ A.T, VW)
        sets.append(polytope_from_points(V))
    return sets


def _zonotope_generators(W: Any) -> tuple[FloatArray, FloatArray] | None:
    if isinstance(W, Box):
        lo, hi = np.asarray(W.lo), np.asarray(W.hi)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            raise InvalidParameterError("W of disturbance_reachable_sets must be bounded.")
        half = (hi - lo) / 2
        G = np.diag(half)[:, half > 0]
        return (lo + hi) / 2, G
    if not isinstance(W, Polytope) and hasattr(W, "generators") and hasattr(W, "center"):
        return np.asarray(W.center, dtype=np.float64), np.asarray(W.generators, dtype=np.float64)
    return None
