"""The planar drone on a windy day: adaptive robust MPC (uncertainty cancellation) and adaptive tightening MPC against tube MPC.

    python examples/adaptive_drone.py [--out docs/figures/adaptive_mpc] [--steps 60]

Writes, for wind 3 m/s straight down and at 22.5 degrees from the vertical (rc.examples.planar_drone()):

drone_trajectories.png   the (p_x, p_z) paths of the three controllers from x0 = (0.6, -0.3), hover target at 0
drone_positions.png      p_x and p_z against time
drone_learning.png       the scales sigma_j of the estimation-error part of D, and D projected on (v_x, v_z)
                         at t = 0 and at the end (22.5-degree run)
summary.json             drift numbers (mean |p_x|, |p_z| over the last 2 s; final position), median QP
                         times, the adaptive controller's wall time per step, the final parameter interval
                         against the truth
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

COLOURS = {"adaptive": "tab:blue", "learned": "tab:green", "tube": "tab:red"}
LABELS = {"adaptive": "adaptive robust MPC", "learned": "adaptive tightening MPC (learned cost)",
          "tube": "tube MPC (no adaptation)"}
ANGLES = (0.0, 22.5)
WIND = 3.0


def run(steps: int) -> tuple[Any, dict[float, dict[str, Any]], dict[str, Any]]:
    drone = rc.examples.planar_drone()
    runs: dict[float, dict[str, Any]] = {}
    learning: dict[str, Any] = {}
    for angle in ANGLES:
        runs[angle] = {name: drone.simulate(name, wind_speed=WIND, angle=angle, steps=steps, seed=0)
                       for name in COLOURS}
    # the learning curve, by replaying the 22.5-degree loop step by step with the same noise
    ctrl = drone.controllers["adaptive"].replace()
    sim = runs[22.5]["adaptive"]
    sigmas, D_first, D_last, wall = [], None, None, []
    for t in range(steps):
        start = time.perf_counter()
        ctrl(sim.x[t])
        wall.append(time.perf_counter() - start)
        sigmas.append(ctrl.scales)
        if t == 0:
            D_first = ctrl.compound_disturbance()
    D_last = ctrl.compound_disturbance()
    learning.update(sigma=np.array(sigmas), step_ms=1e3 * float(np.median(wall)), D_first=D_first, D_last=D_last,
                    interval=ctrl.estimator_state.interval_hull(), truth=drone.true_parameters(WIND, 22.5))
    return drone, runs, learning


def drift(sim: Any, dt: float, window: float = 2.0) -> dict[str, float]:
    last = sim.x[-int(round(window / dt)):, :2]
    return {"mean_abs_px": float(np.abs(last[:, 0]).mean()), "mean_abs_pz": float(np.abs(last[:, 1]).mean()),
            "final_px": float(sim.x[-1, 0]), "final_pz": float(sim.x[-1, 1])}


def figures(drone: Any, runs: dict[float, dict[str, Any]], learning: dict[str, Any], out: Path) -> None:
    fig = Figure(figsize=(9, 4), layout="constrained")
    for i, angle in enumerate(ANGLES):
        ax = fig.add_subplot(1, 2, i + 1)
        for name, sim in runs[angle].items():
            ax.plot(sim.x[:, 0], sim.x[:, 1], color=COLOURS[name], label=LABELS[name])
            ax.plot(sim.x[-1, 0], sim.x[-1, 1], "o", color=COLOURS[name])
        ax.plot(0, 0, "k+", markersize=12)
        ax.set(title=f"wind {WIND:g} m/s, {angle:g} deg from vertical", xlabel="p_x [m]", ylabel="p_z [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.savefig(out / "drone_trajectories.png", dpi=120)

    fig = Figure(figsize=(9, 5), layout="constrained")
    dt = drone.plant.dt
    for i, angle in enumerate(ANGLES):
        for j, label in enumerate(("p_x [m]", "p_z [m]")):
            ax = fig.add_subplot(2, 2, 2 * j + i + 1)
            for name, sim in runs[angle].items():
                t = np.arange(sim.x.shape[0]) * dt
                ax.plot(t, sim.x[:, j], color=COLOURS[name], label=LABELS[name])
            ax.axhline(0.0, color="k", lw=0.5)
            ax.set(ylabel=label, xlabel="t [s]" if j else None, title=f"{angle:g} deg" if not j else None)
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.savefig(out / "drone_positions.png", dpi=120)

    fig = Figure(figsize=(9, 4), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    sigma = learning["sigma"]
    t = np.arange(sigma.shape[0]) * dt
    for j, name in enumerate(("k V_x / m", "k V_z / m", "k / m")):
        ax.semilogy(t, np.maximum(sigma[:, j], 1e-4), label=name)
    ax.set(xlabel="t [s]", ylabel="sigma_j = rho_j(t) / rho_j(0)", title="estimation-error scales (22.5 deg)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(1, 2, 2)
    P = np.zeros((2, 6))
    P[0, 3] = P[1, 4] = 1.0
    (P @ learning["D_first"]).plot(ax, color="tab:orange", alpha=0.4, label="D at t = 0")
    (P @ learning["D_last"]).plot(ax, color="tab:blue", alpha=0.6, label="D at the end")
    ax.set(xlabel="d_vx [m/s]", ylabel="d_vz [m/s]", title="compound disturbance set, (v_x, v_z) projection")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(out / "drone_learning.png", dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/adaptive_mpc"))
    parser.add_argument("--steps", type=int, default=60)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    drone, runs, learning = run(args.steps)
    figures(drone, runs, learning, args.out)
    summary: dict[str, Any] = {"wind_speed": WIND, "steps": args.steps, "dt": drone.plant.dt, "runs": {}}
    for angle in ANGLES:
        for name, sim in runs[angle].items():
            key = f"{name}@{angle:g}deg"
            summary["runs"][key] = {**drift(sim, drone.plant.dt),
                                    "median_qp_ms": float(1e3 * np.median(sim.solve_time)),
                                    "statuses": sorted({s.name for s in sim.status})}
            print(f"{key:>18}: " + ", ".join(f"{k} {v:.4g}" for k, v in summary["runs"][key].items()
                                            if isinstance(v, float)))
    summary["adaptive_step_ms"] = learning["step_ms"]  # estimator LPs + two QP solves + moves, wall clock
    print(f"adaptive robust MPC, median wall time per step (set-membership LPs + QPs): {learning['step_ms']:.3g} ms")
    box = learning["interval"]
    summary["parameter_interval"] = {"lo": list(map(float, box.lo)), "hi": list(map(float, box.hi)),
                                     "truth": list(map(float, learning["truth"]))}
    print("parameter interval at the end (22.5 deg):", summary["parameter_interval"])
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
