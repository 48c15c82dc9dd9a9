"""The same LinearMPC solved in scaled units: better-conditioned QP, identical moves.

``scaled_mpc(mpc, x=, u=, y=)`` rebuilds ``mpc`` on ``recede.systems.scale(model, ...)`` with every
weight, bound, polytope, soft-constraint vector, target and terminal set carried over, so that the
scaled problem is the original one in new coordinates: ``U = Su U_s`` and the cost is unchanged.
The returned controller takes and returns physical units. In the condensed QP only the input
factors change the Hessian (``H_s = Su H Su``, Su block-diagonal over the horizon); state and output
factors change the constraint rows and the linear term.

``"auto"`` factors follow the notes (``y / y_max``): the largest finite bound magnitude of each
variable, 1 where a variable has no finite bound.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._frozen import view
from ..._controller import ConstraintSpec, Controller, CostTerms, Export, FailurePolicy, Step
from ..._validate import as_choice, as_factors, checked_keywords, describe
from ...errors import InvalidParameterError
from ...sets import Polytope
from ...systems import Scaling, scale
from .._constraints import Constraints
from .._weights import Weights
from ._linear import LinearMPC

FloatArray = NDArray[np.float64]

__all__ = ["ScaledMPC", "scaled_mpc"]

_OWNER = "scaled_mpc"


def _auto(bounds: tuple[FloatArray, FloatArray], polytope: Polytope | None) -> FloatArray:
    """Largest finite magnitude per entry, of the bounds or of the polytope's bounding box; 1 if none."""
    lo, hi = bounds
    if polytope is not None:  # the bounding box, one LP per side (offline)
        eye = np.eye(polytope.dim)
        hi = np.asarray(polytope.support(eye), dtype=np.float64)
        lo = -np.asarray(polytope.support(-eye), dtype=np.float64)
    mag = np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0.0), np.where(np.isfinite(hi), np.abs(hi), 0.0))
    return np.where(mag > 0.0, mag, 1.0)


def _factors(value: Any, name: str, res: Any, size: int) -> FloatArray:
    if isinstance(value, str):
        if value != "auto":
            raise InvalidParameterError(f"The '{name}' parameter of {_OWNER} must be 'auto', None or positive "
                                        f"factors; got {value!r}.")
        return _auto(res.bounds[name], res.polytopes.get(name))
    return as_factors(value, name, size, f"n{name}", _OWNER)


def _scaled_bounds(bounds: tuple[FloatArray, FloatArray], s: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    lo, hi = bounds
    if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return None
    return lo / s, hi / s


def _congruence(W: FloatArray, s: FloatArray) -> FloatArray:
    out: FloatArray = W * s[:, None] * s[None, :]
    return 0.5 * (out + out.T)


class _ScaledPredictor:
    """A Solution's lazy X and Y, mapped back to physical units."""

    __slots__ = ("inner", "factors")

    def __init__(self, inner: Any, factors: dict[str, FloatArray]) -> None:
        self.inner, self.factors = inner, factors

    def __call__(self, what: str) -> FloatArray:
        out: FloatArray = self.inner(what) * self.factors[what]
        out.flags.writeable = False
        return out


class ScaledMPC(Controller):
    """A LinearMPC solved in scaled units behind a physical-units interface.

    Parameters
    ----------
    mpc : LinearMPC
        The controller in physical units (condensed or sparse, any solver).
    x : "auto", None or array_like, shape (nx,)
        State factors (``x = Sx x_s``); "auto" takes each state's largest finite bound magnitude (of
        the bounds, or of a polytope's bounding box; 1 if none), None means ones.
    u : "auto", None or array_like, shape (nu,)
        Input factors; "auto" takes the input bounds (``u_max``).
    y : "auto", None or array_like, shape (ny,)
        Output factors; "auto" takes the output bounds (the notes' ``y / y_max``).

    Notes
    -----
    ``solve`` and ``__call__`` take ``x``, ``r``, ``u_prev``, ``v`` and return moves, plans and
    predictions in physical units, like ``mpc``; ``controller`` is the scaled LinearMPC, ``qp`` its
    QP and ``scaling`` the :class:`recede.systems.Scaling`. With ``input_delay`` d the queued
    inputs in the state are scaled by the input factors. Measured disturbances are not scaled.
    The failure policy is ``mpc``'s (``on_failure``). ``replace(**changes)`` takes this class's
    arguments and the LinearMPC's (those go to ``mpc.replace``, keeping the scale factors in force).
    """

    __slots__ = ("source", "controller", "scaling", "_theta_x", "_su", "_sy", "_predict_factors")
    source: LinearMPC
    controller: LinearMPC
    scaling: Scaling
    _theta_x: FloatArray
    _su: FloatArray
    _sy: FloatArray
    _predict_factors: dict[str, FloatArray]

    _parts: ClassVar[tuple[str, ...]] = ("controller",)
    _replace_through: ClassVar[str] = "mpc"

    def __init__(self, mpc: LinearMPC, *, x: Any = "auto", u: Any = "auto", y: Any = "auto") -> None:
        if not isinstance(mpc, LinearMPC):
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must be a LinearMPC; got {describe(mpc)}.")
        model, res = mpc.model, mpc._resolved
        if res.tracking is not None:
            raise InvalidParameterError(
                f"{_OWNER} rescales the constraints on u, du, y and x; the 'mpc' has a tracking-error constraint "
                "(Constraints.e), which it does not carry over.")
        if mpc.weights.staged:
            raise InvalidParameterError(
                f"{_OWNER} rescales weights that hold at every stage; the 'mpc' has {', '.join(mpc.weights.staged)} "
                "weighted per stage, which it does not carry over.")
        if res.staged:
            raise InvalidParameterError(
                f"{_OWNER} rescales constraints that hold at every stage; the 'mpc' has "
                f"{', '.join(mpc.constraints.staged)} varying over the stages (per-stage bounds or "
                "Constraints.stages), which it does not carry over.")
        sx = _factors(x, "x", res, model.nx)
        su = _factors(u, "u", res, model.nu)
        sy = _factors(y, "y", res, model.ny)
        scaling = scale(model, x=sx, u=su, y=sy)
        factors = {"u": su, "du": su, "y": sy, "x": sx}
        fields: dict[str, Any] = {}
        for name, s in factors.items():
            if name in res.polytopes:
                poly = res.polytopes[name]
                fields[name] = Polytope(poly.A * s[None, :], poly.b)
            else:
                fields[name] = _scaled_bounds(res.bounds[name], s)
        soft = {key: {"rho": res.rho, "v_min": vmin / factors[key], "v_max": vmax / factors[key]}
                for key, (vmin, vmax) in res.soft.items()}
        terminal = res.terminal_set
        constraints = Constraints(**fields, soft=soft or None,
                                  terminal_set=None if terminal is None else Polytope(terminal.A * sx[None, :],
                                                                                      terminal.b))
        given = mpc.weights
        weights = Weights(
            y=None if given.y is None else _congruence(mpc.Qy, sy),
            x=None if given.x is None else _congruence(mpc.Qx, sx),
            u=None if given.u is None else _congruence(mpc.Ru, su),
            du=None if given.du is None else _congruence(mpc.Rdu, su),
            terminal=given.terminal if given.terminal is None or isinstance(given.terminal, str)
            else _congruence(mpc.P, sx),
        )
        args = dict(mpc.params)
        args.update(model=scaling.system, weights=weights, constraints=constraints,
                    u_ref=mpc.u_ref / su, x_ref=mpc.x_ref / sx)
        if args.get("contraction") is not None:  # ||M x|| = ||M diag(sx) x_scaled||: the same constraint
            M = np.eye(model.nx) if args.get("contraction_weight") is None else np.asarray(args["contraction_weight"])
            args["contraction_weight"] = M * sx[None, :]
        controller = LinearMPC(**args)
        self._set(source=mpc, controller=controller, scaling=scaling,
                  _theta_x=np.concatenate([sx, np.tile(su, mpc.input_delay)]), _su=su, _sy=sy,
                  _predict_factors={"X": sx, "Y": sy},
                  _policy=FailurePolicy(mpc.on_failure, "ScaledMPC"))  # the inner controller's policy decides

    # -- the physical-units design. bounds, Qy, Qx, Ru, Rdu and u_ref are read by sim.simulate (getattr) until it
    # reads cost_terms() / constraint_specs(); they are also public attributes of this class ------------
    model = property(lambda self: self.source.model, doc="The prediction model in physical units.")
    horizon = property(lambda self: self.source.horizon, doc="Prediction horizon N.")
    control_horizon = property(lambda self: self.source.control_horizon, doc="Control horizon Nu.")
    bounds = property(lambda self: self.source.bounds, doc="Resolved bounds in physical units.")
    Qy = property(lambda self: self.source.Qy, doc="Output weight in physical units.")
    Qx = property(lambda self: self.source.Qx, doc="State weight in physical units.")
    Ru = property(lambda self: self.source.Ru, doc="Input weight in physical units.")
    Rdu = property(lambda self: self.source.Rdu, doc="Input-increment weight in physical units.")
    P = property(lambda self: self.source.P, doc="Terminal weight in physical units.")
    u_ref = property(lambda self: self.source.u_ref, doc="Input target in physical units.")
    qp = property(lambda self: self.controller.qp, doc="The scaled controller's QP (what the solver sees).")

    nx: int = view("source.nx", "Length of the state ``solve`` expects (``mpc.nx``).")

    def _replace_kept(self) -> dict[str, Any]:
        """The scale factors in force, kept when ``replace`` changes ``mpc``'s design."""
        s = self.scaling
        return {"x": s.x, "u": s.u, "y": s.y}

    def _scaled_args(self, x: Any, r: Any, u_prev: Any) -> tuple[Any, Any, Any]:
        xs = np.asarray(x, dtype=np.float64)
        if xs.shape == self._theta_x.shape:
            xs = xs / self._theta_x
        rs = None if r is None else np.asarray(r, dtype=np.float64)
        if rs is not None and rs.ndim >= 1 and rs.shape[-1] == self._sy.shape[0]:
            rs = rs / self._sy
        elif rs is not None and rs.ndim == 0 and self._sy.shape[0] == 1:
            rs = rs / self._sy[0]
        ups = None if u_prev is None else np.asarray(u_prev, dtype=np.float64)
        if ups is not None and ups.shape == self._su.shape:
            ups = ups / self._su
        return xs, rs, ups  # shapes that do not fit are passed on, for the inner controller to reject

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """The scaled LinearMPC's step (its own failure policy applied), mapped back to physical units."""
        xs, rs, ups = self._scaled_args(x, r, u_prev)
        inner = self.controller
        step = inner._policy.settle(inner, inner._step(xs, rs, ups, v, detail), ups)
        su = self._su
        U = None
        if step.U is not None:
            U = step.U * su
            U.flags.writeable = False
        return step._replace(u=None if step.u is None else step.u * su, U=U, plan=U,
                             predict=None if step.predict is None
                             else _ScaledPredictor(step.predict, self._predict_factors))

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """``mpc``'s cost, in physical units (the scaled problem is the same one)."""
        return self.source.design.cost_terms("quadratic")  # (weights per stage are refused at construction)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """``mpc``'s constraints, in physical units."""
        return self.source.constraint_specs()

    def export(self, *, units: str = "physical") -> Export:
        """The parametric problem. In physical units (the default) there is none to export: the QP solved is in
        scaled variables, and code generation and feasible sets read the QP in the user's, so this raises
        InvalidParameterError. ``units="scaled"``: the scaled LinearMPC's export (the QP the solver sees;
        ``extra["controller"]`` is that LinearMPC) with ``extra["scaling"]``, the Scaling from the solver's
        variables to the user's: ``x = Sx x_s``, ``u = Su u_s`` (plans, ``u_prev``), ``y = Sy y_s`` (predictions,
        references), and ``extra["state_factors"]``, the factors of theta's state block (``Sx`` then ``Su`` for each
        input queued by an input delay); measured disturbances are not scaled."""
        units = as_choice(units, "units", owner="ScaledMPC.export", choices=("physical", "scaled"))
        if units == "physical":
            return super().export()
        inner = self.controller.export()
        return dataclasses.replace(inner, extra={**inner.extra, "scaling": self.scaling,
                                                 "state_factors": self._theta_x})

    def _summary(self) -> str:
        return f"{self.source!r}, {self.scaling!r}"


@checked_keywords
def scaled_mpc(mpc: LinearMPC, *, x: Any = "auto", u: Any = "auto", y: Any = "auto") -> ScaledMPC:
    """``mpc`` solved in scaled units, behind the same physical-units interface.

    Parameters
    ----------
    mpc : LinearMPC
        The controller in physical units.
    x : "auto", None or array_like, shape (nx,)
        State factors (``x = Sx x_s``); "auto": each state's largest finite bound magnitude (1 if
        none); None: ones.
    u : "auto", None or array_like, shape (nu,)
        Input factors; "auto": the input bounds.
    y : "auto", None or array_like, shape (ny,)
        Output factors; "auto": the output bounds (``y / y_max``).

    Returns
    -------
    ScaledMPC
        The same optimal moves as ``mpc`` (the problems are equal up to the change of variables),
        from a QP whose condensed Hessian is ``Su H Su``.
    """
    return ScaledMPC(mpc, x=x, u=u, y=y)
