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
``c``: the polar's vertices are the facets, so the same proposal, polishing and checks apply. Its routes are
Qhull's default (merged facets) first and the joggle second: in 5-D and up, a hull whose facets each hold
dozens of the points (a point set with much coplanarity, such as the hull of a polytope and its
translate) makes Qhull's merging end in a dupridge (QH6271, "wide merge") or not depending on the last
bits of the points; its joggle is far above those bits, so its proposal, polished, does not depend on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix, issparse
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
# defining rows whose smallest singular value is below this fraction of the largest are dependent: the
# threshold under which polish takes no correction, so that a sound candidate is solved from its rows in every
# direction (at 1e-12, a joggled sliver whose rows all held one edge, 1.03e-12 from dependent, kept Qhull's
# estimate along the edge and passed as a vertex, 0.04 of the size from every vertex)
_RANK = 1.0 / _ILL
_FINE = 1024  # _clusters first merges the points in one cell of a grid this many times finer than its radius
_WALK_COND = 1e8  # the edges of vertices whose rows are worse conditioned than this are not walked
_CHUNK = 4_000_000  # entries of a slack block computed at once
_DENSE = 4_000_000  # incidence matrices up to this many entries are dense
_MAX_EDGE_SUBSETS = 64  # degenerate vertices with more (n-1)-subsets of tight rows are matched by incidence
_FULL_CHECK = 50_000_000  # vertex-row pairs up to which every vertex is checked against every row


class EnumerationError(Exception):
    """Internal: a proposal failed its checks (the caller tries the next route)."""


#: An incidence matrix (vertices x rows, True where the row is tight): a dense boolean array when it has
#: at most ``_DENSE`` entries, else a ``scipy.sparse.csr_matrix`` (large sets in low dimension).
Incidence = Any


@dataclass(frozen=True, slots=True)
class Enumeration:
    """Vertices of ``{x : A x <= b}`` and the incidence ``tight[k, i]``: row i is tight at vertex k.

    From :func:`vertex_enumeration`, a row is tight when it defines the vertex or its slack there is at
    most ``GEOMETRY_TOL`` of the set's size (the slack test is skipped beyond ``_FULL_CHECK`` vertex-row
    pairs, where only the defining rows are marked).
    """

    vertices: FloatArray
    tight: Incidence
    route: str


def incidence_from_pairs(k: int, m: int, r: NDArray[np.intp], c: NDArray[np.intp]) -> Incidence:
    """The k x m incidence with True at the pairs ``(r[j], c[j])``."""
    if k * m <= _DENSE:
        T = np.zeros((k, m), dtype=bool)
        T[r, c] = True
        return T
    S = csr_matrix((np.ones(r.size, dtype=bool), (r, c)), shape=(k, m))
    S.sum_duplicates()
    S.data[:] = True
    return S


def counts_of(T: Incidence) -> NDArray[np.intp]:
    """Tight rows per vertex."""
    return np.diff(T.indptr) if issparse(T) else T.sum(axis=1)


def rows_of(T: Incidence, vs: NDArray[np.intp], t: int) -> NDArray[np.intp]:
    """The t tight rows (sorted) of each vertex in ``vs`` (each must have exactly t)."""
    if issparse(T):
        return np.asarray(T.indices[T.indptr[vs][:, None] + np.arange(t)], dtype=np.intp)
    return np.nonzero(T[vs])[1].reshape(-1, t)


def dense_rows(T: Incidence, vs: NDArray[np.intp]) -> BoolArray:
    """The incidence rows of the vertices ``vs`` as a dense array."""
    return np.asarray(T[vs].toarray() if issparse(T) else T[vs], dtype=bool)


def tight_matrix(A: FloatArray, s: FloatArray, V: FloatArray, tol: float) -> tuple[Incidence, FloatArray]:
    """``(T, least)``: ``T[k, i]`` when ``s_i - a_i' v_k <= tol``, and each vertex's least slack."""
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
    return incidence_from_pairs(k, m, r, c), least


def vertex_enumeration(A: FloatArray, b: FloatArray, centre: FloatArray, *,
                       joggle_first: bool | None = None, joggle: bool = True) -> Enumeration:
    """The vertices of the bounded full-dimensional set ``{x : A x <= b}`` (unit rows, finite b).

    ``centre`` must be strictly inside (the Chebyshev centre, say). ``joggle_first`` tries Qhull's joggle
    before its default (default: from 5-D); ``joggle=False`` never joggles. Raises SolverError when no
    route passes the checks.
    """
    A_all = np.ascontiguousarray(A, dtype=np.float64)
    s_all = b - A_all @ centre
    if s_all.size == 0 or float(s_all.min()) <= 0.0:
        raise SolverError("vertex enumeration needs a point strictly inside the set.")
    keep = _distinct_rows(A_all, s_all)
    first = A_all.shape[1] >= 5 if joggle_first is None else joggle_first
    V, T, route = _enumerate(A_all[keep], s_all[keep], first, joggle)
    r, c = (T.tocoo().row, T.tocoo().col) if issparse(T) else np.nonzero(T)
    c = keep[c]
    if V.shape[0] * A_all.shape[0] <= _FULL_CHECK:  # rows tight at a vertex without defining it (weakly
        slack_T, _ = tight_matrix(A_all, s_all, V, GEOMETRY_TOL * _size(s_all, V))  # redundant, dropped)
        sr, sc = (slack_T.tocoo().row, slack_T.tocoo().col) if issparse(slack_T) else np.nonzero(slack_T)
        r, c = np.concatenate([r, sr]), np.concatenate([c, sc])
    return Enumeration(V + centre, incidence_from_pairs(V.shape[0], A_all.shape[0], r, c), route)


def _distinct_rows(A: FloatArray, s: FloatArray) -> NDArray[np.intp]:
    """Indices of the rows with numerically distinct normals (within ``1 / _ILL``), the tightest of each group.

    Two unit rows whose normals differ by less than that meet, if at all, at an ill-defined point; keeping
    only the tighter moves no vertex by more than about ``1 / _ILL`` of the set's size.
    """
    everything = np.arange(A.shape[0])
    if A.shape[0] <= 1:
        return everything
    if A.shape[0] <= 500:                            # no two normals within 1e-6 of each other: nothing to do
        gram = A @ A.T
        np.fill_diagonal(gram, -1.0)
        if float(gram.max()) < 1.0 - 1e-12:
            return everything
    label, first = group_rows(np.round(A * _ILL))    # a grid of 1 / _ILL (pairs split by it stay: harmless)
    if first.size == A.shape[0]:
        return everything
    order = np.lexsort((s, label))                  # within each group, the smallest offset first
    _, first = np.unique(label[order], return_index=True)
    return np.sort(order[first])


def _clusters(P: FloatArray, radius: float) -> NDArray[np.intp] | None:
    """Cluster labels of the points closer than ``radius`` (inf-norm, transitively); None if all are apart.

    The points in one cell of a grid ``_FINE`` times finer than ``radius`` are closer than it: each cell is
    represented by its first point, and two cells are joined when those are within
    ``radius (1 + 2 / _FINE)``, which holds every pair of their points within ``radius`` (and admits pairs
    up to 0.4 % farther). A joggled hull proposes each degenerate vertex hundreds of times, all within
    rounding once polished: pairing them all was quadratic (16 s for 214 234 candidates in 6-D).
    """
    k = P.shape[0]
    cell = radius / _FINE
    if cell > 0.0 and float(np.max(np.abs(P), initial=0.0)) < cell * 2.0 ** 50:
        member, first = group_rows(np.floor(P / cell))
        reach = radius * (1.0 + 2.0 / _FINE)
    else:                                                   # a grid that fine would not fit a float
        member, first, reach = np.arange(k), np.arange(k), radius
    pairs = cKDTree(P[first]).query_pairs(reach, p=np.inf, output_type="ndarray")
    if pairs.shape[0] == 0 and first.size == k:
        return None
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(first.size,) * 2)
    label: NDArray[np.intp] = connected_components(graph, directed=False)[1][member]
    return label


def _enumerate(A: FloatArray, s: FloatArray, joggle_first: bool,
               joggle: bool = True) -> tuple[FloatArray, Incidence, str]:
    """Vertices of ``{x : A x <= s}`` (origin inside, distinct unit rows): the routes in turn.

    From 5-D Qhull's default pre-merging ("Qx") is slow and is where its unpolished answers went wrong; the
    joggled hull is simplicial and, polished and checked, exact, so it comes first there. Up to 4-D, and
    for very degenerate sets (the polar of a point cloud, a cross-polytope), the default comes first:
    joggling multiplies the candidates and the slivers between them.
    """
    n = A.shape[1]
    routes: list[tuple[str, str | None]] = [("qhull", None)]
    if joggle and A.shape[0] <= MAX_JOGGLE_POINTS:
        joggled = ("qhull-joggled", "QJ")
        routes = [joggled] + routes if joggle_first else routes + [joggled]
    failures = []
    for name, options in routes:
        try:
            with np.errstate(divide="ignore", invalid="ignore"):  # unbounded: a dual facet through the origin
                hs = HalfspaceIntersection(np.column_stack([A, -s]), np.zeros(n), qhull_options=options)
            if not np.all(np.isfinite(hs.intersections)):
                raise EnumerationError("a candidate vertex at infinity (the set is unbounded)")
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
           facets: list[list[int]]) -> tuple[FloatArray, Incidence, BoolArray]:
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
    try:                                              # every dual facet simplicial: one (k, n) array
        square = np.array(facets, dtype=np.intp)
        uniform = square.ndim == 2 and square.shape[1] == n
    except ValueError:
        uniform = False
    sizes = np.full(k, n, dtype=np.intp) if uniform else np.fromiter((len(f) for f in facets), dtype=np.intp,
                                                                      count=k)
    if np.any(sizes < n):
        raise EnumerationError("a candidate vertex has fewer than n defining rows")
    simple = np.flatnonzero(sizes == n)
    size = max(float(np.max(s)), float(np.max(np.abs(X))))
    odd_any = False
    sound = np.ones(k, dtype=bool)    # defining rows of rank n: a candidate that can be a vertex
    if simple.size:
        rows = square if uniform else np.array([facets[i] for i in simple], dtype=np.intp)
        M = A[rows]
        r = s[rows] - np.einsum("kij,kj->ki", M, X[simple])
        try:
            step = np.linalg.solve(M, r[..., None])[..., 0]
            odd = np.flatnonzero(~np.isfinite(step).all(axis=1) | (np.abs(step).max(axis=1) > 1e-6 * size))
        except np.linalg.LinAlgError:                  # an exactly singular system: all through the SVD
            step, odd = np.zeros_like(r), np.arange(simple.size)
        odd_any = bool(odd.size)
        if odd.size:  # large corrections come from nearly dependent rows: keep Qhull's estimate along those
            U, sv, Wt = np.linalg.svd(M[odd])
            inv = np.divide(1.0, sv, out=np.zeros_like(sv), where=sv > sv[:, :1] / _ILL)
            step[odd] = np.einsum("kji,kj->ki", Wt, inv * np.einsum("kji,kj->ki", U, r[odd]))
            sound[simple[odd]] = sv[:, -1] > sv[:, 0] * _RANK
        V[simple] = X[simple] + step
    for t in np.unique(sizes[sizes != n]):             # merged dual facets, grouped by their size
        group = np.flatnonzero(sizes == t)
        rows = np.array([facets[i] for i in group], dtype=np.intp)
        M = A[rows]
        r = s[rows] - np.einsum("kij,kj->ki", M, X[group])
        U, sv, Wt = np.linalg.svd(M, full_matrices=False)
        inv = np.divide(1.0, sv, out=np.zeros_like(sv), where=sv > sv[:, :1] / _ILL)
        V[group] = X[group] + np.einsum("kji,kj->ki", Wt, inv * np.einsum("kji,kj->ki", U, r))
        sound[group] = sv[:, n - 1] > sv[:, 0] * _RANK
    size = _size(s, V)
    moved = np.max(np.abs(V - X), axis=1) > GEOMETRY_TOL * size
    if moved.any():  # a candidate polishing moved off the set came from an ill-conditioned sliver: no vertex
        far = np.flatnonzero(moved & sound)          # (the unsound ones go anyway)
        sound[far[least_slack(A, s, V[far]) < -GEOMETRY_TOL * size]] = False
    # duplicates (the candidates of one degenerate vertex) agree to rounding once polished exactly: a grid of
    # GEOMETRY_TOL of the set's size merges them; otherwise (ill-conditioned or merged candidates) clusters
    if uniform and not odd_any:
        owner, first = group_rows(np.round(V / (GEOMETRY_TOL * size)))
    else:
        clusters = _clusters(V, GEOMETRY_TOL * size)
        owner, first = group_rows(np.arange(k)[:, None] if clusters is None else clusters[:, None])
    cols = square.reshape(-1) if uniform else np.concatenate([np.asarray(f, dtype=np.intp) for f in facets])
    T = incidence_from_pairs(first.size, A.shape[0], np.repeat(owner, sizes), cols)
    moved_vertex = np.zeros(first.size, dtype=bool)
    np.logical_or.at(moved_vertex, owner, moved)
    pick = first.copy()
    if not sound.all():
        # a point whose defining rows are dependent is no vertex (a sliver of a joggled or merged hull, on an
        # edge or ridge): such clusters go, and a vertex is represented by one of its sound candidates
        good = np.zeros(first.size, dtype=bool)
        np.logical_or.at(good, owner, sound)
        chosen = np.full(first.size, -1)
        idx = np.flatnonzero(sound)
        chosen[owner[idx[::-1]]] = idx[::-1]          # the first sound candidate of each cluster
        pick = np.where(good, chosen, first)[good]
        T, moved_vertex = T[good], moved_vertex[good]
    return V[pick], T, moved_vertex


def group_rows(Q: NDArray[Any]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``(label, first)``: equal rows of Q share a label; labels count up in order of first appearance,
    and ``first[g]`` is the first row with label g."""
    k = Q.shape[0]
    if k == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    order = np.lexsort(Q.T[::-1]) if Q.shape[1] > 1 else np.argsort(Q[:, 0], kind="stable")
    sorted_q = Q[order]
    new = np.r_[True, np.any(sorted_q[1:] != sorted_q[:-1], axis=1)]
    sorted_label = np.cumsum(new) - 1
    heads = np.minimum.reduceat(order, np.flatnonzero(new))        # first row of each group
    rank = np.empty(heads.size, dtype=np.intp)
    rank[np.argsort(heads, kind="stable")] = np.arange(heads.size)
    label = np.empty(k, dtype=np.intp)
    label[order] = rank[sorted_label]
    return label, np.sort(heads)


def merge_points(V: FloatArray, radius: float) -> FloatArray:
    """One representative (the first) of each cluster of points closer than ``radius`` (inf-norm)."""
    if V.shape[0] <= 1:
        return V
    label = _clusters(V, radius)
    if label is None:
        return V
    _, first = np.unique(label, return_index=True)
    return V[np.sort(first)]


def verify(A: FloatArray, s: FloatArray, V: FloatArray, T: Incidence, moved: BoolArray) -> None:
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
    if np.any(counts_of(T) < n):
        raise EnumerationError("a vertex is tight on fewer than n rows")
    _walk(A, s, V, T, size)


def least_slack(A: FloatArray, s: FloatArray, V: FloatArray) -> FloatArray:
    """``min_i (s_i - a_i' v)`` for each row v of V, in blocks."""
    step = max(1, _CHUNK // max(A.shape[0], 1))
    out = np.empty(V.shape[0])
    for start in range(0, V.shape[0], step):
        out[start:start + step] = (s[None, :] - V[start:start + step] @ A.T).min(axis=1)
    return out


def _as_keys(sub: NDArray[np.intp], m: int) -> NDArray[Any]:
    """One sortable key per row of an array of row indices below m (an int64 when they fit in one)."""
    sub = np.ascontiguousarray(sub, dtype=np.int64)
    if sub.shape[1] * math.log2(max(m, 2)) < 62:
        return sub @ (np.int64(m) ** np.arange(sub.shape[1], dtype=np.int64))
    return sub.view(np.dtype((np.void, sub.shape[1] * sub.itemsize))).ravel()


def _walk(A: FloatArray, s: FloatArray, V: FloatArray, T: Incidence, size: float) -> None:
    """Check that every edge of every (well-conditioned) simple vertex ends at a vertex of V.

    An edge of a simple vertex v leaves one of its n tight rows and stays on the other n - 1; its other
    end is the only other point of the set tight on those n - 1 rows. So the edge is accounted for when
    another vertex is tight on them (looked up by hashing row subsets; degenerate vertices contribute all
    their (n-1)-subsets when they have few, else are matched by incidence); the few edges left are
    followed by a ratio test and their end looked up by distance.
    """
    n = A.shape[1]
    counts = counts_of(T)
    simple = np.flatnonzero(counts == n)
    if simple.size == 0:
        return
    rows = rows_of(T, simple, n)                                         # (k, n), sorted
    keep_cols = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp)
    edge_rows = rows[:, keep_cols]                                       # (k, n edges, n - 1): edge j leaves row j
    m = A.shape[0]
    parts = [_as_keys(edge_rows.reshape(simple.size * n, n - 1), m)]
    many = []
    for t in np.unique(counts[counts > n]):
        vs = np.flatnonzero(counts == t)
        if math.comb(int(t), n - 1) > _MAX_EDGE_SUBSETS:
            many.append(vs)
            continue
        deg_rows = rows_of(T, vs, int(t))
        combo = np.array(list(combinations(range(int(t)), n - 1)), dtype=np.intp)
        parts.append(_as_keys(deg_rows[:, combo].reshape(vs.size * combo.shape[0], n - 1), m))
    _, inverse, seen = np.unique(np.concatenate(parts), return_inverse=True, return_counts=True)
    lonely = (seen[inverse.reshape(-1)[: simple.size * n]] < 2).reshape(-1, n)
    if not lonely.any():
        return
    vk, ej = np.nonzero(lonely)                                          # indices into simple, edge
    M = A[rows[vk]]
    sv = np.linalg.svd(M, compute_uv=False)
    sharp = sv[:, -1] > sv[:, 0] / _WALK_COND
    vk, ej, M = vk[sharp], ej[sharp], M[sharp]
    crowded = np.concatenate(many) if many else np.zeros(0, dtype=np.intp)
    if vk.size and crowded.size and crowded.size * A.shape[0] <= _CHUNK:
        Td = dense_rows(T, crowded)                                      # ends at a very degenerate vertex?
        hit = np.zeros(vk.size, dtype=bool)
        step = max(1, _CHUNK // (crowded.size * (n - 1)))
        for start in range(0, vk.size, step):
            part = edge_rows[vk[start:start + step], ej[start:start + step]]
            hit[start:start + step] = Td[:, part].all(axis=2).any(axis=0)
        vk, ej, M = vk[~hit], ej[~hit], M[~hit]
    if vk.size == 0:
        return
    D = -np.linalg.inv(M)                                                # column j: leave row j
    d = D[np.arange(vk.size), :, ej]                                     # (e, n) edge directions
    start_points = V[simple[vk]]
    ends = np.empty((vk.size, n))
    step = max(1, _CHUNK // max(A.shape[0], 1))
    for start in range(0, vk.size, step):
        block = slice(start, start + step)
        rate = d[block] @ A.T                                            # (e, m)
        gap = s[None, :] - start_points[block] @ A.T
        with np.errstate(divide="ignore", invalid="ignore"):
            # rows tight within tolerance but not listed block the edge at once (t = 0): a degenerate vertex
            ratio = np.where(rate > 1e-12, np.maximum(gap, 0.0) / rate, np.inf)
        t = ratio.min(axis=1)
        if not np.all(np.isfinite(t)):
            raise EnumerationError("an edge of a simple vertex is unbounded")
        ends[block] = start_points[block] + t[:, None] * d[block]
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


def facet_mask(A: FloatArray, b: FloatArray, V: FloatArray, T: Incidence | None = None) -> BoolArray:
    """Rows that support a facet of a bounded full-dimensional set, from its vertices and incidence.

    A row's tight vertices form a face; the facets are the maximal ones (no other row's tight set holds
    them strictly), or, for many rows, those spanning ``dim - 1`` dimensions. Of several rows that define
    the same facet, the first is kept. ``T`` is computed from V at ``10 GEOMETRY_TOL`` of the set's size
    if omitted.
    """
    n = A.shape[1]
    size = max(1e-300, float(np.max(np.abs(V), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    if T is None:
        T, _ = tight_matrix(A, b, V, GEOMETRY_TOL * size * 10)
    m = A.shape[0]
    if not issparse(T) and m <= 2000:
        bits = np.packbits(T.T, axis=1)                  # rows x vertex bits
        sizes = T.sum(axis=0)
        inside = np.ones((m, m), dtype=bool)             # row a's vertices all tight at row b
        step = max(1, _CHUNK // max(m * bits.shape[1], 1))
        for start in range(0, m, step):
            part = bits[start:start + step, None, :]
            inside[start:start + step] = ((part & bits[None, :, :]) == part).all(axis=2)
        strictly = inside & (sizes[:, None] < sizes[None, :])
        same_earlier = inside & inside.T & np.tri(m, m, -1, dtype=bool)
        return (sizes >= n) & ~(strictly | same_earlier).any(axis=1)
    Ccsc = csr_matrix(T).tocsc()
    keep = np.zeros(m, dtype=bool)
    seen: set[bytes] = set()
    for i in np.flatnonzero(np.diff(Ccsc.indptr) >= n):
        on = Ccsc.indices[Ccsc.indptr[i]:Ccsc.indptr[i + 1]]
        pts = V[on]
        if np.linalg.matrix_rank(pts[1:] - pts[0], tol=GEOMETRY_TOL * size * 10) >= n - 1:
            key = np.sort(on).tobytes()
            if key not in seen:
                seen.add(key)
                keep[i] = True
    return keep


def facet_enumeration(V: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, b, vertices)`` of conv(V), unit rows, for a full-dimensional point set in 2 to 10 dimensions.

    The polar ``{y : (v_i - c)' y <= 1}`` about the centroid c is enumerated by :func:`vertex_enumeration`
    with Qhull's default merging first (joggling the polar of a point cloud makes many slivers, slow to
    polish) and its joggle when the merged hull fails (QH6271 on many coplanar points); its vertices y_k
    are the facets ``y_k' (x - c) <= 1``, and the points tight at a polar vertex are the points on that
    facet. The answer is then certified both ways: every point satisfies every facet (the polar
    enumeration's feasibility check), and every vertex of the facets' polytope (enumerated again) is one
    of the points, so no facet is missing. Raises SolverError otherwise.
    """
    n = V.shape[1]
    c = V.mean(axis=0)
    P = V - c
    norms = np.linalg.norm(P, axis=1)
    scale = float(norms.max(initial=0.0))
    keep = norms > GEOMETRY_TOL * max(scale, 1e-300)
    P, norms = P[keep], norms[keep]
    polar = vertex_enumeration(P / norms[:, None], 1.0 / norms, np.zeros(n), joggle_first=False)
    Y = polar.vertices
    ny = np.linalg.norm(Y, axis=1)
    A = Y / ny[:, None]
    b = 1.0 / ny + A @ c
    Q = V[keep]
    back = vertex_enumeration(A, b, c).vertices       # the facets' own vertices must all be points of V
    dist, nearest = cKDTree(Q).query(back, p=np.inf)
    if float(np.max(dist, initial=0.0)) > 1e3 * GEOMETRY_TOL * max(scale, 1e-300):
        raise SolverError(f"facet enumeration of {V.shape[0]} points in {n}-D missed a facet (a vertex of the "
                          f"facets found lies {float(np.max(dist)):.2e} from every point).")
    return A, b, Q[np.unique(nearest)]
