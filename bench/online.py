"""Per-call weights and bounds of recede.LinearMPC against ``replace``: what an online change costs.

Usage::

    python bench/online.py --json out/bench_online.json [--steps 100] [--repeat 3] [--replace-steps 30]

Problems (``--problems``, default all four):

di10, di100       the double integrator x+ = [[1, 1], [0, 1]] x + [0.5, 1]' u, y = x_1, N = Nu = 10 or 100,
                  Qy = 1, Ru = 0.1, Rdu = 0.01, |u| <= 1, |y| <= 5, from x0 = (4, 0) to r = 0 (condensed QP)
afti10, afti100   the notes' AFTI-16 as in bench/linear_step.py (N = 10 or 100, Nu = 3, soft |y1| <= 0.5,
                  r = (0, 10)); at N = 100 the default formulation keeps the states (the sparse QP)

Methods, each driving its own nominal closed loop ``x+ = A x + B u``. They run in two groups, the per-step
ones (call, bounds, weights_same) and the rebuilding ones (weights_new, replace); within a group, at every step
each method takes its own step, in an order that rotates (lockstep, so that the machine's load affects them
alike; the groups apart, so that the rebuilds' large matrices do not evict the per-step ones' from the cache):

call           ``mpc(x, r=r, u_prev=u)``: the design as it is (the floor of every per-call method)
bounds         ``mpc(x, ..., bounds={"u": ..., "y": ...})`` with new values at every step: the input limit
               and a horizon-varying (N, ny) output limit that tighten and relax along the loop
weights_same   ``mpc(x, ..., weights=W)`` with one W at every step (refactored once, then cached)
weights_new    ``mpc(x, ..., weights=W_t)``, W_t alternating between two output weights: a refactorisation
               of the Hessian at every step
replace        ``mpc.replace(weights=...)(x, ...)`` with the weights of weights_new: the rebuild per change
(the group of weights_new and replace runs ``--replace-steps`` steps only: it is slow at N = 100)

The JSON holds per method the median, p90, mean, min and max time per call in microseconds, the ratio of
replace's median to each method's median, and, before timing, the largest difference of a per-call move from
that of a controller rebuilt with the same weights or bounds (the per-call changes are exact: 1e-9 is the
tolerance the tests assert). ``OPENBLAS_NUM_THREADS`` is recorded: on a loaded 2-core machine OpenBLAS's
second thread starves and every large matrix product of a rebuild takes ~25 ms (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import gc
import importlib.metadata
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import recede as rc

METHODS = ("call", "bounds", "weights_same", "weights_new", "replace")


@dataclass
class Problem:
    name: str
    title: str
    plant: rc.LinearSystem
    horizon: int
    control_horizon: int
    weights: rc.Weights
    constraints: rc.Constraints
    x0: np.ndarray
    r: np.ndarray
    u_max: float
    y_lo: np.ndarray
    y_hi: np.ndarray
    W1: rc.Weights  # the per-call weights (the terms that change)
    W2: rc.Weights

    def mpc(self, **kw: Any) -> rc.LinearMPC:
        return rc.LinearMPC(self.plant, self.horizon, control_horizon=self.control_horizon, weights=self.weights,
                            constraints=self.constraints, **kw)


def double_integrator(N: int) -> Problem:
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[1.0, 0.0]], dt=1.0)
    return Problem(f"di{N}", f"double integrator (nx=2, nu=1, N=Nu={N}, |u|<=1, |y|<=5)", plant, N, N,
                   rc.Weights(y=1.0, u=0.1, du=0.01), rc.Constraints(u=(-1.0, 1.0), y=(-5.0, 5.0)),
                   np.array([4.0, 0.0]), np.zeros(1), 1.0, np.full(1, -5.0), np.full(1, 5.0),
                   rc.Weights(y=2.0), rc.Weights(y=0.5))


def afti16(N: int) -> Problem:
    Ac = np.array([[-0.0151, -60.5651, 0.0, -32.174], [-0.0001, -1.3411, 0.9929, 0.0],
                   [0.00018, 43.2541, -0.86939, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Bc = np.array([[-2.516, -13.136], [-0.1689, -0.2514], [-17.251, -1.5766], [0.0, 0.0]])
    Cc = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    plant = rc.LinearSystem.from_continuous(Ac, Bc, Cc, dt=0.05)
    y_lo, y_hi = np.array([-0.5, -np.inf]), np.array([0.5, np.inf])
    return Problem(f"afti{N}", f"AFTI-16 (nx=4, nu=2, N={N}, Nu=3, soft |y1|<=0.5)", plant, N, 3,
                   rc.Weights(y=[100.0, 100.0], du=[1e-4, 1e-4]),
                   rc.Constraints(u=(-25.0, 25.0), y=(y_lo, y_hi), soft={"y": 1e5}),
                   np.zeros(4), np.array([0.0, 10.0]), 25.0, y_lo, y_hi,
                   rc.Weights(y=[200.0, 50.0]), rc.Weights(y=[50.0, 200.0]))


PROBLEMS: dict[str, Callable[[], Problem]] = {"di10": lambda: double_integrator(10),
                                              "di100": lambda: double_integrator(100),
                                              "afti10": lambda: afti16(10), "afti100": lambda: afti16(100)}


def merged(p: Problem, W: rc.Weights) -> rc.Weights:
    return p.weights.replace(**{k: getattr(W, k) for k in ("y", "x", "u", "du", "terminal")
                                if getattr(W, k) is not None})


def bounds_at(p: Problem, t: int) -> dict[str, Any]:
    """Limits that move along the loop: the input limit, and an output limit per stage (N, ny)."""
    s = 0.8 + 0.2 * np.cos(0.3 * t)
    stages = s * (1.0 + 0.5 * np.linspace(0.0, 1.0, p.horizon))[:, None]
    return {"u": (-s * p.u_max, s * p.u_max), "y": (stages * p.y_lo, stages * p.y_hi)}


def agreement(p: Problem) -> dict[str, float]:
    """Largest |move difference| of per-call weights and bounds from a rebuilt controller, along a few steps."""
    mpc = p.mpc(solver_options={"primal_tol": 1e-10})
    out = {"weights": 0.0, "bounds": 0.0}
    x, u = p.x0.copy(), np.zeros(p.plant.nu)
    for t in range(5):
        for key, kw, rebuilt in (
                ("weights", {"weights": p.W1}, p.mpc(solver_options={"primal_tol": 1e-10}).replace(
                    weights=merged(p, p.W1))),
                ("bounds", {"bounds": bounds_at(p, t)}, rc.LinearMPC(
                    p.plant, p.horizon, control_horizon=p.control_horizon, weights=p.weights,
                    solver_options={"primal_tol": 1e-10},
                    constraints=p.constraints.replace(**bounds_at(p, t))))):
            a = mpc.solve(x, r=p.r, u_prev=u, **kw)
            b = rebuilt.solve(x, r=p.r, u_prev=u)
            out[key] = max(out[key], float(np.abs(a.U - b.U).max()))
        u = mpc(x, r=p.r, u_prev=u)
        x = p.plant.step(x, u)
    return out


def run(p: Problem, steps: int, repeat: int, replace_steps: int, only: set[str] | None) -> dict[str, Any]:
    methods = [m for m in METHODS if only is None or m in only]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        probe = p.mpc()
    qp = probe.qp
    result: dict[str, Any] = {"title": p.title, "formulation": probe.formulation, "steps": steps, "repeat": repeat,
                              "replace_steps": replace_steps,
                              "qp": {"variables": qp.n_variables, "rows": qp.n_constraints,
                                     "parameters": qp.n_parameters}}
    try:
        result["max_abs_move_difference_from_rebuilt"] = agreement(p)
    except (TypeError, rc.errors.RecedeError) as exc:  # a recede without per-call changes (a baseline run)
        result["max_abs_move_difference_from_rebuilt"] = None
        methods = [m for m in methods if m in ("call", "replace")]
        result["note"] = f"no per-call changes in this recede ({type(exc).__name__})"
    times: dict[str, list[float]] = {m: [] for m in methods}
    perf = time.perf_counter
    W = (p.W1, p.W2)
    full = {m: merged(p, w) for m, w in (("a", p.W1), ("b", p.W2))}
    groups = [[m for m in methods if m in ("call", "bounds", "weights_same")],
              [m for m in methods if m in ("weights_new", "replace")]]
    for rep, group in ((rep, g) for rep in range(repeat) for g in groups if g):
        ctrl = {m: p.mpc() for m in group}
        state = {m: (p.x0.copy(), np.zeros(p.plant.nu)) for m in group}
        for t in range(steps if group is groups[0] else max(replace_steps, 2)):
            order = group[t % len(group):] + group[: t % len(group)]
            for m in order:
                if m == "replace" and t >= replace_steps:
                    continue
                x, u = state[m]
                mpc = ctrl[m]
                if m == "call":
                    start = perf()
                    u = mpc(x, r=p.r, u_prev=u)
                elif m == "bounds":
                    bounds = bounds_at(p, t)  # (forming the mapping is the caller's, not timed)
                    start = perf()
                    u = mpc(x, r=p.r, u_prev=u, bounds=bounds)
                elif m == "weights_same":
                    start = perf()
                    u = mpc(x, r=p.r, u_prev=u, weights=W[0])
                elif m == "weights_new":
                    start = perf()
                    u = mpc(x, r=p.r, u_prev=u, weights=W[t % 2])
                else:
                    start = perf()
                    u = mpc.replace(weights=full["ab"[t % 2]])(x, r=p.r, u_prev=u)
                elapsed = perf() - start
                if t > 0 or m == "replace":  # the first call of a loop also sets up the per-call backend
                    times[m].append(elapsed)
                state[m] = (p.plant.step(x, u), u)
        gc.collect()
    stats: dict[str, Any] = {}
    for m in methods:
        arr = np.array(times[m]) * 1e6
        stats[m] = {"median_us": float(np.median(arr)), "p90_us": float(np.percentile(arr, 90)),
                    "mean_us": float(arr.mean()), "min_us": float(arr.min()), "max_us": float(arr.max()),
                    "calls": int(arr.size)}
    if "replace" in stats:
        for m in methods:
            stats[m]["replace_over_this"] = stats["replace"]["median_us"] / stats[m]["median_us"]
    result["methods"] = stats
    return result


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "daqp", "osqp", "recede"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def machine() -> dict[str, Any]:
    cpu = platform.processor() or None
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    info: dict[str, Any] = {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu,
                            "cpu_count": os.cpu_count(),
                            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}
    if hasattr(os, "getloadavg"):
        info["load_average_at_start"] = [round(v, 2) for v in os.getloadavg()]
    return info


def table(report: dict[str, Any]) -> str:
    lines = []
    for prob in report["problems"].values():
        q = prob["qp"]
        agree = prob["max_abs_move_difference_from_rebuilt"]
        lines.append(f"\n{prob['title']} ({prob['formulation']}; QP {q['variables']} variables, {q['rows']} rows, "
                     f"{q['parameters']} parameters)")
        if agree is not None:
            lines.append(f"  per-call moves vs rebuilt: weights {agree['weights']:.1e}, bounds {agree['bounds']:.1e}")
        lines.append(f"  {'method':14s} {'median us':>11s} {'p90 us':>11s} {'replace / this':>15s}")
        for m, e in prob["methods"].items():
            ratio = e.get("replace_over_this")
            lines.append(f"  {m:14s} {e['median_us']:11.1f} {e['p90_us']:11.1f} "
                         f"{'' if ratio is None else f'{ratio:15.1f}'}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", help="write the results to this JSON file")
    parser.add_argument("--steps", type=int, default=100, help="closed-loop steps per repeat (default 100)")
    parser.add_argument("--repeat", type=int, default=3, help="repeats (default 3)")
    parser.add_argument("--replace-steps", type=int, default=30,
                        help="steps of the rebuilding group (weights_new, replace; default 30)")
    parser.add_argument("--problems", default=",".join(PROBLEMS), help=f"comma-separated, of {','.join(PROBLEMS)}")
    parser.add_argument("--only", help=f"comma-separated methods, of {','.join(METHODS)}")
    args = parser.parse_args(argv)
    if args.steps < 2 or args.repeat < 1 or args.replace_steps < 1:
        parser.error("--steps must be >= 2, --repeat and --replace-steps >= 1")
    names = [n.strip() for n in args.problems.split(",") if n.strip()]
    unknown = [n for n in names if n not in PROBLEMS]
    if unknown:
        parser.error(f"unknown problem(s) {unknown}; choose from {sorted(PROBLEMS)}")
    only = None if args.only is None else {m.strip() for m in args.only.split(",")}
    report: dict[str, Any] = {"command": " ".join([os.path.basename(sys.executable), *sys.argv]),
                              "machine": machine(), "versions": versions(),
                              "timer": "time.perf_counter around each call", "problems": {}}
    for name in names:
        report["problems"][name] = run(PROBLEMS[name](), args.steps, args.repeat, args.replace_steps, only)
    print(table(report))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
