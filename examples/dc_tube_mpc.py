"""Difference-of-convex tube MPC (DC-TMPC): the notes' experiments, with figures in docs/figures/dc/.

Run:  .venv/bin/python examples/dc_tube_mpc.py   (a few minutes; prints the numbers docs/dc_tube_mpc.md quotes)
"""

from __future__ import annotations

import json
import pathlib
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

import recede as rc  # noqa: E402
from recede.systems import DCDynamics, dc_split, fit_dc_network, fit_dc_polynomial, monomials  # noqa: E402

OUT = pathlib.Path(__file__).resolve().parents[1] / "docs" / "figures" / "dc"
QUICK = "--quick" in sys.argv


def notes_split() -> dict:
    """The notes' example f = exp(-2 (x2 - 0.4)^2 - 2 x1^2): N_s = 50 samples, d = 4, 15 monomials."""
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1, 1, (50, 2))
    f = lambda Z: np.exp(-2 * (Z[:, 1] - 0.4) ** 2 - 2 * Z[:, 0] ** 2)  # noqa: E731
    t = time.perf_counter()
    poly = fit_dc_polynomial(Z, f(Z), 4, domain=([-1, -1], [1, 1]))
    t_poly = time.perf_counter() - t
    t = time.perf_counter()
    net = fit_dc_network(Z, f(Z), (16, 16), max_iterations=1000)
    t_net = time.perf_counter() - t
    T = rng.uniform(-1, 1, (2000, 2))
    s = np.linspace(-1, 1, 200)
    line = np.column_stack([s, np.full_like(s, 0.4)])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, model, name in ((axes[0], poly, "DC polynomial (d = 4, SDP split)"), (axes[1], net, "DC network (16, 16)")):
        ax.plot(s, f(line), "k", lw=2, label="f")
        ax.plot(s, model.value(line)[:, 0], "C3--", label="g - h")
        ax.plot(s, model.convex(line)[:, 0], "C0", label="g (convex)")
        ax.plot(s, model.concave(line)[:, 0], "C1", label="h (convex)")
        ax.set_title(name)
        ax.set_xlabel("x1 (x2 = 0.4)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "split.png", dpi=120)
    plt.close(fig)
    return {"monomials": int(poly.exponents.shape[0]), "sigma": float(poly.margin[0]),
            "poly_rms": float(np.sqrt(np.mean((poly.value(T)[:, 0] - f(T)) ** 2))),
            "net_rms": float(np.sqrt(np.mean((net.value(T)[:, 0] - f(T)) ** 2))),
            "poly_seconds": t_poly, "net_seconds": t_net}


def quadratic_system(nx: int, seed: int) -> tuple[DCDynamics, np.ndarray, np.ndarray]:
    """The notes' test family x+ = A x + B u + sum_i theta_i [x]_{j_i}^2 e_i (one input), seeded."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.1 * rng.normal(size=(nx, nx))
    B = rng.normal(size=(nx, 1)) * 0.3
    E = monomials(nx, 2)
    names = [tuple(e) for e in E]
    coef = np.zeros((nx, E.shape[0]))
    for i in range(nx):
        j = rng.integers(nx)
        e = [0] * nx
        e[j] = 2
        coef[i, names.index(tuple(e))] = rng.uniform(-0.3, 0.3)
    phi = dc_split(E, coef)
    S = np.hstack([np.eye(nx), np.zeros((nx, 1))])
    return DCDynamics(A, B, phi=phi, S=S), A, B


def geometry_table() -> list[dict]:
    """Box vs simplex tubes on the quadratic family (nominal, no W): vertices, iterations, time per problem."""
    rows = []
    for nx in ((2, 3) if QUICK else (2, 3, 4)):
        for seed in range(2 if QUICK else 3):
            model, A, B = quadratic_system(nx, seed)
            K, P = rc.dlqr(A, B, np.eye(nx), np.eye(1))
            x0 = np.full(nx, 0.3)
            for tube in ("box", "simplex"):
                ctrl = rc.DCTubeMPC(model, 8, nu=1, weights=rc.Weights(x=np.eye(nx), u=1.0, terminal=P), gain=K,
                                    constraints=rc.Constraints(x=(-3.0, 3.0), u=(-2.0, 2.0)), tube=tube,
                                    max_iterations=6)
                x, times, iters, ok = x0.copy(), [], [], True
                for _ in range(4):
                    res = ctrl.solve_tube(x)
                    if not res.solution.ok:
                        ok = False
                        break
                    times.append(res.solution.solve_time / len(res.statuses))
                    iters.append(len(res.statuses))
                    x = model.step(x, res.solution.u)
                rows.append({"nx": nx, "seed": seed, "tube": tube, "vertices": ctrl._data.n_vertices, "ok": ok,
                             "time_per_problem": float(np.mean(times)) if times else float("nan"),
                             "iterations": float(np.mean(iters)) if iters else float("nan"),
                             "cost0": float(res.costs[-1]) if ok else float("nan")})
                print("  geometry", rows[-1], flush=True)
    return rows


def small_design(model: DCDynamics, **kw: object) -> rc.DCTubeMPC:
    dt = 0.2
    A, B = np.array([[1.0, dt], [0.0, 1.0]]), np.array([[0.0], [dt]])
    K = -scipy.signal.place_poles(A, B, [0.6, 0.9]).gain_matrix
    T = np.linalg.inv(np.linalg.eig(A + B @ K)[1].real)
    P = rc.dlqr(A, B, np.eye(2), np.eye(1))[1]
    return rc.DCTubeMPC(model, 10, nu=1, weights=rc.Weights(x=np.eye(2), u=1.0, terminal=P), gain=K, transform=T,
                        constraints=rc.Constraints(x=([-2.0, -1.0], [2.0, 1.0]), u=(-1.0, 1.0),
                                                   terminal_set=rc.Box([-0.2, -0.2], [0.2, 0.2])), **kw)


def small_model() -> DCDynamics:
    dt = 0.2
    E = monomials(2, 2)
    c = np.zeros((1, E.shape[0]))
    names = [tuple(e) for e in E]
    c[0, names.index((1, 1))], c[0, names.index((2, 0))] = 1.0, -0.5
    return DCDynamics(np.array([[1.0, dt], [0.0, 1.0]]), np.array([[0.0], [dt]]), phi=dc_split(E, c),
                      S=np.hstack([np.eye(2), np.zeros((2, 1))]), E=np.array([[0.0], [dt]]))


def nominal_and_robust() -> dict:
    """The small system x+ = [x1 + 0.2 x2; x2 + 0.2 (u + x1 x2 - x1^2 / 2)]: tubes, costs, Monte Carlo."""
    model = small_model()
    out: dict = {}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, tube in zip(axes, ("box", "simplex")):
        ctrl = small_design(model, tube=tube, disturbance=rc.Box([-0.003] * 2, [0.003] * 2))
        res = ctrl.solve_tube(np.array([0.4, 0.0]))
        for V in res.vertices[1:]:
            rc.Polytope.from_vertices(V).plot(ax, alpha=0.3)
        ax.plot(*res.solution.X.T, "k.-", label="nominal plan")
        ax.set_title(f"{tube} tube from (0.4, 0), W = 0.003 box (cost {res.costs[-1]:.3f})", fontsize=9)
        ax.set_xlabel("x1")
        ax.set_ylabel("x2")
        out[f"robust_{tube}_cost"] = res.costs[-1]
        out[f"robust_{tube}_iterations"] = len(res.statuses)
    fig.tight_layout()
    fig.savefig(OUT / "tubes.png", dpi=120)
    plt.close(fig)
    # nominal closed loop: costs per iteration and per step
    ctrl = small_design(model)
    x, history = np.array([0.6, 0.0]), []
    for _ in range(15):
        res = ctrl.solve_tube(x)
        history.append(res.costs)
        x = model.step(x, res.solution.u)
    out["nominal_costs"] = [list(map(float, h)) for h in history]
    # robust Monte Carlo (disturbances at the vertices of W and inside)
    runs = 4 if QUICK else 10
    rng = np.random.default_rng(0)
    violations, outside, steps = 0, 0, 0
    for _ in range(runs):
        ctrl = small_design(model, disturbance=rc.Box([-0.003] * 2, [0.003] * 2))
        x = rng.uniform([-0.5, -0.2], [0.5, 0.2])
        for _ in range(10):
            res = ctrl.solve_tube(x)
            if not res.solution.usable:
                violations += 1
                break
            w = rng.choice([-0.003, 0.003], 2) * rng.uniform(0.5, 1.0, 2)
            x_next = model.step(x, res.solution.u) + w
            outside += not res.contains(1, x_next, tol=1e-9)
            violations += int(np.any(np.abs(x_next) > [2.0, 1.0]) or np.any(np.abs(res.solution.u) > 1 + 1e-9))
            x, steps = x_next, steps + 1
    out["mc"] = {"runs": runs, "steps": steps, "violations": violations, "outside_tube": outside}
    return out


def bioreactor() -> dict:
    """Adaptive (SME) vs non-adaptive DC-TMPC on the bioreactor."""
    steps = 15 if QUICK else 40
    result: dict = {}
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    for adaptive in (True, False):
        ex = rc.examples.bioreactor(adaptive=adaptive, steps=steps)
        t = time.perf_counter()
        run = ex.run()
        key = "adaptive" if adaptive else "robust"
        result[key] = {"P_final": float(run.x[-1, 2]), "X_final": float(run.x[-1, 0]), "V_final": float(run.x[-1, 3]),
                       "statuses": {name: sum(s.name == name for s in run.statuses)
                                    for name in sorted({s.name for s in run.statuses})},
                       "steps": len(run.statuses), "inside": bool(all(run.inside)),
                       "violations": run.violations, "seconds": time.perf_counter() - t,
                       "fit_error": ex.fit_error.tolist()}
        hours = np.arange(run.x.shape[0])
        for i, (ax, name) in enumerate(zip(axes.flat[:3], ("X (g/L)", "S (g/L)", "P (g/L)"))):
            ax.plot(hours, run.x[:, i], label=key)
            ax.set_ylabel(name)
            ax.set_xlabel("t (h)")
        if adaptive:
            lo = np.array([b[0] for b in run.parameter_boxes])
            hi = np.array([b[1] for b in run.parameter_boxes])
            ax = axes[1, 1]
            ax.fill_between(hours[:-1], 1 / hi[:, 0], 1 / lo[:, 0], alpha=0.3, label="Y_X/S bounds (SME)")
            ax.axhline(0.5, color="k", ls="--", label="true Y_X/S")
            ax.set_xlabel("t (h)")
            ax.legend(fontsize=8)
            result[key]["Y_XS_interval"] = [float(1 / hi[-1, 0]), float(1 / lo[-1, 0])]
            result[key]["S_i_interval"] = [float(lo[-1, 1]), float(hi[-1, 1])]
    axes[0, 0].legend()
    fig.tight_layout()
    fig.savefig(OUT / "bioreactor.png", dpi=120)
    plt.close(fig)
    return result


def quadcopter() -> dict:
    ex = rc.examples.quadcopter_dc(steps=10 if QUICK else 25)
    ctrl, x = ex.controller, np.array(ex.x0)
    xs, us, inside, t = [x.copy()], [], [], time.perf_counter()
    for _ in range(ex.steps):
        res = ctrl.solve_tube(x)
        if not res.solution.usable:
            break
        x_next = ex.plant.step(x, res.solution.u)
        inside.append(res.contains(1, x_next, tol=1e-7))
        x = x_next
        xs.append(x.copy())
        us.append(np.array(res.solution.u))
    X, U = np.array(xs), np.array(us)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    tt = np.arange(X.shape[0]) * ex.plant.dt
    for i, name in enumerate(("pitch a (rad)", "vy (m/s)", "vz (m/s)", "pitch rate (rad/s)")):
        axes[0].plot(tt, X[:, i], label=name)
    axes[0].legend(fontsize=8)
    axes[0].set_xlabel("t (s)")
    axes[1].step(tt[:-1], U, where="post")
    axes[1].legend(["u1 thrust", "u2 torque"], fontsize=8)
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(OUT / "quadcopter.png", dpi=120)
    plt.close(fig)
    return {"steps": int(U.shape[0]), "final_state": X[-1].tolist(), "inside": bool(all(inside)),
            "max_abs_u": float(np.abs(U).max()), "seconds": time.perf_counter() - t,
            "fit_error": ex.fit_error.tolist()}


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    if "--geometry" in sys.argv:
        rows = geometry_table()
        (OUT / "geometry.json").write_text(json.dumps(rows, indent=1))
        return
    if "--bioreactor" in sys.argv:
        result = bioreactor()
        print("bioreactor", result, flush=True)
        (OUT / "bioreactor.json").write_text(json.dumps(result, indent=1))
        return
    report = {"split": notes_split()}
    print("split", report["split"], flush=True)
    report["small"] = nominal_and_robust()
    print("small", {k: v for k, v in report["small"].items() if k != "nominal_costs"}, flush=True)
    report["geometry"] = geometry_table()
    report["bioreactor"] = bioreactor()
    print("bioreactor", report["bioreactor"], flush=True)
    report["quadcopter"] = quadcopter()
    print("quadcopter", report["quadcopter"], flush=True)
    (OUT / "results.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
