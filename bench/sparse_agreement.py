"""Agreement of LinearMPC's sparse and condensed forms over the closed loops of bench/linear_step.py.

Usage::

    python bench/sparse_agreement.py [--json out/bench_sparse_agreement.json] [--steps 200]

Both controllers (defaults, and ``formulation="sparse"``; DAQP for both) solve at the states of one closed loop
driven by the condensed form's moves; reported: the largest ``|u_condensed - u_sparse|`` over the loop and the
largest number of DAQP iterations of the sparse form in one step. An accuracy figure, not a timing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import linear_step  # noqa: E402  (the problems of the step benchmark)

import recede as rc  # noqa: E402


def agreement(name: str, steps: int) -> dict[str, float | int | str]:
    b = linear_step.PROBLEMS[name]()

    def build(**kw: object) -> rc.LinearMPC:
        return rc.LinearMPC(b.plant, b.horizon, control_horizon=b.control_horizon, weights=b.weights,
                            constraints=b.constraints, **kw)

    condensed, sparse = build(), build(formulation="sparse")
    x, u = np.array(b.x0, dtype=float), np.zeros(b.plant.nu)
    worst, iterations = 0.0, 0
    for _ in range(steps):
        a = condensed.solve(x, r=b.r, u_prev=u)
        s = sparse.solve(x, r=b.r, u_prev=u)
        if not (a.ok and s.ok):
            raise RuntimeError(f"{name}: a solve failed ({a.status}, {s.status})")
        worst, iterations = max(worst, float(np.abs(a.u - s.u).max())), max(iterations, s.iterations)
        u = a.u
        x = b.plant.A @ x + b.plant.B @ u
    return {"default_formulation": condensed.formulation, "max_abs_du": worst, "max_sparse_iterations": iterations,
            "steps": steps}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", help="write the results to this JSON file")
    parser.add_argument("--steps", type=int, default=200, help="closed-loop steps (default 200)")
    args = parser.parse_args(argv)
    report = {name: agreement(name, args.steps) for name in linear_step.DEFAULT_PROBLEMS}
    for name, row in report.items():
        print(f"{name:<8} default {row['default_formulation']:<10} max |u_condensed - u_sparse| "
              f"{row['max_abs_du']:.1e}   max sparse DAQP iterations {row['max_sparse_iterations']}")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
