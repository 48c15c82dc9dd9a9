"""Pre-sets, invariant sets, controllable sets, invariance certificates and MPC feasible sets.

pre_set                 {x : A x (+ B u) + w in X for all w in W (for some u in U)}
maximal_invariant_set   maximal (robust) positively invariant set of x+ = A_cl x (+ w) inside X (Gilbert & Tan)
minimal_invariant_set   epsilon outer approximation of the mRPI (Rakovic et al. 2005; in ._reachability)
control_invariant_set   maximal (robust) control invariant set of x+ = A x + B u (+ w) inside X, u in U
controllable_set        N-step (robust) controllable set to a target
disturbance_reachable_sets  E_0 = {0}, E_{k+1} = A_cl E_k + W (in ._reachability)
is_invariant            LP certificate that A_cl S + W is inside S (and K S inside U), with its margins
feasible_set            the states where a regulation LinearMPC's QP is feasible

Every LP goes through one reused HiGHS model per set (a :class:`recede.qp.LinearProgram`, see
``._reachability.support_program``). In 2-D to 8-D the invariant-set iteration keeps the (checked) vertices
of the current set instead (``._vertex_sets``), so that its redundancy tests are matrix products. Plants and
controllers are taken by duck typing (``plant.A``, ``plant.B``; ``mpc.qp.one_sided()``, ``mpc.layout``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_float, as_int, as_matrix, checked_keywords
from ..errors import DimensionError, InvalidParameterError, RecedeWarning, SolverError
from ._polytope import Polytope
from ._polytope_ops import tightened_offsets
from ._reachability import (
    MAX_PROJECTION_DIM,
    EmptySetError,
    SupportFunction,
    _check_square,
    disturbance_reachable_sets,
    hrep,
    lp_is_empty,
    maximize,
    minimal_invariant_set,
    minimal_rows,
    normalize_rows,
    project,
    set_dim,
    support_function,
    support_of,
    support_program,
)
from ._tolerance import check_tol, value_margins
from ._vertex_sets import Degenerate, Polygon, vertex_set

FloatArray = NDArray[np.float64]

_BATCH = 2  # Gilbert-Tan steps whose new rows are added together in 3-D and up (see _mpi_by_vertices)

__all__ = [
    "pre_set", "maximal_invariant_set", "minimal_invariant_set", "control_invariant_set", "controllable_set",
    "disturbance_reachable_sets", "is_invariant", "InvarianceCertificate", "feasible_set",
]


def _empty(n: int) -> Polytope:
    """The canonical empty Polytope of dimension n, ``{x : 0 x <= -1}`` (as ``Polytope.minimal`` gives)."""
    return Polytope(np.zeros((1, n)), [-1.0])


def _polytope(A: FloatArray, b: FloatArray, n: int) -> Polytope:
    """``Polytope(A, b).minimal()`` (the canonical empty polytope if the rows are infeasible)."""
    return Polytope(A, b).minimal()


def _plant_AB(plant: Any, owner: str) -> tuple[FloatArray, FloatArray]:
    try:
        A, B = plant.A, plant.B
    except AttributeError as exc:
        raise InvalidParameterError(f"plant of {owner} must have matrices .A and .B; got "
                                    f"{type(plant).__name__}.") from exc
    A = as_matrix(A, "plant.A", owner=owner)
    n = A.shape[0]
    A = as_matrix(A, "plant.A", owner=owner, shape=(n, n), labels=("nx", "nx"))
    B = as_matrix(B, "plant.B", owner=owner, shape=(n, None), labels=("nx", "nu"))
    return A, B


def _pre_rows(A: FloatArray, B: FloatArray | None, C: FloatArray, d: FloatArray, Gu: FloatArray | None,
              hu: FloatArray | None, Hx: FloatArray | None = None,
              hx: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """Rows of ``{x : exists u in U: A x + B u in {C y <= d}}`` (intersected with ``Hx x <= hx``) by projection.

    Redundant rows are removed (without inputs too); raises EmptySetError when the set is empty.
    """
    n = A.shape[0]
    if B is None or B.shape[1] == 0:
        rows, offs = [C @ A], [d]
        if Hx is not None and hx is not None:
            rows.append(Hx)
            offs.append(hx)
        return minimal_rows(np.vstack(rows), np.concatenate(offs))
    m = B.shape[1]
    rows, offs = [np.hstack([C @ A, C @ B])], [d]
    if Gu is not None and hu is not None:
        rows.append(np.hstack([np.zeros((Gu.shape[0], n)), Gu]))
        offs.append(hu)
    if Hx is not None and hx is not None:
        rows.append(np.hstack([Hx, np.zeros((Hx.shape[0], m))]))
        offs.append(hx)
    Al, bl = np.vstack(rows), np.concatenate(offs)
    if n > MAX_PROJECTION_DIM:
        raise InvalidParameterError(f"pre-sets with inputs are computed by exact projection, implemented for at "
                                    f"most {MAX_PROJECTION_DIM} states; got {n}.")
    Ap, bp, _ = project(Al, bl, n)
    return Ap, bp


@checked_keywords
def pre_set(A: Any, X: Any, B: Any = None, U: Any = None, W: Any = None, K: Any = None) -> Polytope:
    """The (robust) pre-set of X: the states that reach X in one step for every disturbance.

    - ``B`` and ``K`` given (closed loop ``u = K x``): ``{x : (A + B K) x in X - W, K x in U}``
      (``K x in U`` only when U is given).
    - ``B`` given without ``K``: ``{x : exists u in U with A x + B u in X - W}``, computed by exact projection
      of the lifted ``(x, u)`` polytope (convex-hull method, at most 4 states; the result must be bounded,
      so A must be invertible or the set otherwise bounded). ``U=None`` means ``u`` is unconstrained.
    - neither: ``{x : A x in X - W}``.

    ``X - W`` is the Pontryagin difference ``{y : y + w in X for all w in W}`` (one support value per row
    of X; closed form for a Box).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (the closed-loop matrix when neither B nor K is given).
    X : Polytope
        Target set.
    B : array_like, shape (n, m), optional
        Input matrix.
    U : Polytope, optional
        Input set.
    W : Polytope, Box or Zonotope, optional
        Additive disturbance set (robust pre-set).
    K : array_like, shape (m, n), optional
        Feedback gain, ``u = K x``.

    Returns
    -------
    Polytope
        Redundant rows removed; the empty Polytope (``{x : 0 x <= -1}``) when the pre-set is empty.

    Raises
    ------
    DimensionError
        Shapes do not match.
    InvalidParameterError
        K without B, or a projection that is unbounded or in more than 4 states.
    """
    owner = "pre_set"
    A_ = as_matrix(A, "A", owner=owner)
    n = A_.shape[0]
    A_ = as_matrix(A, "A", owner=owner, shape=(n, n), labels=("n", "n"))
    C, d = hrep(X, "X", owner, n)
    d = tightened_offsets(C, d, W)
    if W is not None and set_dim(W) != n:
        raise DimensionError(f"W has dimension {set_dim(W)} but the system has n={n} states.")
    if B is None:
        if K is not None or U is not None:
            raise InvalidParameterError("K and U of pre_set need the input matrix B.")
        return _polytope(C @ A_, d, n)
    B_ = as_matrix(B, "B", owner=owner, shape=(n, None), labels=("n", "m"))
    m = B_.shape[1]
    Gu = hu = None
    if U is not None:
        Gu, hu = hrep(U, "U", owner, m)
    if K is not None:
        K_ = as_matrix(K, "K", owner=owner, shape=(m, n), labels=("m", "n"))
        rows, offs = [C @ (A_ + B_ @ K_)], [d]
        if Gu is not None and hu is not None:
            rows.append(Gu @ K_)
            offs.append(hu)
        return _polytope(np.vstack(rows), np.concatenate(offs), n)
    try:
        Ap, bp = _pre_rows(A_, B_, C, d, Gu, hu)
    except EmptySetError:
        return _empty(n)
    return Polytope(Ap, bp)


@checked_keywords
def maximal_invariant_set(A_cl: Any, X: Any, W: Any = None, *, max_iterations: int = 500,
                          tol: float = 1e-9) -> Polytope:
    """The maximal (robust) positively invariant set of ``x+ = A_cl x (+ w)`` inside X.

    Gilbert & Tan (1991) with the robust tightening of Kolmanovsky & Gilbert: with X = ``{x : H x <= h}``,
    the set is ``{x : H A_cl^t x <= h - sum_{j<t} h_W((A_cl^j)' H') for all t >= 0}``. Rows are added for
    ``t = 1, 2, ...``; a new row is kept only if it cuts the current set: for bounded X in 2-D to 8-D,
    ``max_v a' v`` over the current set's verified vertices (rebuilt by one Qhull call every two steps in
    3-D and up, the facet rows read off the vertex-row incidence at the end); otherwise one LP per row on
    one reused HiGHS model. When every new row of a step is redundant the set is finitely determined and
    equals the limit (the notes' iteration ``X_{k+1} = pre(X_k; W) & X_k`` stopping at ``X_{k+1} = X_k``).
    Finite determination holds when A_cl is strictly stable, X is bounded and ``X - F_inf`` contains the
    origin in its interior; otherwise the iteration may run on and raises.

    Parameters
    ----------
    A_cl : array_like, shape (n, n)
        Closed-loop matrix (for ``u = K x``: ``A + B @ K``; put ``K x in U`` into X as rows ``G K x <= g``).
    X : Polytope
        Constraint set (state and, through K, input constraints).
    W : Polytope, Box or Zonotope, optional
        Additive disturbance set; gives the maximal robust positively invariant set (MRPI).
    max_iterations : int, default 500
        Most steps t before giving up.
    tol : float, default 1e-9
        A new row is redundant when its support over the current set is within ``tol * (1 + |offset|)``.

    Returns
    -------
    Polytope
        Redundant rows removed. The empty Polytope, with a RecedeWarning, when the set is empty.

    Raises
    ------
    SolverError
        Not finitely determined within ``max_iterations`` (the message gives the spectral radius).
    DimensionError
        A_cl does not match X or W.
    """
    owner = "maximal_invariant_set"
    A = _check_square(A_cl, owner, set_dim(X))
    n = A.shape[0]
    iters = as_int(max_iterations, "max_iterations", owner=owner, minimum=1)
    tol_ = as_float(tol, "tol", owner=owner, minimum=0.0)
    if W is not None and set_dim(W) != n:
        raise DimensionError(f"W has dimension {set_dim(W)} but A_cl is {n}x{n}.")
    H, h = hrep(X, "X", owner, n)
    H, h, feasible = normalize_rows(H, h)
    if not feasible:
        return _warn_empty(n)
    h_W = None if W is None else support_function(W)
    try:
        result = _mpi_by_vertices(A, H, h, h_W, iters, tol_)
        if result is None:
            result = _mpi_by_lps(A, H, h, h_W, iters, tol_)
    except EmptySetError:
        return _warn_empty(n)
    if result is not None:
        return result
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    raise SolverError(
        f"maximal_invariant_set did not converge in max_iterations={iters} steps (spectral radius of A_cl = "
        f"{rho:.6g}); the set is not finitely determined. It needs a strictly stable A_cl, a bounded X and, "
        "with W, X - F_inf containing the origin in its interior. Raise max_iterations or check these.")


def _gilbert_tan_rows(A: FloatArray, H: FloatArray, h: FloatArray, h_W: SupportFunction | None,
                      iters: int) -> Any:
    """For t = 1..iters: the unit rows ``H A^t / |.|``, their offsets ``(h - sum_{j<t} h_W((A^j)' H')) / |.|``
    and the row norms (zero rows come with norm 0 and offsets unscaled)."""
    P = H.copy()
    tight = np.zeros(H.shape[0])
    for _ in range(iters):
        if h_W is not None:
            tight = tight + h_W(P)                 # h_W((A^{t-1})' H_i')
        P = P @ A
        offsets = h - tight
        norms = np.linalg.norm(P, axis=1)
        safe = np.where(norms > 0, norms, 1.0)
        yield P / safe[:, None], offsets / safe, norms


def _zero_rows_ok(offsets: FloatArray, norms: FloatArray, tol: float) -> NDArray[np.bool_]:
    """Mask of the rows with a nonzero normal; raises EmptySetError if a zero row ``0 <= offset`` fails."""
    zero = norms <= 1e-14
    if np.any(offsets[zero] < -tol * (1.0 + np.abs(offsets[zero]))):
        raise EmptySetError
    return ~zero


def _mpi_by_vertices(A: FloatArray, H: FloatArray, h: FloatArray, h_W: SupportFunction | None, iters: int,
                     tol: float) -> Polytope | None:
    """Gilbert-Tan with the current set kept by its vertices (2-D to 8-D, bounded X): each redundancy test is
    ``max_v a' v``. None when the route does not apply (the caller uses LPs); EmptySetError if empty.

    In 3-D and up, rebuilding the vertices (one Qhull call and its checks) is the cost, so the rows of
    ``_BATCH`` consecutive steps are tested against the vertices of the set before them and added together:
    a row that does not cut that larger set does not cut the smaller one either, and a row that no longer
    cuts once the others are in is only redundant (the facet rows are picked at the end). The iteration
    stops at the first step none of whose rows cuts the set, which is then the limit.
    """
    S = vertex_set(H, h)
    if S is None:
        return None
    batch = 1 if isinstance(S, Polygon) else _BATCH
    pending_A: list[FloatArray] = []
    pending_b: list[FloatArray] = []
    try:
        for rows, offsets, norms in _gilbert_tan_rows(A, H, h, h_W, iters):
            live = _zero_rows_ok(offsets, norms, tol)
            vals = np.max(rows @ S.vertices.T, axis=1)
            new = live & (vals > offsets + tol * (1.0 + np.abs(offsets)))
            if new.any():
                pending_A.append(rows[new])
                pending_b.append(offsets[new])
                if len(pending_A) < batch:
                    continue
            if pending_A:
                S.add(np.vstack(pending_A), np.concatenate(pending_b))
                pending_A, pending_b = [], []
            if not new.any():
                RA, Rb = S.rows()
                keep = S.facets()
                tight = getattr(S, "T", None)
                return Polytope._irredundant(RA[keep], Rb[keep], S.vertices,
                                             None if tight is None else tight[:, keep])
    except Degenerate:
        return None
    return None  # not finitely determined within iters: the LP route reports it


def _mpi_by_lps(A: FloatArray, H: FloatArray, h: FloatArray, h_W: SupportFunction | None, iters: int,
                tol: float) -> Polytope | None:
    """Gilbert-Tan with one LP per new row on one growing HiGHS model; None if not converged."""
    n = A.shape[0]
    lp = support_program(H, h)
    kept_A, kept_b = [H], [h]
    for rows, offsets, norms in _gilbert_tan_rows(A, H, h, h_W, iters):
        live = _zero_rows_ok(offsets, norms, tol)
        vals = np.full(rows.shape[0], -np.inf)
        if live.any():
            vals[live] = maximize(lp, rows[live])
        new = live & (vals > offsets + tol * (1.0 + np.abs(offsets)))
        if not new.any():
            return _polytope(np.vstack(kept_A), np.concatenate(kept_b), n)
        kept_A.append(rows[new])
        kept_b.append(offsets[new])
        lp.add_rows(kept_A[-1], kept_b[-1])
        if lp_is_empty(lp):
            raise EmptySetError
    return None


def _warn_empty(n: int) -> Polytope:
    warnings.warn("The invariant set is empty: no state stays in X under the disturbance set.", RecedeWarning,
                  stacklevel=3)
    return _empty(n)


def _inside(inner_A: FloatArray, inner_b: FloatArray, outer_A: FloatArray, outer_b: FloatArray,
            tol: float) -> bool:
    """True when ``{inner}`` is inside ``{outer}`` up to ``tol`` (one LP per outer row)."""
    vals = maximize(support_program(inner_A, inner_b), outer_A)
    return bool(np.all(vals <= outer_b + tol * (1.0 + np.abs(outer_b))))


def _check_sets(plant: Any, X: Any, U: Any, W: Any, owner: str) -> tuple[Any, ...]:
    A, B = _plant_AB(plant, owner)
    n, m = B.shape
    if n > MAX_PROJECTION_DIM:
        raise InvalidParameterError(f"{owner} uses exact projection, implemented for at most "
                                    f"{MAX_PROJECTION_DIM} states; the plant has nx={n}.")
    H, h = hrep(X, "X", owner, n)
    G, g = hrep(U, "U", owner, m)
    if W is not None and set_dim(W) != n:
        raise DimensionError(f"W has dimension {set_dim(W)} but the plant has nx={n} states.")
    return A, B, H, h, G, g


@checked_keywords
def control_invariant_set(plant: Any, X: Any, U: Any, W: Any = None, *, max_iterations: int = 200,
                          tol: float = 1e-7) -> Polytope:
    """The maximal (robust) control invariant set of ``x+ = A x + B u (+ w)`` in X with ``u`` in U.

    Iterates ``C_0 = X``, ``C_{k+1} = C_k & pre(C_k; U, W)``, each pre-set the exact projection of the lifted
    polytope ``{(x, u) : x in C_k, u in U, A x + B u in C_k - W}`` onto x (convex-hull method, one LP per
    vertex and facet found). Stops when ``C_k`` is inside ``C_{k+1}`` to within ``tol`` (relative), so the
    result is control invariant to that tolerance.

    Parameters
    ----------
    plant : object with ``.A`` (nx, nx) and ``.B`` (nx, nu)
        A LinearSystem or anything with those matrices; at most 4 states (the projection's limit).
    X : Polytope
        State constraint set (bounded).
    U : Polytope
        Input constraint set.
    W : Polytope, Box or Zonotope, optional
        Additive disturbance set (robust control invariance).
    max_iterations : int, default 200
        Most pre-set steps.
    tol : float, default 1e-7
        Relative inclusion tolerance of the stopping test.

    Returns
    -------
    Polytope
        Redundant rows removed; the empty Polytope, with a RecedeWarning, if no state can be kept in X.

    Raises
    ------
    SolverError
        No convergence within ``max_iterations``.
    InvalidParameterError
        More than 4 states, or X unbounded.
    """
    owner = "control_invariant_set"
    A, B, H, h, G, g = _check_sets(plant, X, U, W, owner)
    n = A.shape[0]
    iters = as_int(max_iterations, "max_iterations", owner=owner, minimum=1)
    tol_ = as_float(tol, "tol", owner=owner, minimum=0.0)
    try:
        Ck, ck = minimal_rows(H, h)
        for _ in range(iters):
            An, bn = _pre_rows(A, B, Ck, tightened_offsets(Ck, ck, W), G, g, Ck, ck)
            if _inside(Ck, ck, An, bn, tol_):
                return Polytope(An, bn)
            Ck, ck = An, bn
    except EmptySetError:
        return _warn_empty(n)
    raise SolverError(f"control_invariant_set did not converge in max_iterations={iters} steps; the maximal "
                      "control invariant set may not be finitely determined. Raise max_iterations or tol.")


@checked_keywords
def controllable_set(plant: Any, X: Any, U: Any, target: Any, steps: int, W: Any = None) -> Polytope:
    """The N-step (robust) controllable set: states of X steerable into ``target`` in ``steps`` steps.

    ``K_0 = target``, ``K_{j+1} = X & pre(K_j; U, W)``; returns ``K_steps``. Each pre-set is an exact
    projection (at most 4 states).

    Parameters
    ----------
    plant : object with ``.A`` and ``.B``
        The system ``x+ = A x + B u (+ w)``.
    X : Polytope
        State constraints for ``x_0 .. x_{N-1}``.
    U : Polytope
        Input constraints.
    target : Polytope
        Set to reach at step N.
    steps : int
        N >= 0 (N = 0 gives ``target``).
    W : Polytope, Box or Zonotope, optional
        Disturbance set (robust version: reach the target for every disturbance sequence, with the inputs
        chosen from the current state).

    Returns
    -------
    Polytope
        Redundant rows removed; the empty Polytope if nothing can reach the target.
    """
    owner = "controllable_set"
    A, B, H, h, G, g = _check_sets(plant, X, U, W, owner)
    n = A.shape[0]
    N = as_int(steps, "steps", owner=owner, minimum=0)
    T, t = hrep(target, "target", owner, n)
    try:
        Kk, kk = minimal_rows(T, t)
        for _ in range(N):
            Kk, kk = _pre_rows(A, B, Kk, tightened_offsets(Kk, kk, W), G, g, H, h)
    except EmptySetError:
        return _empty(n)
    return Polytope(Kk, kk)


@dataclass(frozen=True, slots=True)
class InvarianceCertificate:
    """The result of :func:`is_invariant`.

    Attributes
    ----------
    ok : bool
        True when every margin is at least ``-tol * scale``.
    margins : ndarray
        One per checked row, in distance units (each row scaled to a unit normal): ``(b_i - h_S(A_cl' a_i)
        - h_W(a_i)) / |a_i|`` for the rows ``a_i' x <= b_i`` of S, then ``(g_j - h_S(K' f_j)) / |f_j|`` for
        the rows ``f_j' u <= g_j`` of U (when U and K are given).
    worst : float
        The smallest margin (``inf`` if nothing was checked).
    checked : str
        What was checked, in words.
    tol : float
        The relative tolerance used.
    scale : float
        The data scale the tolerance multiplies: the largest ``|b_i| / |a_i|`` and support value (per unit
        normal) of the rows checked.
    relative_margin : float
        ``worst / scale``: the margin found, as a fraction of the data's size (``inf`` if nothing was
        checked; ``worst`` itself when the scale is 0).
    """

    ok: bool
    margins: FloatArray
    worst: float
    checked: str
    tol: float
    scale: float = 0.0
    relative_margin: float = float("inf")


@checked_keywords
def is_invariant(S: Any, A_cl: Any, W: Any = None, U: Any = None, K: Any = None, *,
                 tol: float | None = None) -> InvarianceCertificate:
    """Check by LPs that S is (robustly) positively invariant for ``x+ = A_cl x (+ w)``.

    Checks ``A_cl S + W`` inside S row by row (``h_S(A_cl' a_i) + h_W(a_i) <= b_i``, one LP per row of S) and,
    with U and K, ``K S`` inside U (``h_S(K' f_j) <= g_j``). The tolerance is the sets' policy (module
    ``recede.sets._tolerance``): margins per unit normal, compared with ``-tol * scale``.

    Parameters
    ----------
    S : Polytope
        Candidate set (its rows as given; redundant rows only add margins).
    A_cl : array_like, shape (n, n)
        Closed-loop matrix.
    W : Polytope, Box or Zonotope, optional
        Disturbance set.
    U : Polytope, optional
        Input set (needs K).
    K : array_like, shape (m, n), optional
        Feedback gain.
    tol : float, optional
        Relative tolerance on the margins, default ``1e-7`` (of the data's scale).

    Returns
    -------
    InvarianceCertificate
        With the margins, the worst one, the scale and the relative margin found.
    """
    owner = "is_invariant"
    A = _check_square(A_cl, owner, set_dim(S))
    n = A.shape[0]
    tol_ = check_tol(tol, owner)
    if (U is None) != (K is None):
        raise InvalidParameterError("U and K of is_invariant go together (the input constraint K x in U).")
    Hs, hs = hrep(S, "S", owner, n)
    lp = support_program(Hs, hs)
    try:
        values = maximize(lp, Hs @ A)
    except EmptySetError:
        return InvarianceCertificate(True, _frozen(np.zeros(0)), float("inf"), "S is empty (trivially invariant)",
                                     tol_, 0.0, float("inf"))
    what = f"A_cl S inside S ({Hs.shape[0]} rows, one LP each)"
    if W is not None:
        values = values + support_of(W, Hs)
        what = f"A_cl S + W inside S ({Hs.shape[0]} rows, one LP each)"
    margins, scale = value_margins(Hs, hs, values)
    if K is not None:
        Gu, gu = hrep(U, "U", owner)
        K_ = as_matrix(K, "K", owner=owner, shape=(Gu.shape[1], n), labels=("m", "n"))
        u_margins, u_scale = value_margins(Gu, gu, maximize(lp, Gu @ K_))
        margins = np.concatenate([margins, u_margins])
        scale = max(scale, u_scale)
        what += f"; K S inside U ({Gu.shape[0]} rows)"
    worst = float(margins.min()) if margins.size else float("inf")
    relative = worst / scale if scale > 0 and np.isfinite(worst) else worst
    return InvarianceCertificate(bool(worst >= -tol_ * scale), _frozen(margins), worst, what, tol_, scale,
                                 relative)


def _frozen(a: FloatArray) -> FloatArray:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@checked_keywords
def feasible_set(mpc: Any, region: Any = None) -> Polytope:
    """The states where a regulation LinearMPC's QP is feasible: the projection of ``{(x, z) : G z <= W + S x}``.

    Reads the controller's ``export()`` (its ParametricQP ``qp``, ``qp.one_sided()`` = ``G z <= W + S theta``,
    and its parameter ``layout``; an object with ``.qp`` and ``.layout`` itself is read directly); theta must be
    the state alone
    (no reference, previous-input or measured-disturbance parameters). The projection onto x is exact
    (convex-hull method: one LP per vertex and per facet of the result), for at most 4 states (theta
    includes delayed inputs when the plant has an input delay). With soft constraints or without state
    constraints the feasible set is typically unbounded: pass a bounded ``region`` to intersect with.

    Parameters
    ----------
    mpc : controller
        A controller whose step is one parametric QP (``export()``: LinearMPC, the robust designs, ...).
    region : Polytope, optional
        Bounded set of states to intersect the feasible set with.

    Returns
    -------
    Polytope
        Redundant rows removed; the empty Polytope if no state is feasible.

    Raises
    ------
    InvalidParameterError
        theta is not the state alone, has more than 4 entries, or the feasible set is unbounded and no
        region was given.
    """
    owner = "feasible_set"
    source = mpc.export() if callable(getattr(mpc, "export", None)) else mpc
    try:
        lay = source.layout
        G, Wv, S = source.qp.one_sided()
    except AttributeError as exc:
        raise InvalidParameterError(f"mpc of {owner} must be a controller that exports a parametric QP (such as a "
                                    f"LinearMPC); got {type(mpc).__name__}.") from exc
    extra = [name for name in ("r", "u_prev", "v") if getattr(lay, name, None) is not None]
    if extra or lay.x != slice(0, lay.size):
        raise InvalidParameterError(
            f"{owner} needs a regulation problem whose QP parameter is the state alone; this controller's theta "
            f"also holds {', '.join(extra) or 'other entries'}. Drop output references, input-increment terms "
            "and measured disturbances, or project the QP yourself.")
    n = int(lay.size)
    if n > MAX_PROJECTION_DIM:
        raise InvalidParameterError(f"{owner} projects exactly for at most {MAX_PROJECTION_DIM} states; "
                                    f"theta has {n} entries.")
    G, Wv, S = np.asarray(G, dtype=np.float64), np.asarray(Wv, dtype=np.float64), np.asarray(S, dtype=np.float64)
    rows, offs = [np.hstack([-S, G])], [Wv]
    if region is not None:
        Hr, hr = hrep(region, "region", owner, n)
        rows.append(np.hstack([Hr, np.zeros((Hr.shape[0], G.shape[1]))]))
        offs.append(hr)
    try:
        Ap, bp, _ = project(np.vstack(rows), np.concatenate(offs), n)
    except EmptySetError:
        return _empty(n)
    except InvalidParameterError as exc:
        if "unbounded" in str(exc):
            raise InvalidParameterError(f"The feasible set of this controller is unbounded; pass a bounded "
                                        f"region= to {owner}.") from exc
        raise
    return Polytope(Ap, bp)
