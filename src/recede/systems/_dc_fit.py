"""DC models fitted to data: polynomials split by an SDP, and difference-of-convex neural networks.

PolynomialDC      ``f_j = g_j - h_j`` with polynomial ``g_j, h_j`` (monomials of the scaled input)
fit_dc_polynomial least-squares polynomial fit of samples, then ``dc_split``
dc_split          the SDP: maximise sigma with Hess(g) - sigma I and Hess(g - f) - sigma I sums of squares
DCNetwork         ReLU network with non-negative hidden-to-hidden weights and a free last layer
fit_dc_network    trains a DCNetwork by L-BFGS-B (bounds keep the weights non-negative)

The input is scaled to ``s = (z - center) / scale`` (``domain`` gives the box the data live in);
convexity in ``s`` is convexity in ``z``. cvxpy (with Clarabel) is imported only inside ``dc_split``.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import scipy.optimize
import scipy.sparse as sp
from numpy.typing import NDArray

from .._validate import as_float, as_int, as_matrix, as_vector, checked_keywords, describe
from ..errors import BackendNotInstalledError, DimensionError, InvalidParameterError, SolverError
from ._dc import DCModelBase

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["PolynomialDC", "fit_dc_polynomial", "dc_split", "DCNetwork", "fit_dc_network", "monomials"]


def monomials(n: int, degree: int) -> IntArray:
    """Exponents (M, n) of every monomial in n variables of total degree <= degree, graded order."""
    rows = [e for d in range(degree + 1) for e in _of_degree(n, d)]
    return np.asarray(rows, dtype=np.intp).reshape(-1, n)


def _of_degree(n: int, d: int) -> list[tuple[int, ...]]:
    out = []
    for combo in itertools.combinations_with_replacement(range(n), d):
        e = [0] * n
        for i in combo:
            e[i] += 1
        out.append(tuple(e))
    return sorted(out, reverse=True)


def _basis(S: FloatArray, E: IntArray) -> FloatArray:
    """Monomials of the rows of S: (m, M)."""
    return np.prod(S[:, None, :] ** E[None, :, :], axis=2)


def _basis_gradient(S: FloatArray, E: IntArray) -> FloatArray:
    """d monomial / d s: (m, M, n)."""
    m, n = S.shape
    out = np.empty((m, E.shape[0], n))
    for i in range(n):
        Ei = E.copy()
        Ei[:, i] = np.maximum(Ei[:, i] - 1, 0)
        out[:, :, i] = E[:, i][None, :] * _basis(S, Ei)
    return out


def _domain(domain: Any, Z: FloatArray | None, n: int, owner: str) -> tuple[FloatArray, FloatArray]:
    if domain is None:
        if Z is None:
            return np.zeros(n), np.ones(n)
        lo, hi = Z.min(axis=0), Z.max(axis=0)
    else:
        pair = tuple(domain)
        if len(pair) != 2:
            raise InvalidParameterError(f"The 'domain' parameter of {owner} must be a pair (lo, hi); got "
                                        f"{describe(domain)}.")
        lo = as_vector(pair[0], "domain lo", owner=owner, size=n, label="n_inputs")
        hi = as_vector(pair[1], "domain hi", owner=owner, size=n, label="n_inputs")
    if np.any(hi <= lo):
        raise InvalidParameterError(f"The 'domain' of {owner} must have hi > lo in every input; got lo={lo}, "
                                    f"hi={hi}.")
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


class PolynomialDC(DCModelBase):
    """Polynomials ``g_j, h_j`` (convex) of the scaled input ``s = (z - center) / scale``; ``f = g - h``.

    Attributes
    ----------
    exponents : ndarray (M, n_inputs)
        Monomial exponents.
    coef_g, coef_h : ndarray (n_outputs, M)
        Coefficients of g and h; ``coef_f = coef_g - coef_h`` is the fitted polynomial.
    center, scale : ndarray (n_inputs,)
        The input scaling.
    margin : ndarray (n_outputs,)
        The SDP's sigma: both Hessians (in s) are at least ``margin * I`` (as SOS matrices).
    """

    __slots__ = ("exponents", "coef_g", "coef_h", "center", "scale", "margin")
    exponents: IntArray
    coef_g: FloatArray
    coef_h: FloatArray
    center: FloatArray
    scale: FloatArray
    margin: FloatArray

    def __init__(self, exponents: Any, coef_g: Any, coef_h: Any, *, center: Any = None, scale: Any = None,
                 margin: Any = None) -> None:
        owner = "PolynomialDC"
        E = np.asarray(exponents, dtype=np.intp)
        if E.ndim != 2 or np.any(E < 0):
            raise InvalidParameterError(f"The 'exponents' of {owner} must be an (M, n) array of non-negative ints; "
                                        f"got {describe(exponents)}.")
        M, n = E.shape
        G = as_matrix(coef_g, "coef_g", owner=owner, shape=(None, M), labels=("n_outputs", "M"))
        H = as_matrix(coef_h, "coef_h", owner=owner, shape=G.shape, labels=("n_outputs", "M"))
        c = np.zeros(n) if center is None else as_vector(center, "center", owner=owner, size=n)
        s = np.ones(n) if scale is None else as_vector(scale, "scale", owner=owner, size=n)
        if np.any(s <= 0):
            raise InvalidParameterError(f"The 'scale' of {owner} must be positive; got {s}.")
        mg = np.zeros(G.shape[0]) if margin is None else as_vector(margin, "margin", owner=owner, size=G.shape[0])
        self._set(exponents=E, coef_g=G, coef_h=H, center=c, scale=s, margin=mg, n_inputs=n,
                  n_outputs=G.shape[0])

    @property
    def coef_f(self) -> FloatArray:
        """Coefficients of the fitted polynomial ``f = g - h``."""
        return np.asarray(self.coef_g - self.coef_h)

    @property
    def degree(self) -> int:
        """Total degree."""
        return int(self.exponents.sum(axis=1).max())

    def _s(self, Z: FloatArray) -> FloatArray:
        return (Z - self.center) / self.scale

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        S = self._s(Z)
        Y = _basis(S, self.exponents)
        dY = _basis_gradient(S, self.exponents) / self.scale[None, None, :]
        return (Y @ self.coef_g.T, Y @ self.coef_h.T, np.einsum("jM,mMi->mji", self.coef_g, dY),
                np.einsum("jM,mMi->mji", self.coef_h, dY))

    def _g(self, Z: FloatArray) -> FloatArray:
        return _basis(self._s(Z), self.exponents) @ self.coef_g.T

    def _h(self, Z: FloatArray) -> FloatArray:
        return _basis(self._s(Z), self.exponents) @ self.coef_h.T

    def hessians(self, z: Any) -> tuple[FloatArray, FloatArray]:
        """Hessians of g and h at a point z: two arrays (n_outputs, n_inputs, n_inputs)."""
        s = self._s(np.asarray(z, dtype=np.float64).reshape(1, -1))
        n = self.n_inputs
        D = np.empty((self.exponents.shape[0], n, n))
        for i in range(n):
            for j in range(n):
                E = self.exponents.copy()
                k = E[:, i] * (E[:, j] - (i == j))
                E[:, i] -= 1
                E[:, j] -= 1
                E = np.maximum(E, 0)
                D[:, i, j] = k * _basis(s, E)[0] / (self.scale[i] * self.scale[j])
        return np.einsum("jM,Mab->jab", self.coef_g, D), np.einsum("jM,Mab->jab", self.coef_h, D)

    def __repr__(self) -> str:
        return (f"PolynomialDC(n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, degree={self.degree}, "
                f"monomials={self.exponents.shape[0]}, margin={np.array2string(self.margin, precision=3)})")


def _import_cvxpy() -> Any:
    try:
        import cvxpy
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise BackendNotInstalledError(
            "dc_split solves a semidefinite program with cvxpy and Clarabel, which are not installed; "
            "install them with: pip install 'recede[design]'  (or pip install cvxpy clarabel).") from exc
    if "CLARABEL" not in cvxpy.installed_solvers():  # pragma: no cover
        raise BackendNotInstalledError("dc_split needs the Clarabel SDP solver for cvxpy: pip install clarabel.")
    return cvxpy


def _hessian_maps(E: IntArray) -> tuple[sp.csr_matrix, IntArray, list[tuple[int, int]]]:
    """Linear map coefficients -> Hessian-entry coefficients, for the entries (i <= j) of the Hessian.

    Rows are (pair, monomial of degree <= D - 2); returns the map, that basis and the pairs.
    """
    M, n = E.shape
    D = int(E.sum(axis=1).max())
    low = monomials(n, max(D - 2, 0))
    index = {tuple(e): k for k, e in enumerate(low)}
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    rows, cols, vals = [], [], []
    for p, (i, j) in enumerate(pairs):
        for a in range(M):
            e = E[a].copy()
            k = e[i] * (e[j] - (i == j))
            if k == 0:
                continue
            e[i] -= 1
            e[j] -= 1
            rows.append(p * low.shape[0] + index[tuple(e)])
            cols.append(a)
            vals.append(float(k))
    H = sp.csr_matrix((vals, (rows, cols)), shape=(len(pairs) * low.shape[0], M))
    return H, low, pairs


def _gram_map(n: int, low: IntArray, half: IntArray, pairs: list[tuple[int, int]]) -> sp.csr_matrix:
    """Linear map vec(Q) (column-major, Q of size n*|half|) -> Hessian-entry coefficients of Y' Q Y,
    ``Y = I_n kron half(s)``, in the rows of ``_hessian_maps``."""
    index = {tuple(e): k for k, e in enumerate(low)}
    m = half.shape[0]
    size = n * m
    rows, cols = [], []
    for p, (i, j) in enumerate(pairs):
        for a in range(m):
            for b in range(m):
                e = tuple(half[a] + half[b])
                r = p * low.shape[0] + index[e]
                q_row, q_col = i * m + a, j * m + b
                rows.append(r)
                cols.append(q_row + q_col * size)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(pairs) * low.shape[0], size * size))


@checked_keywords
def dc_split(exponents: Any, coef_f: Any, *, slack: float = 0.1, center: Any = None,
             scale: Any = None) -> PolynomialDC:
    """Split polynomials into differences of SOS-convex polynomials by semidefinite programming.

    For each output, with ``f`` the given polynomial (degree D, even) of the scaled input ``s``, the
    Hessians are written as SOS matrices ``Hess(p)(s) - sigma I = Y(s)' Q Y(s)``, ``Q >= 0``,
    ``Y = I_n kron m(s)``, ``m`` the monomials of degree <= (D - 2) / 2. Stage 1 finds the least total
    curvature ``t* = min tr(Q_g) + tr(Q_h)`` with ``sigma = 0``; stage 2 is the notes' SDP,
    ``maximise sigma s.t. Hess(g) - sigma I, Hess(g - f) - sigma I SOS``, bounded by the curvature
    budget ``tr(Q_g) + tr(Q_h) + 2 n sigma <= (1 + slack) t*`` (the traces of the two Hessians' full
    Gram matrices; without a bound sigma grows without limit, since any convex quadratic may be added
    to both parts). So sigma is the uniform convexity bought with a ``slack`` share of extra curvature. The affine part of f stays in g. Clarabel via cvxpy.

    Parameters
    ----------
    exponents : array_like (M, n)
        Monomials (every monomial of degree <= D should be present, e.g. ``monomials(n, D)``).
    coef_f : array_like (n_outputs, M)
        Coefficients of the polynomials to split.
    slack : float, default 0.1
        Relative curvature budget of stage 2.
    center, scale : array_like (n,), optional
        The input scaling the coefficients refer to (stored in the result).

    Returns
    -------
    PolynomialDC
        ``g - h`` equals f exactly (``coef_g - coef_h = coef_f``, up to Clarabel's accuracy on the
        free coefficients, which are then projected); ``margin`` holds each output's sigma.

    Raises
    ------
    SolverError
        If Clarabel does not solve an SDP.
    """
    owner = "dc_split"
    cp = _import_cvxpy()
    E = np.asarray(exponents, dtype=np.intp)
    M, n = E.shape
    F = as_matrix(coef_f, "coef_f", owner=owner, shape=(None, M), labels=("n_outputs", "M"))
    slack = as_float(slack, "slack", owner=owner, minimum=0.0)
    D = int(E.sum(axis=1).max())
    if D % 2:
        D += 1
    Hmap, low, pairs = _hessian_maps(E)
    half = monomials(n, max((D - 2) // 2, 0))
    Gmap = _gram_map(n, low, half, pairs)
    size = n * half.shape[0]
    ident = np.zeros(Hmap.shape[0])  # Hessian-coefficient vector of sigma I
    for p, (i, j) in enumerate(pairs):
        if i == j:
            ident[p * low.shape[0] + 0] = 1.0  # the constant monomial is first in graded order
    affine = E.sum(axis=1) <= 1
    coef_g = np.zeros_like(F)
    margins = np.zeros(F.shape[0])
    for out in range(F.shape[0]):
        f = F[out]
        cg = cp.Variable(M)
        sigma = cp.Variable()
        Qg = cp.Variable((size, size), PSD=True)
        Qh = cp.Variable((size, size), PSD=True)
        base = [Gmap @ cp.vec(Qg, order="F") == Hmap @ cg - sigma * ident,
                Gmap @ cp.vec(Qh, order="F") == Hmap @ (cg - f) - sigma * ident,
                cg[np.flatnonzero(affine)] == f[affine]]
        trace = cp.trace(Qg) + cp.trace(Qh)
        stage1 = cp.Problem(cp.Minimize(trace), base + [sigma == 0])
        stage1.solve(solver="CLARABEL")
        if stage1.status not in ("optimal", "optimal_inaccurate"):
            raise SolverError(f"{owner}: the least-curvature SDP of output {out} ended with status {stage1.status}.")
        budget = (1.0 + slack) * float(stage1.value) + 1e-9
        # sigma I is part of each Hessian's Gram matrix (n constant diagonal entries per part)
        stage2 = cp.Problem(cp.Maximize(sigma), base + [trace + 2 * n * sigma <= budget])
        stage2.solve(solver="CLARABEL")
        if stage2.status not in ("optimal", "optimal_inaccurate"):
            raise SolverError(f"{owner}: the max-sigma SDP of output {out} ended with status {stage2.status}.")
        coef_g[out] = np.asarray(cg.value, dtype=np.float64)
        margins[out] = float(sigma.value)
    return PolynomialDC(E, coef_g, coef_g - F, center=center, scale=scale, margin=margins)


@checked_keywords
def fit_dc_polynomial(Z: Any, Y: Any, degree: int = 4, *, domain: Any = None, ridge: float = 0.0,
                      slack: float = 0.1) -> PolynomialDC:
    """Fit polynomials of total degree ``degree`` to samples by least squares, then split them (dc_split).

    Parameters
    ----------
    Z : array_like (m, n_inputs)
        Sample inputs.
    Y : array_like (m, n_outputs) or (m,)
        Sample outputs.
    degree : int, default 4
        Total degree D (even; an odd degree is raised by one for the SOS Gram basis).
    domain : (lo, hi), optional
        Box used for the input scaling; default the samples' bounding box.
    ridge : float, default 0
        Tikhonov weight on the coefficients (in scaled units).
    slack : float, default 0.1
        Passed to :func:`dc_split`.

    Returns
    -------
    PolynomialDC
    """
    owner = "fit_dc_polynomial"
    Zm = as_matrix(Z, "Z", owner=owner)
    Ya = np.asarray(Y, dtype=np.float64)
    Ym = Ya.reshape(-1, 1) if Ya.ndim == 1 else as_matrix(Ya, "Y", owner=owner)
    if Ym.shape[0] != Zm.shape[0]:
        raise DimensionError(f"Z and Y of {owner} must have the same number of rows; got {Zm.shape[0]} and "
                             f"{Ym.shape[0]}.")
    D = as_int(degree, "degree", owner=owner, minimum=2)
    ridge = as_float(ridge, "ridge", owner=owner, minimum=0.0)
    center, scale = _domain(domain, Zm, Zm.shape[1], owner)
    E = monomials(Zm.shape[1], D + (D % 2))
    if E.shape[0] > Zm.shape[0] and ridge == 0.0:
        raise InvalidParameterError(f"{owner}: {E.shape[0]} monomials need at least as many samples (or ridge > 0); "
                                    f"got {Zm.shape[0]}.")
    Phi = _basis((Zm - center) / scale, E)
    A = Phi.T @ Phi + ridge * np.eye(E.shape[0])
    coef = np.linalg.solve(A, Phi.T @ Ym).T
    return dc_split(E, coef, slack=slack, center=center, scale=scale)


class DCNetwork(DCModelBase):
    """A DC ReLU network of the scaled input ``s = (z - center) / scale`` (the notes' DCNN).

    ``z_1 = relu(Phi_0 s + b_0)``, ``z_{l+1} = relu(Theta_l z_l + Phi_l s + b_l)`` (l = 1..L-2, every
    ``Theta_l >= 0``), output ``y = out_scale * (Theta_L z_L + Phi_L s + b_L) + out_center`` with
    ``Theta_L`` free. Each ``z_l`` is convex in s (non-negative sums of convex functions through a
    convex non-decreasing ReLU), so ``g = out_scale * (Theta_L^+ z_L + Phi_L s + b_L) + out_center``
    and ``h = out_scale * Theta_L^- z_L``.

    Attributes
    ----------
    Phi : tuple of ndarray
        Input (skip) weights of every layer, the last one included.
    Theta : tuple of ndarray
        Hidden-to-hidden weights ``Theta_1..Theta_L`` (all but the last non-negative).
    b : tuple of ndarray
        Biases.
    """

    __slots__ = ("Phi", "Theta", "b", "center", "scale", "out_center", "out_scale", "loss")
    Phi: tuple[FloatArray, ...]
    Theta: tuple[FloatArray, ...]
    b: tuple[FloatArray, ...]
    center: FloatArray
    scale: FloatArray
    out_center: FloatArray
    out_scale: FloatArray
    loss: float

    def __init__(self, Phi: Any, Theta: Any, b: Any, *, center: Any = None, scale: Any = None,
                 out_center: Any = None, out_scale: Any = None, loss: float = float("nan")) -> None:
        owner = "DCNetwork"
        Phi_ = tuple(np.array(P, dtype=np.float64) for P in Phi)
        Theta_ = tuple(np.array(T, dtype=np.float64) for T in Theta)
        b_ = tuple(np.array(v, dtype=np.float64).reshape(-1) for v in b)
        if len(Phi_) < 2 or len(Theta_) != len(Phi_) - 1 or len(b_) != len(Phi_):
            raise InvalidParameterError(
                f"{owner} needs L >= 2 layers: len(Phi) = len(b) = L and len(Theta) = L - 1; got "
                f"{len(Phi_)}, {len(b_)}, {len(Theta_)}.")
        n = Phi_[0].shape[1]
        for T in Theta_[:-1]:
            if np.any(T < 0):
                raise InvalidParameterError(f"The hidden-to-hidden weights of {owner} must be non-negative; "
                                            f"min is {T.min():.3g}.")
        for ell, P in enumerate(Phi_):
            if P.ndim != 2 or P.shape[1] != n or b_[ell].shape[0] != P.shape[0]:
                raise DimensionError(f"Phi[{ell}] / b[{ell}] of {owner} have inconsistent shapes {P.shape}, "
                                     f"{b_[ell].shape}.")
            if ell >= 1 and Theta_[ell - 1].shape != (P.shape[0], Phi_[ell - 1].shape[0]):
                raise DimensionError(f"Theta[{ell - 1}] of {owner} must have shape "
                                     f"({P.shape[0]}, {Phi_[ell - 1].shape[0]}); got {Theta_[ell - 1].shape}.")
        n_out = Phi_[-1].shape[0]
        c = np.zeros(n) if center is None else as_vector(center, "center", owner=owner, size=n)
        s = np.ones(n) if scale is None else as_vector(scale, "scale", owner=owner, size=n)
        oc = np.zeros(n_out) if out_center is None else as_vector(out_center, "out_center", owner=owner, size=n_out)
        os_ = np.ones(n_out) if out_scale is None else as_vector(out_scale, "out_scale", owner=owner, size=n_out)
        if np.any(s <= 0) or np.any(os_ <= 0):
            raise InvalidParameterError(f"The scales of {owner} must be positive.")
        for arr in (*Phi_, *Theta_, *b_):
            arr.flags.writeable = False
        self._set(Phi=Phi_, Theta=Theta_, b=b_, center=c, scale=s, out_center=oc, out_scale=os_, loss=float(loss),
                  n_inputs=n, n_outputs=n_out)

    def _forward(self, S: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Last hidden layer z_L (m, n_L) and its Jacobian in s (m, n_L, n)."""
        pre = S @ self.Phi[0].T + self.b[0]
        z = np.maximum(pre, 0.0)
        J = (pre > 0)[:, :, None] * self.Phi[0][None, :, :]
        for ell in range(1, len(self.Phi) - 1):
            T = self.Theta[ell - 1]
            pre = z @ T.T + S @ self.Phi[ell].T + self.b[ell]
            J = (pre > 0)[:, :, None] * (np.einsum("ij,mjk->mik", T, J) + self.Phi[ell][None, :, :])
            z = np.maximum(pre, 0.0)
        return z, J

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        S = (Z - self.center) / self.scale
        z, J = self._forward(S)
        T = self.Theta[-1]
        Tp, Tm = np.maximum(T, 0.0), np.maximum(-T, 0.0)
        k = self.out_scale
        g = (z @ Tp.T + S @ self.Phi[-1].T + self.b[-1]) * k + self.out_center
        h = (z @ Tm.T) * k
        jg = (np.einsum("ij,mjk->mik", Tp, J) + self.Phi[-1][None, :, :]) * k[None, :, None] / self.scale
        jh = np.einsum("ij,mjk->mik", Tm, J) * k[None, :, None] / self.scale
        return g, h, jg, jh

    def __repr__(self) -> str:
        widths = [P.shape[0] for P in self.Phi[:-1]]
        return (f"DCNetwork(n_inputs={self.n_inputs}, hidden={widths}, n_outputs={self.n_outputs}, "
                f"loss={self.loss:.3g})")


def _unpack(theta: FloatArray, shapes: list[tuple[int, ...]]) -> list[FloatArray]:
    out, k = [], 0
    for shp in shapes:
        size = int(np.prod(shp))
        out.append(theta[k:k + size].reshape(shp))
        k += size
    return out


@checked_keywords
def fit_dc_network(Z: Any, Y: Any, hidden: Any = (16, 16), *, domain: Any = None, seed: int = 0,
                   max_iterations: int = 2000, l2: float = 0.0) -> DCNetwork:
    """Train a :class:`DCNetwork` on samples by least squares with L-BFGS-B (scipy.optimize).

    Inputs are scaled to [-1, 1] on ``domain`` and outputs standardised; the hidden-to-hidden weights
    get bounds ``[0, inf)``, everything else is free. Gradients by backpropagation in NumPy.

    Parameters
    ----------
    Z : array_like (m, n_inputs)
    Y : array_like (m, n_outputs) or (m,)
    hidden : sequence of int, default (16, 16)
        Widths of the hidden layers (at least one).
    domain : (lo, hi), optional
        Input scaling box; default the samples' bounding box.
    seed : int, default 0
        Seed of the initial weights.
    max_iterations : int, default 2000
        L-BFGS-B iteration limit.
    l2 : float, default 0
        Weight decay on all weights (in scaled units).

    Returns
    -------
    DCNetwork
        ``loss`` is the final mean squared error in the original output units.
    """
    owner = "fit_dc_network"
    Zm = as_matrix(Z, "Z", owner=owner)
    Ya = np.asarray(Y, dtype=np.float64)
    Ym = Ya.reshape(-1, 1) if Ya.ndim == 1 else as_matrix(Ya, "Y", owner=owner)
    if Ym.shape[0] != Zm.shape[0]:
        raise DimensionError(f"Z and Y of {owner} must have the same number of rows.")
    widths = [as_int(w, "hidden", owner=owner, minimum=1) for w in hidden]
    if not widths:
        raise InvalidParameterError(f"The 'hidden' parameter of {owner} must list at least one layer width.")
    as_int(seed, "seed", owner=owner, minimum=0)
    iters = as_int(max_iterations, "max_iterations", owner=owner, minimum=1)
    l2 = as_float(l2, "l2", owner=owner, minimum=0.0)
    n, n_out = Zm.shape[1], Ym.shape[1]
    center, scale = _domain(domain, Zm, n, owner)
    S = (Zm - center) / scale
    oc, os_ = Ym.mean(axis=0), Ym.std(axis=0)
    os_ = np.where(os_ > 0, os_, 1.0)
    T = (Ym - oc) / os_
    sizes = widths + [n_out]
    shapes: list[tuple[int, ...]] = []
    lower: list[FloatArray] = []
    rng = np.random.default_rng(seed)
    init: list[FloatArray] = []
    for ell, width in enumerate(sizes):
        shapes.append((width, n))           # Phi_ell
        init.append(rng.normal(0.0, 1.0 / np.sqrt(n), (width, n)))
        lower.append(np.full(width * n, -np.inf))
        shapes.append((width,))             # b_ell
        init.append(rng.normal(0.0, 0.1, width))
        lower.append(np.full(width, -np.inf))
        if ell >= 1:
            shapes.append((width, sizes[ell - 1]))  # Theta_ell (non-negative unless last)
            free = ell == len(sizes) - 1
            init.append(np.abs(rng.normal(0.0, 1.0 / np.sqrt(sizes[ell - 1]), (width, sizes[ell - 1]))))
            lower.append(np.full(width * sizes[ell - 1], -np.inf if free else 0.0))
    x0 = np.concatenate([a.reshape(-1) for a in init])
    lo = np.concatenate(lower)
    bounds = list(zip(lo, np.full(lo.size, np.inf)))
    n_layers = len(sizes)

    def split(theta: FloatArray) -> tuple[list[FloatArray], list[FloatArray], list[FloatArray]]:
        parts = _unpack(theta, shapes)
        Phi, b, Th, k = [], [], [], 0
        for ell in range(n_layers):
            Phi.append(parts[k])
            b.append(parts[k + 1])
            k += 2
            if ell >= 1:
                Th.append(parts[k])
                k += 1
        return Phi, b, Th

    def loss_and_grad(theta: FloatArray) -> tuple[float, FloatArray]:
        Phi, b, Th = split(theta)
        zs, pres = [], []
        pre = S @ Phi[0].T + b[0]
        z = np.maximum(pre, 0.0)
        pres.append(pre)
        zs.append(z)
        for ell in range(1, n_layers - 1):
            pre = z @ Th[ell - 1].T + S @ Phi[ell].T + b[ell]
            z = np.maximum(pre, 0.0)
            pres.append(pre)
            zs.append(z)
        out = z @ Th[-1].T + S @ Phi[-1].T + b[-1]
        r = out - T
        loss = float(np.mean(r ** 2))
        gPhi = [np.zeros_like(P) for P in Phi]
        gb = [np.zeros_like(v) for v in b]
        gTh = [np.zeros_like(M) for M in Th]
        d = 2.0 * r / r.size
        gTh[-1] = d.T @ zs[-1]
        gPhi[-1] = d.T @ S
        gb[-1] = d.sum(axis=0)
        dz = d @ Th[-1]
        for ell in range(n_layers - 2, -1, -1):
            da = dz * (pres[ell] > 0)
            gPhi[ell] = da.T @ S
            gb[ell] = da.sum(axis=0)
            if ell >= 1:
                gTh[ell - 1] = da.T @ zs[ell - 1]
                dz = da @ Th[ell - 1]
        if l2:
            loss += l2 * float(sum(np.sum(P ** 2) for P in Phi) + sum(np.sum(M ** 2) for M in Th))
            gPhi = [g + 2 * l2 * P for g, P in zip(gPhi, Phi)]
            gTh = [g + 2 * l2 * M for g, M in zip(gTh, Th)]
        grads: list[FloatArray] = []
        for ell in range(n_layers):
            grads += [gPhi[ell].reshape(-1), gb[ell]]
            if ell >= 1:
                grads.append(gTh[ell - 1].reshape(-1))
        return loss, np.concatenate(grads)

    res = scipy.optimize.minimize(loss_and_grad, np.maximum(x0, lo), jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": iters, "maxfun": 4 * iters})
    Phi, b, Th = split(np.maximum(res.x, lo))
    net = DCNetwork(Phi, Th, b, center=center, scale=scale, out_center=oc, out_scale=os_)
    err = float(np.mean((net.value(Zm) - Ym) ** 2))
    return DCNetwork(Phi, Th, b, center=center, scale=scale, out_center=oc, out_scale=os_, loss=err)
