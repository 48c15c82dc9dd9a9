"""Exact zero-order-hold sampling of a continuous LTI plant with input and output delays of any length.

The plant is ``dx/dt = A x(t) + B u(t - tau_u) + Bv v(t)``, ``z(t) = C x(t) + D u(t - tau_u) + Dv v(t)``, and the
measured output is ``y_i(t) = z_i(t - tau_y_i)``. ``u`` and ``v`` are held constant over each sample
(``u(t) = u[k]`` for ``k dt <= t < (k+1) dt``); each input ``j`` has its own delay ``tau_u_j = d_j dt + f_j``
and each output its own ``tau_y_i = e_i dt + g_i`` (whole samples ``d, e``; fractions ``0 <= f, g < dt``).

Input delay. Over ``[k dt, (k+1) dt)`` input ``j`` acts as ``u_j[k-d_j-1]`` until ``k dt + f_j``, then as
``u_j[k-d_j]``, so, with ``Gamma(s) = int_0^s expm(A r) dr``,
``x[k+1] = expm(A dt) x[k] + sum_j (Gamma1_j u_j[k-d_j-1] + Gamma0_j u_j[k-d_j]) + Gamma(dt) Bv v[k]``,
``Gamma0_j = Gamma(dt - f_j) b_j`` and ``Gamma1_j = expm(A (dt - f_j)) Gamma(f_j) b_j`` (``Gamma1_j = 0`` when
``f_j = 0``). The past inputs ``u_j[k-1] .. u_j[k-L_j]`` (``L_j = d_j + [f_j > 0]``) are states.

Output delay. ``y_i[k] = z_i(k dt - tau_y_i) = w_i[k - M_i]`` with ``w_i[m] = z_i(m dt + s_i)``, ``s_i = dt - g_i``
if ``g_i > 0`` (then ``M_i = e_i + 1``), else ``s_i = 0`` (``M_i = e_i``). ``w_i[m]`` is exact and linear in the
state, the queued and the current input and ``v[m]``: ``x(m dt + s)`` follows from the same piecewise-constant
input over ``[m dt, m dt + s]``. The values ``w_i[k-1] .. w_i[k-M_i]`` are states (the last is ``y_i[k]``); so
the sampled model gives ``y[k]`` equal to the delayed continuous output at every sample, with no approximation.

State order: ``x``, then the queued inputs (oldest lag first, then by input, as ``with_input_delay``; named
``u1(t-2)``), then the queued outputs (oldest first; ``y1(t-1.6)`` holds ``z_1`` at 1.6 samples ago).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._validate import as_vector
from ..errors import InvalidParameterError

__all__ = ["delayed_zoh", "split_delays"]

FloatArray = NDArray[np.float64]
_WHOLE_RTOL = 1e-9  # a delay within this fraction of a sample of a whole number of samples is whole


def split_delays(value: Any, name: str, size: int, label: str, dt: float, owner: str
                 ) -> tuple[NDArray[np.intp], FloatArray]:
    """Delays in seconds (a scalar or one per signal, >= 0) as whole samples ``d`` and fractions ``f``."""
    tau = as_vector(value, name, owner=owner, size=size, label=label)
    if np.any(tau < 0):
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner} must be delays in seconds >= 0; got {tau.tolist()}.")
    q = tau / dt
    nearest = np.round(q)
    whole = np.abs(q - nearest) <= _WHOLE_RTOL * np.maximum(1.0, q)
    d = np.where(whole, nearest, np.floor(q)).astype(np.intp)
    f = np.where(whole, 0.0, tau - d * dt)
    return d, np.clip(f, 0.0, dt)


class _Sampler:
    """``expm(A s)`` and ``Gamma(s)`` for the plant's ``A``, cached per ``s``."""

    def __init__(self, A: FloatArray, owner: str) -> None:
        self.A, self.owner = A, owner
        self.cache: dict[float, tuple[FloatArray, FloatArray]] = {}

    def __call__(self, s: float) -> tuple[FloatArray, FloatArray]:
        if s not in self.cache:
            n = self.A.shape[0]
            block = np.zeros((2 * n, 2 * n))
            block[:n, :n], block[:n, n:] = self.A, np.eye(n)
            with np.errstate(over="ignore", invalid="ignore"):
                E = scipy.linalg.expm(block * s)
            if not np.all(np.isfinite(E)):
                raise InvalidParameterError(
                    f"The ZOH discretisation in {self.owner} overflowed (expm(A s) is not finite) at s={s:g}; "
                    "use a smaller dt or check A.")
            self.cache[s] = (E[:n, :n], E[:n, n:])
        return self.cache[s]


def delayed_zoh(A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray, Bv: FloatArray, Dv: FloatArray,
                dt: float, input_delay: tuple[NDArray[np.intp], FloatArray],
                output_delay: tuple[NDArray[np.intp], FloatArray], names: dict[str, tuple[str, ...]], owner: str
                ) -> tuple[tuple[FloatArray, ...], dict[str, tuple[str, ...]]]:
    """The exact sampled model (see the module docstring) and its names (queue states appended to ``x``)."""
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    d, f = input_delay
    e, g = output_delay
    gamma = _Sampler(A, owner)
    lags = d + (f > 0)
    slots = [(j, lag) for lag in range(int(lags.max(initial=0)), 0, -1) for j in range(nu) if lags[j] >= lag]
    index = {key: nx + k for k, key in enumerate(slots)}
    n1 = nx + len(slots)

    def at(s: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``x(m dt + s)`` (rows ``X, U`` over the input-delayed state and the current input), and ``z(m dt + s)``
        (rows ``Cz, Dz`` and ``Dvz`` over ``v[m]``), for ``0 <= s <= dt``."""
        Phi, Gs = gamma(s)
        X, U = np.zeros((nx, n1)), np.zeros((nx, nu))
        Cz, Dz = np.zeros((ny, n1)), np.zeros((ny, nu))
        X[:, :nx] = Phi
        for j in range(nu):
            b = B[:, j]
            if f[j] == 0.0:  # u_j[m-d_j] over the whole sample
                old, new, held_old = np.zeros(nx), Gs @ b, False
            elif s <= f[j]:  # still u_j[m-d_j-1] at m dt + s (and at s == f_j the switch has happened)
                old, new, held_old = Gs @ b, np.zeros(nx), s < f[j]
            else:  # u_j[m-d_j-1] for f_j, then u_j[m-d_j] for s - f_j
                Pr, Gr = gamma(s - float(f[j]))
                old, new, held_old = Pr @ gamma(float(f[j]))[1] @ b, Gr @ b, False
            for lag, column, feed in ((int(d[j]) + 1, old, held_old), (int(d[j]), new, not held_old)):
                if lag == int(d[j]) + 1 and f[j] == 0.0:
                    continue  # no such queue entry
                X_, Z_, k = (U, Dz, j) if lag == 0 else (X, Cz, index[(j, lag)])
                X_[:, k] += column
                if feed:
                    Z_[:, k] += D[:, j]
        return X, U, Cz + C @ X, Dz + C @ U, C @ Gs @ Bv + Dv

    # the input-delayed system: x, then the queued inputs
    A1, B1, Bv1 = np.zeros((n1, n1)), np.zeros((n1, nu)), np.zeros((n1, Bv.shape[1]))
    A1[:nx], B1[:nx], _, _, _ = at(dt)
    Bv1[:nx] = gamma(dt)[1] @ Bv
    for j, lag in slots:
        if lag == 1:
            B1[index[(j, 1)], j] = 1.0
        else:
            A1[index[(j, lag)], index[(j, lag - 1)]] = 1.0

    # the output queues
    depth = e + (g > 0)
    queue = [(i, lag) for lag in range(int(depth.max(initial=0)), 0, -1) for i in range(ny) if depth[i] >= lag]
    where = {key: n1 + k for k, key in enumerate(queue)}
    n = n1 + len(queue)
    Af, Bf, Bvf = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((n, Bv.shape[1]))
    Cf, Df, Dvf = np.zeros((ny, n)), np.zeros((ny, nu)), np.zeros((ny, Bv.shape[1]))
    Af[:n1, :n1], Bf[:n1], Bvf[:n1] = A1, B1, Bv1
    offsets = np.where(g > 0, dt - g, 0.0)
    for i in range(ny):
        _, _, Cz, Dz, Dvz = at(float(offsets[i]))
        if depth[i] == 0:
            Cf[i, :n1], Df[i], Dvf[i] = Cz[i], Dz[i], Dvz[i]
            continue
        first = where[(i, 1)]
        Af[first, :n1], Bf[first], Bvf[first] = Cz[i], Dz[i], Dvz[i]
        for lag in range(2, int(depth[i]) + 1):
            Af[where[(i, lag)], where[(i, lag - 1)]] = 1.0
        Cf[i, where[(i, int(depth[i]))]] = 1.0

    labels = dict(names)
    labels["x"] = (names["x"] + tuple(f"{names['u'][j]}(t-{lag})" for j, lag in slots)
                   + tuple(f"{names['y'][i]}(t-{round(lag - offsets[i] / dt, 9):g})" for i, lag in queue))
    return (Af, Bf, Cf, Df, Bvf, Dvf), labels

