"""A design review of an MPC controller: legal but risky choices, each reported as a Finding."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._validate import as_float, checked_keywords, describe, format_mode
from ...errors import InvalidParameterError, RecedeError, RecedeWarning
from ...sets import Polytope, controllable_set
from .._constraints import ResolvedConstraints
from ..linear._integral import IntegralMPC
from ..linear._linear import LinearMPC
from ..linear._lp import LPMPC
from ..linear._offset_free import OffsetFreeMPC

FloatArray = NDArray[np.float64]

__all__ = ["Finding", "review", "CHECKS"]

_OWNER = "review"
_MAX_SET_DIM = 4  # exact projections of the controllable sets (recede.sets) stop here
_VOLUME_TOL = 1e-3  # relative growth of the feasible set that counts as "a longer horizon would help"
_HORIZON_SEARCH = 30  # extra steps searched for the horizon at which the feasible set stops growing

#: The checks ``review`` runs, in order: name -> what it looks for.
CHECKS = {
    "terminal_horizon": "the horizon is too short for the terminal set: the feasible set grows with N",
    "hessian_condition": "the QP Hessian is ill-conditioned",
    "disturbance_model": "the disturbance model is (nearly) undetectable, or has fewer integrators than "
                         "measured outputs (offset-free tracking not guaranteed)",
    "integral_action": "the plant nearly has a zero at z = 1 from u to the integrated outputs",
    "weight_scales": "weights (scaled by their variables' ranges) of very different sizes",
    "hard_output_constraints": "hard output (or, with an observer, state) constraints without softening",
}


@dataclass(frozen=True, eq=False)
class Finding:
    """One result of :func:`review`.

    Attributes
    ----------
    check : str
        Which check found it (a key of ``CHECKS``).
    message : str
        What was found, with the measured numbers, and what to do about it.
    value : float
        The measured quantity the check compares with its threshold (a volume ratio, a
        condition number, a singular value, a weight ratio, the number of hard bounds).
    """

    __slots__ = ("check", "message", "value")
    check: str
    message: str
    value: float

    def __str__(self) -> str:
        return f"{self.check}: {self.message}"


def _parts(ctrl: Any) -> tuple[Any, Any, int, bool]:
    """(inner predictive controller, plant model, nx of the plant, uses an observer)."""
    if isinstance(ctrl, (LinearMPC, LPMPC)):
        return ctrl, ctrl.model, int(ctrl.model.nx), False
    if isinstance(ctrl, OffsetFreeMPC):
        return ctrl.mpc, ctrl.model, ctrl.nx, True
    if isinstance(ctrl, IntegralMPC):
        return ctrl.mpc, ctrl.model, ctrl.nx, ctrl.observer is not None
    raise InvalidParameterError(
        f"ctrl of {_OWNER} must be a LinearMPC, LPMPC, OffsetFreeMPC or IntegralMPC; got {describe(ctrl)}.")


def _state_set(model: Any, cons: ResolvedConstraints, nx: int) -> Polytope | None:
    """The hard state constraints of the plant (x bounds and polytope, y bounds and polytope via C)."""
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    eye = np.eye(nx)
    for name, M in (("x", eye), ("y", model.C)):
        if name in cons.soft:
            continue  # softened: not a hard limit on the feasible set
        lo, hi = cons.bounds[name]
        lo, hi = lo[: M.shape[0]], hi[: M.shape[0]]
        up, down = np.isfinite(hi), np.isfinite(lo)
        rows += [M[up], -M[down]]
        rhs += [hi[up], -lo[down]]
        if name in cons.polytopes:
            poly = cons.polytopes[name]
            rows.append(poly.A[:, : M.shape[0]] @ M)
            rhs.append(np.asarray(poly.b))
    A = np.vstack(rows) if rows else np.zeros((0, nx))
    if A.shape[0] == 0:
        return None
    return Polytope(A, np.concatenate(rhs))


def _input_set(cons: ResolvedConstraints, nu: int) -> Polytope | None:
    lo, hi = cons.bounds["u"]
    up, down = np.isfinite(hi), np.isfinite(lo)
    eye = np.eye(nu)
    rows, rhs = [eye[up], -eye[down]], [hi[up], -lo[down]]
    if "u" in cons.polytopes:
        rows.append(cons.polytopes["u"].A)
        rhs.append(np.asarray(cons.polytopes["u"].b))
    A = np.vstack(rows)
    return Polytope(A, np.concatenate(rhs)) if A.shape[0] else None


def _terminal_horizon(inner: Any, model: Any, nx: int) -> Finding | None:
    """Compare the N-step controllable set of X_f (the feasible set) with the (N+1)-step one."""
    cons = inner._resolved
    terminal = cons.terminal_set
    if terminal is None or nx > _MAX_SET_DIM:
        return None
    Xf = Polytope(terminal.A[:, :nx], terminal.b)  # the padded columns of OffsetFree/IntegralMPC are zero
    X, U = _state_set(model, cons, nx), _input_set(cons, model.nu)
    if X is None or U is None or not X.is_bounded():
        return None  # unbounded constraint sets: the controllable sets may be unbounded (no finite comparison)
    N = inner.horizon
    try:
        sets = [controllable_set(model, X, U, Xf, N)]
        sets.append(controllable_set(model, X, U, sets[0], 1))
        volumes = [sets[0].volume(), sets[1].volume()]
    except RecedeError:
        return None
    if volumes[1] <= 0.0 or volumes[0] >= (1.0 - _VOLUME_TOL) * volumes[1]:
        return None
    enough = None
    for extra in range(2, _HORIZON_SEARCH + 1):
        sets.append(controllable_set(model, X, U, sets[-1], 1))
        volumes.append(sets[-1].volume())
        if volumes[-2] >= (1.0 - _VOLUME_TOL) * volumes[-1]:
            enough = N + extra - 1
            break
    ratio = volumes[0] / volumes[1]
    advice = (f"a horizon of N = {enough} reaches the largest feasible set (to {100 * _VOLUME_TOL:g} % in volume)"
              if enough is not None else f"it still grows at N = {N + _HORIZON_SEARCH}")
    blocked = (f" (with control_horizon={inner.control_horizon} < N the true feasible set is smaller still)"
               if inner.control_horizon < N else "")
    return Finding(
        "terminal_horizon",
        f"the horizon N = {N} is too short for the terminal set: the feasible set (the {N}-step controllable set "
        f"of X_f{blocked}, volume {volumes[0]:.4g}) is only {100 * ratio:.1f} % of the {N + 1}-step one (volume "
        f"{volumes[1]:.4g}), so states that can reach X_f are infeasible for this MPC; {advice}. Lengthen the "
        "horizon or enlarge the terminal set.",
        float(ratio))


def _hessian(inner: Any, limit: float) -> Finding | None:
    if not isinstance(inner, LinearMPC):
        return None  # an LP has no Hessian
    mpc = inner if inner.formulation == "condensed" else inner.replace(formulation="condensed")
    H = np.asarray(mpc.qp.H.toarray() if hasattr(mpc.qp.H, "toarray") else mpc.qp.H)
    if H.size == 0:
        return None
    eig = np.linalg.eigvalsh(0.5 * (H + H.T))
    top, low = float(eig.max()), float(eig.min())
    condition = float("inf") if low <= 0.0 else top / low
    if condition <= limit:
        return None
    return Finding(
        "hessian_condition",
        f"the condensed QP Hessian has condition number {condition:.3g} (eigenvalues {low:.3g}..{top:.3g}), above "
        f"{limit:.3g}: solvers lose accuracy (see OSQP in PITFALLS) and the moves react to round-off. Scale the "
        "model's variables to similar ranges, or raise the input-increment weights.",
        condition)


def _pbh(A: FloatArray, C: FloatArray, lam: complex) -> float:
    n = A.shape[0]
    stacked = np.vstack([lam * np.eye(n) - A, C.astype(complex)])
    scale = max(1.0, float(np.linalg.norm(np.vstack([A, C]), 2)))
    return float(np.linalg.svd(stacked, compute_uv=False)[n - 1] / scale)


def _disturbance(ctrl: Any, tol: float) -> list[Finding]:
    if not isinstance(ctrl, OffsetFreeMPC):
        return []
    found = []
    aug, rows = ctrl.augmented, list(ctrl.measured)
    A, Cm = aug.A, aug.C[rows]
    nx, model = ctrl.nx, ctrl.disturbance
    worst, where = np.inf, 1.0 + 0j
    plant_A, plant_C = A[:nx, :nx], Cm[:, :nx]
    for lam in np.linalg.eigvals(A[nx:, nx:]) if A.shape[0] > nx else []:
        if abs(lam) < 1.0 - 1e-9:
            continue
        # the augmented model's PBH value relative to the plant's own at the same z: how much the
        # disturbance states cost in detectability (a plant mode hard to see by itself is not blamed on them)
        sigma = _pbh(A, Cm, complex(lam)) / max(_pbh(plant_A, plant_C, complex(lam)), 1e-300)
        if sigma < worst:
            worst, where = sigma, complex(lam)
    if worst < tol:
        found.append(Finding(
            "disturbance_model",
            f"the disturbance model is nearly undetectable: at the disturbance mode z = {format_mode(where)} the "
            f"smallest singular value of the PBH matrix [z I - A_aug; C_m] is {worst:.3g} times the plant's own "
            f"(below {tol:.3g}), so the observer can hardly tell the disturbance from the plant's slow dynamics; "
            "its estimate will be slow or noisy. Move the disturbance to other channels (e.g. inputs) or drop it.",
            worst))
    block = np.eye(model.nxd + model.nxm)
    block[: model.nxd, : model.nxd] = model.Abar
    block[model.nxd:, model.nxd:] = model.Atilde
    integrators = int(block.shape[0] - np.linalg.matrix_rank(block - np.eye(block.shape[0]), tol=1e-9))
    if integrators < len(rows):
        found.append(Finding(
            "disturbance_model",
            f"the disturbance model has {integrators} integrator(s) for {len(rows)} measured outputs: offset-free "
            "tracking of every measured output needs as many integrating disturbances as measured outputs "
            "(Pannocchia & Rawlings), so a constant disturbance or model error can leave an offset. Add "
            "integrators (output_disturbance_model gives one per measured output).",
            float(integrators)))
    return found


def _integral(ctrl: Any, tol: float) -> Finding | None:
    if not isinstance(ctrl, IntegralMPC):
        return None
    model = ctrl.model
    Cm = model.C[list(ctrl.measured)]
    nx, nm = model.nx, Cm.shape[0]
    M = np.block([[model.A - np.eye(nx), model.B], [Cm, np.zeros((nm, model.nu))]])
    sigma = float(np.linalg.svd(M, compute_uv=False)[nx + nm - 1] / max(1.0, float(np.linalg.norm(M, 2))))
    if sigma >= tol:
        return None
    return Finding(
        "integral_action",
        f"[[A - I, B], [C_m, 0]] is nearly rank deficient (relative smallest singular value {sigma:.3g}, below "
        f"{tol:.3g}): the plant nearly has a zero at z = 1 from u to the integrated outputs, so holding them at a "
        "reference takes very large inputs and the integral states are barely controllable. Integrate fewer "
        "outputs.",
        sigma)


def _weights(inner: Any, model: Any, nx: int, ctrl: Any, limit: float) -> Finding | None:
    """The diagonal weights, scaled by their variables' half-ranges, compared over every term."""
    cons = inner._resolved
    entries: list[tuple[float, str]] = []
    power = 1 if isinstance(inner, LPMPC) else 2  # LPMPC's weights act inside a norm: ||W e||, not e' W e

    def add(W: FloatArray, kind: str, bound: str | None, names: tuple[str, ...]) -> None:
        lo, hi = cons.bounds[bound] if bound is not None else (np.full(W.shape[0], -np.inf),) * 2
        for i in range(min(W.shape[0], len(names))):
            value = float(W[i, i])
            if value <= 0.0:
                continue
            scale = 1.0
            if i < lo.shape[0] and np.isfinite(lo[i]) and np.isfinite(hi[i]) and hi[i] > lo[i]:
                scale = 0.5 * float(hi[i] - lo[i])
            entries.append((value * scale ** power, f"{kind}[{i},{i}] = {value:.3g} on {names[i]}"
                            + (f" (range +-{scale:.3g})" if scale != 1.0 else "")))

    names = model.names
    add(inner.Qy, "Qy", "y", tuple(names["y"]))
    add(inner.Qx[:nx, :nx], "Qx", "x", tuple(names["x"]))
    add(inner.Ru, "Ru", "u", tuple(names["u"]))
    add(inner.Rdu, "Rdu", "du", tuple(names["u"]))
    if isinstance(ctrl, IntegralMPC):
        add(ctrl.Qi, "Qi", None, tuple(ctrl.extended.names["x"][nx:]))
    if len(entries) < 2:
        return None
    entries.sort()
    (low, low_text), (high, high_text) = entries[0], entries[-1]
    ratio = high / low
    if ratio <= limit:
        return None
    return Finding(
        "weight_scales",
        f"the weights span a factor {ratio:.3g} (above {limit:.3g}), from {low_text} to {high_text} (each scaled "
        f"by the {'squared ' if power == 2 else ''}half-range of its variable where both bounds are finite): the "
        "smallest terms are lost in "
        "round-off and the Hessian is ill-conditioned. Scale the variables (e.g. y / y_max) and re-tune.",
        ratio)


def _hard_outputs(inner: Any, nx: int, observed: bool) -> Finding | None:
    cons = inner._resolved
    kinds = ["y"] + (["x"] if observed else [])
    hard: list[str] = []
    count = 0
    for kind in kinds:
        if kind in cons.soft:
            continue
        lo, hi = cons.bounds[kind]
        if kind == "x":
            lo, hi = lo[:nx], hi[:nx]
        n = int(np.isfinite(lo).sum() + np.isfinite(hi).sum())
        if kind in cons.polytopes:
            n += int(cons.polytopes[kind].A.shape[0])
        if n:
            hard.append(f"{n} {'output' if kind == 'y' else 'state'} bound(s)")
            count += n
    if not count:
        return None
    extra = " (on estimated states, which an observer error can push out)" if observed and "x" in kinds else ""
    return Finding(
        "hard_output_constraints",
        f"{' and '.join(hard)} are hard{extra}: a disturbance, noise or model error can make the QP infeasible. "
        "Soften them, e.g. Constraints(..., soft={'y': 1e5}).",
        float(count))


@checked_keywords
def review(ctrl: Any, *, hessian_condition: float = 1e8, weight_ratio: float = 1e7, detectability: float = 1e-3,
           warn: bool = True) -> list[Finding]:
    """Review an MPC design for legal but risky choices; each finding is also a RecedeWarning.

    The checks (``CHECKS``):

    - ``terminal_horizon``: with a terminal set and bounded hard constraints (at most 4 plant
      states), the feasible set, the N-step controllable set of ``X_f``, is compared with the
      (N+1)-step one; if it is more than 0.1 % smaller in volume, states that could reach
      ``X_f`` are infeasible, and the horizon at which the set stops growing is suggested.
    - ``hessian_condition``: the condensed QP Hessian's condition number above ``hessian_condition``.
    - ``disturbance_model`` (OffsetFreeMPC): a disturbance mode z whose PBH test passes only
      narrowly: the smallest singular value of ``[z I - A_aug; C_m]`` below ``detectability``
      times that of the plant's own ``[z I - A; C_m]``; or fewer integrators than measured outputs.
    - ``integral_action`` (IntegralMPC): ``[[A - I, B], [C_m, 0]]`` nearly rank deficient (its
      smallest singular value below ``detectability`` times its norm).
    - ``weight_scales``: the diagonal weights, each times the squared half-range of its variable
      when both bounds are finite (the half-range itself for LPMPC, whose weights act inside a
      norm), spanning more than ``weight_ratio``.
    - ``hard_output_constraints``: hard output bounds (and hard state bounds when an observer
      estimates the state).

    Parameters
    ----------
    ctrl : LinearMPC, LPMPC, OffsetFreeMPC or IntegralMPC
        The design to review.
    hessian_condition : float, default 1e8
        Largest acceptable condition number of the QP Hessian.
    weight_ratio : float, default 1e7
        Largest acceptable ratio between the (scaled) weights.
    detectability : float, default 1e-3
        Smallest acceptable relative PBH singular value of a disturbance mode (and of the
        integral-action rank test).
    warn : bool, default True
        Emit one RecedeWarning per finding.

    Returns
    -------
    list of Finding
        Empty for a design that passes every check.
    """
    inner, model, nx, observed = _parts(ctrl)
    limit_h = as_float(hessian_condition, "hessian_condition", owner=_OWNER, minimum=1.0)
    limit_w = as_float(weight_ratio, "weight_ratio", owner=_OWNER, minimum=1.0)
    tol = as_float(detectability, "detectability", owner=_OWNER, minimum=0.0)
    if not isinstance(warn, (bool, np.bool_)):
        raise InvalidParameterError(f"The 'warn' parameter of {_OWNER} must be a bool. Got {describe(warn)} instead.")
    findings: list[Finding] = []
    for item in (_terminal_horizon(inner, model, nx), _hessian(inner, limit_h)):
        if item is not None:
            findings.append(item)
    findings += _disturbance(ctrl, tol)
    for item in (_integral(ctrl, tol), _weights(inner, model, nx, ctrl, limit_w),
                 _hard_outputs(inner, nx, observed)):
        if item is not None:
            findings.append(item)
    if warn:
        for finding in findings:
            warnings.warn(f"{type(ctrl).__name__} design review: {finding}", RecedeWarning, stacklevel=3)
    return findings
