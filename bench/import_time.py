"""Import time of recede: ``import recede`` and the first use of a controller, in fresh interpreters.

Usage::

    python bench/import_time.py [--json out/bench_import_time.json] [--runs 5]

Each run starts a new interpreter with ``python -X importtime -c CODE`` and reads the cumulative time of
the ``recede`` line (recede and everything it imports, numpy included, without the interpreter's start-up);
the wall time of the same process is kept too. Cases:

import          ``import recede``
numpy           ``import numpy`` (the floor every case pays once something needs arrays)
linear_mpc      ``import recede; recede.LinearMPC`` (the linear family, scipy.linalg and the QP solvers)
everything      ``import recede.mpc`` and every public name of it resolved (casadi, clarabel, scipy.stats)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time

CASES = {
    "import": ("import recede", "recede"),
    "numpy": ("import numpy", "numpy"),
    "linear_mpc": ("import recede; recede.LinearMPC", None),
    "everything": ("import recede.mpc as m; [getattr(m, n) for n in m.__all__]", None),
}
_LINE = re.compile(r"^import time:\s+(\d+)\s+\|\s+(\d+)\s+\|(\s*)(\S+)\s*$")


def cumulative_us(stderr: str, module: str | None) -> float:
    """The cumulative microseconds of ``module`` (None: of every top-level import together)."""
    total = 0.0
    for line in stderr.splitlines():
        match = _LINE.match(line)
        if not match:
            continue
        depth = len(match.group(3)) - 1
        if module is not None and match.group(4) == module and depth == 0:
            return float(match.group(2))
        if module is None and depth == 0:
            total += float(match.group(2))
    if module is not None:
        raise RuntimeError(f"no import-time line for {module!r}")
    return total


def run_case(code: str, module: str | None, runs: int) -> dict[str, object]:
    imports, walls = [], []
    for _ in range(runs):
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True,
                              check=True)
        walls.append(time.perf_counter() - start)
        imports.append(cumulative_us(done.stderr, module) / 1e6)
    return {"code": code, "import_s": imports, "wall_s": walls, "median_import_s": statistics.median(imports),
            "median_wall_s": statistics.median(walls)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", help="write the results to this JSON file")
    parser.add_argument("--runs", type=int, default=5, help="fresh interpreters per case (default 5)")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    report = {"command": " ".join([os.path.basename(sys.executable), *sys.argv]),
              "machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                          "cpus": os.cpu_count(), "load": os.getloadavg()},
              "cases": {name: run_case(code, module, args.runs) for name, (code, module) in CASES.items()}}
    print(f"{'case':<12} {'median import s':>16} {'median wall s':>14}  code")
    for name, case in report["cases"].items():
        print(f"{name:<12} {case['median_import_s']:>16.3f} {case['median_wall_s']:>14.3f}  {case['code']}")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
