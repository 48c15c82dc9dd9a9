"""generate_c: library-free C99 for a condensed LinearMPC (problem data apart from the fixed solver).

What is generated is decided by what ``controller.export()`` holds (``_source.read_source``), never by the
controller's class. The generated QP is the exported ``qp`` in least-distance form. With ``H = L L'`` and
``w = L' z``, ``min 1/2 z'Hz + f'z`` becomes ``min 1/2 |w - w0|^2`` with ``w0 = -L^-1 f``, and every
finite side of a bound or row becomes one unit-normal inequality ``n_i' w <= b_i``. The parameter
vector theta = T q is a fixed linear function of ``q = [x; dr; u_prev; dv]``, where ``dr_k = r_k - r_{k-1}``
are the increments of the reference rows (``dr_0 = r_0``; a held reference has ``dr = [r, 0, ..., 0]``) and
``dv`` those of the disturbance rows, so the data stores the products with T (whose columns are suffix sums
over the rows, and the C multiplies only the columns of rows it was given):

    w0 = -(g0 + G q)        g0 = L^-1 f0,   G = L^-1 F' T
    b  = b0 + S q           (one-sided rows, scaled by 1 / |n_i|)
    z  = L^-T w

A Hessian that is only positive semidefinite (a disturbance-feedback MPC's: its gains and LP-duality multipliers
carry no cost) is taken for a state-feedback move map whose move is unique on the QP's solution set (the rows of
the map's S in the range of H). Then ``L L' = H + eps I`` with ``eps = PROX_EPS |H|_2`` (1e-7 in double, 1e-5 in
float), and the C runs proximal-point iterations on it (``_prox_c``); the other data are formed as above.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._validate import as_choice, as_int, checked_keywords, describe
from ..errors import InvalidParameterError
from ._c_text import c_array, fill_template, header_head, size_macros, status_enum, version
from ._move_c import MOVE_STEP_TEMPLATE
from ._nominal_c import NOMINAL_TEMPLATE
from ._observer_c import OBSERVER_TEMPLATE, PREDICTOR_TEMPLATE
from ._prox_c import PROX_CORE
from ._solver_c import SOLVER_CORE, SOLVER_TEMPLATE
from ._source import Source, read_source

FloatArray = NDArray[np.float64]

__all__ = ["generate_c", "CodeData", "code_data", "qp_data", "write_any", "write_sources", "check_prefix"]

_OWNER = "generate_c"
_REFACTOR = 50  # the C rebuilds the QR factors of the warm-start active set from scratch every 50 solves
_TOLERANCES = {  # primal feasibility (relative to 1 + |b_i|), dual ratio test, linear dependence
    "double": (1e-10, 1e-12, 1e-10),
    "float": (2e-6, 1e-6, 1e-5),
}
# A semidefinite Hessian (``_prox_c``): eps = PROX_EPS * |H|_2 (the proximal weight, relative to the Hessian's scale),
# the stopping tolerance on |z_{k+1} - z_k|_inf / (1 + |z_{k+1}|_inf), and the cap on proximal iterations
_PROX = {
    "double": (1e-7, 3e-10, 1000),
    "float": (1e-5, 1e-4, 1000),
}
_UNIQUE_TOL = 1e-9  # a move's map S is in the range of H when |S V0| <= 1e-9 |S| (V0: null space of H)


@dataclass(frozen=True, eq=False)
class CodeData:
    """The arrays written into ``<prefix>_data.c`` and how they map back to the controller's QP.

    ``q = [x; dr_0..dr_{N-1}; u_prev; dv_0..dv_{V-1}]`` (blocks the problem uses; ``dr_k = r_k - r_{k-1}``,
    the increments of the reference preview, so a held reference is ``dr_0 = r`` and zeros).
    ``origin[i]`` numbers one-sided constraint i as ``QPResult.active`` does (``j < nz``: bound of
    ``z_j``; ``nz + k``: row k of ``A``); ``sizes`` holds nx, nu, ny, nq and the flags. ``prox_eps`` is 0 for a
    positive definite Hessian (``L L' = H``), else the proximal weight of a semidefinite one (``L L' = H + eps I``),
    whose solver also reads ``twin``, the other side of each equality row.
    """

    __slots__ = ("LinvT", "g0", "G", "N", "b0", "S", "ck0", "Sk", "scan", "scan_start", "scan_lo", "u_index",
                 "origin", "sizes", "digest", "prox_eps", "twin")
    LinvT: FloatArray
    g0: FloatArray
    G: FloatArray
    N: FloatArray
    b0: FloatArray
    S: FloatArray
    ck0: FloatArray
    Sk: FloatArray
    scan: FloatArray
    scan_start: NDArray[np.intp]
    scan_lo: NDArray[np.intp]
    u_index: NDArray[np.intp]
    origin: NDArray[np.intp]
    sizes: dict[str, int]
    digest: str
    prox_eps: float  # 0 for a positive definite H; else the proximal weight eps (L L' = H + eps I)
    twin: NDArray[np.intp]  # with prox_eps: the other side of an equality row (-1: none); else empty


def code_data(controller: Any, float_type: str = "double") -> CodeData:
    """The generated data of a condensed LinearMPC (or of the QP inside an OffsetFreeMPC)."""
    return qp_data(read_source(controller, _OWNER), float_type)


def qp_data(source: Source, float_type: str) -> CodeData:
    """The generated data of a source's QP (see the module docstring for the transform)."""
    export, owner = source.export, source.qp_owner
    qp, lay = export.qp, export.layout
    nz, nth = qp.n_variables, qp.n_parameters
    nx, nu, ny, N = owner.nx, owner.nu, owner.ny, export.horizon
    x_rows = lay.x
    if source.kind == "nominal":  # the step builds all of theta = (x, z_0, tau): the QP's "x" is theta
        nx, x_rows = nth, slice(0, nth)
    H = np.asarray(qp.H, dtype=np.float64)
    prox_eps = 0.0
    try:
        L = np.linalg.cholesky(0.5 * (H + H.T))
    except np.linalg.LinAlgError as exc:
        prox_eps = _proximal_weight(source, 0.5 * (H + H.T), float_type, exc)
        L = np.linalg.cholesky(0.5 * (H + H.T) + prox_eps * np.eye(nz))
    Linv = scipy.linalg.solve_triangular(L, np.eye(nz), lower=True)
    # theta = T q with q = [x; increments of r; u_prev; increments of v] (the blocks the layout uses)
    uses_r, uses_u, uses_v = lay.r is not None, lay.u_prev is not None, lay.v is not None
    nv = owner.nv
    v_rows = (lay.v.stop - lay.v.start) // nv if lay.v is not None else 0
    nq = nx + (N * ny if uses_r else 0) + (nu if uses_u else 0) + v_rows * nv
    T = np.zeros((nth, nq))
    T[x_rows, :nx] = np.eye(nx)
    col = nx
    if lay.r is not None:  # r_k = dr_0 + ... + dr_k: row block k sums the increments up to k
        T[lay.r, col:col + N * ny] = np.kron(np.tril(np.ones((N, N))), np.eye(ny))
        col += N * ny
    q_u_prev = col
    if lay.u_prev is not None:
        T[lay.u_prev, col:col + nu] = np.eye(nu)
        col += nu
    q_v = col
    if lay.v is not None:
        T[lay.v, col:col + v_rows * nv] = np.kron(np.tril(np.ones((v_rows, v_rows))), np.eye(nv))
    g0 = Linv @ qp.f0
    G = Linv @ (qp.F.T @ T)
    # one-sided rows a' z <= c + s' theta
    A = np.asarray(qp.A, dtype=np.float64).reshape(qp.n_constraints, nz)
    eye = np.eye(nz)
    rows: list[tuple[FloatArray, float, FloatArray, int]] = []
    for i in range(nz):
        if np.isfinite(qp.ub[i]):
            rows.append((eye[i], float(qp.ub[i]), np.zeros(nth), i))
        if np.isfinite(qp.lb[i]):
            rows.append((-eye[i], -float(qp.lb[i]), np.zeros(nth), i))
    for k in range(qp.n_constraints):
        if np.isfinite(qp.wu[k]):
            rows.append((A[k], float(qp.wu[k]), qp.Su[k], nz + k))
        if np.isfinite(qp.wl[k]):
            rows.append((-A[k], -float(qp.wl[k]), -qp.Sl[k], nz + k))
    Nrows, b0, S, origin, ck0, Sk = [], [], [], [], [], []
    scan_values: list[FloatArray] = []  # a_i / |n_i| over its nonzero column range, for the z-space scan
    scan_lo: list[int] = []
    for a, c, s, where in rows:
        n = Linv @ a
        norm = float(np.linalg.norm(n))
        if norm <= 1e-13 * max(1.0, float(np.abs(a).max(initial=0.0))):
            ck0.append(c)  # a condition on theta alone: 0 <= c + s' theta
            Sk.append(s @ T)
            continue
        Nrows.append(n / norm)
        b0.append(c / norm)
        S.append((s @ T) / norm)
        origin.append(where)
        used = np.flatnonzero(a != 0.0)
        lo, hi = int(used[0]), int(used[-1]) + 1
        scan_values.append(a[lo:hi] / norm)
        scan_lo.append(lo)
    nc, nk = len(Nrows), len(ck0)
    data = dict(
        LinvT=np.ascontiguousarray(Linv.T), g0=g0, G=G,
        N=np.array(Nrows).reshape(nc, nz), b0=np.array(b0), S=np.array(S).reshape(nc, nq),
        ck0=np.array(ck0), Sk=np.array(Sk).reshape(nk, nq),
        scan=np.concatenate(scan_values) if scan_values else np.zeros(0),
    )
    scan_start = np.concatenate([[0], np.cumsum([v.shape[0] for v in scan_values])]).astype(np.intp)
    for name, value in data.items():
        if not np.all(np.isfinite(value)):
            raise InvalidParameterError(f"{_OWNER}: the generated array {name} is not finite; check the weights.")
        if float_type == "float" and np.abs(value).max(initial=0.0) > 3e38:
            raise InvalidParameterError(f"{_OWNER}: the array {name} overflows float; use float_type='double'.")
    u_index = np.asarray(export.u_index[0], dtype=np.intp)
    data_int = {"scan_start": scan_start, "scan_lo": np.array(scan_lo, dtype=np.intp)}
    sizes = dict(nx=nx, nu=nu, ny=ny, nv=nv, horizon=N, nz=nz, nc=nc, nq=nq, ncheck=nk, uses_r=int(uses_r),
                 uses_u_prev=int(uses_u), uses_v=int(uses_v), q_u_prev=q_u_prev, q_v=q_v, v_rows=v_rows,
                 input_delay=export.input_delay)
    digest = hashlib.sha256()
    digest.update(repr(sorted(sizes.items())).encode())
    digest.update(float_type.encode())
    for name in sorted(data):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(data[name], dtype=np.float64).tobytes())
    digest.update(u_index.astype(np.int64).tobytes())
    for name in sorted(data_int):
        digest.update(data_int[name].astype(np.int64).tobytes())
    twin = np.zeros(0, dtype=np.intp)
    if prox_eps:  # a positive definite QP's hash is what it was before the proximal path existed
        twin = _twins(origin, np.asarray(qp.equality), nz)
        sizes["prox_max_outer"] = _PROX[float_type][2]
        digest.update(f"prox {prox_eps!r} {_PROX[float_type]!r}".encode())
        digest.update(twin.astype(np.int64).tobytes())
    return CodeData(u_index=u_index, origin=np.array(origin, dtype=np.intp), sizes=sizes,
                    scan_start=data_int["scan_start"], scan_lo=data_int["scan_lo"], digest=digest.hexdigest(),
                    prox_eps=prox_eps, twin=twin, **data)


def _twins(origin: list[int], equality: NDArray[np.bool_], nz: int) -> NDArray[np.intp]:
    """For each one-sided row, the index of the other side of the same equality row of A, else -1 (the two sides of
    an equality are written one after the other, or both dropped as conditions on theta alone)."""
    twin = np.full(len(origin), -1, dtype=np.intp)
    for i in range(len(origin) - 1):
        where = origin[i]
        if where >= nz and equality[where - nz] and origin[i + 1] == where:
            twin[i], twin[i + 1] = i + 1, i
    return twin


def _proximal_weight(source: Source, H: FloatArray, float_type: str, exc: Exception) -> float:
    """The proximal weight eps for a semidefinite H (``_prox_c``): ``PROX_EPS |H|_2``, for a controller whose move
    ``u = S z + T theta + c`` is unique on the QP's solution set (the rows of S in the range of H: over the solutions
    of a convex QP, H z is constant); else InvalidParameterError."""
    name = type(source.controller).__name__
    head = (f"{_OWNER} needs a positive definite QP Hessian (the C solver factors it offline), or a semidefinite one "
            f"with a unique move; the {name}'s H is not positive definite ({exc})")
    if source.kind != "move":
        hint = ("Add an input or input-increment weight." if source.kind not in ("move", "nominal") else
                "Its QP has variables without a quadratic cost, which the generated solver takes only for a "
                "state-feedback move map.")
        raise InvalidParameterError(f"{head}. {hint}")
    values, vectors = np.linalg.eigh(H)
    scale = float(max(values.max(initial=0.0), 0.0))
    if scale == 0.0 or values.min() < -1e-12 * scale:
        raise InvalidParameterError(f"{head}, nor positive semidefinite (eigenvalues {values.min():.3g} to "
                                    f"{values.max():.3g}).")
    move = source.extra["move"]
    S = np.asarray(move.S.toarray() if hasattr(move.S, "toarray") else move.S, dtype=np.float64)
    null = vectors[:, values <= 1e-12 * scale]
    off = float(np.abs(S @ null).max(initial=0.0))
    if off > _UNIQUE_TOL * max(float(np.abs(S).max(initial=0.0)), 1.0):
        raise InvalidParameterError(
            f"{head}, and its move is not unique on the QP's solution set: the move's map reads variables without a "
            f"quadratic cost (|S V0| = {off:.3g} on the null space V0 of H). Its QP has variables without a "
            "quadratic cost (multipliers, generator coefficients) that the move depends on.")
    return _PROX[float_type][0] * scale


def check_prefix(prefix: Any, owner: str) -> str:
    """A prefix usable as a C identifier stem and a file name."""
    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,30}", prefix) \
            or prefix.endswith("_"):
        raise InvalidParameterError(
            f"The 'prefix' parameter of {owner} must be a C identifier of letters, digits and inner "
            f"underscores starting with a letter (at most 31 characters). Got {describe(prefix)} instead.")
    return prefix


def _header(prefix: str, data: CodeData, float_type: str, max_iter: int, source: Source,
            observer: dict[str, int] | None = None) -> str:
    """The public header of the QP path; ``observer`` (sizes) when the step starts with a Kalman update."""
    P, s = prefix.upper(), data.sizes
    ft = f"{prefix}_float"
    tol_p, tol_d, tol_dep = _TOLERANCES[float_type]
    nominal = source.kind == "nominal"
    mapped = source.kind in ("move", "nominal")
    state = ("length of theta = (x, z_0, tau), the QP's parameter" if nominal else
             "state length of the QP (with input delay: x, then queued inputs)")
    macros = size_macros(s, state) + [
        ("CONTROL_HORIZON", source.control_horizon, "free moves Nu"),
        ("NZ", s["nz"], "QP variables"), ("NC", s["nc"], "one-sided QP constraints"),
        ("NQ", s["nq"], "length of q = [x; dr; u_prev; dv] (used blocks)"),
        ("NCHECK", s["ncheck"], "constraints on q alone"),
        ("USES_R", s["uses_r"], "1 if r enters the problem"),
        ("USES_U_PREV", s["uses_u_prev"], "1 if u_prev enters the problem"),
        ("USES_V", s["uses_v"], "1 if v enters the problem"),
        ("Q_U_PREV", s["q_u_prev"], "offset of u_prev in q"),
        ("Q_V", s["q_v"], "offset of dv in q"),
        ("V_ROWS", s["v_rows"], "rows of the disturbance block (d + N + 1)"),
        ("INPUT_DELAY", s["input_delay"], "compensated input delay d"),
        ("MAX_ITER", max_iter, "iteration cap of the QP solver"),
        ("REFACTOR", _REFACTOR, "warm starts on kept factors between two rebuilds from scratch"),
        ("OBSERVER", int(observer is not None), "1 if the step takes measured outputs (Kalman filter)"
         if source.kind != "move" else "1 if the step takes measured outputs (Luenberger observer)")]
    if nominal:
        macros[-1] = ("OBSERVER", 1, "1: the step carries a nominal state and error age before the QP")
        nom = observer or {}
        macros += [("NXS", nom["nxs"], "plant states (length of x)"),
                   ("NTAU", nom["ntau"], "tightening entries of theta"),
                   ("AGES", nom["ages"], "last row of the tightening table (error ages beyond share it)"),
                   ("RESET_FIRST", nom["reset_first"], "1: try z_0 = x first at every step (initialization 'reset')")]
    elif observer is not None:
        macros += [("NXA", observer["nxa"], "states of the filter's (augmented) model"
                    if source.kind != "move" else "states of the observer's model"),
                   ("NYM", observer["nym"], "measured outputs (length of y)")]
    guard = f"{P}_H_INCLUDED"
    first = "y" if observer is not None and not nominal else "x"
    v_arg = f"const {ft} *v, " if s["nv"] else ""
    if nominal:
        what_first = f"x has {P}_NXS entries (the state)"
        extra_api = f"""/* The QP solution z ({P}_NZ entries) and the move u ({P}_NU) on {P}_OPTIMAL; returns a {prefix}_status. */
int {prefix}_solve_move(const {ft} *x, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr,
    {ft} *z, {ft} *u);
/* theta = (x, z_0, tau) of the last QP tried ({P}_NX entries). */
void {prefix}_estimate({ft} *theta);
"""
        memory = ("the solver works in static memory and keeps its last active set,\n * the step its nominal state "
                  f"z_0 and error age; {prefix}_reset() forgets them (the next step starts at z_0 = x)")
    elif source.kind == "move":
        what_first = f"y has {P}_NYM entries (the measurement)" if observer is not None else f"x has {P}_NX entries"
        extra_api = f"""/* The QP solution z ({P}_NZ entries) and the move u ({P}_NU) on {P}_OPTIMAL; returns a {prefix}_status. */
int {prefix}_solve_move(const {ft} *{first}, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr,
    {ft} *z, {ft} *u);
"""
        memory = "the solver works in static memory and keeps its last active set"
        if observer is not None:
            extra_api += f"""/* The observer's estimate x_hat the last step planned at ({P}_NXA entries). */
void {prefix}_estimate({ft} *x_hat);
"""
            memory += (",\n * the observer its estimate, the last y and the last move (u_prev, when not NULL, is the "
                       f"input applied\n * since the last step); {prefix}_reset() starts over from x_hat0")
    elif observer is not None:
        what_first = (f"y has {P}_NYM entries (the measured outputs, in the order of the controller's "
                      "`measured`)")
        extra_api = f"""/* The filtered estimate x(t|t) of the last step ({P}_NXA entries). */
void {prefix}_estimate({ft} *x_hat);
"""
        memory = ("the steady-state Kalman filter keeps its estimate, the last move and the last v; "
                  f"{prefix}_reset() starts over from the prior")
    else:
        what_first = f"x has {P}_NX entries"
        extra_api = ""
        memory = "the solver works in static memory and keeps its last active set"
    if nominal:
        outcome = (f"The QP is in theta = (x, z_0, tau): r, u_prev and v\n * are not used (pass NULL). On "
                   f"{P}_OPTIMAL the move of the export's map,\n * u = S z + T theta + c, is written into u "
                   f"({P}_NU entries); otherwise u is left unchanged.\n * Not reentrant: {memory}.")
    elif source.kind == "move":
        at = "x" if observer is None else "x_hat"
        outcome = (f"The QP is in theta = {at}: r and v are\n * not used (pass NULL). On {P}_OPTIMAL the "
                   f"move of the export's map at the QP solution z,\n * u = S z + T {at} + c, is written into u "
                   f"({P}_NU entries); otherwise u is left unchanged.\n * Not reentrant: {memory}.")
    else:
        outcome = (f"On {P}_OPTIMAL the first move is written into u\n * ({P}_NU entries); otherwise u is left "
                   f"unchanged.\n * Not reentrant: {memory}.")
    prox = ""
    if data.prox_eps:
        outcome += (f"\n * H is only positive semidefinite: the QP is solved by proximal-point iterations on H + "
                    f"{P}_PROX_EPS I\n * (see {prefix}_qp.c); the move is unique on the QP's solution set, the rest "
                    f"of z need not be.\n * The solver also keeps its last solution, the next step's first proximal "
                    f"centre ({prefix}_reset() forgets it).")
        macros.append(("PROX_MAX_OUTER", s["prox_max_outer"], "cap on the proximal iterations of a step"))
        extra_api += f"""/* The proximal iterations of the last solve. */
int {prefix}_prox_iterations(void);
"""
        prox = (f"#define {P}_PROX_EPS (({ft}){data.prox_eps!r}) /* proximal weight eps: H + eps I = L L' */\n"
                f"#define {P}_PROX_TOL (({ft}){_PROX[float_type][1]!r}) /* stop: |z_(k+1) - z_k| <= TOL (1 + "
                "|z_(k+1)|) */\n")
    controller = source.controller
    head = header_head(prefix, type(controller).__name__, controller, first, what_first, s, outcome, float_type,
                       data.digest, macros)
    return head + f"""
#define {P}_SQRT {"sqrtf" if float_type == "float" else "sqrt"} /* square root of {ft} (libm) */
#define {P}_TOL_PRIMAL (({ft}){tol_p!r})
#define {P}_TOL_DUAL (({ft}){tol_d!r})
#define {P}_TOL_DEPENDENT (({ft}){tol_dep!r})
{prox}
{status_enum(prefix)}

/* The {"move" if mapped else "first move"} u (nu); returns a {prefix}_status. */
int {prefix}_step(const {ft} *{first}, const {ft} *r, const {ft} *u_prev, {v_arg}{ft} *u);
/* The same with reference and disturbance previews (nr, nvr >= 1 rows; NULL means zeros). */
int {prefix}_step_preview(const {ft} *{first}, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr,
    {ft} *u);
/* The whole QP solution z ({P}_NZ entries) on {P}_OPTIMAL; returns a {prefix}_status. */
int {prefix}_solve(const {ft} *{first}, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr,
    {ft} *z);
/* A static text for a status code. */
const char *{prefix}_status_message(int status);
/* Forget the warm-start active set{" and the estimate" if observer is not None else ""}. */
void {prefix}_reset(void);
/* Of the last solve: iterations, and on {P}_OPTIMAL the objective 1/2 z'Hz + f'z (without the terms in
 * theta alone) and the active set (indices of one-sided constraints, up to {P}_NZ of them); returns the
 * active set's size. Any pointer may be NULL. */
int {prefix}_statistics(int *iterations, {ft} *objective, int *active_set);
{extra_api}
#endif /* {guard} */
"""


def _data_files(prefix: str, data: CodeData, float_type: str,
                extra: dict[str, FloatArray] | None = None, move: bool = False) -> tuple[str, str]:
    P, ft = prefix.upper(), f"{prefix}_float"
    extra = extra or {}
    described = [(name, what) for name, what in _OBSERVER_ARRAYS + _MOVE_ARRAYS + _PREDICTOR_ARRAYS
                 if name in extra]
    arrays = [("LinvT", "L^-T (nz x nz, row-major): z = L^-T w"), ("g0", "L^-1 f0"),
              ("G", "L^-1 F' T (nz x nq)"), ("N", "unit constraint normals (nc x nz)"),
              ("b0", "constraint bounds at q = 0"), ("S", "bound dependence on q (nc x nq)"),
              ("ck0", "conditions on q alone: 0 <= ck0 + Sk q"), ("Sk", "(ncheck x nq)"),
              ("scan", "a_i / |n_i| on its nonzero columns, all rows concatenated (the z-space scan)")]
    decl = "\n".join(f"extern const {ft} {prefix}_data_{name}[]; /* {what} */" for name, what in arrays + described)
    move_decl = (f"/* the move map u = S z + T x + c at the state (or estimate) x and the QP solution z */\n"
                 f"void {prefix}_move_at(const {ft} *x, const {ft} *z, {ft} *u);\n") if move else ""
    twin_decl = (f"extern const int {prefix}_data_twin[]; /* the other side of an equality row, or -1 */\n"
                 if data.prox_eps else "")
    header = f"""/* {prefix}_data.h -- generated by recede {version()}; do not edit. Internal to the solver. */
#ifndef {P}_DATA_H_INCLUDED
#define {P}_DATA_H_INCLUDED

#include "{prefix}.h"

{decl}
extern const int {prefix}_data_u_index[]; /* entries of z holding the first move */
extern const int {prefix}_data_scan_start[]; /* NC + 1 offsets into scan */
extern const int {prefix}_data_scan_lo[]; /* first column of each scan row */
{twin_decl}/* the QP at the state x (what {prefix}_solve calls; with an observer, at the estimate) */
int {prefix}_qp_solve(const {ft} *x, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr, {ft} *z);
{move_decl}#if {P}_OBSERVER
void {prefix}_observer_reset(void);
#endif

#endif /* {P}_DATA_H_INCLUDED */
"""
    body = [f"""/* {prefix}_data.c -- generated by recede {version()}; do not edit.
 * Problem data of the QP in least-distance form; data hash {data.digest}.
 */
#include "{prefix}_data.h"
"""]
    for name, what in arrays:
        body.append(f"/* {what} */\n" + c_array(ft, f"{prefix}_data_{name}", getattr(data, name), float_type))
    body.append(c_array("int", f"{prefix}_data_u_index", data.u_index, float_type))
    body.append("/* row i of the scan: scan[scan_start[i]..scan_start[i+1]) on columns scan_lo[i].. */\n"
                + c_array("int", f"{prefix}_data_scan_start", data.scan_start, float_type)
                + c_array("int", f"{prefix}_data_scan_lo", data.scan_lo, float_type))
    if data.prox_eps:
        body.append("/* one-sided row i and twin[i] are the two sides of one equality row (-1: no twin) */\n"
                    + c_array("int", f"{prefix}_data_twin", data.twin, float_type))
    for name, what in described:
        body.append(f"/* {what} */\n" + c_array(ft, f"{prefix}_data_{name}", extra[name], float_type))
    return header, "\n".join(body)


@checked_keywords
def generate_c(controller: Any, out_dir: Any, *, prefix: str = "mpc", float_type: str = "double",
               max_iter: int | None = None) -> dict[str, Path]:
    """Write library-free C99 for a condensed LinearMPC, an OffsetFreeMPC, an ExplicitMPC or a tube,
    tightening, robust or disturbance-feedback MPC into ``out_dir``.

    Parameters
    ----------
    controller : LinearMPC, OffsetFreeMPC, ExplicitMPC or a tube, tightening, robust or disturbance-feedback MPC
        The controller (read, never changed). A LinearMPC (or an OffsetFreeMPC's inner one) must be
        condensed with a positive definite Hessian; so must the QP of a controller whose step is one QP in
        ``theta = x`` mapped to the move by its export's ``extra["move"]`` (TubeMPC, ConstraintTighteningMPC,
        RobustMPC, OutputFeedbackTubeMPC after its observer, StochasticMPC with its nominal state; the C of
        those two steps is ``<prefix>_observer.c``), except that a state-feedback move map's QP may have a
        positive semidefinite Hessian when the move is unique on the QP's solution set (DisturbanceFeedbackMPC,
        whose feedback gains and multipliers carry no cost, and TubeMPC with a zonotopic error set): its C
        solves the QP by proximal-point iterations on ``H + eps I``, ``eps = 1e-7 |H|_2`` (``1e-5 |H|_2`` in
        float); docs/codegen.md says how.
    out_dir : str or os.PathLike
        Directory for the files (created if missing; existing files of the same names are
        overwritten).
    prefix : str, default "mpc"
        C identifier that starts every file name and every external symbol.
    float_type : {"double", "float"}, default "double"
        The C type of every number (``<prefix>_float``), data included.
    max_iter : int, optional
        Iteration cap of the QP solver (default ``10 * (nz + nc) + 50``; with proximal iterations, of the
        active-set iterations of all of a step's solves together); checked but unused for an ExplicitMPC.

    Returns
    -------
    dict of str to Path
        ``{"header", "data_header", "data", "solver"}``: ``<prefix>.h``, ``<prefix>_data.h``,
        ``<prefix>_data.c`` and the fixed logic file (``<prefix>_qp.c``, or ``<prefix>_explicit.c``
        for an ExplicitMPC); an OffsetFreeMPC adds ``"observer"``: ``<prefix>_observer.c``.

    Raises
    ------
    InvalidParameterError
        If the controller is none of the above, its Hessian is not positive definite (or, for a
        state-feedback move map, not positive semidefinite with a unique move), an explicit law has no
        region, or ``prefix`` is not a C identifier.

    Notes
    -----
    ``<prefix>_step(x, r, u_prev, u)`` (with measured disturbances ``(x, r, u_prev, v, u)``; for an
    OffsetFreeMPC the first argument is the measurement y) gives the first move; with a move map, the move
    ``u = S z + T x + c`` at the QP solution z (``<prefix>_solve_move`` gives both).
    ``<prefix>_step_preview`` takes reference and disturbance previews. A QP controller is solved by
    a dense dual active-set method (Goldfarb-Idnani) warm-started from the last active set; an explicit
    law is evaluated after point location in a binary search tree. A semidefinite QP is solved by
    proximal-point iterations ``z_{k+1} = argmin 1/2 z'(H + eps I) z + (f - eps z_k)' z`` over its rows, each
    by that active-set method warm-started from the last, from the last optimal solution, until
    ``|z_{k+1} - z_k|_inf <= PROX_TOL (1 + |z_{k+1}|_inf)`` (3e-10 in double, 1e-4 in float) or 1000 iterations
    (``ITERATION_LIMIT``, no move); ``<prefix>_prox_iterations()`` counts them. See docs/codegen.md.
    """
    source = read_source(controller, _OWNER)
    float_type = as_choice(float_type, "float_type", owner=_OWNER, choices=("double", "float"))
    check_prefix(prefix, _OWNER)
    if not isinstance(out_dir, (str, os.PathLike)):
        raise InvalidParameterError(
            f"The 'out_dir' parameter of {_OWNER} must be a path (str or os.PathLike). "
            f"Got {describe(out_dir)} instead.")
    return write_any(source, Path(out_dir), prefix, float_type, max_iter)[0]


def write_any(source: Source, directory: Path, prefix: str, float_type: str,
              max_iter: int | None) -> tuple[dict[str, Path], Any]:
    """Write the sources of a controller read by ``read_source``: an explicit law's, or a QP's."""
    if source.kind == "explicit":
        from ._generate_explicit import write_explicit_sources

        return write_explicit_sources(source, directory, prefix, float_type, max_iter)
    return write_sources(source, directory, prefix, float_type, max_iter)


_OBSERVER_ARRAYS = (("obs_A", "A of the filter's model (NXA x NXA)"), ("obs_B", "B (NXA x NU)"),
                    ("obs_Bv", "Bv (NXA x NV)"), ("obs_C", "measured rows of C (NYM x NXA)"),
                    ("obs_Dv", "measured rows of Dv (NYM x NV)"), ("obs_M", "innovation gain M (NXA x NYM)"),
                    ("obs_x0", "prior x(0|-1) (NXA)"))


_MOVE_ARRAYS = (("move_S", "the move's map on z (NU x NZ)"), ("move_T", "on x (NU x NX)"),
                ("move_c", "its constant (NU)"))


_PREDICTOR_ARRAYS = (("obs_L", "observer gain L (NXA x NYM)"), ("nom_A", "A of the nominal model (NXS x NXS)"),
                     ("nom_B", "B (NXS x NU)"), ("nom_tau", "tightening by error age ((AGES + 1) x NTAU)"))


def move_data(source: Source) -> dict[str, FloatArray]:
    """The export's move map ``u = S z + T theta + c`` (theta = x), for a source of kind ``"move"``; with an
    observer before the QP, also its model (``obs_A``, ``obs_B``, ``obs_C``), gain ``obs_L`` and start ``obs_x0``."""
    move = source.extra["move"]
    S = move.S.toarray() if hasattr(move.S, "toarray") else move.S
    arrays = {"move_S": S, "move_T": move.T, "move_c": move.c}
    if source.kind == "nominal":
        model = source.export.model
        arrays.update(nom_A=model.A, nom_B=model.B, nom_tau=source.extra["tightening"])
    predictor = source.predictor
    if predictor is not None:
        model = source.export.model
        arrays.update(obs_A=model.A, obs_B=model.B, obs_C=model.C, obs_L=predictor["L"],
                      obs_x0=predictor["x_hat0"])
    out = {name: np.ascontiguousarray(value, dtype=np.float64) for name, value in arrays.items()}
    for name, value in out.items():
        if not np.all(np.isfinite(value)):
            raise InvalidParameterError(f"{_OWNER}: the move map's array {name} is not finite.")
    return out


def observer_data(source: Source) -> dict[str, FloatArray]:
    """The steady-state Kalman filter of the export (``extra["observer"]``, its gain ``extra["kalman_gain"]``)."""
    obs = source.extra["observer"]
    model = obs.system
    rows = list(obs.measured)
    if np.any(model.D[rows]):
        raise InvalidParameterError(f"{_OWNER}: the filter's model has D != 0 on the measured outputs; the "
                                    "generated filter supports strictly proper models only.")
    arrays = {"obs_A": model.A, "obs_B": model.B, "obs_Bv": model.Bv, "obs_C": obs.C_m, "obs_Dv": model.Dv[rows],
              "obs_M": source.extra["kalman_gain"], "obs_x0": obs.initial_state().x}
    out = {name: np.ascontiguousarray(value, dtype=np.float64) for name, value in arrays.items()}
    for name, value in out.items():
        if not np.all(np.isfinite(value)):
            raise InvalidParameterError(f"{_OWNER}: the filter's array {name} is not finite.")
    return out


def write_sources(source: Source, directory: Path, prefix: str, float_type: str,
                  max_iter: int | None) -> tuple[dict[str, Path], CodeData]:
    """Write the files of a QP source (arguments already checked); also return the data written.

    A QP gets four files; with an observer, also ``<prefix>_observer.c`` (the filter) and the filter's
    matrices in the data file; with a move map (kind ``"move"``), the map's matrices in the data file and its
    step in ``<prefix>_qp.c``.
    """
    observer = source.kind == "observer"
    data = qp_data(source, float_type)
    extra: dict[str, FloatArray] = {}
    if observer or source.kind in ("move", "nominal"):
        extra = observer_data(source) if observer else move_data(source)
        digest = hashlib.sha256(data.digest.encode())
        for name in sorted(extra):
            digest.update(name.encode())
            digest.update(extra[name].tobytes())
        data = dataclasses.replace(data, digest=digest.hexdigest())
    default_iter = 10 * (data.sizes["nz"] + data.sizes["nc"]) + 50
    cap = default_iter if max_iter is None else as_int(max_iter, "max_iter", owner=_OWNER, minimum=1)
    data.sizes["max_iter"] = cap
    directory.mkdir(parents=True, exist_ok=True)
    mapped = source.kind in ("move", "nominal")
    data_header, data_source = _data_files(prefix, data, float_type, extra, move=mapped)
    sizes = None
    predictor = source.predictor is not None
    if observer or predictor:
        sizes = {"nxa": int(extra["obs_A"].shape[0]), "nym": int(extra["obs_C"].shape[0])}
    if source.kind == "nominal":
        sizes = {"nxs": int(extra["nom_A"].shape[0]), "ntau": int(extra["nom_tau"].shape[1]),
                 "ages": int(extra["nom_tau"].shape[0]) - 1, "reset_first": int(source.extra["nominal"] == "reset")}
    files = {
        "header": (directory / f"{prefix}.h", _header(prefix, data, float_type, cap, source, sizes)),
        "data_header": (directory / f"{prefix}_data.h", data_header),
        "data": (directory / f"{prefix}_data.c", data_source),
        "solver": (directory / f"{prefix}_qp.c", fill_template(
            (PROX_CORE if data.prox_eps else SOLVER_CORE) + MOVE_STEP_TEMPLATE if mapped else SOLVER_TEMPLATE,
            prefix)),
    }
    if observer or predictor or source.kind == "nominal":
        template = OBSERVER_TEMPLATE if observer else PREDICTOR_TEMPLATE if predictor else NOMINAL_TEMPLATE
        files["observer"] = (directory / f"{prefix}_observer.c", fill_template(template, prefix))
    return write_files(files), data


def write_files(files: dict[str, tuple[Path, str]]) -> dict[str, Path]:
    """Write each ``(path, text)``; the paths by key."""
    for path, text in files.values():
        path.write_text(text)
    return {key: path for key, (path, _) in files.items()}
