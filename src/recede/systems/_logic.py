"""Logic as mixed-integer inequalities, in the spirit of HYSDEL (Torrisi & Bemporad 2004).

Each helper returns ``LogicRows``: inequalities ``W w + D delta + Z z <= rhs`` over a continuous
vector ``w`` (for an MLD system ``w = (x, u)``), binaries ``delta`` and auxiliary reals ``z``. The
big-M constants come from LPs over a bounded polytope ``domain`` of ``w`` (HiGHS, through
recede.qp), so they are as tight as the domain allows:

implication   delta_j = 1  =>  a_i' w <= b_i (each row i)       one row per row of a
equivalence   [a' w <= b]  <=>  delta_j = 1                      two rows
exactly_one   sum_{j in J} delta_j = 1                           two rows
product       z_k = delta_j * (a_k' w + c_k) (each row k)        four rows per row of a
domain_rows   w in domain                                        the domain's own rows
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_float, as_int, as_matrix, as_vector, describe
from ..errors import DimensionError, InvalidParameterError
from ..qp import LinearProgram, Status
from ..sets import Polytope

FloatArray = NDArray[np.float64]

__all__ = ["LogicRows", "implication", "equivalence", "exactly_one", "product", "domain_rows", "extremes"]


class LogicRows(Frozen):
    """Inequalities ``w_coef @ w + delta_coef @ delta + z_coef @ z <= rhs`` (immutable).

    Parameters
    ----------
    w, delta, z : array_like, shapes (m, nw), (m, n_delta), (m, n_z)
        Coefficients of the continuous vector, the binaries and the auxiliary reals.
    rhs : array_like, shape (m,)
        Right-hand side (finite).

    Notes
    -----
    ``rows_a + rows_b`` stacks two sets of rows of the same sizes.
    """

    __slots__ = ("w", "delta", "z", "rhs")
    w: FloatArray
    delta: FloatArray
    z: FloatArray
    rhs: FloatArray
    _immutable = "LogicRows is immutable."
    _fields = ("w", "delta", "z", "rhs")

    def __init__(self, w: Any, delta: Any, z: Any, rhs: Any) -> None:
        owner = "LogicRows"
        r = as_vector(rhs, "rhs", owner=owner, broadcast=False)
        m = r.shape[0]
        mats = []
        for name, value in (("w", w), ("delta", delta), ("z", z)):
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[0] != m:
                raise DimensionError(f"{name} of {owner} must be a matrix with m={m} rows (one per entry of rhs); "
                                     f"got shape {arr.shape}.")
            mats.append(as_matrix(arr, name, owner=owner) if arr.size else arr.copy())
        for name, value in zip(("w", "delta", "z", "rhs"), (*mats, r)):
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def n_rows(self) -> int:
        """Number of inequalities m."""
        return int(self.rhs.shape[0])

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(nw, n_delta, n_z)``."""
        return int(self.w.shape[1]), int(self.delta.shape[1]), int(self.z.shape[1])

    def __add__(self, other: Any) -> LogicRows:
        if not isinstance(other, LogicRows):
            return NotImplemented
        if other.sizes != self.sizes:
            raise DimensionError(f"LogicRows of sizes (nw, n_delta, n_z) = {self.sizes} and {other.sizes} "
                                 "cannot be stacked.")
        return LogicRows(np.vstack([self.w, other.w]), np.vstack([self.delta, other.delta]),
                         np.vstack([self.z, other.z]), np.concatenate([self.rhs, other.rhs]))

    def holds(self, w: Any, delta: Any, z: Any, tol: float = 1e-9) -> bool:
        """Whether ``(w, delta, z)`` satisfies every row to within ``tol``."""
        lhs = self.w @ np.asarray(w, dtype=np.float64) + self.delta @ np.asarray(delta, dtype=np.float64)
        lhs = lhs + self.z @ np.asarray(z, dtype=np.float64)
        return bool(np.all(lhs <= self.rhs + tol))

    def __repr__(self) -> str:
        nw, nd, nz = self.sizes
        return f"LogicRows({self.n_rows} rows over nw={nw}, n_delta={nd}, n_z={nz})"


def _domain(domain: Any, owner: str) -> Polytope:
    if not isinstance(domain, Polytope):
        raise InvalidParameterError(f"The 'domain' parameter of {owner} must be a Polytope (a Box, say) over w; "
                                    f"got {describe(domain)}.")
    return domain


def extremes(G: Any, domain: Polytope, *, owner: str = "extremes") -> tuple[FloatArray, FloatArray]:
    """``(min, max)`` of each row of ``G w`` over the polytope ``domain``, by LPs (HiGHS).

    Parameters
    ----------
    G : array_like, shape (k, nw)
        Rows whose range is wanted.
    domain : Polytope
        A bounded, nonempty polytope of dimension nw.
    owner : str
        Name used in error messages.

    Returns
    -------
    lo, hi : ndarray, shape (k,)

    Raises
    ------
    InvalidParameterError
        If the domain is empty or a row is unbounded on it (the message names the domain).
    """
    D = _domain(domain, owner)
    rows = as_matrix(G, "G", owner=owner, shape=(None, D.dim), labels=("k", "nw"))
    if rows.shape[0] == 0:
        return np.zeros(0), np.zeros(0)
    keep = np.isfinite(D.b)
    lp = LinearProgram(D.A[keep], D.b[keep])
    values, statuses = lp.minimize_many(np.vstack([rows, -rows]))
    if Status.INFEASIBLE in statuses:
        raise InvalidParameterError(f"The domain of {owner} is empty; big-M bounds need a nonempty, bounded domain.")
    if not np.all(np.isfinite(values)) or any(s is not Status.OPTIMAL for s in statuses):
        bad = int(np.argmax(~np.isfinite(values))) % rows.shape[0]
        raise InvalidParameterError(
            f"The domain of {owner} is unbounded along row {bad} of the expression ({describe(rows[bad])}); "
            "give finite bounds on every state and input (a Box) so that the big-M constants exist.")
    k = rows.shape[0]
    return values[:k].copy(), -values[k:]


def _sizes(n_delta: Any, n_z: Any, owner: str) -> tuple[int, int]:
    return as_int(n_delta, "n_delta", owner=owner, minimum=0), as_int(n_z, "n_z", owner=owner, minimum=0)


def _index(value: Any, name: str, owner: str, size: int) -> int:
    idx = as_int(value, name, owner=owner, minimum=0)
    if idx >= size:
        raise InvalidParameterError(f"The '{name}' parameter of {owner} must be an index below {size}; got {idx}.")
    return idx


def implication(delta: int, a: Any, b: Any, domain: Polytope, *, n_delta: int, n_z: int = 0) -> LogicRows:
    """``delta_j = 1  =>  a w <= b`` (row-wise) as ``a w - b <= M (1 - delta_j)``.

    Parameters
    ----------
    delta : int
        Index j of the binary.
    a : array_like, shape (k, nw) or (nw,)
        Rows of the implied inequality.
    b : array_like, shape (k,)
        Its right-hand side.
    domain : Polytope
        Bounded domain of w; ``M_i = max_{w in domain} a_i' w - b_i``. Rows with ``M_i <= 0`` hold on the
        whole domain and are left out.
    n_delta, n_z : int
        Sizes of delta and z (for the row shapes).

    Returns
    -------
    LogicRows
    """
    owner = "implication"
    D = _domain(domain, owner)
    nd, nz = _sizes(n_delta, n_z, owner)
    j = _index(delta, "delta", owner, nd)
    G = as_matrix(a, "a", owner=owner, shape=(None, D.dim), labels=("k", "nw"))
    h = as_vector(b, "b", owner=owner, size=G.shape[0], label="rows of a")
    _, top = extremes(G, D, owner=owner)
    M = top - h
    keep = M > 1e-12
    Dm = np.zeros((int(keep.sum()), nd))
    Dm[:, j] = M[keep]
    return LogicRows(G[keep], Dm, np.zeros((Dm.shape[0], nz)), h[keep] + M[keep])


def equivalence(delta: int, a: Any, b: Any, domain: Polytope, *, n_delta: int, n_z: int = 0,
                epsilon: float = 1e-6) -> LogicRows:
    """``[a' w <= b]  <=>  delta_j = 1`` (HYSDEL's AD item), with ``a' w >= b + epsilon`` when delta_j = 0.

    Parameters
    ----------
    delta : int
        Index j of the binary.
    a : array_like, shape (nw,)
        One row.
    b : float
        Its right-hand side.
    domain : Polytope
        Bounded domain of w (for ``M = max a'w - b`` and ``m = min a'w - b``).
    n_delta, n_z : int
        Sizes of delta and z.
    epsilon : float, default 1e-6
        Margin that makes the strict inequality of the ``delta = 0`` side closed.

    Returns
    -------
    LogicRows
        ``a'w - b <= M (1 - delta)`` and ``a'w - b >= epsilon + (m - epsilon) delta``.
    """
    owner = "equivalence"
    D = _domain(domain, owner)
    nd, nz = _sizes(n_delta, n_z, owner)
    j = _index(delta, "delta", owner, nd)
    row = as_vector(a, "a", owner=owner, size=D.dim, label="nw")
    rhs = as_float(b, "b", owner=owner)
    eps = as_float(epsilon, "epsilon", owner=owner, minimum=0.0)
    lo, hi = extremes(row[None, :], D, owner=owner)
    M, m = float(hi[0] - rhs), float(lo[0] - rhs)
    Dm = np.zeros((2, nd))
    Dm[0, j] = M
    Dm[1, j] = m - eps
    # a'w + M delta <= b + M ;  -a'w + (m - eps) delta <= -b - eps
    return LogicRows(np.vstack([row, -row]), Dm, np.zeros((2, nz)), np.array([rhs + M, -rhs - eps]))


def exactly_one(deltas: Sequence[int], *, n_delta: int, nw: int, n_z: int = 0) -> LogicRows:
    """``sum_{j in deltas} delta_j = 1`` (mode selection) as two inequalities.

    Parameters
    ----------
    deltas : sequence of int
        Indices of the binaries of which exactly one is 1.
    n_delta, nw, n_z : int
        Sizes of delta, w and z.

    Returns
    -------
    LogicRows
    """
    owner = "exactly_one"
    nd, nz = _sizes(n_delta, n_z, owner)
    nw_ = as_int(nw, "nw", owner=owner, minimum=0)
    idx = [_index(j, "deltas", owner, nd) for j in deltas]
    if not idx or len(set(idx)) != len(idx):
        raise InvalidParameterError(f"The 'deltas' parameter of {owner} must list distinct indices; got {list(deltas)}.")
    Dm = np.zeros((2, nd))
    Dm[0, idx], Dm[1, idx] = 1.0, -1.0
    return LogicRows(np.zeros((2, nw_)), Dm, np.zeros((2, nz)), np.array([1.0, -1.0]))


def product(delta: int, z: Sequence[int], a: Any, c: Any, domain: Polytope, *, n_delta: int,
            n_z: int) -> LogicRows:
    """``z_k = delta_j * (a_k' w + c_k)`` for each row k, by the four big-M rows of Bemporad & Morari (1999).

    With ``g = a_k' w + c_k`` and ``m <= g <= M`` on the domain::

        z <= M delta,   z >= m delta,   z <= g - m (1 - delta),   z >= g - M (1 - delta)

    Parameters
    ----------
    delta : int
        Index j of the binary.
    z : sequence of int
        Indices of the auxiliary variables, one per row of a.
    a : array_like, shape (k, nw)
        Linear part of the affine expressions.
    c : array_like, shape (k,)
        Their offsets.
    domain : Polytope
        Bounded domain of w.
    n_delta, n_z : int
        Sizes of delta and z.

    Returns
    -------
    LogicRows
    """
    owner = "product"
    D = _domain(domain, owner)
    nd, nz = _sizes(n_delta, n_z, owner)
    j = _index(delta, "delta", owner, nd)
    G = as_matrix(a, "a", owner=owner, shape=(None, D.dim), labels=("k", "nw"))
    k = G.shape[0]
    off = as_vector(c, "c", owner=owner, size=k, label="rows of a")
    zi = [_index(i, "z", owner, nz) for i in z]
    if len(zi) != k or len(set(zi)) != k:
        raise InvalidParameterError(f"The 'z' parameter of {owner} must list {k} distinct indices (one per row of a); "
                                    f"got {list(z)}.")
    lo, hi = extremes(G, D, owner=owner)
    m, M = lo + off, hi + off
    W, Dm, Z, rhs = np.zeros((4 * k, D.dim)), np.zeros((4 * k, nd)), np.zeros((4 * k, nz)), np.zeros(4 * k)
    for r in range(k):
        i, s = zi[r], 4 * r
        Z[s, i], Dm[s, j] = 1.0, -M[r]                                              # z - M delta <= 0
        Z[s + 1, i], Dm[s + 1, j] = -1.0, m[r]                                      # -z + m delta <= 0
        Z[s + 2, i], W[s + 2], Dm[s + 2, j], rhs[s + 2] = 1.0, -G[r], -m[r], off[r] - m[r]  # z <= g - m(1-d)
        Z[s + 3, i], W[s + 3], Dm[s + 3, j], rhs[s + 3] = -1.0, G[r], M[r], M[r] - off[r]   # z >= g - M(1-d)
    return LogicRows(W, Dm, Z, rhs)


def domain_rows(domain: Polytope, *, n_delta: int, n_z: int = 0) -> LogicRows:
    """The domain's own finite rows ``G w <= g`` (so that the big-M constants stay valid).

    Parameters
    ----------
    domain : Polytope
        The domain of w.
    n_delta, n_z : int
        Sizes of delta and z.

    Returns
    -------
    LogicRows
    """
    owner = "domain_rows"
    D = _domain(domain, owner)
    nd, nz = _sizes(n_delta, n_z, owner)
    keep = np.isfinite(D.b)
    m = int(keep.sum())
    return LogicRows(D.A[keep], np.zeros((m, nd)), np.zeros((m, nz)), D.b[keep])
