"""A design review of an MPC controller: legal but risky choices, each reported as a Finding."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, CostTerms, Export
from ..._validate import as_float, checked_keywords, describe, format_mode
from ...errors import InvalidParameterError, RecedeError, RecedeWarning
from ...sets import Polytope, controllable_set
from ...systems import LinearSystem
from ._analysis import _form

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


@dataclass(frozen=True, eq=False)
class _Subject:
    """What the checks read of a design, all from its protocol: the plant model (``ctrl.model``), the horizons,
    the constraint specs and cost terms (at the plant's sizes), the export (None for an LP design) and its
    form (``_form``: "state", "disturbance", "integral"; "lp" without an export), and whether an observer
    estimates the state (``measures_outputs``)."""

    model: Any
    nx: int
    horizon: int
    control_horizon: int
    specs: tuple[ConstraintSpec, ...]
    cost: CostTerms
    exported: Export | None
    form: str
    observed: bool


def _subject(ctrl: Any) -> _Subject:
    """The design to review: a quadratic-cost QP controller (as ``linear_controller`` reads it), or an LP design
    (1- or inf-norm cost of a LinearSystem, without an export)."""
    form = _form(ctrl)
    cost = ctrl.cost_terms() if callable(getattr(ctrl, "cost_terms", None)) else None
    model: Any = getattr(ctrl, "model", None)
    if form is not None and cost is not None:
        exported = form[1]
        plan_rows = len(np.unique(exported.u_index, axis=0))  # u_k = u_{Nu-1} for k >= Nu: Nu distinct rows
        return _Subject(model, int(model.nx), exported.horizon, plan_rows, ctrl.constraint_specs(), cost, exported,
                        form[0], bool(ctrl.measures_outputs))
    if cost is not None and cost.kind in ("1-norm", "inf-norm") and isinstance(model, LinearSystem):
        return _Subject(model, int(model.nx), int(ctrl.horizon), int(ctrl.control_horizon), ctrl.constraint_specs(),
                        cost, None, "lp", bool(ctrl.measures_outputs))
    costless = callable(getattr(ctrl, "cost_terms", None)) and cost is None and form is None
    why = (" Its cost_terms() is None: its cost is of none of DESIGN.md's forms (an LPMPC with PWA costs, say), "
           "so there are no weights to review." if costless else "")
    raise InvalidParameterError(
        f"ctrl of {_OWNER} must be a LinearMPC, LPMPC, OffsetFreeMPC or IntegralMPC whose cost (cost_terms()) and, "
        "for a quadratic cost, QP (export()) it can read (a LinearMPC with weights per stage has no closed-loop cost; "
        f"with tail='lqr' or contraction= it has no export); got {describe(ctrl)}.{why}")


def _bounds(specs: tuple[ConstraintSpec, ...], signal: str, n: int) -> tuple[FloatArray, FloatArray]:
    """The bounds on ``signal`` (hard or soft), infinite where there are none, ``n`` entries (at least)."""
    for spec in specs:
        if spec.signal == signal and spec.lo is not None and spec.hi is not None:
            return spec.lo, spec.hi
    return np.full(n, -np.inf), np.full(n, np.inf)


def _sets(specs: tuple[ConstraintSpec, ...], signal: str, hard: bool = True) -> list[Polytope]:
    """The polytopes on ``signal`` (the hard ones only, unless ``hard`` is False)."""
    return [spec.set for spec in specs
            if spec.signal == signal and spec.set is not None and not (hard and spec.kind == "soft")]


def _soft(specs: tuple[ConstraintSpec, ...], signal: str) -> bool:
    return any(spec.signal == signal and spec.kind == "soft" for spec in specs)


def _state_set(subject: _Subject) -> Polytope | None:
    """The hard state constraints of the plant (x bounds and polytope, y bounds and polytope via C)."""
    nx, specs = subject.nx, subject.specs
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    for name, M in (("x", np.eye(nx)), ("y", subject.model.C)):
        if _soft(specs, name):
            continue  # softened: not a hard limit on the feasible set
        lo, hi = _bounds(specs, name, M.shape[0])
        lo, hi = lo[: M.shape[0]], hi[: M.shape[0]]
        up, down = np.isfinite(hi), np.isfinite(lo)
        rows += [M[up], -M[down]]
        rhs += [hi[up], -lo[down]]
        for poly in _sets(specs, name):
            rows.append(poly.A[:, : M.shape[0]] @ M)
            rhs.append(np.asarray(poly.b))
    A = np.vstack(rows) if rows else np.zeros((0, nx))
    if A.shape[0] == 0:
        return None
    return Polytope(A, np.concatenate(rhs))


def _input_set(subject: _Subject) -> Polytope | None:
    nu = subject.model.nu
    lo, hi = _bounds(subject.specs, "u", nu)
    up, down = np.isfinite(hi), np.isfinite(lo)
    eye = np.eye(nu)
    rows, rhs = [eye[up], -eye[down]], [hi[up], -lo[down]]
    for poly in _sets(subject.specs, "u", hard=False):
        rows.append(poly.A)
        rhs.append(np.asarray(poly.b))
    A = np.vstack(rows)
    return Polytope(A, np.concatenate(rhs)) if A.shape[0] else None


def _terminal_horizon(subject: _Subject) -> Finding | None:
    """Compare the N-step controllable set of X_f (the feasible set) with the (N+1)-step one."""
    model, nx = subject.model, subject.nx
    terminal = next(iter(_sets(subject.specs, "x_N", hard=False)), None)
    if terminal is None or nx > _MAX_SET_DIM:
        return None
    Xf = Polytope(terminal.A[:, :nx], terminal.b)  # the padded columns of OffsetFree/IntegralMPC are zero
    X, U = _state_set(subject), _input_set(subject)
    if X is None or U is None or not X.is_bounded():
        return None  # unbounded constraint sets: the controllable sets may be unbounded (no finite comparison)
    N = subject.horizon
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
    blocked = (f" (with control_horizon={subject.control_horizon} < N the true feasible set is smaller still)"
               if subject.control_horizon < N else "")
    return Finding(
        "terminal_horizon",
        f"the horizon N = {N} is too short for the terminal set: the feasible set (the {N}-step controllable set "
        f"of X_f{blocked}, volume {volumes[0]:.4g}) is only {100 * ratio:.1f} % of the {N + 1}-step one (volume "
        f"{volumes[1]:.4g}), so states that can reach X_f are infeasible for this MPC; {advice}. Lengthen the "
        "horizon or enlarge the terminal set.",
        float(ratio))


def _hessian(subject: _Subject, limit: float) -> Finding | None:
    exported = subject.exported
    if exported is None:
        return None  # an LP has no Hessian
    if exported.formulation != "condensed":  # the condensed QP of the same design
        exported = exported.extra["controller"].replace(formulation="condensed").export()
    qp = exported.qp
    H = np.asarray(qp.H.toarray() if hasattr(qp.H, "toarray") else qp.H)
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


def _disturbance(subject: _Subject, tol: float) -> list[Finding]:
    if subject.form != "disturbance" or subject.exported is None:
        return []
    found = []
    extra = subject.exported.extra
    aug, rows = extra["augmented"], list(extra["measured"])
    A, Cm = aug.A, aug.C[rows]
    nx, model = subject.nx, extra["disturbance"]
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


def _integral(subject: _Subject, tol: float) -> Finding | None:
    if subject.form != "integral" or subject.exported is None:
        return None
    model = subject.model
    Cm = subject.exported.extra["integrator"][0]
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


def _weights(subject: _Subject, limit: float) -> Finding | None:
    """The diagonal weights, scaled by their variables' half-ranges, compared over every term."""
    specs, nx, cost = subject.specs, subject.nx, subject.cost
    entries: list[tuple[float, str]] = []
    power = 2 if cost.kind == "quadratic" else 1  # an LP's weights act inside a norm: ||W e||, not e' W e

    def add(W: FloatArray | None, kind: str, bound: str | None, names: tuple[str, ...]) -> None:
        if W is None:
            return  # an absent term
        n = W.shape[1]  # the variables (an LP's W inside a norm may be (m, n))
        lo, hi = _bounds(specs, bound, n) if bound is not None else (np.full(n, -np.inf),) * 2
        diagonal = W.shape[0] == n and not np.any(W - np.diag(np.diag(W)))
        for i in range(min(n, len(names))):
            # the term's cost of one unit of variable i alone: W[i, i] in a quadratic form, ||W[:, i]||_p in a norm
            # (|W[i, i]| when W is diagonal)
            column = np.abs(W[:, i])
            value = float(W[i, i]) if power == 2 else float(column.max() if cost.kind == "inf-norm" else column.sum())
            if value <= 0.0:
                continue
            scale = 1.0
            if i < lo.shape[0] and np.isfinite(lo[i]) and np.isfinite(hi[i]) and hi[i] > lo[i]:
                scale = 0.5 * float(hi[i] - lo[i])
            what = f"{kind}[{i},{i}] = {value:.3g}" if power == 2 or diagonal else \
                f"{kind}[:,{i}] (its {cost.kind} {value:.3g})"
            entries.append((value * scale ** power, f"{what} on {names[i]}"
                            + (f" (range +-{scale:.3g})" if scale != 1.0 else "")))

    names, weights = subject.model.names, cost.weights
    Qx = weights.get("Qx")
    add(weights.get("Qy"), "Qy", "y", tuple(names["y"]))
    add(None if Qx is None else Qx[:, :nx], "Qx", "x", tuple(names["x"]))  # the plant's columns
    add(weights.get("Ru"), "Ru", "u", tuple(names["u"]))
    add(weights.get("Rdu"), "Rdu", "du", tuple(names["u"]))
    if subject.form == "integral" and subject.exported is not None:
        extra = subject.exported.extra
        add(extra["integral_weight"], "Qi", None, tuple(extra["extended"].names["x"][nx:]))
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


def _hard_outputs(subject: _Subject) -> Finding | None:
    specs, nx, observed = subject.specs, subject.nx, subject.observed
    kinds = ["y"] + (["x"] if observed else [])
    hard: list[str] = []
    count = 0
    for kind in kinds:
        if _soft(specs, kind):
            continue
        lo, hi = _bounds(specs, kind, 0)
        if kind == "x":
            lo, hi = lo[:nx], hi[:nx]
        n = int(np.isfinite(lo).sum() + np.isfinite(hi).sum())
        n += sum(int(poly.A.shape[0]) for poly in _sets(specs, kind))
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
      when both bounds are finite, spanning more than ``weight_ratio``; for LPMPC, whose weights
      act inside a norm, the norm of each weight's column (its diagonal entry for a diagonal
      weight) times the half-range itself.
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
    subject = _subject(ctrl)
    limit_h = as_float(hessian_condition, "hessian_condition", owner=_OWNER, minimum=1.0)
    limit_w = as_float(weight_ratio, "weight_ratio", owner=_OWNER, minimum=1.0)
    tol = as_float(detectability, "detectability", owner=_OWNER, minimum=0.0)
    if not isinstance(warn, (bool, np.bool_)):
        raise InvalidParameterError(f"The 'warn' parameter of {_OWNER} must be a bool. Got {describe(warn)} instead.")
    findings: list[Finding] = []
    for item in (_terminal_horizon(subject), _hessian(subject, limit_h)):
        if item is not None:
            findings.append(item)
    findings += _disturbance(subject, tol)
    for item in (_integral(subject, tol), _weights(subject, limit_w), _hard_outputs(subject)):
        if item is not None:
            findings.append(item)
    if warn:
        for finding in findings:
            warnings.warn(f"{type(ctrl).__name__} design review: {finding}", RecedeWarning, stacklevel=3)
    return findings
