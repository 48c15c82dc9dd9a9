"""A binary search tree over the facets of a polytopic partition, for point location (explicit laws, their C).

Each inner node holds a hyperplane ``a' theta = b`` taken from the facets of the regions below it (unit
normal, sign fixed by its first nonzero entry); the descent goes left when ``a' theta <= b``, right
otherwise. A region goes to the left child when part of it lies strictly below the hyperplane, to the
right when part lies strictly above, to both when it is cut. A node becomes a leaf when no facet
hyperplane sends fewer than all of its regions to each side; a leaf lists its candidate regions, which the
caller checks exactly. The tree is built breadth first with an explicit queue (no recursion), so that the C
that walks it needs none either.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["SearchTree", "search_tree"]

_SIDE_TOL = 1e-9  # a region is on a side when it reaches more than this (relative) beyond the hyperplane
_MAX_DEPTH = 64
_VERTEX_DIM = 8  # value ranges from vertices up to this dimension, from support LPs above it


@dataclass(frozen=True, slots=True, eq=False)
class SearchTree:
    """A point-location tree as flat arrays (node 0 is the root); ``left[k] < 0`` marks a leaf.

    Attributes
    ----------
    normal : ndarray (n_nodes, dim)
        The unit normal of each inner node's hyperplane (zeros at leaves).
    offset : ndarray (n_nodes,)
        Its offset: the descent goes left when ``normal @ theta <= offset``.
    left, right : ndarray of int (n_nodes,)
        The children (-1 at a leaf).
    start, count : ndarray of int (n_nodes,)
        A leaf's candidates are ``regions[start[k]:start[k] + count[k]]`` (region indices, ascending).
    regions : ndarray of int
        The candidates of all leaves, leaf after leaf.
    depth : int
        The length of the longest descent.
    """

    normal: FloatArray
    offset: FloatArray
    left: IntArray
    right: IntArray
    start: IntArray
    count: IntArray
    regions: IntArray
    depth: int

    @property
    def n_nodes(self) -> int:
        """Number of nodes (inner and leaves)."""
        return int(self.left.shape[0])

    @property
    def max_leaf(self) -> int:
        """The largest number of candidate regions in one leaf."""
        return int(self.count.max(initial=0))

    def candidates(self, node: int) -> IntArray:
        """The candidate regions of leaf ``node`` (ascending; empty at an inner node)."""
        return self.regions[self.start[node]:self.start[node] + self.count[node]]

    def leaf(self, theta: FloatArray) -> int:
        """The leaf the descent reaches from ``theta``."""
        node = 0
        while self.left[node] >= 0:
            node = int(self.left[node] if self.normal[node] @ theta <= self.offset[node] else self.right[node])
        return node

    def locate(self, theta: FloatArray, polytopes: Sequence[Polytope], tol: float) -> int:
        """The first candidate of theta's leaf with ``A theta - b <= tol`` (the regions the tree was built on), or
        -1 when none holds theta."""
        for k in self.candidates(self.leaf(theta)):
            P = polytopes[int(k)]
            if np.all(P.A @ theta - P.b <= tol):
                return int(k)
        return -1


def _candidate_planes(polytopes: Sequence[Polytope], dim: int) -> tuple[FloatArray, FloatArray]:
    """Every facet hyperplane of the partition, unit-normalised, sign-fixed and deduplicated."""
    seen: dict[tuple[float, ...], int] = {}
    normals: list[FloatArray] = []
    offsets: list[float] = []
    for P in polytopes:
        for a, b in zip(P.A, P.b):
            length = float(np.linalg.norm(a))
            if length == 0.0:
                continue
            a, b = a / length, float(b) / length
            first = int(np.flatnonzero(np.abs(a) > 1e-12)[0])
            if a[first] < 0.0:
                a, b = -a, -b
            key = tuple(np.round(np.append(a, b), 10).tolist())
            if key not in seen:
                seen[key] = len(normals)
                normals.append(a)
                offsets.append(b)
    return np.array(normals).reshape(-1, dim), np.array(offsets)


def _ranges(polytopes: Sequence[Polytope], H: FloatArray, dim: int,
            vertices: Callable[[int], FloatArray | None] | None) -> tuple[FloatArray, FloatArray]:
    """Minimum and maximum of ``H theta`` over each region (rows: regions, columns: hyperplanes)."""
    lo = np.empty((len(polytopes), H.shape[0]))
    hi = np.empty_like(lo)
    for i, P in enumerate(polytopes):
        if dim <= _VERTEX_DIM:
            V = vertices(i) if vertices is not None else None
            values = (P.vertices() if V is None else V) @ H.T
            lo[i], hi[i] = values.min(axis=0), values.max(axis=0)
        else:
            hi[i] = P.support(H)
            lo[i] = -P.support(-H)
    return lo, hi


def search_tree(polytopes: Sequence[Polytope], dim: int, *,
                vertices: Callable[[int], FloatArray | None] | None = None) -> SearchTree:
    """Build the point-location tree of a partition of bounded, full-dimensional polytopes.

    The hyperplane at a node minimises the larger of the two child sizes (then their sum), over the facet
    hyperplanes of the partition; cut regions count on both sides.

    Parameters
    ----------
    polytopes : sequence of Polytope
        The regions (indexed by their position), each of dimension ``dim``.
    dim : int
        The dimension of the space partitioned.
    vertices : callable, optional
        ``vertices(i)``: the vertices of region ``i`` (rows), or None, when the caller has them by a cheaper
        route than ``Polytope.vertices()`` (which is used otherwise); read in dimension 8 or less only (above
        it, support LPs give each region's extent along the hyperplanes).

    Returns
    -------
    SearchTree
    """
    n = len(polytopes)
    if n == 0:
        return SearchTree(np.zeros((1, dim)), np.zeros(1), np.array([-1]), np.array([-1]), np.array([0]),
                          np.array([0]), np.zeros(0, dtype=np.intp), 0)
    H, h = _candidate_planes(polytopes, dim)
    lo, hi = _ranges(polytopes, H, dim, vertices)
    tol = _SIDE_TOL * (1.0 + np.abs(h))
    below = lo - h < -tol  # part of region i is strictly below hyperplane j
    above = hi - h > tol
    stranded = ~(below | above)  # (a region flat along the hyperplane: keep it on both sides)
    below |= stranded
    above |= stranded
    normal: list[FloatArray] = []
    offset: list[float] = []
    left: list[int] = []
    right: list[int] = []
    members: list[IntArray] = []
    depth = 0

    def new_node(group: IntArray) -> int:
        normal.append(np.zeros(dim))
        offset.append(0.0)
        left.append(-1)
        right.append(-1)
        members.append(group)
        return len(left) - 1

    queue = deque([(new_node(np.arange(n, dtype=np.intp)), 0)])
    while queue:
        node, level = queue.popleft()
        depth = max(depth, level)
        group = members[node]
        if group.shape[0] <= 1 or level >= _MAX_DEPTH:
            continue
        n_below = below[group].sum(axis=0)
        n_above = above[group].sum(axis=0)
        larger = np.maximum(n_below, n_above)
        score = larger * (2 * group.shape[0] + 1) + n_below + n_above
        best = int(np.argmin(score))
        if larger[best] >= group.shape[0]:
            continue  # no facet hyperplane separates these regions: a leaf
        normal[node], offset[node] = H[best], float(h[best])
        members[node] = np.zeros(0, dtype=np.intp)
        left[node] = new_node(group[below[group, best]])
        right[node] = new_node(group[above[group, best]])
        queue.append((left[node], level + 1))
        queue.append((right[node], level + 1))
    counts = np.array([m.shape[0] for m in members], dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    flat = np.concatenate(members).astype(np.intp) if members else np.zeros(0, dtype=np.intp)
    return SearchTree(np.array(normal).reshape(-1, dim), np.array(offset), np.array(left, dtype=np.intp),
                      np.array(right, dtype=np.intp), starts, counts, flat, depth)
