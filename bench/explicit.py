"""Explicit MPC against PPOPT: build time, region count and point location on the same mpQPs.

Usage::

    python bench/explicit.py [--json out/bench_explicit.json] [--repeat 3] [--points 2000]
                             [--problems di2 di5 di10 triple] [--ppopt-algorithms geometric graph combinatorial]

Problems (regulators, theta = x): the notes' double integrator x+ = [[1, 1], [0, 1]] x + [0, 1]' u with
position weight 1, input weight 0.1, terminal weight I, |u| <= 1, over |x_i| <= 10, at N = 2, 5, 10
(``di2``, ``di5``, ``di10``); and a 3-state example (``triple``): the triple integrator
x+ = [[1, 1, 0.5], [0, 1, 1], [0, 0, 1]] x + [1/6, 1/2, 1]' u, Q = I, R = 1, |u| <= 1, |x_i| <= 5 over the
horizon, N = 4, explored over |x_i| <= 5.

PPOPT gets the same data (``G z <= W + S theta`` from ``mpc.qp.one_sided()``, the Hessian, the linear term
and the box) through its ``MPQP_Program``. Before anything is timed, every PPOPT algorithm's answer is checked
against ours: the region count and, at ``--points`` random states, the first move of both laws (and that the
same states are inside both partitions). Build times are the minimum over ``--repeat`` runs (PPOPT's program
construction, which removes redundant rows, is included in its time, as the conversion of ``mpc.qp`` is in
ours); ``recede_mpqp`` is ``solve_mpqp`` alone, ``recede_explicit`` the whole ``ExplicitMPC`` build (mpQP,
search tree, compiled locator). PPOPT's combinatorial algorithm is skipped beyond 60 regions (274 s at
N = 10 when tried). Point location: per-call wall time over the sample states, ours through
``empc.evaluate(theta)`` (the lean path), ``empc(x)`` and ``empc.locate(x)``, PPOPT's through its
numba-compiled ``upop.PointLocation.evaluate`` and ``Solution.evaluate``. Ratios are PPOPT / recede
(above 1: recede faster). Timings never decide pass/fail; a disagreement does (exit status 1).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

import recede as rc
from recede.mpc.explicit._mpqp import solve_mpqp

C2 = np.array([[1.0, 0.0]])


def double_integrator(N: int) -> tuple[rc.LinearMPC, rc.Polytope]:
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    mpc = rc.LinearMPC(plant, N, weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                       constraints=rc.Constraints(u=(-1, 1)))
    return mpc, rc.Box([-10.0, -10.0], [10.0, 10.0])


def triple_integrator(N: int = 4) -> tuple[rc.LinearMPC, rc.Polytope]:
    plant = rc.LinearSystem([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]], [[1 / 6], [0.5], [1.0]],
                            np.eye(3), dt=1.0)
    mpc = rc.LinearMPC(plant, N, weights=rc.Weights(x=np.eye(3), u=1.0),
                       constraints=rc.Constraints(u=(-1, 1), x=(-5, 5)))
    return mpc, rc.Box(-5.0 * np.ones(3), 5.0 * np.ones(3))


PROBLEMS = {"di2": lambda: double_integrator(2), "di5": lambda: double_integrator(5),
            "di10": lambda: double_integrator(10), "triple": triple_integrator}


def ppopt_program(mpc: rc.LinearMPC, bound: rc.Polytope) -> Any:
    """PPOPT's MPQP_Program of ``mpc.qp`` over ``bound`` (min 1/2 z'Hz + theta'F z + f0'z, G z <= W + S theta)."""
    from ppopt.mpqp_program import MPQP_Program

    qp = mpc.qp
    G, W, S = qp.one_sided()
    H = np.asarray(qp.H)
    with contextlib.redirect_stdout(io.StringIO()):  # Gurobi's licence banner
        return MPQP_Program(G, W.reshape(-1, 1), np.asarray(qp.f0).reshape(-1, 1), np.asarray(qp.F).T, H,
                            bound.A, bound.b.reshape(-1, 1), S)


def ppopt_solve(mpc: rc.LinearMPC, bound: rc.Polytope, algorithm: str) -> tuple[Any, float]:
    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp as ppopt_solve_mpqp

    start = time.perf_counter()
    program = ppopt_program(mpc, bound)
    with contextlib.redirect_stdout(io.StringIO()):
        solution = ppopt_solve_mpqp(program, getattr(mpqp_algorithm, algorithm))
    return solution, time.perf_counter() - start


def agreement(empc: rc.ExplicitMPC, solution: Any, states: np.ndarray) -> dict[str, float | int]:
    """First moves of both laws at the states; states inside one partition but not the other are counted."""
    first = empc.mpc._u_index[0]
    worst, mismatched, inside = 0.0, 0, 0
    for x in states:
        theta = empc.mpc.parameters(x)
        ours = empc.locate(x) >= 0
        z = solution.evaluate(theta.reshape(-1, 1))
        theirs = z is not None
        if ours != theirs:
            mismatched += 1
            continue
        if ours:
            inside += 1
            worst = max(worst, float(np.abs(np.asarray(z).reshape(-1)[first] - empc.evaluate(theta)).max()))
    return {"max_abs_u": worst, "inside_one_only": mismatched, "inside_both": inside}


def per_call(fn: Any, points: list[Any], repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for p in points:
            fn(p)
        best = min(best, (time.perf_counter() - start) / len(points))
    return float(best * 1e6)


def run_problem(name: str, algorithms: list[str], repeat: int, n_points: int) -> dict[str, Any]:
    mpc, bound = PROBLEMS[name]()
    rng = np.random.default_rng(0)
    extent = bound.support(np.vstack([np.eye(bound.dim), -np.eye(bound.dim)]))
    states = rng.uniform(-extent[bound.dim:], extent[:bound.dim], (n_points, mpc.nx))
    empc = rc.ExplicitMPC(mpc, region=bound)
    builds = {"recede_mpqp": min(solve_mpqp(mpc.qp, bound).build_time for _ in range(repeat)),
              "recede_explicit": min(rc.ExplicitMPC(mpc, region=bound).build_time for _ in range(repeat))}
    regions = {"recede": len(empc.regions)}
    checks: dict[str, Any] = {}
    solutions: dict[str, Any] = {}
    failed = []
    for algorithm in algorithms:
        if algorithm == "combinatorial" and len(empc.regions) > 60:
            continue
        solution, _ = ppopt_solve(mpc, bound, algorithm)  # the check, untimed
        regions[f"ppopt_{algorithm}"] = len(solution.critical_regions)
        checks[algorithm] = agreement(empc, solution, states)
        ok = (len(solution.critical_regions) == len(empc.regions) and checks[algorithm]["max_abs_u"] <= 1e-6
              and checks[algorithm]["inside_one_only"] == 0)
        checks[algorithm]["agrees"] = ok
        if not ok:
            failed.append(algorithm)
        builds[f"ppopt_{algorithm}"] = min(ppopt_solve(mpc, bound, algorithm)[1] for _ in range(repeat))
        solutions[algorithm] = solution
    ppopt_times = {k: v for k, v in builds.items() if k.startswith("ppopt_")}
    fastest = min(ppopt_times, key=lambda k: ppopt_times[k]) if ppopt_times else None
    ratios = {}
    if fastest is not None:
        ratios = {"fastest_ppopt/recede_mpqp": ppopt_times[fastest] / builds["recede_mpqp"],
                  "fastest_ppopt/recede_explicit": ppopt_times[fastest] / builds["recede_explicit"]}
    # point location over the states inside the partition
    inside = [x for x in states if empc.locate(x) >= 0]
    thetas = [mpc.parameters(x) for x in inside]
    location = {"recede_evaluate_us": per_call(empc.evaluate, thetas, repeat),
                "recede_call_us": per_call(empc, inside, repeat),
                "recede_locate_us": per_call(empc.locate, inside, repeat),
                "recede_sequential_us": per_call(lambda x: empc.locate(x, method="sequential"), inside, repeat)}
    if solutions:
        from ppopt.upop.point_location import PointLocation

        solution = solutions.get("geometric", next(iter(solutions.values())))
        compiled = PointLocation(solution)
        columns = [t.reshape(-1, 1) for t in thetas]
        compiled.evaluate(columns[0])  # numba compiles on the first call
        location["ppopt_point_location_us"] = per_call(compiled.evaluate, columns, repeat)
        location["ppopt_solution_evaluate_us"] = per_call(solution.evaluate, columns, repeat)
        ratios["ppopt_point_location/recede_evaluate"] = (location["ppopt_point_location_us"]
                                                          / location["recede_evaluate_us"])
        ratios["ppopt_point_location/recede_call"] = location["ppopt_point_location_us"] / location["recede_call_us"]
    return {"problem": name, "nx": mpc.nx, "horizon": mpc.horizon, "regions": regions, "tree_depth": empc.tree_depth,
            "build_s": builds, "fastest_ppopt": fastest, "location_us": location, "ratios": ratios,
            "checks": checks, "disagreeing": failed, "points": len(inside)}


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in ("recede", "numpy", "scipy", "daqp", "ppopt", "gurobipy", "numba"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS))
    parser.add_argument("--ppopt-algorithms", nargs="+", default=["geometric", "graph", "combinatorial"],
                        choices=["geometric", "graph", "combinatorial"])
    args = parser.parse_args()
    try:
        metadata.version("ppopt")
        algorithms = list(args.ppopt_algorithms)
    except metadata.PackageNotFoundError:
        print("PPOPT is not installed (pip install ppopt): timing recede alone", file=sys.stderr)
        algorithms = []
    results = []
    print("| problem | regions (recede / PPOPT) | recede mpQP (s) | recede ExplicitMPC (s) | fastest PPOPT (s) "
          "| ratio | evaluate (us) | empc(x) (us) | PPOPT PointLocation (us) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.problems:
        res = run_problem(name, algorithms, args.repeat, args.points)
        results.append(res)
        fastest = res["fastest_ppopt"]
        loc = res["location_us"]
        theirs = "/".join(str(v) for k, v in res["regions"].items() if k != "recede") or "-"
        best = "-" if fastest is None else f"{res['build_s'][fastest]:.3f} ({fastest[6:]})"
        print(f"| {name} | {res['regions']['recede']} / {theirs} | {res['build_s']['recede_mpqp']:.4f} "
              f"| {res['build_s']['recede_explicit']:.4f} | {best} "
              f"| {res['ratios'].get('fastest_ppopt/recede_mpqp', float('nan')):.1f} "
              f"| {loc['recede_evaluate_us']:.2f} | {loc['recede_call_us']:.2f} "
              f"| {loc.get('ppopt_point_location_us', float('nan')):.2f} |", flush=True)
    report = {"machine": {"platform": platform.platform(), "processor": platform.processor()},
              "versions": versions(), "results": results}
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    print(text)
    if any(r["disagreeing"] for r in results):
        sys.exit("PPOPT and recede disagree: " + ", ".join(f"{r['problem']}: {r['disagreeing']}" for r in results
                                                           if r["disagreeing"]))


if __name__ == "__main__":
    main()
