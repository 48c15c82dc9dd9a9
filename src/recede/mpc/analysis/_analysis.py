"""The unconstrained MPC law as a linear map, and the closed loop it makes (the notes' "ss(mpc)").

With no constraint active the condensed QP's minimiser is ``z* = -H^{-1} (f0 + F' theta)``, so the
first move is affine in the parameter vector: ``u = K theta + k``. ``linear_law`` returns ``K`` split
by the blocks of theta. With the observer of OffsetFreeMPC or IntegralMPC (a constant gain) the
controller is a linear dynamic system from (measurement, reference) to u (``linear_controller``);
``closed_loop`` closes it around a plant, ``closed_loop_poles``, ``sensitivity`` and
``complementary_sensitivity`` analyse that loop (discrete time, ``z = exp(j omega dt)``, omega in rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._controller import Export
from ..._validate import as_choice, as_int, as_vector, describe
from ...errors import InvalidParameterError
from ...systems import LinearSystem, as_linear_system

FloatArray = NDArray[np.float64]

__all__ = ["LinearLaw", "linear_law", "linear_controller", "closed_loop", "closed_loop_poles", "FrequencyResponse",
           "frequency_response", "sensitivity", "complementary_sensitivity"]


@dataclass(frozen=True, eq=False)
class LinearLaw:
    """The unconstrained first move ``u = Kx x + Kr r + Ku u_prev + Kv v + k``.

    ``Kr`` acts on a reference held over the horizon, (nu, ny); ``Kr_preview`` on the stacked preview
    r_1..r_N, (nu, N ny); ``Kv`` on a held measured disturbance, ``Kv_preview`` on v_0..v_{d+N}.
    Blocks the controller does not use are zero matrices.
    """

    __slots__ = ("Kx", "Kr", "Kr_preview", "Ku", "Kv", "Kv_preview", "k", "K")
    Kx: FloatArray
    Kr: FloatArray
    Kr_preview: FloatArray
    Ku: FloatArray
    Kv: FloatArray
    Kv_preview: FloatArray
    k: FloatArray
    K: FloatArray  # on the whole theta, (nu, n_theta)


def linear_law(mpc: Any) -> LinearLaw:
    """The law ``mpc`` applies whenever no constraint is active.

    Parameters
    ----------
    mpc : LinearMPC
        A controller on the condensed formulation (any solver); its Hessian must be definite.

    Returns
    -------
    LinearLaw
        The gains, split by the blocks of theta.
    """
    form = _form(mpc)
    if form is None or form[0] != "state":
        raise InvalidParameterError(f"linear_law needs a LinearMPC; got {type(mpc).__name__}.")
    return _law(form[1])


def _exported(ctrl: Any) -> Export | None:
    """``ctrl.export()``, or None for an object without a parametric problem to export."""
    export = getattr(ctrl, "export", None)
    if not callable(export):
        return None
    try:
        exported = export()
    except InvalidParameterError:
        return None
    return exported if isinstance(exported, Export) else None


def _form(ctrl: Any) -> tuple[str, Export] | None:
    """How the unconstrained law of ``ctrl`` reads off its export (a quadratic cost is needed, else None):

    - ``"state"``: ``ctrl`` solves the exported QP itself at the state it is given (``extra["controller"]`` is
      ``ctrl``, and no ``extra["move"]`` maps the QP's solution to a move other than the first planned input);
    - ``"disturbance"``: a constant-size disturbance observer before the QP (``extra["augmented"]``, the
      augmented model, ``extra["observer"]``, ``extra["kalman_gain"]``, ``extra["measured"]``);
    - ``"integral"``: integral states of the measured outputs (``extra["integrator"]``, ``extra["extended"]``,
      ``extra["measured"]``, ``extra["observer"]``, None with state feedback).
    """
    cost = ctrl.cost_terms() if callable(getattr(ctrl, "cost_terms", None)) else None
    exported = _exported(ctrl) if cost is not None and cost.kind == "quadratic" else None
    if exported is None:
        return None
    extra = exported.extra
    if "integrator" in extra:
        return "integral", exported
    if "augmented" in extra and "observer" in extra:
        return "disturbance", exported
    if extra.get("controller") is ctrl and "move" not in extra:
        return "state", exported
    return None


def _law(exported: Export) -> LinearLaw:
    """The unconstrained first move of an exported QP: ``z* = -H^{-1} (f0 + F' theta)`` at the rows of u_0."""
    qp = exported.qp
    H = qp.H.toarray() if hasattr(qp.H, "toarray") else np.asarray(qp.H)
    eig = np.linalg.eigvalsh(H)
    if eig.min() <= 1e-12 * max(1.0, float(eig.max())):
        raise InvalidParameterError(
            "linear_law needs a positive definite QP Hessian (the unconstrained optimum must be unique); "
            f"its smallest eigenvalue is {eig.min():.3g}. Add input or input-increment weights.")
    first = exported.u_index[0]  # z entries of u_0
    Hinv_rows = np.linalg.solve(H, np.eye(H.shape[0]))[first]  # rows of H^-1 picking u_0
    K = -Hinv_rows @ qp.F.T
    k = -Hinv_rows @ qp.f0
    lay, model, N = exported.layout, exported.model, exported.horizon
    nu, ny, nv = int(model.nu), int(model.ny), int(getattr(model, "nv", 0))

    def part(block: slice | None, width: int) -> FloatArray:
        return K[:, block] if block is not None else np.zeros((nu, width))

    Kr_preview = part(lay.r, N * ny)
    Kv_preview = part(lay.v, (exported.input_delay + N + 1) * nv)
    Kr = Kr_preview.reshape(nu, -1, ny).sum(axis=1) if ny else np.zeros((nu, 0))
    Kv = Kv_preview.reshape(nu, -1, nv).sum(axis=1) if nv else np.zeros((nu, 0))
    arrays = (K[:, lay.x], Kr, Kr_preview, part(lay.u_prev, nu), Kv, Kv_preview, k, K)
    for arr in arrays:
        arr.flags.writeable = False
    return LinearLaw(*arrays)


@dataclass(frozen=True, eq=False)
class _Pieces:
    """A controller's unconstrained LTI form ``s+ = Ac s + Bm m + Br r``, ``u = Cc s + Dm m + Dr r``.

    ``m`` is what the controller measures: the plant state (``output_feedback`` False) or the
    measured outputs ``y_m`` (rows ``measured`` of y).
    """

    __slots__ = ("Ac", "Bm", "Br", "Cc", "Dm", "Dr", "state_names", "output_feedback", "measured")
    Ac: FloatArray
    Bm: FloatArray
    Br: FloatArray
    Cc: FloatArray
    Dm: FloatArray
    Dr: FloatArray
    state_names: tuple[str, ...]
    output_feedback: bool
    measured: tuple[int, ...]


def _constant_gain(observer: Any, gain: Any, owner: str) -> FloatArray:
    if not isinstance(gain, np.ndarray):
        raise InvalidParameterError(
            f"{owner} needs an observer with a constant gain (SteadyStateKalmanFilter or LuenbergerObserver); "
            f"got {type(observer).__name__}, whose gain changes with time.")
    return gain


def _pieces(ctrl: Any, owner: str) -> _Pieces:
    """The LTI form of a controller whose export has a ``_form`` (no constraint active)."""
    form = _form(ctrl)
    if form is None:
        raise InvalidParameterError(
            f"{owner} needs a LinearMPC, OffsetFreeMPC or IntegralMPC (a QP-based controller, whose unconstrained "
            f"law is linear); got {type(ctrl).__name__}.")
    kind, exported = form
    if ctrl.nv:
        raise InvalidParameterError(f"{owner} covers controllers without measured disturbances (nv = 0).")
    if exported.input_delay:
        raise InvalidParameterError(f"{owner} covers controllers without input delay.")
    law = _law(exported)
    if np.any(law.k != 0):
        raise InvalidParameterError(f"{owner} needs a law without a constant term (u_ref = x_ref = 0).")
    extra, names = exported.extra, ctrl.signals.names
    u_names = tuple(f"{n}(t-1)" for n in names["u"])
    if kind == "state":
        # s = u(t-1);  u = Kx x + Kr r + Ku s;  s+ = u
        return _Pieces(law.Ku, law.Kx, law.Kr, law.Ku, law.Kx, law.Kr, u_names, False, ())
    observer = extra["observer"]
    if kind == "disturbance":
        aug = extra["augmented"]
        M, Cm = _constant_gain(observer, extra["kalman_gain"], owner), observer.C_m
        na, nu = aug.nx, ctrl.nu
        F = np.eye(na) - M @ Cm  # x(t|t) = F x(t|t-1) + M y_m
        # s = [x(t|t-1); u(t-1)];  u = Kx (F xp + M y_m) + Ku up + Kr r
        Cc = np.hstack([law.Kx @ F, law.Ku])
        Dm, Dr = law.Kx @ M, law.Kr
        Ac = np.vstack([np.hstack([aug.A @ F, np.zeros((na, nu))]) + aug.B @ Cc, Cc])
        Bm = np.vstack([aug.A @ M + aug.B @ Dm, Dm])
        Br = np.vstack([aug.B @ Dr, Dr])
        x_names = tuple(f"{n}_hat" for n in aug.names["x"]) + tuple(f"{n}(t-1)" for n in aug.names["u"])
        return _Pieces(Ac, Bm, Br, Cc, Dm, Dr, x_names, True, tuple(extra["measured"]))
    model, nx, nu, ny = ctrl.model, ctrl.nx, ctrl.nu, ctrl.ny
    measured = tuple(extra["measured"])
    nm = len(measured)
    Sm = np.eye(ny)[list(measured)]  # r_m = Sm r
    Kxp, Kq = law.Kx[:, :nx], law.Kx[:, nx:]
    Dr_all = law.Kr + law.Kv @ Sm  # r enters as the reference and as the measured disturbance r_m
    Cm = extra["integrator"][0]
    q_names = tuple(extra["extended"].names["x"][nx:])
    if observer is None:
        # s = [q; u(t-1)];  m = x;  u = Kxp x + Kq q + Ku up + Dr r;  q+ = q + Cm x - Sm r
        Cc = np.hstack([Kq, law.Ku])
        Ac = np.vstack([np.hstack([np.eye(nm), np.zeros((nm, nu))]), Cc])
        return _Pieces(Ac, np.vstack([Cm, Kxp]), np.vstack([-Sm, Dr_all]), Cc, Kxp, Dr_all, q_names + u_names,
                       False, ())
    M, Cmo = _constant_gain(observer, getattr(observer, "M", None), owner), observer.C_m
    F = np.eye(nx) - M @ Cmo
    # s = [x(t|t-1); q; u(t-1)];  m = y_m;  xf = F xp + M y_m;  u = Kxp xf + Kq q + Ku up + Dr r
    Cc = np.hstack([Kxp @ F, Kq, law.Ku])
    Dm = Kxp @ M
    top = np.hstack([model.A @ F, np.zeros((nx, nm + nu))]) + model.B @ Cc
    mid = np.hstack([np.zeros((nm, nx)), np.eye(nm), np.zeros((nm, nu))])  # q+ = q + y_m - r_m
    Ac = np.vstack([top, mid, Cc])
    Bm = np.vstack([model.A @ M + model.B @ Dm, np.eye(nm), Dm])
    Br = np.vstack([model.B @ Dr_all, -Sm, Dr_all])
    x_names = tuple(f"{n}_hat" for n in names["x"]) + q_names + u_names
    return _Pieces(Ac, Bm, Br, Cc, Dm, Dr_all, x_names, True, measured)


def linear_controller(ctrl: Any) -> LinearSystem:
    """The controller with no constraint active, as an LTI system from (measurement, reference) to u.

    The notes' ``ss(mpc)``: the unconstrained MPC gain plus a linear observer is a two-degree-of-
    freedom dynamic controller. Its input is ``[m; r]``, where ``m`` is what ``ctrl.solve`` takes
    (the plant state for LinearMPC and for IntegralMPC with ``observer=None``, the measured
    outputs ``y_m`` otherwise) and ``r`` (ny,) the reference held over the horizon; its output
    is the move u. Its state, zero at the first call, is the controller's memory: the previous
    move u(t-1) for LinearMPC; ``[x_aug(t|t-1); u(t-1)]`` for OffsetFreeMPC;
    ``[x(t|t-1); q; u(t-1)]`` for IntegralMPC (``[q; u(t-1)]`` without observer). The state
    update assumes that ``u_prev`` at each call is the controller's own previous move (as
    :func:`recede.simulate` passes it).

    Parameters
    ----------
    ctrl : LinearMPC, OffsetFreeMPC or IntegralMPC
        A controller without measured disturbances, input delay or constant term (``u_ref = 0``),
        whose observer (if any) has a constant gain.

    Returns
    -------
    LinearSystem
        ``s+ = A s + B [m; r]``, ``u = C s + D [m; r]`` with the controller's ``dt``.

    Raises
    ------
    InvalidParameterError
        An unsupported controller (LPMPC: its law is piecewise affine) or design.
    """
    owner = "linear_controller"
    p = _pieces(ctrl, owner)
    signals = ctrl.signals
    own = signals.names
    m_names = tuple(own["y"][i] for i in p.measured) if p.output_feedback else tuple(own["x"])
    names = {"x": p.state_names, "u": m_names + tuple(f"r_{n}" for n in own["y"]), "y": tuple(own["u"])}
    return LinearSystem(p.Ac, np.hstack([p.Bm, p.Br]), p.Cc, np.hstack([p.Dm, p.Dr]), dt=signals.dt, names=names)


def _check_plant(ctrl: Any, plant: LinearSystem | None, owner: str) -> LinearSystem:
    model = ctrl.model
    plant = model if plant is None else plant
    plant = as_linear_system(plant, "plant", owner)
    if (plant.nx, plant.nu, plant.ny) != (model.nx, ctrl.nu, ctrl.ny):
        raise InvalidParameterError(
            f"plant of {owner} must have the model's sizes (nx={model.nx}, nu={ctrl.nu}, ny={ctrl.ny}); "
            f"got nx={plant.nx}, nu={plant.nu}, ny={plant.ny}.")
    if np.any(plant.D != 0):
        raise InvalidParameterError(f"plant of {owner} must have D = 0 (simulate measures y before u is applied).")
    if plant.nv:
        raise InvalidParameterError(f"plant of {owner} must have no measured disturbance (nv = 0).")
    return plant


def _loop(ctrl: Any, plant: LinearSystem | None, owner: str) -> tuple[LinearSystem, _Pieces, int]:
    """The closed loop with inputs ``[r; d_m; d_u]`` and outputs ``[y; u; m; u + d_u]``.

    ``d_m`` adds to the controller's measurement m (output disturbance or measurement noise on
    y_m; absent, 0 columns, with state feedback), ``d_u`` to the input reaching the plant. The
    state is ``[x; s]`` (plant, then controller). Returns the system, the pieces and ``dim m``.
    """
    plant = _check_plant(ctrl, plant, owner)
    p = _pieces(ctrl, owner)
    A, B, C = plant.A, plant.B, plant.C
    nx, nu, ny = plant.nx, plant.nu, plant.ny
    Cmeas = C[list(p.measured)] if p.output_feedback else np.eye(nx)
    nm = Cmeas.shape[0]
    nd = nm if p.output_feedback else 0
    ns = p.Ac.shape[0]
    # u = Cc s + Dm (Cmeas x + d_m) + Dr r
    Ku_x, Ku_s = p.Dm @ Cmeas, p.Cc
    A_cl = np.block([[A + B @ Ku_x, B @ Ku_s], [p.Bm @ Cmeas, p.Ac]])
    Dm_d = p.Dm[:, :nm] if nd else np.zeros((nu, 0))
    B_r = np.vstack([B @ p.Dr, p.Br])
    B_d = np.vstack([B @ Dm_d, p.Bm if nd else np.zeros((ns, 0))])
    B_u = np.vstack([B, np.zeros((ns, nu))])
    B_cl = np.hstack([B_r, B_d, B_u])
    C_cl = np.vstack([np.hstack([C, np.zeros((ny, ns))]),
                      np.hstack([Ku_x, Ku_s]),
                      np.hstack([Cmeas, np.zeros((nm, ns))]),
                      np.hstack([Ku_x, Ku_s])])
    zeros = np.zeros
    D_cl = np.vstack([np.hstack([zeros((ny, ny)), zeros((ny, nd)), zeros((ny, nu))]),
                      np.hstack([p.Dr, Dm_d, zeros((nu, nu))]),
                      np.hstack([zeros((nm, ny)), np.eye(nm)[:, :nd], zeros((nm, nu))]),
                      np.hstack([p.Dr, Dm_d, np.eye(nu)])])
    x_names = tuple(plant.names["x"]) + p.state_names
    return LinearSystem(A_cl, B_cl, C_cl, D_cl, dt=plant.dt, names={"x": x_names}), p, nm


def closed_loop(ctrl: Any, plant: LinearSystem | None = None, *, disturbances: bool = False) -> LinearSystem:
    """The plant under the unconstrained controller, as an LTI system from the held reference to the output.

    The state is ``[x, s]``: the plant's state, then the controller's memory (see
    :func:`linear_controller`; for LinearMPC ``s = u(t-1)``); the input is the reference r held
    over the horizon, the output the plant's y. Valid while no constraint is active; a zero
    state is the controller's first call from rest (``u0 = 0``).

    Parameters
    ----------
    ctrl : LinearMPC, OffsetFreeMPC or IntegralMPC
        The controller (see :func:`linear_controller` for what is supported).
    plant : LinearSystem, optional
        The plant closed by the law (the controller's model if omitted); same sizes as the model, D = 0.
    disturbances : bool, default False
        Also take the loop's disturbances as inputs and return the moves as outputs: inputs
        ``[r; d_m; d_u]``, where ``d_m`` adds to the controller's measurement (the measured
        outputs; absent with state feedback) and ``d_u`` to the input reaching the plant (an
        input bias: ``w = B d_u``); outputs ``[y; u]``.

    Returns
    -------
    LinearSystem
        ``x_cl+ = A_cl x_cl + B_cl r``, ``y = C_cl x_cl``; ``A_cl``'s eigenvalues are the closed-loop poles.
    """
    loop, p, nm = _loop(ctrl, plant, "closed_loop")
    ny, nu = ctrl.ny, ctrl.nu
    own = ctrl.signals.names
    y_names = tuple((plant or ctrl.model).names["y"])
    r_names = tuple(f"r_{n}" for n in own["y"])
    if disturbances:
        nd = nm if p.output_feedback else 0
        names = {"x": loop.names["x"],
                 "u": r_names + tuple(f"d_{n}" for n in (own["y"][i] for i in p.measured))[:nd]
                 + tuple(f"d_{n}" for n in own["u"]),
                 "y": y_names + tuple(own["u"])}
        return LinearSystem(loop.A, loop.B, loop.C[: ny + nu], loop.D[: ny + nu], dt=loop.dt, names=names)
    names = {"x": loop.names["x"], "u": r_names, "y": y_names}
    return LinearSystem(loop.A, loop.B[:, :ny], loop.C[:ny], loop.D[:ny, :ny], dt=loop.dt, names=names)


def closed_loop_poles(ctrl: Any, plant: LinearSystem | None = None) -> NDArray[np.complex128]:
    """Eigenvalues of the unconstrained closed loop (see :func:`closed_loop`), largest modulus first.

    Parameters
    ----------
    ctrl : LinearMPC, OffsetFreeMPC or IntegralMPC
        The controller.
    plant : LinearSystem, optional
        The plant (the controller's model if omitted).

    Returns
    -------
    ndarray of complex
        Discrete-time poles; the loop is stable when all have modulus below 1.
    """
    loop, _, _ = _loop(ctrl, plant, "closed_loop_poles")
    poles = np.linalg.eigvals(loop.A).astype(np.complex128)
    return poles[np.argsort(-np.abs(poles), kind="stable")]


class FrequencyResponse(NamedTuple):
    """A frequency response: ``omega`` (k,) in rad/s and ``response`` (k, outputs, inputs), complex.

    ``response[i] = C (z I - A)^{-1} B + D`` at ``z = exp(1j * omega[i] * dt)``.
    """

    omega: FloatArray
    response: NDArray[np.complex128]


def _grid(omega: Any, dt: float, points: int, owner: str) -> FloatArray:
    if omega is None:
        nyquist = np.pi / dt
        return np.logspace(np.log10(1e-3 * nyquist), np.log10(nyquist), points)
    grid = as_vector(omega, "omega", owner=owner)
    if np.any(grid < 0):
        raise InvalidParameterError(f"omega of {owner} must be frequencies >= 0 in rad/s; got {describe(omega)}.")
    return grid


def _evaluate(system: LinearSystem, grid: FloatArray) -> NDArray[np.complex128]:
    A, B, C, D = system.A, system.B, system.C, system.D
    eye = np.eye(A.shape[0])
    out = np.empty((grid.size, C.shape[0], B.shape[1]), dtype=np.complex128)
    for i, w in enumerate(grid):
        z = np.exp(1j * w * system.dt)
        out[i] = C @ np.linalg.solve(z * eye - A, B) + D
    return out


def frequency_response(system: LinearSystem, omega: Any = None, *, points: int = 200) -> FrequencyResponse:
    """The discrete-time frequency response of ``system`` at ``z = exp(j omega dt)``.

    Parameters
    ----------
    system : LinearSystem
        Any discrete-time LTI system.
    omega : array_like, optional
        Frequencies in rad/s (>= 0); by default ``points`` log-spaced from 1e-3 to 1 times the
        Nyquist frequency ``pi / dt``.
    points : int, default 200
        Size of the default grid.

    Returns
    -------
    FrequencyResponse
        ``(omega, response)`` with ``response`` of shape (len(omega), ny, nu).
    """
    owner = "frequency_response"
    system = as_linear_system(system, "system", owner)
    grid = _grid(omega, system.dt, as_int(points, "points", owner=owner, minimum=2), owner)
    return FrequencyResponse(grid, _evaluate(system, grid))


def _sensitivity_system(ctrl: Any, plant: LinearSystem | None, at: str, owner: str) -> LinearSystem:
    at = as_choice(at, "at", owner=owner, choices=("output", "input"))
    loop, p, nm = _loop(ctrl, plant, owner)
    ny, nu = ctrl.ny, ctrl.nu
    nd = nm if p.output_feedback else 0
    if at == "output":
        if not p.output_feedback:
            raise InvalidParameterError(
                f"{owner}(at='output') needs an output-feedback controller (one that measures y); "
                f"{type(ctrl).__name__} here feeds back the state. Use at='input' (the loop broken at the "
                "plant input).")
        cols, rows = slice(ny, ny + nd), slice(ny + nu, ny + nu + nm)
    else:
        cols, rows = slice(ny + nd, ny + nd + nu), slice(ny + nu + nm, ny + nu + nm + nu)
    return LinearSystem(loop.A, loop.B[:, cols], loop.C[rows], loop.D[rows, cols], dt=loop.dt)


def sensitivity(ctrl: Any, plant: LinearSystem | None = None, omega: Any = None, *, at: str = "output",
                points: int = 200) -> FrequencyResponse:
    """The sensitivity S of the unconstrained loop over frequency (discrete time, z = exp(j omega dt)).

    With the controller's measurement feedback ``u = K(z) m + ...`` and the plant ``m = P(z) u``,
    the loop gain is ``L = -P K`` (negative-feedback convention), and

    - ``at="output"`` (default, output-feedback controllers): ``S = (I + P_m K_m)^{-1}`` over the
      measured outputs, the map from an additive disturbance on ``y_m`` to ``y_m``, (nm, nm);
    - ``at="input"``: ``S_i = (I + K P)^{-1}``, from a disturbance added to the plant input to
      the input reaching the plant, (nu, nu); it also covers state feedback (LinearMPC).

    Parameters
    ----------
    ctrl : LinearMPC, OffsetFreeMPC or IntegralMPC
        The controller (see :func:`linear_controller`).
    plant : LinearSystem, optional
        The plant (the controller's model if omitted).
    omega : array_like, optional
        Frequencies in rad/s; the default grid of :func:`frequency_response`.
    at : {"output", "input"}
        Where the loop is broken.
    points : int, default 200
        Size of the default grid.

    Returns
    -------
    FrequencyResponse
        ``(omega, S)`` with ``S`` of shape (len(omega), n, n).
    """
    owner = "sensitivity"
    system = _sensitivity_system(ctrl, plant, at, owner)
    return frequency_response(system, omega, points=points)


def complementary_sensitivity(ctrl: Any, plant: LinearSystem | None = None, omega: Any = None, *,
                              at: str = "output", points: int = 200) -> FrequencyResponse:
    """The complementary sensitivity ``T = I - S`` (see :func:`sensitivity`), over frequency.

    At the output, ``T = P_m K_m (I + P_m K_m)^{-1}`` up to the sign convention of ``u = K m``:
    the map from measurement noise (entering with a minus sign) to the measured outputs.

    Parameters
    ----------
    ctrl, plant, omega, at, points : as in :func:`sensitivity`
        The controller, the plant (the controller's model if omitted), the frequencies in rad/s, where the
        loop is broken (``"output"`` or ``"input"``) and the size of the default grid.

    Returns
    -------
    FrequencyResponse
        ``(omega, T)`` with ``T`` of shape (len(omega), n, n).
    """
    owner = "complementary_sensitivity"
    system = _sensitivity_system(ctrl, plant, at, owner)
    grid, S = frequency_response(system, omega, points=points)
    return FrequencyResponse(grid, np.eye(S.shape[1])[None, :, :] - S)
