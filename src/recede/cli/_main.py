"""``recede`` on the command line: ``run`` a TOML spec, ``codegen`` its controller as C, list bundled
``examples``, ``bench``, ``--version``."""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.resources
import json
import math
import re
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

from ..errors import RecedeError, SpecError
from ..sim import SimulationResult, simulate
from ._bench import available_benchmarks, run_benchmarks
from ._report import render_report
from ._spec import Spec, build_spec

__all__ = ["main", "run_spec", "bundled_specs"]


def _version() -> str:
    try:
        return importlib.metadata.version("recede")
    except importlib.metadata.PackageNotFoundError:  # a source tree that was never installed
        return "unknown"


def bundled_specs() -> dict[str, tuple[str, str]]:
    """The specs shipped in ``recede/examples/specs``: stem -> (one-line description, TOML text)."""
    folder = importlib.resources.files("recede.examples").joinpath("specs")
    found = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            text = entry.read_text(encoding="utf-8")
            description = str(tomllib.loads(text).get("description", ""))
            found[entry.name.removesuffix(".toml")] = (description, text)
    return found


def _load(source: str) -> tuple[str, str]:
    """(TOML text, stem) of a spec path, or of a bundled spec named without its path."""
    path = Path(source)
    if path.is_file():
        return path.read_text(encoding="utf-8"), path.stem
    bundled = bundled_specs()
    if source in bundled:
        return bundled[source][1], source
    raise SpecError(f"{source}: no such spec file, and no bundled spec of that name "
                    f"(bundled: {', '.join(bundled)}).")


def _json_safe(value: Any) -> Any:
    """Replace non-finite floats by None so the JSON is strict."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _file_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def run_spec(text: str, out: str | Path) -> dict[str, SimulationResult]:
    """Simulate every controller of a spec and write the report, metrics and trajectories.

    Parameters
    ----------
    text : str
        The TOML spec.
    out : str or path
        Output folder (created if needed). It receives ``report.html``, ``metrics.json`` and
        ``trajectory.csv``; with several controllers, ``metrics.json`` is keyed by controller
        name and each has its own ``trajectory-<name>.csv``.

    Returns
    -------
    dict of str to SimulationResult
        Each controller's closed loop, by name.

    Raises
    ------
    SpecError
        If the TOML is malformed or a key is missing, unknown or ill-typed.
    InfeasibleError, SolverError
        If a controller fails during the simulation.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"the spec is not valid TOML: {exc}") from exc
    spec: Spec = build_spec(data)
    results = {
        name: simulate(spec.plant, entry.controller, spec.x0, spec.steps, r=spec.r, u0=spec.u0,
                       preview=spec.preview, actuator_limits=entry.actuator_limits, w=spec.w)
        for name, entry in spec.controllers.items()
    }
    metrics = {name: _json_safe(res.metrics()) for name, res in results.items()}
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    several = len(results) > 1
    for name, res in results.items():
        res.to_csv(folder / (f"trajectory-{_file_name(name)}.csv" if several else "trajectory.csv"))
    payload = metrics if several else next(iter(metrics.values()))
    (folder / "metrics.json").write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n",
                                         encoding="utf-8")
    (folder / "report.html").write_text(render_report(spec, text, results, metrics), encoding="utf-8")
    return results


def _summary_line(name: str, res: SimulationResult) -> str:
    metric = res.metrics()
    errors = ", ".join(f"{y} {t['final']:+.3g}" for y, t in metric["tracking"].items() if t["weighted"])
    worst = max((v for v in metric["violation"].values() if v is not None), default=0.0)
    bad = sum(count for status, count in metric["status"].items() if status != "OPTIMAL")
    return (f"  {name}: final error {errors or '-'}; worst violation {worst:.3g}; "
            f"{bad} non-optimal step(s) of {res.steps}")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="recede", description="Model predictive control: simulate a TOML spec and report.")
    parser.add_argument("--version", action="version", version=f"recede {_version()}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    run = commands.add_parser("run", help="simulate a spec and write report.html, metrics.json, "
                                          "trajectory CSV")
    run.add_argument("spec", metavar="SPEC.toml",
                     help="a spec file, or the name of a bundled spec (see `recede examples`)")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="output folder (default: out/<spec name>)")
    codegen = commands.add_parser("codegen", help="write library-free C99 for a spec's controller")
    codegen.add_argument("spec", metavar="SPEC.toml", help="a spec file, or the name of a bundled spec")
    codegen.add_argument("--out", metavar="DIR", default=None, help="output folder (default: out/<spec>_c)")
    codegen.add_argument("--controller", metavar="NAME", default=None,
                         help="which of the spec's controllers (default: the first)")
    codegen.add_argument("--prefix", default="mpc", help="C prefix of every file and symbol (default: mpc)")
    codegen.add_argument("--float-type", choices=("double", "float"), default="double",
                         help="the C number type (default: double)")
    commands.add_parser("examples", help="list the bundled specs")
    bench = commands.add_parser("bench", help="run the benchmark suite of a checkout's bench/ folder")
    bench.add_argument("names", nargs="*", metavar="NAME", help="benchmarks to run (default: all; see --list)")
    bench.add_argument("--json", metavar="OUT", default=None, help="write the combined results here")
    bench.add_argument("--dir", metavar="DIR", default="bench", help="the bench folder (default: ./bench)")
    bench.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``recede`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 for a bad spec or usage (the error is printed, without a traceback),
        1 when a controller fails during the simulation.
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command == "examples":
        specs = bundled_specs()
        width = max(len(name) for name in specs)
        for name, (description, _) in specs.items():
            print(f"{name:<{width}}  {description}")
        print("\nrun one with: recede run <name> --out DIR")
        return 0
    if args.command == "bench":
        return _bench(args)
    if args.command == "codegen":
        return _codegen(args)
    matplotlib.use("Agg")
    try:
        text, stem = _load(args.spec)
        out = Path(args.out) if args.out else Path("out") / stem
        results = run_spec(text, out)
    except SpecError as exc:
        print(f"recede: error in spec {args.spec}: {exc}", file=sys.stderr)
        return 2
    except RecedeError as exc:
        print(f"recede: simulation failed: {exc}", file=sys.stderr)
        return 1
    print(f"recede: simulated {len(results)} controller(s) for {len(next(iter(results.values())).u)} "
          f"steps")
    for name, res in results.items():
        print(_summary_line(name, res))
    print(f"wrote {out / 'report.html'}, {out / 'metrics.json'} and the trajectory CSV")
    return 0


def _codegen(args: argparse.Namespace) -> int:
    from ..codegen import generate_c

    try:
        text, stem = _load(args.spec)
        spec = build_spec(tomllib.loads(text))
        name = args.controller or next(iter(spec.controllers))
        if name not in spec.controllers:
            raise SpecError(f"--controller {name}: the spec has no such controller; it has "
                            f"{', '.join(spec.controllers)}.")
        out = Path(args.out) if args.out else Path("out") / f"{stem}_c"
        files = generate_c(spec.controllers[name].controller, out, prefix=args.prefix,
                           float_type=args.float_type)
    except SpecError as exc:
        print(f"recede: error in spec {args.spec}: {exc}", file=sys.stderr)
        return 2
    except RecedeError as exc:
        print(f"recede: cannot generate C for controller {name!r}: {exc}", file=sys.stderr)
        return 2
    print(f"recede: wrote C for controller {name!r} of {args.spec}:")
    for path in files.values():
        print(f"  {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    folder = Path(args.dir)
    known = available_benchmarks(folder)
    if not known:
        print(f"recede: no benchmarks in {folder}/ (run from a checkout of recede, or pass --dir)", file=sys.stderr)
        return 2
    if args.list:
        for name in known:
            print(name)
        return 0
    try:
        document = run_benchmarks(folder, args.names, Path(args.json) if args.json else None)
    except ValueError as exc:
        print(f"recede: {exc}", file=sys.stderr)
        return 2
    failed = [n for n, e in document["benchmarks"].items() if e["status"] != "ok"]
    if failed:
        print(f"recede: benchmark(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
