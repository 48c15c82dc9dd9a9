"""Nonlinear MPC of the notes' quadcopter: SQP vs real-time iteration vs LTV; writes PNGs and a JSON summary.

    python examples/nonlinear_mpc.py [--out docs/figures/nonlinear] [--repeats 3] [--steps 60]

closed_loop.png   velocities, pitch, pitch rate and inputs from X0 = (0, 0, 0.3, 12, -4, 0) for 6 s, the three
                  modes of rc.examples.quadcopter() (N = 20, dt = 0.1 s), with the notes' bounds
drag_plant.png    the same controllers on a plant the model does not know: linear drag 0.3 * (y', z') and
                  a 10 % thrust loss, where RTI (shifted multiple-shooting plan) and LTV (rollout about
                  the measured state) differ
rti_kkt.png       the KKT residual of every step of the RTI loop (one QP per step) and of SQP's first
                  step, iteration by iteration
summary.json      closed-loop costs, per-step solve times (median and max over --repeats runs), SQP
                  iterations, and the agreement of SQP's optimum with IPOPT's at X0

Linear algebra threads are pinned to one (OPENBLAS_NUM_THREADS=1 before NumPy loads): on a shared
two-core machine threaded BLAS made a 160 x 160 product 70x slower (see ../shared/PITFALLS.md).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import recede as rc  # noqa: E402
from recede.examples._quadcopter import GRAVITY, X0  # noqa: E402

Q = np.diag([0.0, 0.0, 10.0, 1.0, 1.0, 0.1])
R = np.diag([0.1, 0.1])
MODES = ("sqp", "rti", "ltv")
COLORS = {"sqp": "C0", "rti": "C1", "ltv": "C2"}


def drag_field(x: Any, u: Any) -> Any:
    """The 'true' plant of drag_plant.png: 10 % less thrust and linear drag 0.3 on both velocities."""
    thrust = 0.9 * (u[0] + GRAVITY)
    return np.array([x[3], x[4], x[5], thrust * np.sin(x[2]) - 0.3 * x[3],
                     thrust * np.cos(x[2]) - GRAVITY - 0.3 * x[4], u[1]])


def closed_loop_cost(result: Any) -> float:
    return float(sum(x @ Q @ x for x in result.x[1:]) + sum(u @ R @ u for u in result.u))


def run_modes(plant: Any, repeats: int, steps: int) -> dict[str, dict[str, Any]]:
    example = rc.examples.quadcopter()
    runs: dict[str, dict[str, Any]] = {}
    for mode in MODES:
        times = []
        result = None
        for _ in range(repeats):
            result = rc.simulate(plant, example.controllers[mode].replace(), example.x0, steps)
            times.append(result.solve_time)
        assert result is not None
        per_step = np.array(times)
        runs[mode] = {"result": result, "cost": closed_loop_cost(result),
                      "median_ms": float(np.median(per_step) * 1e3), "max_ms": float(per_step.max() * 1e3),
                      "iterations": int(result.iterations.sum()), "final": result.x[-1].tolist()}
    return runs


def ipopt_agreement(horizon: int = 20) -> dict[str, Any]:
    """SQP at X0 against the same problem written with casadi.Opti (RK4 by hand) and solved by IPOPT."""
    mpc = rc.examples.quadcopter().controller.replace(tol=1e-9)
    start = time.perf_counter()
    sol = mpc.solve(X0)
    sqp_time = time.perf_counter() - start
    opti = ca.Opti()
    X, U = opti.variable(6, horizon + 1), opti.variable(2, horizon)
    opti.subject_to(X[:, 0] == np.array(X0))
    dt, cost = 0.1, 0

    def f(x: Any, u: Any) -> Any:
        thrust = u[0] + GRAVITY
        return ca.vertcat(x[3], x[4], x[5], thrust * ca.sin(x[2]), thrust * ca.cos(x[2]) - GRAVITY, u[1])

    for k in range(horizon):
        xk, uk = X[:, k], U[:, k]
        k1 = f(xk, uk)
        k2 = f(xk + dt / 2 * k1, uk)
        k3 = f(xk + dt / 2 * k2, uk)
        k4 = f(xk + dt * k3, uk)
        opti.subject_to(X[:, k + 1] == xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        opti.subject_to(opti.bounded(-10, uk, 10))
        opti.subject_to(opti.bounded([-3, -30, -10, -1], X[2:, k + 1], [3, 30, 10, 1]))
        cost += ca.mtimes([X[:, k + 1].T, Q, X[:, k + 1]]) + ca.mtimes([uk.T, R, uk])
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10, "bound_relax_factor": 0.0,
                                                  "sb": "yes"})
    start = time.perf_counter()
    ref = opti.solve()
    ipopt_time = time.perf_counter() - start
    U_ref = np.asarray(ref.value(U)).T
    return {"horizon": horizon, "max_abs_U_difference": float(np.abs(sol.U - U_ref).max()),
            "cost_sqp": sol.cost, "cost_ipopt": float(ref.value(cost)),
            "relative_cost_difference": abs(sol.cost - float(ref.value(cost))) / float(ref.value(cost)),
            "sqp_iterations": sol.iterations, "sqp_kkt_residual": sol.kkt_residual,
            "sqp_seconds_cold": sqp_time, "ipopt_seconds_cold": ipopt_time,
            "ipopt_iterations": int(ref.stats()["iter_count"])}


def plot_runs(runs: dict[str, dict[str, Any]], title: str, path: Path) -> None:
    fig = Figure(figsize=(11, 7))
    axes = fig.subplots(2, 3, sharex=True)
    panels = [(3, "y' [m/s]", 30.0), (4, "z' [m/s]", 10.0), (2, "pitch a [rad]", 3.0), (5, "a' [rad/s]", 1.0)]
    for ax, (i, label, bound) in zip(axes.flat[:4], panels):
        for mode, run in runs.items():
            res = run["result"]
            ax.plot(res.t, res.x[:, i], color=COLORS[mode], label=mode.upper())
        if bound <= 3.0:
            for sign in (-1, 1):
                ax.axhline(sign * bound, color="k", lw=0.8, ls="--")
        ax.set_ylabel(label)
    for ax, j, label in ((axes.flat[4], 0, "u1 thrust [m/s^2]"), (axes.flat[5], 1, "u2 [rad/s^2]")):
        for mode, run in runs.items():
            res = run["result"]
            ax.step(res.t[:-1], res.u[:, j], where="post", color=COLORS[mode])
        for sign in (-1, 1):
            ax.axhline(sign * 10.0, color="k", lw=0.8, ls="--")
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes.flat[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")


def plot_kkt(path: Path, steps: int) -> dict[str, Any]:
    example = rc.examples.quadcopter("rti")
    mpc, plant = example.controller.replace(), example.plant
    x, u_prev, kkt = np.array(example.x0), np.zeros(2), []
    for _ in range(steps):
        sol = mpc.solve(x, u_prev=u_prev)
        kkt.append(sol.kkt_residual)
        x, u_prev = plant.step(x, sol.u), sol.u
    first = rc.examples.quadcopter().controller.replace().solve(np.array(X0))
    fig = Figure(figsize=(10, 3.6))
    left, right = fig.subplots(1, 2)
    left.semilogy(np.arange(len(kkt)) * 0.1, kkt, "o-", ms=3, color=COLORS["rti"])
    left.set_xlabel("t [s]")
    left.set_ylabel("KKT residual after the step's QP")
    left.set_title("RTI: one QP per step")
    right.semilogy(first.history, "o-", color=COLORS["sqp"])
    right.set_xlabel("SQP iteration")
    right.set_title(f"SQP at X0 (cold start): {first.iterations} iterations")
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return {"rti_kkt_first": kkt[0], "rti_kkt_at_1s": kkt[min(10, steps - 1)],
            "rti_kkt_at_3s": kkt[min(30, steps - 1)], "rti_kkt_last": kkt[-1], "sqp_cold_history": list(first.history)}


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/nonlinear"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=60, help="closed-loop steps (60 = 6 s, the example's)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    nominal = run_modes(rc.examples.quadcopter_system(), args.repeats, args.steps)
    plot_runs(nominal, "Quadcopter, nominal plant: SQP, RTI and LTV (N = 20, dt = 0.1 s)", args.out / "closed_loop.png")
    drag = rc.NonlinearSystem(drag_field, 6, 2, dt=0.1, substeps=4)
    mismatch = run_modes(drag, args.repeats, args.steps)
    plot_runs(mismatch, "Plant with drag and 10 % thrust loss (the model has neither)", args.out / "drag_plant.png")
    summary = {
        "nominal": {m: {k: v for k, v in r.items() if k != "result"} for m, r in nominal.items()},
        "drag_plant": {m: {k: v for k, v in r.items() if k != "result"} for m, r in mismatch.items()},
        "ipopt": ipopt_agreement(),
        "kkt": plot_kkt(args.out / "rti_kkt.png", args.steps),
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
