"""Vertex and facet enumeration that checks its own answer: Qhull proposes, linear algebra decides.

vertex_enumeration   the vertices of a bounded full-dimensional ``{x : A x <= b}`` and which rows are tight
                     at each (the vertex-facet incidence), any dimension up to 10
facet_enumeration    the facets of the convex hull of points (vertex enumeration of the polar set)
facet_mask           which rows of a bounded full-dimensional set support a facet, from its vertices

Route. Qhull's halfspace intersection about a well-centred interior point (the caller's, moved to the
origin) gives one candidate point per facet of the dual hull of ``a_i / (b_i - a_i' c)`` and, with it, the
rows that define that dual facet. The candidates are not used as they come: each is *polished*, solved
again from its defining rows (so no merge or joggle error survives), then the set is *verified*:

- every vertex satisfies every row to ``GEOMETRY_TOL`` of the set's size and is tight on rows of rank n;
- from every simple vertex (exactly n tight rows) each of its n edges is followed to its other end by a
  ratio test, and that end must be a vertex found. The graph of a polytope is connected, so a vertex set
  closed under this walk misses no vertex reachable through simple vertices.

When a check fails the enumeration is repeated with Qhull's joggle ("QJ": the dual points perturbed so
that the hull is simplicial; the joggled answer is again only a proposal, polished and verified), and
when that fails too, small problems are enumerated exhaustively (every n-subset of rows, at most
``MAX_SUBSETS``); otherwise SolverError. In dimension 5 and up Qhull merges nearly coplanar dual facets by
default ("Qx"), which is where unpolished answers used to go wrong (``docs/benchmarks.md``, "Sets").

``facet_enumeration`` writes conv(V) as the polar of ``{y : (v_i - c)' y <= 1}`` about an interior point
``c``: the polar's vertices are the facets, so the same proposal, polishing and checks apply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import HalfspaceIntersection, QhullError, cKDTree

from ..errors import SolverError
from ._tolerance import GEOMETRY_TOL

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__: list[str] = []

#: Most n-subsets of rows the exhaustive fallback tries.
MAX_SUBSETS = 400_000
#: Joggled proposals are skipped for more dual points than this (the joggled hull is triangulated).
MAX_JOGGLE_POINTS = 3000
_ILL = 1e10  # condition number above which a vertex's defining rows are numerically dependent
_WALK_COND = 1e8  # the edges of vertices whose rows are worse conditioned than this are not walked
_CHUNK = 4_000_000  # entries of a slack block computed at once
_MAX_EDGE_SUBSETS = 64  # degenerate vertices with more (n-1)-subsets of tight rows are matched by incidence
_FULL_CHECK = 50_000_000  # vertex-row pairs up to which every vertex is checked against every row


class EnumerationError(Exception):
    """Internal: a proposal failed its checks (the caller tries the next route)."""


@dataclass(frozen=True, slots=True)
class Enumeration:
    """Vertices of ``{x : A x <= b}`` and the sparse incidence ``tight[k, i]``: row i is tight at vertex k."""

    vertices: FloatArray
    tight: csr_matrix
    route: str


def tight_matrix(A: FloatArray, s: FloatArray, V: FloatArray, tol: float) -> tuple[csr_matrix, FloatArray]:
    """``(T, least)``: ``T[k, i]`` when ``s_i - a_i' v_k <= tol`` (sparse), and each vertex's least slack."""
    k, m = V.shape[0], A.shape[0]
    step = max(1, _CHUNK // max(m, 1))
    least = np.empty(k)
    rows, cols = [], []
    for start in range(0, k, step):
        slack = s[None, :] - V[start:start + step] @ A.T
        least[start:start + step] = slack.min(axis=1) if m else np.inf
        r, c = np.nonzero(slack <= tol)
        rows.append(r + start)
        cols.append(c)
    r, c = (np.concatenate(rows), np.concatenate(cols)) if rows else (np.zeros(0, int), np.zeros(0, int))
    T = csr_matrix((np.ones(r.size, dtype=bool), (r, c)), shape=(k, m))
    return T, least


def vertex_enumeration(A: FloatArray, b: FloatArray, centre: FloatArray) -> Enumeration:
    """The vertices of the bounded full-dimensional set ``{x : A x <= b}`` (unit rows, finite b).

    ``centre`` must be strictly inside (the Chebyshev centre, say). Raises SolverError when no route
    passes the checks.
    """
    A_all = np.ascontiguousarray(A, dtype=np.float64)
    s_all = b - A_all @ centre
    if s_all.size == 0 or float(s_all.min()) <= 0.0:
        raise SolverError("vertex enumeration needs a point strictly inside the set.")
    keep = _distinct_rows(A_all, s_all)
    V, T, route = _enumerate(A_all[keep], s_all[keep])
    T = T.tocoo()
    T = csr_matrix((T.data, (T.row, keep[T.col])), shape=(V.shape[0], A_all.shape[0]))
    return Enumeration(V + centre, T, route)


def _distinct_rows(A: FloatArray, s: FloatArray) -> NDArray[np.intp]:
    """Indices of the rows with numerically distinct normals (within ``1 / _ILL``), the tightest of each group.

    Two unit rows whose normals differ by less than that meet, if at all, at an ill-defined point; keeping
    only the tighter moves no vertex by more than about ``1 / _ILL`` of the set's size.
    """
    everything = np.arange(A.shape[0])
    if A.shape[0] <= 1:
        return everything
    label = _clusters(A, 1.0 / _ILL)
    if label is None:
        return everything
    order = np.lexsort((s, label))                  # within each group, the smallest offset first
    _, first = np.unique(label[order], return_index=True)
    return np.sort(order[first])


def _clusters(P: FloatArray, radius: float) -> NDArray[np.intp] | None:
    """Cluster labels of the points closer than ``radius`` (inf-norm, transitively); None if all are apart."""
    pairs = cKDTree(P).query_pairs(radius, p=np.inf, output_type="ndarray")
    if pairs.shape[0] == 0:
        return None
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(P.shape[0],) * 2)
    label: NDArray[np.intp] = connected_components(graph, directed=False)[1]
    return label


def _enumerate(A: FloatArray, s: FloatArray) -> tuple[FloatArray, csr_matrix, str]:
    """Vertices of ``{x : A x <= s}`` (origin inside, distinct unit rows): the routes in turn."""
    n = A.shape[1]
    routes: list[tuple[str, str | None]] = [("qhull", None)]
    if A.shape[0] <= MAX_JOGGLE_POINTS:
        routes.append(("qhull-joggled", "QJ"))
    failures = []
    for name, options in routes:
        try:
            hs = HalfspaceIntersection(np.column_stack([A, -s]), np.zeros(n), qhull_options=options)
            V, T, moved = polish(A, s, hs.intersections, hs.dual_facets)
            verify(A, s, V, T, moved)
        except (QhullError, EnumerationError, np.linalg.LinAlgError, ValueError) as exc:
            failures.append(f"{name}: {str(exc).splitlines()[0][:120]}")
            continue
        return V, T, name
    if math.comb(A.shape[0], n) <= MAX_SUBSETS:
        try:
            V = exhaustive(A, s)
            T, _ = tight_matrix(A, s, V, GEOMETRY_TOL * _size(s, V))
            verify(A, s, V, T, np.ones(V.shape[0], dtype=bool))
            return V, T, "exhaustive"
        except EnumerationError as exc:
            failures.append(f"exhaustive: {exc}")
    raise SolverError(
        f"vertex enumeration of a {n}-dimensional set with {A.shape[0]} rows failed every route "
        f"({'; '.join(failures)}). The set is numerically degenerate (nearly parallel or nearly coincident "
        "rows); remove redundant rows with minimal() or round the data.")


def _size(s: FloatArray, V: FloatArray) -> float:
    """The set's size about the centre: the largest hyperplane distance or vertex coordinate."""
    return max(float(np.max(s)), float(np.max(np.abs(V), initial=0.0)))


def polish(A: FloatArray, s: FloatArray, X: FloatArray,
           facets: list[list[int]]) -> tuple[FloatArray, csr_matrix, BoolArray]:
    """Re-solve each candidate from its defining rows and merge duplicates: ``(V, T, moved)``.

    ``{x : A x <= s}`` with the origin inside; ``X`` are Qhull's candidates, ``facets[k]`` the rows whose
    dual points span candidate k's dual facet. The correction that makes the defining rows tight is taken
    only along well-determined directions, so an ill-conditioned vertex (nearly dependent rows) keeps
    Qhull's estimate along the others. ``T`` (sparse) marks each vertex's defining rows (the union over
    the candidates merged into it); ``moved`` the vertices that polishing moved by more than
    ``GEOMETRY_TOL`` of the set's size.
    """
    n = A.shape[1]
    k = X.shape[0]
    if k == 0:
        raise EnumerationError("no candidate vertex")
    V = np.empty((k, n))
    sizes = np.fromiter((len(f) for f in facets), dtype=np.intp, count=k)
    if np.any(sizes < n):
        raise EnumerationError("a candidate vertex has fewer than n defining rows")
    simple = np.flatnonzero(sizes == n)
    if simple.size:
        rows = np.array([facets[i] for i in simple], dtype=np.intp)
        M = A[rows]
        U, sv, Wt = np.linalg.svd(M)
        good = sv > sv[:, :1] / _ILL
        inv = np.divide(1.0, sv, out=np.zeros_like(sv), where=good)
        r = s[rows] - np.einsum("kij,kj->ki", M, X[simple])
        V[simple] = X[simple] + np.einsum("kji,kj->ki", Wt, inv * np.einsum("kji,kj->ki", U, r))
    for t in np.unique(sizes[sizes != n]):             # merged dual facets, grouped by their size
        group = np.flatnonzero(sizes == t)
        rows = np.array([facets[i] for i in group], dtype=np.intp)
        M = A[rows]
        r = s[rows] - np.einsum("kij,kj->ki", M, X[group])
        V[group] = X[group] + np.einsum("kij,kj->ki", np.linalg.pinv(M, rcond=1.0 / _ILL), r)
    size = _size(s, V)
    moved = np.max(np.abs(V - X), axis=1) > GEOMETRY_TOL * size
    label = _clusters(V, GEOMETRY_TOL * size)
    if label is None:
        label = np.arange(k)
    groups, first, label = np.unique(label, return_index=True, return_inverse=True)
    order = np.argsort(first)                        # clusters numbered by their first candidate
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    owner = rank[label.reshape(-1)]
    cols = np.concatenate([np.asarray(f, dtype=np.intp) for f in facets])
    T = csr_matrix((np.ones(cols.size, dtype=bool), (np.repeat(owner, sizes), cols)),
                   shape=(groups.size, A.shape[0]))
    T.sum_duplicates()
    T.data[:] = True
    moved_vertex = np.zeros(groups.size, dtype=bool)
    np.logical_or.at(moved_vertex, owner, moved)
    return V[np.sort(first)], T, moved_vertex


def merge_points(V: FloatArray, radius: float) -> FloatArray:
    """One representative (the first) of each cluster of points closer than ``radius`` (inf-norm)."""
    if V.shape[0] <= 1:
        return V
    label = _clusters(V, radius)
    if label is None:
        return V
    _, first = np.unique(label, return_index=True)
    return V[np.sort(first)]


def verify(A: FloatArray, s: FloatArray, V: FloatArray, T: csr_matrix, moved: BoolArray) -> None:
    """Raise EnumerationError unless V is a feasible vertex set closed under the edge walk.

    Feasibility is checked against every row (in blocks) up to ``_FULL_CHECK`` vertex-row pairs, and
    beyond that (large sets, where the proposal comes from Qhull in low dimension) for the vertices that
    polishing moved.
    """
    n = A.shape[1]
    if V.shape[0] < n + 1:
        raise EnumerationError(f"{V.shape[0]} vertices cannot span {n} dimensions")
    size = _size(s, V)
    check = np.arange(V.shape[0]) if V.shape[0] * A.shape[0] <= _FULL_CHECK or n > 4 else np.flatnonzero(moved)
    if check.size:
        least = least_slack(A, s, V[check])
        if float(least.min()) < -GEOMETRY_TOL * size:
            raise EnumerationError(f"a vertex violates a row by {-float(least.min()):.2e}")
    if np.any(np.diff(T.indptr) < n):
        raise EnumerationError("a vertex is tight on fewer than n rows")
    _walk(A, s, V, T, size)


def least_slack(A: FloatArray, s: FloatArray, V: FloatArray) -> FloatArray:
    """``min_i (s_i - a_i' v)`` for each row v of V, in blocks."""
    step = max(1, _CHUNK // max(A.shape[0], 1))
    out = np.empty(V.shape[0])
    for start in range(0, V.shape[0], step):
        out[start:start + step] = (s[None, :] - V[start:start + step] @ A.T).min(axis=1)
    return out


def _as_keys(sub: NDArray[np.intp]) -> NDArray[np.void]:
    """One hashable key per row of an integer array."""
    sub = np.ascontiguousarray(sub, dtype=np.intp)
    return sub.view(np.dtype((np.void, sub.shape[1] * sub.itemsize))).ravel()


def _walk(A: FloatArray, s: FloatArray, V: FloatArray, T: csr_matrix, size: float) -> None:
    """Check that every edge of every (well-conditioned) simple vertex ends at a vertex of V.

    An edge of a simple vertex v leaves one of its n tight rows and stays on the other n - 1; its other
    end is the only other point of the set tight on those n - 1 rows. So the edge is accounted for when
    another vertex is tight on them (looked up by hashing row subsets; degenerate vertices contribute all
    their (n-1)-subsets when they have few, else are matched by incidence); the few edges left are
    followed by a ratio test and their end looked up by distance.
    """
    n = A.shape[1]
    counts = np.diff(T.indptr)
    simple = np.flatnonzero(counts == n)
    if simple.size == 0:
        return
    rows = T.indices[T.indptr[simple][:, None] + np.arange(n)]          # (k, n), sorted
    keep_cols = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp)
    edge_rows = rows[:, keep_cols]                                       # (k, n edges, n - 1): edge j leaves row j
    parts = [_as_keys(edge_rows.reshape(-1, n - 1))]
    many = []
    for t in np.unique(counts[counts > n]):
        vs = np.flatnonzero(counts == t)
        if math.comb(int(t), n - 1) > _MAX_EDGE_SUBSETS:
            many.append(vs)
            continue
        deg_rows = T.indices[T.indptr[vs][:, None] + np.arange(t)]
        combo = np.array(list(combinations(range(int(t)), n - 1)), dtype=np.intp)
        parts.append(_as_keys(deg_rows[:, combo].reshape(-1, n - 1)))
    _, inverse, seen = np.unique(np.concatenate(parts), return_inverse=True, return_counts=True)
    lonely = (seen[inverse.reshape(-1)[: simple.size * n]] < 2).reshape(-1, n)
    if not lonely.any():
        return
    M = A[rows]
    sv = np.linalg.svd(M, compute_uv=False)
    lonely &= (sv[:, -1] > sv[:, 0] / _WALK_COND)[:, None]
    vk, ej = np.nonzero(lonely)                                          # indices into simple, edge
    crowded = np.concatenate(many) if many else np.zeros(0, dtype=np.intp)
    if vk.size and crowded.size and crowded.size * A.shape[0] <= _CHUNK:
        Td = T[crowded].toarray()                                        # ends at a very degenerate vertex?
        hit = np.zeros(vk.size, dtype=bool)
        step = max(1, _CHUNK // (crowded.size * (n - 1)))
        for start in range(0, vk.size, step):
            part = edge_rows[vk[start:start + step], ej[start:start + step]]
            hit[start:start + step] = Td[:, part].all(axis=2).any(axis=0)
        vk, ej = vk[~hit], ej[~hit]
    if vk.size == 0:
        return
    D = -np.linalg.inv(M[vk])                                            # column j: leave row j
    d = D[np.arange(vk.size), :, ej]                                     # (e, n) edge directions
    start_points = V[simple[vk]]
    ends = np.empty((vk.size, n))
    step = max(1, _CHUNK // max(A.shape[0], 1))
    for start in range(0, vk.size, step):
        part = slice(start, start + step)
        rate = d[part] @ A.T                                             # (e, m)
        gap = s[None, :] - start_points[part] @ A.T
        with np.errstate(divide="ignore", invalid="ignore"):
            # rows tight within tolerance but not listed block the edge at once (t = 0): a degenerate vertex
            ratio = np.where(rate > 1e-12, np.maximum(gap, 0.0) / rate, np.inf)
        t = ratio.min(axis=1)
        if not np.all(np.isfinite(t)):
            raise EnumerationError("an edge of a simple vertex is unbounded")
        ends[part] = start_points[part] + t[:, None] * d[part]
    dist, _ = cKDTree(V).query(ends, p=np.inf)
    if float(dist.max()) > 1e3 * GEOMETRY_TOL * size:
        raise EnumerationError(f"an edge ends {float(dist.max()):.2e} away from every vertex found")


def exhaustive(A: FloatArray, s: FloatArray) -> FloatArray:
    """Every feasible intersection of n rows (the caller bounds the number of subsets)."""
    m, n = A.shape
    found = []
    chunk: list[tuple[int, ...]] = []
    size = float(np.max(s))

    def flush() -> None:
        rows = np.array(chunk, dtype=np.intp)
        M = A[rows]
        sv = np.linalg.svd(M, compute_uv=False)
        ok = sv[:, -1] > sv[:, 0] / _ILL
        if ok.any():
            X = np.linalg.solve(M[ok], s[rows[ok]][..., None])[..., 0]
            feasible = np.all(X @ A.T <= s + GEOMETRY_TOL * size, axis=1)
            found.append(X[feasible])
        chunk.clear()

    for subset in combinations(range(m), n):
        chunk.append(subset)
        if len(chunk) == 20_000:
            flush()
    if chunk:
        flush()
    V = np.vstack(found) if found else np.zeros((0, n))
    if V.shape[0] == 0:
        raise EnumerationError("no feasible intersection of n rows")
    return merge_points(V, GEOMETRY_TOL * _size(s, V))


def facet_mask(A: FloatArray, b: FloatArray, V: FloatArray, T: csr_matrix | None = None) -> BoolArray:
    """Rows tight at ``dim`` affinely independent vertices (the facets) of a bounded full-dimensional set.

    ``T`` is the incidence (computed from V at ``10 GEOMETRY_TOL`` of the set's size if omitted). Of
    several rows that define the same facet, the first is kept.
    """
    n = A.shape[1]
    size = max(1e-300, float(np.max(np.abs(V), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    if T is None:
        T, _ = tight_matrix(A, b, V, GEOMETRY_TOL * size * 10)
    C = csr_matrix(T).tocsc()
    keep = np.zeros(A.shape[0], dtype=bool)
    seen: set[bytes] = set()
    for i in np.flatnonzero(np.diff(C.indptr) >= n):
        on = C.indices[C.indptr[i]:C.indptr[i + 1]]
        pts = V[on]
        if np.linalg.matrix_rank(pts[1:] - pts[0], tol=GEOMETRY_TOL * size * 10) >= n - 1:
            key = np.sort(on).tobytes()
            if key not in seen:
                seen.add(key)
                keep[i] = True
    return keep


def facet_enumeration(V: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, b, vertices)`` of conv(V), unit rows, for a full-dimensional point set in 2 to 10 dimensions.

    The polar ``{y : (v_i - c)' y <= 1}`` about the centroid c is enumerated by :func:`vertex_enumeration`;
    its vertices y_k are the facets ``y_k' (x - c) <= 1``, and the points tight at a polar vertex are the
    points on that facet. Raises SolverError when no route passes the checks.
    """
    n = V.shape[1]
    c = V.mean(axis=0)
    P = V - c
    norms = np.linalg.norm(P, axis=1)
    scale = float(norms.max(initial=0.0))
    keep = norms > GEOMETRY_TOL * max(scale, 1e-300)
    P, norms = P[keep], norms[keep]
    polar = vertex_enumeration(P / norms[:, None], 1.0 / norms, np.zeros(n))
    Y = polar.vertices
    ny = np.linalg.norm(Y, axis=1)
    A = Y / ny[:, None]
    b = 1.0 / ny + A @ c
    Q = V[keep]
    on = polar.tight.T.tocsr()                          # on[p, f]: point p lies on facet f
    counts = np.diff(on.indptr)
    extreme = np.zeros(Q.shape[0], dtype=bool)
    for p in np.flatnonzero(counts >= n):
        extreme[p] = np.linalg.matrix_rank(A[on.indices[on.indptr[p]:on.indptr[p + 1]]]) == n
    return A, b, Q[extreme]
