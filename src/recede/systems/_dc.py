"""Difference-of-convex (DC) models ``f = g - h`` with ``g`` and ``h`` convex, componentwise.

DCModel         the protocol DCTubeMPC relies on: ``convex(z)`` (g), ``concave(z)`` (h, the part that is
                subtracted: ``-h`` is concave), their Jacobians, the value ``f(z)`` and its Jacobian
DCCombination   ``sum_i w_i f_i`` of DC models, kept DC by splitting the signs of the weights
DCDynamics      ``x+ = A x + B u + c + E phi(S [x; u] + s)``: a DC model of the state update whose
                nonlinear part ``phi`` is a DC model of some inputs (an affine part is convex)
ParametricDC    ``f(z) + sum_i theta_i F_i(z)`` (the notes' ``f + F theta``) for set-membership adaptation
QuadraticOverLinear  ``(a'z + a0)^2 / (b'z + b0)``, convex: exact DC forms of ratios such as ``u X / (V0 + V)``
DCStack         outputs of several DC models (each at its own affine input) stacked

Every model takes a point ``z`` of shape ``(n_inputs,)`` (returning ``(n_outputs,)``; Jacobians
``(n_outputs, n_inputs)``) or a batch ``(m, n_inputs)`` (returning ``(m, n_outputs)``; Jacobians
``(m, n_outputs, n_inputs)``). The fitted models (polynomials split by SDP, DC neural networks) are in
``_dc_fit``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, slot_values
from .._validate import as_matrix, as_vector, describe
from ..errors import DimensionError, InvalidParameterError

FloatArray = NDArray[np.float64]

__all__ = ["DCModel", "DCModelBase", "DCCombination", "DCDynamics", "ParametricDC", "check_dc_model",
           "QuadraticOverLinear", "DCStack"]


@runtime_checkable
class DCModel(Protocol):
    """A vector function ``f = g - h`` of ``n_inputs`` variables, with every ``g_j`` and ``h_j`` convex."""

    n_inputs: int
    n_outputs: int

    def convex(self, z: Any) -> FloatArray:
        """``g(z)``."""
        ...

    def concave(self, z: Any) -> FloatArray:
        """``h(z)`` (convex; ``f = g - h``, so ``-h`` is the concave part)."""
        ...

    def convex_jacobian(self, z: Any) -> FloatArray:
        """Jacobian (a subgradient where g is not smooth) of ``g`` at ``z``."""
        ...

    def concave_jacobian(self, z: Any) -> FloatArray:
        """Jacobian (a subgradient where h is not smooth) of ``h`` at ``z``."""
        ...


def check_dc_model(model: Any, name: str, owner: str, n_inputs: int | None = None,
                   n_outputs: int | None = None) -> DCModel:
    """Raise unless ``model`` follows the DCModel protocol with the given sizes."""
    if not isinstance(model, DCModel):
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner} must be a DC model (convex, concave, convex_jacobian, "
            f"concave_jacobian, n_inputs, n_outputs); got {describe(model)}.")
    for attr, want in (("n_inputs", n_inputs), ("n_outputs", n_outputs)):
        if want is not None and int(getattr(model, attr)) != want:
            raise DimensionError(f"The '{name}' of {owner} must have {attr}={want}; got {getattr(model, attr)}.")
    return model


def _points(z: Any, n: int, owner: str) -> tuple[FloatArray, bool]:
    """``z`` as an (m, n) batch and whether it was a single point."""
    arr = np.asarray(z, dtype=np.float64)
    single = arr.ndim == 1
    if single:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise DimensionError(f"z of {owner} must have shape ({n},) or (m, {n}); got shape {np.shape(z)}.")
    return arr, single


class DCModelBase(Frozen):
    """Shared evaluation of a DC model from its batch methods ``_g, _h, _jg, _jh`` on (m, n) arrays.

    Immutable; pickled as its fields (the constructor is not re-run), ``replace`` rebuilds it.
    """

    __slots__ = ("n_inputs", "n_outputs")
    n_inputs: int
    n_outputs: int

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``g, h, Jg, Jh`` on the batch ``Z`` in one pass (every model provides it; ``_g``, ``_h``, ``_jg``,
        ``_jh`` pick one of them, and a model overrides those where one alone is cheaper)."""
        raise NotImplementedError  # pragma: no cover

    def _g(self, Z: FloatArray) -> FloatArray:
        return self._parts(Z)[0]

    def _h(self, Z: FloatArray) -> FloatArray:
        return self._parts(Z)[1]

    def _jg(self, Z: FloatArray) -> FloatArray:
        return self._parts(Z)[2]

    def _jh(self, Z: FloatArray) -> FloatArray:
        return self._parts(Z)[3]

    def _apply(self, z: Any, fn: Any) -> FloatArray:
        Z, single = _points(z, self.n_inputs, type(self).__name__)
        out = np.asarray(fn(Z), dtype=np.float64)
        return out[0] if single else out

    def convex(self, z: Any) -> FloatArray:
        """The convex part ``g(z)``: (n_outputs,) for a point, (m, n_outputs) for a batch."""
        return self._apply(z, self._g)

    def concave(self, z: Any) -> FloatArray:
        """The subtracted convex part ``h(z)`` (``f = g - h``; ``-h`` is concave)."""
        return self._apply(z, self._h)

    def convex_jacobian(self, z: Any) -> FloatArray:
        """Jacobian of ``g``: (n_outputs, n_inputs), or (m, n_outputs, n_inputs) for a batch."""
        return self._apply(z, self._jg)

    def concave_jacobian(self, z: Any) -> FloatArray:
        """Jacobian of ``h``."""
        return self._apply(z, self._jh)

    def value(self, z: Any) -> FloatArray:
        """``f(z) = g(z) - h(z)``."""
        return self._apply(z, lambda Z: self._g(Z) - self._h(Z))

    __call__ = value

    def jacobian(self, z: Any) -> FloatArray:
        """Jacobian of ``f``."""
        return self._apply(z, lambda Z: self._jg(Z) - self._jh(Z))

    def _portable_fields(self) -> dict[str, Any]:
        return slot_values(self)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_inputs={self.n_inputs}, n_outputs={self.n_outputs})"


def dc_parts(model: Any, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(g, h, Jg, Jh)`` of any DCModel on a batch of points ``Z`` (rows): the convex and concave parts and
    their Jacobians (one pass for recede's own models)."""
    if isinstance(model, DCModelBase):
        return model._parts(Z)
    return (np.asarray(model.convex(Z)), np.asarray(model.concave(Z)), np.asarray(model.convex_jacobian(Z)),
            np.asarray(model.concave_jacobian(Z)))


class DCCombination(DCModelBase):
    """``f = sum_i w_i f_i`` for DC models ``f_i`` of the same sizes and scalar weights ``w_i``.

    The split is ``g = sum (w_i^+ g_i + w_i^- h_i)``, ``h = sum (w_i^+ h_i + w_i^- g_i)`` with
    ``w^+ = max(w, 0)``, ``w^- = max(-w, 0)``, so both stay convex.
    """

    __slots__ = ("models", "weights")
    models: tuple[Any, ...]
    weights: FloatArray
    _fields = ("models", "weights")

    def __init__(self, models: Sequence[Any], weights: Any) -> None:
        owner = "DCCombination"
        models = tuple(models)
        if not models:
            raise InvalidParameterError(f"The 'models' parameter of {owner} must hold at least one DC model.")
        first = check_dc_model(models[0], "models[0]", owner)
        for i, m in enumerate(models[1:], 1):
            check_dc_model(m, f"models[{i}]", owner, first.n_inputs, first.n_outputs)
        w = as_vector(weights, "weights", owner=owner, size=len(models), label="len(models)")
        self._set(models=models, weights=w, n_inputs=int(first.n_inputs), n_outputs=int(first.n_outputs))

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        m, n, p = Z.shape[0], self.n_outputs, self.n_inputs
        g, h = np.zeros((m, n)), np.zeros((m, n))
        jg, jh = np.zeros((m, n, p)), np.zeros((m, n, p))
        for model, w in zip(self.models, self.weights):
            if w == 0.0:
                continue
            gi, hi, jgi, jhi = dc_parts(model, Z)
            if w > 0:
                g += w * gi
                h += w * hi
                jg += w * jgi
                jh += w * jhi
            else:
                g -= w * hi
                h -= w * gi
                jg -= w * jhi
                jh -= w * jgi
        return g, h, jg, jh


class DCDynamics(DCModelBase):
    """The state update ``x+ = A x + B u + c + E phi(S [x; u] + s)`` as a DC model of ``z = [x; u]``.

    ``phi`` is a DC model of ``S z + s`` (an affine precomposition keeps convexity); ``E`` mixes its
    outputs into the states with the signs split as in :class:`DCCombination`. The affine part goes
    into ``g``. Without ``phi`` the model is affine (``h = 0``).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    B : array_like, shape (nx, nu)
    phi : DCModel, optional
        The nonlinear part, ``phi.n_inputs`` = rows of ``S``.
    S : array_like, shape (phi.n_inputs, nx + nu), optional
        Selects phi's inputs from ``[x; u]``; default: all of them (the identity).
    E : array_like, shape (nx, phi.n_outputs), optional
        Default: the identity (phi has nx outputs).
    c, s : array_like, optional
        Constant offsets (nx,) and (phi.n_inputs,).
    """

    __slots__ = ("A", "B", "c", "phi", "S", "s", "E", "nx", "nu")
    A: FloatArray
    B: FloatArray
    c: FloatArray
    phi: Any
    S: FloatArray
    s: FloatArray
    E: FloatArray
    nx: int
    nu: int

    def __init__(self, A: Any, B: Any, *, phi: Any = None, S: Any = None, E: Any = None, c: Any = None,
                 s: Any = None) -> None:
        owner = "DCDynamics"
        A_ = as_matrix(A, "A", owner=owner)
        nx = A_.shape[0]
        A_ = as_matrix(A, "A", owner=owner, shape=(nx, nx), labels=("nx", "nx"))
        B_ = as_matrix(B, "B", owner=owner, shape=(nx, None), labels=("nx", "nu"))
        nu = B_.shape[1]
        c_ = np.zeros(nx) if c is None else as_vector(c, "c", owner=owner, size=nx, label="nx")
        if phi is None:
            S_, s_, E_ = np.zeros((0, nx + nu)), np.zeros(0), np.zeros((nx, 0))
        else:
            check_dc_model(phi, "phi", owner)
            S_ = (np.eye(nx + nu) if S is None else
                  as_matrix(S, "S", owner=owner, shape=(phi.n_inputs, nx + nu), labels=("phi.n_inputs", "nx+nu")))
            if S_.shape[0] != phi.n_inputs:
                raise DimensionError(f"phi of {owner} takes {phi.n_inputs} inputs but S gives {S_.shape[0]}.")
            s_ = np.zeros(phi.n_inputs) if s is None else as_vector(s, "s", owner=owner, size=phi.n_inputs)
            E_ = (np.eye(nx) if E is None else
                  as_matrix(E, "E", owner=owner, shape=(nx, phi.n_outputs), labels=("nx", "phi.n_outputs")))
            if E_.shape != (nx, phi.n_outputs):
                raise DimensionError(f"E of {owner} must have shape ({nx}, {phi.n_outputs}); got {E_.shape}.")
        self._set(A=A_, B=B_, c=c_, phi=phi, S=S_, s=s_, E=E_, nx=nx, nu=nu, n_inputs=nx + nu, n_outputs=nx)

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        nx = self.nx
        AB = np.hstack([self.A, self.B])
        g = Z @ AB.T + self.c
        jg = np.broadcast_to(AB, (Z.shape[0], nx, self.n_inputs)).copy()
        h = np.zeros((Z.shape[0], nx))
        jh = np.zeros_like(jg)
        if self.phi is not None:
            pg, ph, pjg, pjh = dc_parts(self.phi, Z @ self.S.T + self.s)
            Ep, Em = np.maximum(self.E, 0.0), np.maximum(-self.E, 0.0)
            g += pg @ Ep.T + ph @ Em.T
            h += ph @ Ep.T + pg @ Em.T
            # chain rule: d/dz phi(S z + s) = J_phi S
            jg += np.einsum("ij,mjk,kl->mil", Ep, pjg, self.S) + np.einsum("ij,mjk,kl->mil", Em, pjh, self.S)
            jh += np.einsum("ij,mjk,kl->mil", Ep, pjh, self.S) + np.einsum("ij,mjk,kl->mil", Em, pjg, self.S)
        return g, h, jg, jh

    def step(self, x: Any, u: Any) -> FloatArray:
        """``x+ = f(x, u)`` for one state (nx,) and input (nu,)."""
        return self.value(np.concatenate([np.asarray(x, dtype=np.float64).reshape(-1),
                                          np.asarray(u, dtype=np.float64).reshape(-1)]))

    def __repr__(self) -> str:
        return f"DCDynamics(nx={self.nx}, nu={self.nu}, phi={self.phi!r})"


class ParametricDC(Frozen):
    """``x+ = f(z) + F(z) theta`` with ``F(z) = [F_1(z), ..., F_p(z)]`` (columns), each a DC model.

    ``at(theta)`` is the DC model for one parameter value; ``regressor(z)`` is ``F(z)``, shape
    (n_outputs, p), for set-membership estimation (``x+ - f(z) = F(z) theta + w``).
    """

    __slots__ = ("nominal", "columns", "n_inputs", "n_outputs", "n_params")
    nominal: Any
    columns: tuple[Any, ...]
    n_inputs: int
    n_outputs: int
    n_params: int
    _immutable = "ParametricDC is immutable."
    _fields = ("nominal", "columns")

    def __init__(self, nominal: Any, columns: Sequence[Any]) -> None:
        owner = "ParametricDC"
        f = check_dc_model(nominal, "nominal", owner)
        cols = tuple(columns)
        if not cols:
            raise InvalidParameterError(f"The 'columns' parameter of {owner} must hold at least one DC model.")
        for i, Fi in enumerate(cols):
            check_dc_model(Fi, f"columns[{i}]", owner, f.n_inputs, f.n_outputs)
        for name, value in (("nominal", f), ("columns", cols), ("n_inputs", int(f.n_inputs)),
                            ("n_outputs", int(f.n_outputs)), ("n_params", len(cols))):
            object.__setattr__(self, name, value)

    def _portable_fields(self) -> dict[str, Any]:
        return slot_values(self)

    def at(self, theta: Any) -> DCCombination:
        """The DC model ``f + F theta`` at one parameter vector."""
        th = as_vector(theta, "theta", owner="ParametricDC.at", size=self.n_params, label="n_params")
        return DCCombination((self.nominal, *self.columns), np.concatenate([[1.0], th]))

    def regressor(self, z: Any) -> FloatArray:
        """``F(z)``: shape (n_outputs, n_params) for a point."""
        Z = np.asarray(z, dtype=np.float64).reshape(1, -1)
        return np.column_stack([np.asarray(Fi.convex(Z))[0] - np.asarray(Fi.concave(Z))[0] for Fi in self.columns])

    def value(self, z: Any, theta: Any) -> FloatArray:
        """``f(z) + F(z) theta`` at one point."""
        Z = np.asarray(z, dtype=np.float64).reshape(1, -1)
        base = np.asarray(self.nominal.convex(Z))[0] - np.asarray(self.nominal.concave(Z))[0]
        return np.asarray(base + self.regressor(z) @ np.asarray(theta, dtype=np.float64), dtype=np.float64)

    def __repr__(self) -> str:
        return f"ParametricDC(n_inputs={self.n_inputs}, n_outputs={self.n_outputs}, n_params={self.n_params})"


class QuadraticOverLinear(DCModelBase):
    """The convex function ``(a' z + a0)^2 / (b' z + b0)`` on ``b' z + b0 > 0`` (h = 0), one output.

    With :class:`DCCombination` it gives exact DC forms of ratios: ``u / (c + V) = ((u + 1)^2 - u^2 - 1) /
    (2 (c + V))`` and ``u X / (c + V) = ((u + X)^2 - (u - X)^2) / (4 (c + V))``.
    """

    __slots__ = ("a", "a0", "b", "b0")
    a: FloatArray
    a0: float
    b: FloatArray
    b0: float
    _fields = ("a", "a0", "b", "b0")

    def __init__(self, a: Any, a0: float, b: Any, b0: float) -> None:
        owner = "QuadraticOverLinear"
        a_ = as_vector(a, "a", owner=owner)
        b_ = as_vector(b, "b", owner=owner, size=a_.size)
        self._set(a=a_, a0=float(a0), b=b_, b0=float(b0), n_inputs=a_.size, n_outputs=1)

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        num = Z @ self.a + self.a0
        den = Z @ self.b + self.b0
        if np.any(den <= 0):
            raise InvalidParameterError(f"QuadraticOverLinear is evaluated where b'z + b0 = {den.min():.3g} <= 0.")
        g = (num ** 2 / den)[:, None]
        jg = (2 * num / den)[:, None, None] * self.a[None, None, :] - (num ** 2 / den ** 2)[:, None, None] * self.b
        return g, np.zeros_like(g), jg, np.zeros_like(jg)

    def _h(self, Z: FloatArray) -> FloatArray:
        return np.zeros((Z.shape[0], 1))

    def _jh(self, Z: FloatArray) -> FloatArray:
        return np.zeros((Z.shape[0], 1, self.n_inputs))


class DCStack(DCModelBase):
    """Outputs of several DC models stacked, each evaluated at its own affine input ``S_i z + s_i``.

    Parameters
    ----------
    models : sequence of DCModel
    inputs : sequence of (S, s) or None, optional
        Per model, the map from the stack's input z (``n_inputs`` wide); None means z itself.
    n_inputs : int
        Width of z.
    """

    __slots__ = ("models", "maps")
    models: tuple[Any, ...]
    maps: tuple[tuple[FloatArray, FloatArray], ...]

    def __init__(self, models: Sequence[Any], n_inputs: int, inputs: Sequence[Any] | None = None) -> None:
        owner = "DCStack"
        models = tuple(models)
        if not models:
            raise InvalidParameterError(f"The 'models' parameter of {owner} must hold at least one DC model.")
        maps = []
        for i, m in enumerate(models):
            check_dc_model(m, f"models[{i}]", owner)
            spec = None if inputs is None else inputs[i]
            if spec is None:
                S, s = np.eye(n_inputs), np.zeros(n_inputs)
            else:
                S = as_matrix(spec[0], f"inputs[{i}] S", owner=owner, shape=(m.n_inputs, n_inputs))
                s = as_vector(spec[1], f"inputs[{i}] s", owner=owner, size=m.n_inputs)
            if S.shape != (m.n_inputs, n_inputs):
                raise DimensionError(f"models[{i}] of {owner} takes {m.n_inputs} inputs; its map gives {S.shape}.")
            maps.append((S, s))
        self._set(models=models, maps=tuple(maps), n_inputs=int(n_inputs),
                  n_outputs=int(sum(m.n_outputs for m in models)))

    def _parts(self, Z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        parts = []
        for m, (S, s) in zip(self.models, self.maps):
            g, h, jg, jh = dc_parts(m, Z @ S.T + s)
            parts.append((g, h, jg @ S, jh @ S))
        return tuple(np.concatenate([p[i] for p in parts], axis=1) for i in range(4))  # type: ignore[return-value]
