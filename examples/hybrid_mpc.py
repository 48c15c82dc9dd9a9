"""Hybrid MPC of the PWA system of Bemporad & Morari (1999); writes PNGs and a JSON summary.

    python examples/hybrid_mpc.py [--out docs/figures/hybrid] [--steps 20]

The plant: x+ = 0.8 [[cos a, -sin a], [sin a, cos a]] x + [[0], [1]] u, a = pi/3 if x1 >= 0 else -pi/3,
|u| <= 1, and the state box |x_i| <= 10 (the domain of the big-M translation; it is also a constraint).
Cost: Q = I, R = 0.1, P = I, horizon N = 8, from x0 = (1, 1), (-6, 6) and (6, -6).

trajectories.png   closed-loop state trajectories over the two mode regions (quadratic cost, MIQP, solid;
                   inf-norm cost, MILP, dashed)
inputs.png         the inputs, quadratic (MIQP) and inf-norm (MILP) costs, from x0 = (-6, 6)
summary.json       costs, modes, per-step solve times (median / max) and branch-and-bound nodes per solver
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

import recede as rc
from recede.mpc import HybridMPC
from recede.systems import PWASystem

STARTS = ([1.0, 1.0], [-6.0, 6.0], [6.0, -6.0])
HORIZON = 8


def plant() -> PWASystem:
    """The PWA system: mode 0 for x1 >= 0 (a = pi/3), mode 1 for x1 <= 0 (a = -pi/3)."""
    return rc.examples.pwa_rotation_plant()


def controller(pwa: PWASystem, norm: Any = 2, solver: str | None = None, warm_start: bool = True) -> HybridMPC:
    return HybridMPC(pwa, HORIZON, weights=rc.Weights(x=np.eye(2), u=0.1, terminal=np.eye(2)),
                     constraints=rc.Constraints(u=(-1.0, 1.0), x=(-10.0, 10.0)), norm=norm, solver=solver,
                     warm_start=warm_start)


def closed_loop(pwa: PWASystem, ctrl: HybridMPC, x0: Any, steps: int) -> dict[str, Any]:
    x = np.array(x0, dtype=float)
    X, U, times, nodes, modes, cost = [x], [], [], [], [], []
    for _ in range(steps):
        start = time.perf_counter()
        sol = ctrl.solve(x)
        times.append(time.perf_counter() - start)
        sol.raise_for_status()
        U.append(sol.u)
        nodes.append(sol.nodes)
        modes.append(sol.modes[0])
        cost.append(sol.cost)
        x = pwa.step(x, sol.u)
        X.append(x)
    return {"x": np.array(X), "u": np.array(U), "time": np.array(times), "nodes": np.array(nodes),
            "modes": modes, "cost": cost}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures/hybrid")
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pwa = plant()
    variants = {
        "miqp_daqp": dict(norm=2, solver="daqp"),
        "miqp_bnb_warm": dict(norm=2, solver="bnb", warm_start=True),
        "miqp_bnb_cold": dict(norm=2, solver="bnb", warm_start=False),
        "milp_inf_highs_warm": dict(norm="inf", solver="highs", warm_start=True),
        "milp_inf_highs_cold": dict(norm="inf", solver="highs", warm_start=False),
    }
    runs: dict[str, list[dict[str, Any]]] = {}
    summary: dict[str, Any] = {"horizon": HORIZON, "steps": args.steps, "state_box": 10.0, "input_bound": 1.0}
    for name, kw in variants.items():
        ctrl = controller(pwa, **kw)
        summary.setdefault("problem_" + ("miqp" if kw["norm"] == 2 else "milp"), repr(ctrl))
        runs[name] = [closed_loop(pwa, ctrl.replace(), x0, args.steps) for x0 in STARTS]
        times = np.concatenate([r["time"] for r in runs[name]])
        nodes = np.concatenate([r["nodes"] for r in runs[name]])
        summary[name] = {
            "median_solve_ms": round(1e3 * float(np.median(times)), 3),
            "max_solve_ms": round(1e3 * float(times.max()), 3),
            "mean_nodes": round(float(nodes.mean()), 2), "max_nodes": int(nodes.max()),
            "first_cost": [round(r["cost"][0], 6) for r in runs[name]],
            "final_norm_x": [round(float(np.linalg.norm(r["x"][-1])), 6) for r in runs[name]],
        }
    ref = runs["miqp_daqp"]
    summary["max_u_difference_daqp_vs_bnb"] = float(max(np.abs(a["u"] - b["u"]).max()
                                                        for a, b in zip(ref, runs["miqp_bnb_warm"])))
    summary["modes_miqp"] = [r["modes"] for r in ref]

    fig = Figure(figsize=(6.0, 5.0))
    ax = fig.subplots()
    ax.axvspan(0.0, 10.0, color="tab:blue", alpha=0.08, label="mode 0: x1 >= 0, a = pi/3")
    ax.axvspan(-10.0, 0.0, color="tab:orange", alpha=0.08, label="mode 1: x1 < 0, a = -pi/3")
    for color, r, r_inf, x0 in zip(("tab:blue", "tab:green", "tab:red"), ref, runs["milp_inf_highs_warm"], STARTS):
        ax.plot(r["x"][:, 0], r["x"][:, 1], "o-", ms=3, color=color, label=f"x0 = {tuple(x0)}, quadratic")
        ax.plot(r_inf["x"][:, 0], r_inf["x"][:, 1], "x--", ms=4, lw=0.9, color=color, label="inf-norm")
    ax.set_xlim(-10, 10)
    ax.set_ylim(-10, 10)
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_title(f"Hybrid MPC (N = {HORIZON}): closed loop")
    ax.legend(loc="lower left", fontsize=7)
    fig.savefig(out / "trajectories.png", dpi=120, bbox_inches="tight")

    fig = Figure(figsize=(6.5, 3.2))
    ax = fig.subplots()
    for name, label in (("miqp_daqp", "quadratic cost (MIQP)"), ("milp_inf_highs_warm", "inf-norm cost (MILP)")):
        u = runs[name][1]["u"][:, 0]
        ax.step(np.arange(u.size), u, where="post", label=label)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.axhline(-1.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("step t")
    ax.set_ylabel("u")
    ax.set_title("Inputs from x0 = (-6, 6)")
    ax.legend(fontsize=8)
    fig.savefig(out / "inputs.png", dpi=120, bbox_inches="tight")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
