"""Stochastic MPC on a double integrator with Gaussian noise: empirical violation rates against the target.

    python examples/stochastic_mpc.py [--out docs/figures/stochastic] [--runs 10000]

Plant ``x+ = [[1, 1], [0, 1]] x + [[0.5], [1]] u + w``, ``w ~ N(0, diag(0.02^2, 0.05^2))``, |u| <= 1 and the
chance constraint ``P[x2 <= 0.5] >= 0.9`` (a speed limit), weights Q = I, R = 1, LQR terminal weight, N = 8,
from x0 = (-3, 0): the controller drives to the origin at the speed limit for about six steps.

violation_rates.png   P[x2 > 0.5] at every step over ``runs`` closed loops (99 % Clopper-Pearson bands) for
                      StochasticMPC (indirect feedback and reset), ScenarioMPC and a nominal LinearMPC (the same
                      bound as a soft, untightened constraint), against the target 0.1
trajectories.png      the speed x2 of 40 loops under StochasticMPC and under the nominal LinearMPC
stochastic_mpc.json   the rates per step, their maxima, the tightening, run times
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy.stats import beta

import recede as rc

SPEED, RISK, STEPS = 0.5, 0.1, 10  # the case itself is rc.examples.chance_constrained_controllers()


NAMES = {"indirect": "StochasticMPC (indirect feedback)", "reset": "StochasticMPC (reset)",
         "scenario": "ScenarioMPC", "nominal": "LinearMPC (nominal)"}


def case() -> dict[str, Any]:
    plant, noise, controllers = rc.examples.chance_constrained_controllers()
    return {"plant": plant, "noise": noise, "controllers": {NAMES[k]: c for k, c in controllers.items()},
            "x0": np.array([-3.0, 0.0])}


def clopper_pearson(count: np.ndarray, n: int, level: float = 0.99) -> tuple[np.ndarray, np.ndarray]:
    a = 1.0 - level
    lo = np.where(count == 0, 0.0, beta.ppf(a / 2, np.maximum(count, 1), n - count + 1))
    hi = np.where(count == n, 1.0, beta.ppf(1 - a / 2, count + 1, np.maximum(n - count, 1)))
    return lo, hi


def run(runs: int) -> dict[str, Any]:
    c = case()
    out: dict[str, Any] = {"runs": runs, "steps": STEPS, "risk": RISK, "controllers": {}}
    trajectories = {}
    for name, ctrl in c["controllers"].items():
        start = time.perf_counter()
        mc = rc.monte_carlo(c["plant"], ctrl, c["x0"], steps=STEPS, disturbance=c["noise"], runs=runs, keep="all",
                            seed=1)
        elapsed = time.perf_counter() - start
        count = np.count_nonzero(mc.x[:, :, 1] > SPEED, axis=0)
        lo, hi = clopper_pearson(count, runs)
        out["controllers"][name] = {"rate": (count / runs).tolist(), "lower": lo.tolist(), "upper": hi.tolist(),
                                    "max_rate": float(count.max() / runs), "seconds": round(elapsed, 2),
                                    "fallbacks": int(np.count_nonzero(mc.status == 1))}
        trajectories[name] = mc.x[:40, :, 1]
    smpc = c["controllers"]["StochasticMPC (indirect feedback)"]
    out["tightening_x2"] = smpc.tightening["x"][:, 1].tolist()[:STEPS + 1] + [float(smpc.tightening["x"][-1, 1])]
    out["scenarios"] = c["controllers"]["ScenarioMPC"].scenarios
    out["_trajectories"] = trajectories
    out["_smpc"] = smpc
    return out


def figures(result: dict[str, Any], folder: Path) -> None:
    t = np.arange(result["steps"] + 1)
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for (name, data), marker in zip(result["controllers"].items(), "osd^"):
        rate = np.array(data["rate"])
        ax.errorbar(t + 0.06 * "osd^".index(marker), rate, yerr=[rate - data["lower"], np.array(data["upper"]) - rate],
                    marker=marker, ms=4, capsize=2, label=name)
    ax.axhline(result["risk"], color="k", ls="--", lw=1, label=f"target {result['risk']:g}")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("step t")
    ax.set_ylabel("P[x2(t) > 0.5] (empirical, 99 % CP)")
    ax.set_title(f"Violation rate over {result['runs']} closed loops")
    ax.legend(fontsize=8, loc="upper right")
    fig.savefig(folder / "violation_rates.png", dpi=130)

    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    smpc = result["_smpc"]
    bound = SPEED - smpc.tightening["x"][np.minimum(t, smpc.tightening["x"].shape[0] - 1), 1]
    for ax, name in zip(axes, ("StochasticMPC (indirect feedback)", "LinearMPC (nominal)")):
        ax.plot(t, result["_trajectories"][name].T, color="tab:blue", lw=0.6, alpha=0.6)
        ax.axhline(SPEED, color="tab:red", lw=1.2, label="x2 = 0.5")
        if name.startswith("Stochastic"):
            ax.step(t, bound, where="post", color="k", ls="--", lw=1, label="tightened bound for z2")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("step t")
        ax.legend(fontsize=8, loc="lower center")
    axes[0].set_ylabel("speed x2")
    fig.savefig(folder / "trajectories.png", dpi=130)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/stochastic"))
    parser.add_argument("--runs", type=int, default=10_000)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    result = run(args.runs)
    figures(result, args.out)
    public = {k: v for k, v in result.items() if not k.startswith("_")}
    (args.out / "stochastic_mpc.json").write_text(json.dumps(public, indent=1))
    for name, data in result["controllers"].items():
        print(f"{name:36s} max rate {data['max_rate']:.4f}  rate at t=3 {data['rate'][3]:.4f}  "
              f"[{data['lower'][3]:.4f}, {data['upper'][3]:.4f}]  ({data['seconds']} s)")


if __name__ == "__main__":
    main()
