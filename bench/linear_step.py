"""Per-step wall time of linear MPC in a closed loop: recede.LinearMPC against hand-written and peer routes.

Usage::

    python bench/linear_step.py --json out/bench_linear_step.json [--steps 200] [--repeat 3]

Two problems (see ``docs/benchmarks.md``):

afti16  the notes' AFTI-16 (ZOH at Ts = 0.05 s), N = 10, Nu = 3, output tracking, soft |y1| <= 0.5
chain   six masses in a line (12 states, 3 forces), ZOH at 0.5 s, N = 20, LQR terminal weight,
        |u| <= 0.5 and |positions| <= 4
afti16_n100, afti16_n200   AFTI-16 over N = 100 and 200 steps (not run unless named in --problems):
        condensed, this unstable plant's QP is lost to round-off; the default route keeps the states

Methods, each driving the same nominal closed loop ``x+ = A x + B u`` for ``--steps`` steps:

linearmpc             ``mpc(x, r=..., u_prev=...)`` of recede.LinearMPC with its defaults (DAQP; condensed,
                      or sparse where condensing is unsound: the long AFTI-16 horizons)
daqp_model            a daqp.Model set up once on LinearMPC's condensed QP (H, F, f0, A, wl, Sl, wu, Su,
                      lb, ub of ``mpc.qp``); theta formed by hand in a preallocated vector, then
                      f = f0 + F' theta, bupper = (ub, wu + Su theta), blower = (lb, wl + Sl theta) written in
                      place, update, solve. The ratios of the target are taken against this one.
daqp_model_stacked    the same, with the three vectors from one stacked matrix-vector product (what
                      recede's backend does): the floor for any Python code around daqp.Model
osqp_model            an osqp.OSQP set up once by hand on LinearMPC(formulation="sparse")'s QP (simple bounds
                      as identity rows), with the settings recede's OSQP backend uses (eps 1e-8, polished,
                      warm-started); q, l, u formed by hand each step. The peer of linearmpc_sparse_osqp,
                      with which it runs in lockstep ("x osqp" in the table)
cvxpy_osqp            cvxpy with Parameters (x0, r, u_prev), states as variables, OSQP eps 1e-5,
                      polished, warm-started
cvxpy_clarabel        the same cvxpy problem solved by Clarabel
linearmpc_osqp        LinearMPC(solver="osqp") (for information)
linearmpc_sparse      LinearMPC(formulation="sparse") with DAQP (for information)
linearmpc_sparse_osqp LinearMPC(formulation="sparse", solver="osqp") (for information)
do_mpc                do-mpc (IPOPT on the NLP form), where the problem can be expressed (the chain only:
                      do-mpc has no control horizon, and it penalises soft-constraint slacks linearly)

Before timing, every method's first move at the initial state is compared with LinearMPC's; the
difference goes into the JSON. A method that cannot be imported or built is reported as unavailable;
the benchmark itself never fails because a peer is missing. Setup is never timed; each method gets one
untimed call at the initial state (the agreement check, which also compiles cvxpy problems), then the
timed closed loop starts from that state. Within each repeat the methods run one after another
(round-robin) on fresh controllers, so that a change of machine load affects all of them alike; the
statistics pool the steps of all repeats, and the JSON also holds the ratios within each repeat.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import importlib.metadata
import json
import os
import platform
import sys
import warnings
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

import recede as rc

Step = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (x, u_prev) -> u


# -- problems ------------------------------------------------------------------------------------
@dataclass
class Bench:
    """One benchmark problem: the plant, LinearMPC's arguments, and what a peer needs to rebuild it."""

    name: str
    title: str
    plant: rc.LinearSystem
    horizon: int
    control_horizon: int
    weights: rc.Weights
    constraints: rc.Constraints
    x0: np.ndarray
    r: np.ndarray | None  # held reference (None: no output weight)
    uses_u_prev: bool  # does the problem use u(t-1) (input-increment terms)?
    raw: dict[str, Any] = field(default_factory=dict)  # the plain numbers, for the peers

    def mpc(self, **kwargs: Any) -> rc.LinearMPC:
        return rc.LinearMPC(self.plant, self.horizon, control_horizon=self.control_horizon,
                            weights=self.weights, constraints=self.constraints, **kwargs)


def afti16(horizon: int = 10) -> Bench:
    """AFTI-16 of the notes: 4 states, 2 inputs, 2 outputs; track [0, 10] with soft |y1| <= 0.5."""
    Ac = np.array([[-0.0151, -60.5651, 0.0, -32.174],
                   [-0.0001, -1.3411, 0.9929, 0.0],
                   [0.00018, 43.2541, -0.86939, 0.0],
                   [0.0, 0.0, 1.0, 0.0]])
    Bc = np.array([[-2.516, -13.136], [-0.1689, -0.2514], [-17.251, -1.5766], [0.0, 0.0]])
    Cc = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    plant = rc.LinearSystem.from_continuous(Ac, Bc, Cc, dt=0.05)
    Qy, Rdu, rho = np.array([100.0, 100.0]), np.array([1e-4, 1e-4]), 1e5
    y_lo, y_hi = np.array([-0.5, -np.inf]), np.array([0.5, np.inf])
    return Bench(
        name="afti16" if horizon == 10 else f"afti16_n{horizon}",
        title=f"AFTI-16 (nx=4, nu=2, N={horizon}, Nu=3, soft |y1|<=0.5)", plant=plant,
        horizon=horizon, control_horizon=3, weights=rc.Weights(y=Qy, du=Rdu),
        constraints=rc.Constraints(u=(-25.0, 25.0), y=(y_lo, y_hi), soft={"y": rho}),
        x0=np.zeros(4), r=np.array([0.0, 10.0]), uses_u_prev=True,
        raw=dict(Qy=np.diag(Qy), Rdu=np.diag(Rdu), rho=rho, u_max=25.0, y_lo=y_lo, y_hi=y_hi),
    )


def chain() -> Bench:
    """Six unit masses between two walls, springs k=1 and dampers c=0.1; forces on masses 1, 3, 5."""
    n = 6
    L = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)  # neighbours and walls
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-1.0 * L, -0.1 * L]])
    E = np.zeros((n, 3))
    E[[0, 2, 4], [0, 1, 2]] = 1.0
    Bc = np.vstack([np.zeros((n, 3)), E])
    plant = rc.LinearSystem.from_continuous(Ac, Bc, dt=0.5)
    x_hi = np.concatenate([np.full(n, 4.0), np.full(n, np.inf)])
    Qx, Ru = np.eye(2 * n), 0.1 * np.eye(3)
    return Bench(
        name="chain", title="chain of 6 masses (nx=12, nu=3, N=20, LQR terminal, |u|<=0.5, |p|<=4)",
        plant=plant, horizon=20, control_horizon=20,
        weights=rc.Weights(x=Qx, u=Ru, terminal="lqr"),
        constraints=rc.Constraints(u=(-0.5, 0.5), x=(-x_hi, x_hi)),
        # all masses displaced by 3.5: the inputs saturate for the first ~19 steps
        x0=np.concatenate([np.full(n, 3.5), np.zeros(n)]), r=None, uses_u_prev=False,
        raw=dict(Qx=Qx, Ru=Ru, u_max=0.5, p_max=4.0, n_pos=n),
    )


PROBLEMS = {"afti16": afti16, "chain": chain,
            # long horizons on the unstable AFTI-16 (spectral radius 1.31 per step): condensing loses the
            # problem to round-off, so LinearMPC's default ("auto") keeps the states (the sparse form)
            "afti16_n100": lambda: afti16(100), "afti16_n200": lambda: afti16(200)}
DEFAULT_PROBLEMS = ("afti16", "chain")


# -- methods -------------------------------------------------------------------------------------
class Unavailable(Exception):
    """The method cannot run here (missing package, or the problem is not expressible)."""


def make_linearmpc(b: Bench, **kwargs: Any) -> Step:
    mpc = b.mpc(**kwargs)
    r, uses_u_prev = b.r, b.uses_u_prev
    if r is not None and uses_u_prev:
        return lambda x, u_prev: mpc(x, r=r, u_prev=u_prev)
    if r is not None:
        return lambda x, u_prev: mpc(x, r=r)
    if uses_u_prev:
        return lambda x, u_prev: mpc(x, u_prev=u_prev)
    return lambda x, u_prev: mpc(x)


def make_daqp_model(b: Bench, stacked: bool = False) -> Step:
    """daqp.Model set up once on LinearMPC's condensed QP; theta and the QP vectors formed by hand.

    ``stacked=False``: the direct transcription of the QP's form, ``f = f0 + F' theta``,
    ``bupper = (ub, wu + Su theta)``, ``blower = (lb, wl + Sl theta)``, each written in place into
    preallocated buffers (``ndarray.dot(out=)`` and an in-place add). ``stacked=True``: one product
    ``[F'; 0; Su; 0; Sl] theta + c`` gives all three vectors at once (what recede's backend does).
    """
    import daqp

    mpc = b.mpc(formulation="condensed")  # only for its QP data and the parameter layout
    qp, lay = mpc.qp, mpc.layout
    nz, nth, nu, m = qp.n_variables, qp.n_parameters, b.plant.nu, qp.n_constraints
    H = np.array(qp.H, dtype=np.float64, order="C")
    A = np.array(qp.A, dtype=np.float64, order="C")
    if m and not np.all(np.any(A != 0.0, axis=1)):
        raise RuntimeError("a QP row without decision variables: not handled by the hand-written route")
    if np.any(qp.equality):
        raise RuntimeError("equality rows: not handled by the hand-written route")
    big = 1e30  # DAQP's infinity
    f0, Ft = qp.f0.copy(), np.ascontiguousarray(qp.F.T)
    Su, Sl = np.ascontiguousarray(qp.Su), np.ascontiguousarray(qp.Sl)
    wu, wl = np.clip(qp.wu, -big, big), np.clip(qp.wl, -big, big)
    if stacked:  # out = M theta + c = [f | bupper = (ub, wu + Su theta) | blower = (lb, wl + Sl theta)]
        M = np.zeros((nz + 2 * (nz + m), nth))
        M[:nz] = Ft
        M[2 * nz: 2 * nz + m] = Su
        M[3 * nz + m:] = Sl
        c = np.concatenate([f0, np.minimum(qp.ub, big), wu, np.maximum(qp.lb, -big), wl])
        out = np.empty(M.shape[0])
        f, bupper, blower = out[:nz], out[nz: 2 * nz + m], out[2 * nz + m:]
    else:
        f = np.empty(nz)
        bupper = np.concatenate([np.minimum(qp.ub, big), np.zeros(m)])
        blower = np.concatenate([np.maximum(qp.lb, -big), np.zeros(m)])
    bu_rows, bl_rows = bupper[nz:], blower[nz:]
    model = daqp.Model()
    settings = model.settings
    settings["presolve"] = 0  # as LinearMPC: presolve would drop rows redundant at the setup bounds
    model.settings = settings
    theta = np.zeros(nth)
    x_part = theta[lay.x]
    r_part = theta[lay.r].reshape(b.horizon, -1) if lay.r is not None else None
    u_part = theta[lay.u_prev] if lay.u_prev is not None else None
    r = b.r if b.r is not None else np.zeros(b.plant.ny)
    # setup at theta = 0; DAQP keeps pointers to what setup gets, so it gets copies, and every
    # update passes the buffers again
    if stacked:
        out[:] = c
    else:
        f[:], bu_rows[:], bl_rows[:] = f0, wu, wl
    flag = model.setup(H, f.copy(), A, bupper.copy(), blower.copy())[0]
    if flag < 0:
        raise RuntimeError(f"daqp setup failed ({flag})")

    def step_stacked(x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        x_part[:] = x
        if r_part is not None:
            r_part[:] = r
        if u_part is not None:
            u_part[:] = u_prev
        M.dot(theta, out=out)
        np.add(out, c, out=out)
        model.update(f=f, bupper=bupper, blower=blower)
        z, _, exitflag, _ = model.solve()
        if exitflag < 1:
            raise RuntimeError(f"DAQP exit flag {exitflag}")
        return z[:nu]

    def step(x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        x_part[:] = x
        if r_part is not None:
            r_part[:] = r
        if u_part is not None:
            u_part[:] = u_prev
        Ft.dot(theta, out=f)
        np.add(f, f0, out=f)
        Su.dot(theta, out=bu_rows)
        np.add(bu_rows, wu, out=bu_rows)
        Sl.dot(theta, out=bl_rows)
        np.add(bl_rows, wl, out=bl_rows)
        model.update(f=f, bupper=bupper, blower=blower)
        z, _, exitflag, _ = model.solve()
        if exitflag < 1:
            raise RuntimeError(f"DAQP exit flag {exitflag}")
        return z[:nu]

    return step_stacked if stacked else step


def make_osqp_model(b: Bench) -> Step:
    """osqp.OSQP set up once on LinearMPC(formulation="sparse")'s QP; q, l, u formed by hand per step."""
    import osqp
    import scipy.sparse as sp

    mpc = b.mpc(formulation="sparse")  # only for its QP data and the parameter layout
    qp, lay = mpc.qp, mpc.layout
    nz, nu = qp.n_variables, b.plant.nu
    first = nz - (1 if mpc._resolved.soft else 0) - mpc.control_horizon * nu  # z = [x_1..x_N, u_0.., eps]
    P = sp.triu(sp.csc_matrix(qp.H), format="csc")
    A = sp.vstack([sp.identity(nz, format="csc"), sp.csc_matrix(qp.A)], format="csc")
    lo0, hi0 = np.concatenate([qp.lb, qp.wl]), np.concatenate([qp.ub, qp.wu])
    Ft = np.ascontiguousarray(qp.F.T)
    Sl = np.vstack([np.zeros((nz, qp.n_parameters)), qp.Sl])
    Su = np.vstack([np.zeros((nz, qp.n_parameters)), qp.Su])
    model = osqp.OSQP()
    model.setup(P=P, q=qp.f0.copy(), A=A, l=lo0.copy(), u=hi0.copy(), eps_abs=1e-8, eps_rel=1e-8,
                eps_prim_inf=1e-9, eps_dual_inf=1e-9, polishing=True, polish_refine_iter=10,
                max_iter=200_000, warm_starting=True, verbose=False)
    theta = np.zeros(qp.n_parameters)
    q, lo, hi = np.empty(nz), np.empty(lo0.size), np.empty(hi0.size)
    r = b.r if b.r is not None else np.zeros(b.plant.ny)

    def step(x: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        theta[lay.x] = x
        if lay.r is not None:
            theta[lay.r] = np.tile(r, b.horizon)
        if lay.u_prev is not None:
            theta[lay.u_prev] = u_prev
        Ft.dot(theta, out=q)
        np.add(q, qp.f0, out=q)
        Sl.dot(theta, out=lo)
        np.add(lo, lo0, out=lo)
        Su.dot(theta, out=hi)
        np.add(hi, hi0, out=hi)
        model.update(q=q, l=lo, u=hi)
        res = model.solve(raise_error=False)
        if res.info.status_val != 1:
            raise RuntimeError(f"OSQP status {res.info.status}")
        return np.array(res.x[first:first + nu])

    return step


def _cvxpy_problem(b: Bench) -> tuple[Any, dict[str, Any], Any]:
    """The problem written naturally in cvxpy: states as variables, x0, r, u_prev as Parameters."""
    import cvxpy as cp

    A, B, C = b.plant.A, b.plant.B, b.plant.C
    nx, nu, N, Nu = b.plant.nx, b.plant.nu, b.horizon, b.control_horizon
    raw = b.raw
    x = cp.Variable((N + 1, nx))
    u = cp.Variable((Nu, nu))
    x0 = cp.Parameter(nx, name="x0")
    params: dict[str, Any] = {"x0": x0}
    cons = [x[0] == x0, cp.abs(u) <= raw["u_max"]]
    cost: Any = 0
    if b.name.startswith("afti16"):
        r = cp.Parameter(b.plant.ny, name="r")
        u_prev = cp.Parameter(nu, name="u_prev")
        params.update(r=r, u_prev=u_prev)
        eps = cp.Variable(nonneg=True)
        # weights as square roots: cvxpy's quad_form of a Parameter-dependent argument is not DPP
        Ly, Ldu = np.linalg.cholesky(raw["Qy"]).T, np.linalg.cholesky(raw["Rdu"]).T
        for k in range(N):
            cons.append(x[k + 1] == A @ x[k] + B @ u[min(k, Nu - 1)])
            y = C @ x[k + 1]
            cost += cp.sum_squares(Ly @ (y - r))
            cons += [y[0] <= raw["y_hi"][0] + eps, y[0] >= raw["y_lo"][0] - eps]
        for k in range(Nu):
            du = u[k] - (u_prev if k == 0 else u[k - 1])
            cost += cp.sum_squares(Ldu @ du)
        cost += raw["rho"] * cp.square(eps)
    else:  # chain: terminal weight P_dare in total (DESIGN.md's terminal="lqr")
        P = scipy.linalg.solve_discrete_are(A, B, raw["Qx"], raw["Ru"])
        n_pos = raw["n_pos"]
        for k in range(N):
            cons.append(x[k + 1] == A @ x[k] + B @ u[k])
            cons.append(cp.abs(x[k + 1, :n_pos]) <= raw["p_max"])
            cost += cp.quad_form(u[k], raw["Ru"])
            cost += cp.quad_form(x[k + 1], P if k == N - 1 else raw["Qx"])
    prob = cp.Problem(cp.Minimize(cost), cons)
    if not prob.is_dpp():
        raise RuntimeError("the cvxpy problem is not DPP: Parameters would not be reused")
    return prob, params, u


def make_cvxpy(b: Bench, solver: str) -> Step:
    try:
        import cvxpy as cp
    except ImportError as exc:
        raise Unavailable(f"cvxpy not installed ({exc})") from exc
    if solver not in cp.installed_solvers():
        raise Unavailable(f"cvxpy has no {solver} solver installed")
    prob, params, u = _cvxpy_problem(b)
    options: dict[str, Any] = {"solver": solver, "warm_start": True}
    if solver == "OSQP":
        options.update(eps_abs=1e-5, eps_rel=1e-5, polishing=True, max_iter=20_000)
    x0 = params["x0"]
    r = params.get("r")
    u_prev = params.get("u_prev")
    if r is not None:
        r.value = b.r

    stats = {"inaccurate": 0}

    def step(x: np.ndarray, up: np.ndarray) -> np.ndarray:
        x0.value = x
        if u_prev is not None:
            u_prev.value = up
        with warnings.catch_warnings():  # "Solution may be inaccurate": counted below instead
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(**options)
        if prob.status != "optimal":
            if prob.status != "optimal_inaccurate":
                raise RuntimeError(f"cvxpy/{solver} status {prob.status}")
            stats["inaccurate"] += 1  # the move is used, and the count reported
        return np.array(u.value[0])

    step.stats = stats  # type: ignore[attr-defined]
    return step


def make_do_mpc(b: Bench) -> Step:
    if b.name != "chain":
        raise Unavailable("not expressible in do-mpc: it has no control horizon (move blocking), and its soft "
                          "constraints carry a linear, not quadratic, slack penalty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import casadi
            import do_mpc
    except ImportError as exc:
        raise Unavailable(f"do-mpc not installed ({exc})") from exc
    A, B = b.plant.A, b.plant.B
    nx, nu = b.plant.nx, b.plant.nu
    raw = b.raw
    P = scipy.linalg.solve_discrete_are(A, B, raw["Qx"], raw["Ru"])
    model = do_mpc.model.Model("discrete")
    xs = model.set_variable("_x", "x", shape=(nx, 1))
    us = model.set_variable("_u", "u", shape=(nu, 1))
    model.set_rhs("x", casadi.DM(A) @ xs + casadi.DM(B) @ us)
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = b.horizon
    mpc.settings.t_step = b.plant.dt
    mpc.settings.store_full_solution = False
    mpc.settings.supress_ipopt_output()
    # do-mpc sums lterm over k = 0..N-1 (x_0 is fixed, so its term is a constant) and adds mterm(x_N)
    mpc.set_objective(lterm=xs.T @ casadi.DM(raw["Qx"]) @ xs + us.T @ casadi.DM(raw["Ru"]) @ us,
                      mterm=xs.T @ casadi.DM(P) @ xs)
    mpc.set_rterm(u=np.zeros(nu))
    mpc.bounds["lower", "_u", "u"] = -raw["u_max"] * np.ones(nu)
    mpc.bounds["upper", "_u", "u"] = raw["u_max"] * np.ones(nu)
    x_hi = np.concatenate([np.full(raw["n_pos"], raw["p_max"]), np.full(nx - raw["n_pos"], np.inf)])
    mpc.bounds["lower", "_x", "x"] = -x_hi
    mpc.bounds["upper", "_x", "x"] = x_hi
    mpc.setup()
    mpc.x0 = b.x0.reshape(-1, 1)
    mpc.set_initial_guess()

    def step(x: np.ndarray, up: np.ndarray) -> np.ndarray:
        u = mpc.make_step(x.reshape(-1, 1))
        if not mpc.solver_stats["success"]:
            raise RuntimeError(f"do-mpc: {mpc.solver_stats['return_status']}")
        return np.asarray(u, dtype=np.float64).reshape(nu)

    return step


@dataclass
class Method:
    key: str
    label: str
    build: Callable[[Bench], Step]
    tolerance: float  # expected first-move agreement with LinearMPC (absolute)


METHODS = [
    Method("linearmpc", "recede LinearMPC (defaults: DAQP, auto)", lambda b: make_linearmpc(b), 0.0),
    Method("daqp_model", "hand-written daqp.Model", make_daqp_model, 1e-6),
    Method("daqp_model_stacked", "hand-written daqp.Model, stacked", lambda b: make_daqp_model(b, True), 1e-6),
    Method("osqp_model", "hand-written osqp.OSQP (sparse QP)", make_osqp_model, 1e-6),
    Method("cvxpy_osqp", "cvxpy + OSQP (eps 1e-5, polish)", lambda b: make_cvxpy(b, "OSQP"), 1e-3),
    Method("cvxpy_clarabel", "cvxpy + Clarabel", lambda b: make_cvxpy(b, "CLARABEL"), 1e-6),
    Method("linearmpc_osqp", "LinearMPC solver='osqp'", lambda b: make_linearmpc(b, solver="osqp"), 1e-6),
    Method("linearmpc_sparse", "LinearMPC formulation='sparse'",
           lambda b: make_linearmpc(b, formulation="sparse"), 1e-6),
    Method("linearmpc_sparse_osqp", "LinearMPC sparse + osqp",
           lambda b: make_linearmpc(b, formulation="sparse", solver="osqp"), 1e-6),
    Method("do_mpc", "do-mpc (IPOPT)", make_do_mpc, 1e-2),
]
BASELINE = "daqp_model"  # the ratios of the target are taken against this
FLOOR = "daqp_model_stacked"
LOCKSTEP = ("linearmpc", BASELINE, FLOOR)
SPARSE_PEER = "osqp_model"  # the hand-written peer of LinearMPC(formulation="sparse", solver="osqp")
SPARSE_LOCKSTEP = ("linearmpc_sparse_osqp", SPARSE_PEER)


# -- running -------------------------------------------------------------------------------------
@contextlib.contextmanager
def quiet_stdout() -> Any:
    """Silence what C libraries print on file descriptor 1 (OSQP's "Polishing not needed", IPOPT)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass
class Run:
    times: np.ndarray  # per-step wall time, s
    inputs: np.ndarray  # applied inputs (steps, nu)
    failures: int
    reasons: list[str]


def closed_loops(b: Bench, steppers: list[Step], steps: int) -> list[Run]:
    """Run one nominal closed loop ``x+ = A x + B u`` per stepper, in lockstep.

    At every step each loop takes its step in turn (the order rotates from step to step), so that
    all of them see the same machine load; each keeps its own state, input and solver warm start.
    A failed step holds the previous input.
    """
    A, B, nu = b.plant.A, b.plant.B, b.plant.nu
    n = len(steppers)
    xs = [b.x0.copy() for _ in range(n)]
    u_prevs = [np.zeros(nu) for _ in range(n)]
    runs = [Run(np.empty(steps), np.full((steps, nu), np.nan), 0, []) for _ in range(n)]
    clock = time.perf_counter
    for k in range(steps):
        for i in [(k + j) % n for j in range(n)]:
            step, run = steppers[i], runs[i]
            start = clock()
            try:
                u = step(xs[i], u_prevs[i])
            except Exception as exc:  # noqa: BLE001 - counted and reported, never fatal
                run.times[k] = clock() - start
                run.failures += 1
                if len(run.reasons) < 3:
                    run.reasons.append(f"step {k}: {type(exc).__name__}: {str(exc)[:160]}")
                u = u_prevs[i]
            else:
                run.times[k] = clock() - start
            run.inputs[k] = u
            xs[i] = A @ xs[i] + B @ u
            u_prevs[i] = np.array(u, dtype=np.float64)
    return runs


def closed_loop(b: Bench, step: Step, steps: int) -> Run:
    """One nominal closed loop on its own."""
    return closed_loops(b, [step], steps)[0]


def build(method: Method, b: Bench) -> tuple[Step, float]:
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        step = method.build(b)
    return step, time.perf_counter() - start


def run_problem(b: Bench, steps: int, repeat: int, only: set[str] | None) -> dict[str, Any]:
    always = LOCKSTEP + SPARSE_LOCKSTEP
    methods = [m for m in METHODS if only is None or m.key in only or m.key in always]
    nu = b.plant.nu
    reference = METHODS[0]
    u_ref0 = np.asarray(build(reference, b)[0](b.x0, np.zeros(nu)), dtype=np.float64)
    ref_inputs = closed_loop(b, build(reference, b)[0], steps).inputs
    results: dict[str, dict[str, Any]] = {}
    for m in methods:  # build each once, and check its first move against LinearMPC's
        entry: dict[str, Any] = {"label": m.label}
        try:
            step, setup = build(m, b)
            u0 = np.asarray(step(b.x0, np.zeros(nu)), dtype=np.float64)
        except Unavailable as exc:
            entry.update(available=False, reason=str(exc))
        except Exception as exc:  # noqa: BLE001 - a peer that breaks is reported, never fatal
            entry.update(available=False, reason=f"{type(exc).__name__}: {str(exc)[:200]}")
        else:
            diff = float(np.max(np.abs(u0 - u_ref0)))
            entry.update(available=True, setup_s=setup, first_move=u0.tolist(), first_move_max_abs_diff=diff,
                         tolerance=m.tolerance, agrees=bool(diff <= max(m.tolerance, 1e-9)))
        results[m.key] = entry
    runnable = [m for m in methods if results[m.key]["available"]]
    runs: dict[str, list[Run]] = {m.key: [] for m in runnable}
    inaccurate: dict[str, int] = {m.key: 0 for m in runnable}
    # The DAQP routes take microseconds per step: they run in lockstep, so that their ratios do not
    # depend on the machine's load drifting between loops. The others run one loop after another.
    groups = [[m for m in runnable if m.key in LOCKSTEP], [m for m in runnable if m.key in SPARSE_LOCKSTEP]] + [
        [m] for m in runnable if m.key not in LOCKSTEP + SPARSE_LOCKSTEP]
    for _ in range(repeat):  # every method once per repeat, each on a fresh controller
        for group in groups:
            if not group:
                continue
            steppers = []
            for m in group:
                step, _ = build(m, b)
                step(b.x0, np.zeros(nu))  # the untimed first call, as in the agreement check
                steppers.append(step)
            before = [getattr(step, "stats", {}).get("inaccurate", 0) for step in steppers]
            gc.collect()  # every repeat starts from the same collector state
            for m, run in zip(group, closed_loops(b, steppers, steps)):
                runs[m.key].append(run)
            for m, step, count in zip(group, steppers, before):
                inaccurate[m.key] += getattr(step, "stats", {}).get("inaccurate", 0) - count
    pooled = {key: np.concatenate([r.times for r in rs]) for key, rs in runs.items()}

    def stat(key: str, q: float) -> float:
        return float(np.percentile(pooled[key], q)) if key in pooled else float("nan")

    def per_repeat(key: str, base: str, q: float) -> list[float]:
        """Ratio of the q-th percentiles within each repeat (the DAQP routes ran in lockstep)."""
        if base not in runs:
            return []
        return [float(np.percentile(a.times, q) / np.percentile(c.times, q)) for a, c in zip(runs[key], runs[base])]

    for m in runnable:
        t, rs = pooled[m.key], runs[m.key]
        med, p90 = float(np.median(t)), float(np.percentile(t, 90))
        ratios = {f"{name}_vs_{base}": per_repeat(m.key, base, q)
                  for base in (BASELINE, FLOOR, SPARSE_PEER) for name, q in (("ratio_median", 50), ("ratio_p90", 90))}
        results[m.key].update(
            median_us=med * 1e6, p90_us=p90 * 1e6, mean_us=float(t.mean()) * 1e6, min_us=float(t.min()) * 1e6,
            max_us=float(t.max()) * 1e6, median_per_repeat_us=[float(np.median(r.times)) * 1e6 for r in rs],
            # headline ratios: the median over repeats of the within-repeat ratios (robust to the machine
            # changing speed between repeats); the ratios of the pooled statistics follow
            **{key: float(np.median(values)) if values else float("nan") for key, values in ratios.items()},
            **{f"{key}_per_repeat": values for key, values in ratios.items()},
            ratio_pooled_median_vs_daqp_model=med / stat(BASELINE, 50),
            ratio_pooled_p90_vs_daqp_model=p90 / stat(BASELINE, 90),
            failed_steps=sum(r.failures for r in rs), failure_examples=[x for r in rs for x in r.reasons][:3],
            inaccurate_steps=inaccurate[m.key],
            closed_loop_max_abs_input_diff_vs_linearmpc=max(
                float(np.nanmax(np.abs(r.inputs - ref_inputs))) for r in rs),
        )
    mpc = b.mpc()
    return {"title": b.title, "steps": steps, "repeat": repeat, "x0": b.x0.tolist(),
            "reference": None if b.r is None else b.r.tolist(),
            "qp": {"variables": mpc.qp.n_variables, "rows": mpc.qp.n_constraints,
                   "parameters": mpc.qp.n_parameters},
            "methods": results}


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist, module in (("numpy", "numpy"), ("scipy", "scipy"), ("daqp", "daqp"), ("osqp", "osqp"),
                         ("cvxpy", "cvxpy"), ("clarabel", "clarabel"), ("do-mpc", "do_mpc"),
                         ("casadi", "casadi"), ("recede", "recede")):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    out[dist] = str(getattr(importlib.import_module(module), "__version__", None))
            except ImportError:
                out[dist] = None
    return out


def machine() -> dict[str, Any]:
    cpu = platform.processor() or None
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu,
                            "cpu_count": os.cpu_count()}
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = [round(v, 2) for v in os.getloadavg()]
    return info


def table(report: dict[str, Any]) -> str:
    lines = []
    for prob in report["problems"].values():
        q = prob["qp"]
        lines.append(f"\n{prob['title']}\n  QP: {q['variables']} variables, {q['rows']} rows, "
                     f"{q['parameters']} parameters; {prob['steps']} steps x {prob['repeat']} repeats")
        lines.append(f"  {'method':36s} {'median us':>10s} {'p90 us':>10s} {'x hand':>7s} {'x hand p90':>10s} "
                     f"{'x stacked':>9s} {'x osqp':>7s} {'|du0|':>9s}  fails/inacc.")
        for e in prob["methods"].values():
            if not e["available"]:
                lines.append(f"  {e['label']:36s} unavailable: {e['reason']}")
                continue
            mark = "" if e["agrees"] else "(!)"
            lines.append(f"  {e['label']:36s} {e['median_us']:10.1f} {e['p90_us']:10.1f} "
                         f"{e['ratio_median_vs_daqp_model']:7.2f} {e['ratio_p90_vs_daqp_model']:10.2f} "
                         f"{e['ratio_median_vs_daqp_model_stacked']:9.2f} {e['ratio_median_vs_osqp_model']:7.2f} "
                         f"{e['first_move_max_abs_diff']:9.1e}"
                         f"{mark:3s} {e['failed_steps']}/{e['inaccurate_steps']}")
    lines.append("\nx hand: ratio to the hand-written daqp.Model (three products) of the median and of the p90, "
                 "within each repeat,\nmedian over the repeats; x stacked: the same for the median against the "
                 "hand-written model with one stacked product;\nx osqp: the same against the hand-written osqp.OSQP on the sparse QP; |du0|: max |first move - LinearMPC's| at x0, (!) "
                 "when above the expected tolerance; fails/inacc.: failed steps / steps\na solver flagged inaccurate.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", help="write the results to this JSON file")
    parser.add_argument("--steps", type=int, default=200, help="closed-loop steps per run (default 200)")
    parser.add_argument("--repeat", type=int, default=3, help="closed-loop runs per method (default 3)")
    parser.add_argument("--problems", default=",".join(DEFAULT_PROBLEMS),
                        help=f"comma-separated, of {','.join(PROBLEMS)} (default afti16,chain)")
    parser.add_argument("--only", help="comma-separated method keys (LinearMPC and daqp_model always run)")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeat < 1:
        parser.error("--steps and --repeat must be >= 1")
    names = [p.strip() for p in args.problems.split(",") if p.strip()]
    unknown = [p for p in names if p not in PROBLEMS]
    if unknown:
        parser.error(f"unknown problem(s) {unknown}; choose from {sorted(PROBLEMS)}")
    only = None if args.only is None else {k.strip() for k in args.only.split(",")}
    report: dict[str, Any] = {"command": " ".join([os.path.basename(sys.executable), *sys.argv]),
                              "machine": machine(), "versions": versions(),
                              "timer": "time.perf_counter around each per-step call", "problems": {}}
    for name in names:
        with quiet_stdout():
            report["problems"][name] = run_problem(PROBLEMS[name](), args.steps, args.repeat, only)
    print(table(report))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
