"""A self-contained HTML report of one spec's simulations (figures inlined as base64 PNG)."""

from __future__ import annotations

import base64
import html
import importlib.metadata
import io
import platform
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .._controller import Export
from ..errors import InvalidParameterError, RecedeError
from ..mpc import closed_loop_poles, review, sensitivity
from ..plot import plot_comparison
from ..sim import SimulationResult
from ..systems import LinearSystem, Scaling
from ._spec import Spec

__all__ = ["render_report"]

FloatArray = NDArray[np.float64]
_PACKAGES = ("recede", "numpy", "scipy", "matplotlib", "daqp", "osqp", "highspy")
_STYLE = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1f2328;
       background: #f6f8fa; margin: 0; }
main { max-width: 1040px; margin: 0 auto; padding: 24px 32px 48px; background: #fff;
       box-shadow: 0 0 0 1px #d0d7de; }
h1 { font-size: 24px; margin: 4px 0 2px; }
h2 { font-size: 18px; margin: 32px 0 8px; padding-bottom: 4px; border-bottom: 1px solid #d0d7de; }
h3 { font-size: 15px; margin: 18px 0 6px; }
p.lead { font-size: 15px; color: #424a53; margin: 4px 0; }
p.meta { color: #59636e; font-size: 13px; margin: 4px 0 0; }
table { border-collapse: collapse; margin: 6px 0 12px; font-size: 13px; }
th, td { border: 1px solid #d0d7de; padding: 4px 10px; text-align: right; }
th { background: #f0f3f6; font-weight: 600; }
td.label, th.label { text-align: left; }
td.bad { background: #ffebe9; color: #a40e26; font-weight: 600; }
td.good { color: #1a7f37; }
img { max-width: 100%; border: 1px solid #d0d7de; border-radius: 4px; }
pre { background: #f6f8fa; border: 1px solid #d0d7de; border-radius: 4px; padding: 10px 12px;
      overflow-x: auto; font-size: 12.5px; }
details { margin: 8px 0; } summary { cursor: pointer; color: #0969da; }
.note { color: #59636e; font-size: 12.5px; }
"""


def _png(figure: Figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f'<img alt="trajectory figure" src="data:image/png;base64,{data}">'


def _number(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    magnitude = abs(value)
    if magnitude == float("inf"):
        return "∞" if value > 0 else "−∞"
    if magnitude != 0 and (magnitude >= 1e5 or magnitude < 1e-3):
        return f"{value:.3e}"
    return f"{value:.4g}"


def _seconds(value: float) -> str:
    if value < 1e-3:
        return f"{value * 1e6:.1f} µs"
    if value < 1.0:
        return f"{value * 1e3:.2f} ms"
    return f"{value:.3f} s"


def _with_unit(name: str, units: Mapping[str, Sequence[str | None]], key: str, i: int) -> str:
    seq = units.get(key, ())
    unit = seq[i] if i < len(seq) else None
    return f"{name} [{unit}]" if unit else name


def _row(label: str, cells: Sequence[str], classes: Sequence[str] = ()) -> str:
    tds = "".join(f'<td class="{c}">{cell}</td>' if c else f"<td>{cell}</td>"
                  for cell, c in zip(cells, list(classes) + [""] * (len(cells) - len(classes)),
                                     strict=True))
    return f'<tr><td class="label">{html.escape(label)}</td>{tds}</tr>'


def _summary(metrics: Mapping[str, Mapping[str, Any]], result: SimulationResult,
             units: Mapping[str, Sequence[str | None]]) -> str:
    """Rows are figures of merit, columns the controllers."""
    names = list(metrics)
    head = "".join(f"<th>{html.escape(n)}</th>" for n in names)
    rows = []
    y_names, u_names = result.names["y"], result.names["u"]
    for i, y in enumerate(y_names):
        label = _with_unit(y, units, "y", i)
        if all(m["tracking"][y]["weighted"] for m in metrics.values()):
            rows.append(_row(f"final error {label}",
                             [_number(m["tracking"][y]["final"]) for m in metrics.values()]))
            rows.append(_row(f"steady-state max |error| {label} (last 20 %)",
                             [_number(m["tracking"][y]["steady_state_max_abs"]) for m in metrics.values()]))
            rows.append(_row(f"RMS error {label}",
                             [_number(m["tracking"][y]["rms"]) for m in metrics.values()]))
        rows.append(_row(f"peak |{label}|", [_number(m["peak"]["y"][y]) for m in metrics.values()]))
    for i, u in enumerate(u_names):
        rows.append(_row(f"peak |{_with_unit(u, units, 'u', i)}| applied",
                         [_number(m["peak"]["u"][u]) for m in metrics.values()]))
    for kind in ("u", "du", "y", "x"):
        values = [m["violation"][kind] for m in metrics.values()]
        rows.append(_row(f"worst {kind} constraint violation", [_number(v) for v in values],
                         ["bad" if v else "good" for v in values]))
    rows.append(_row("closed-loop cost (controller's weights)",
                     ["n/a" if m["cost"] is None else _number(m["cost"]["total"]) for m in metrics.values()]))
    statuses = []
    for m in metrics.values():
        counts = [f"{count} {name}" for name, count in m["status"].items() if count]
        statuses.append(", ".join(counts))
    rows.append(_row("solves", statuses))
    rows.append(_row("solve time p50 / p99 / max", [
        " / ".join(_seconds(m["solve_time"][k]) for k in ("p50", "p99", "max"))
        for m in metrics.values()]))
    return f'<table><tr><th class="label">figure of merit</th>{head}</tr>{"".join(rows)}</table>'


def _tracking_table(metric: Mapping[str, Any], units: Mapping[str, Sequence[str | None]],
                    names: Sequence[str]) -> str:
    head = ("<tr><th class='label'>output</th><th>RMS</th><th>max |e|</th>"
            "<th>steady-state RMS</th><th>steady-state max |e|</th><th>final e</th>"
            "<th>weighted</th></tr>")
    rows = []
    for i, y in enumerate(names):
        t = metric["tracking"][y]
        rows.append(_row(_with_unit(y, units, "y", i), [
            _number(t["rms"]), _number(t["max_abs"]), _number(t["steady_state_rms"]),
            _number(t["steady_state_max_abs"]), _number(t["final"]), _number(t["weighted"])]))
    return f"<table>{head}{''.join(rows)}</table>"


def _bounds_table(result: SimulationResult, metric: Mapping[str, Any],
                  units: Mapping[str, Sequence[str | None]]) -> str:
    """The controller's finite bounds, channel by channel, with the run's worst violation."""
    rows = []
    for kind in ("u", "du", "y", "x"):
        if kind not in result.bounds:
            continue
        lo, hi = result.bounds[kind]
        channel_names = result.names["u" if kind == "du" else kind]
        for i in range(lo.shape[0]):
            if not (np.isfinite(lo[i]) or np.isfinite(hi[i])) or i >= len(channel_names):
                continue
            label = _with_unit(channel_names[i], units, "u" if kind == "du" else kind, i)
            worst = metric["violation_by_channel"][kind].get(channel_names[i], 0.0)
            rows.append(_row(f"{kind}: {label}", [_number(float(lo[i])), _number(float(hi[i])),
                                                  _number(worst)], ["", "", "bad" if worst else "good"]))
    if not rows:
        return "<p class='note'>The controller has no bounds.</p>"
    head = ("<tr><th class='label'>bound</th><th>lower</th><th>upper</th>"
            "<th>worst violation</th></tr>")
    soft = "Soft bounds were relaxed during the run: the slack eps peaked at " \
        f"{_number(metric['max_slack'])}." if metric["max_slack"] > 0 else ""
    return f"<table>{head}{''.join(rows)}</table>" + (f"<p class='note'>{soft}</p>" if soft else "")


def _has_state_bounds(result: SimulationResult) -> bool:
    pair = result.bounds.get("x")
    return pair is not None and bool(np.isfinite(pair[0]).any() or np.isfinite(pair[1]).any())


def _tightest(results: Iterable[SimulationResult]) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Per kind, the intersection of every controller's bounds (and actuator limits for u)."""
    bands: dict[str, tuple[FloatArray, FloatArray]] = {}
    for res in results:
        pairs = dict(res.bounds)
        if res.actuator_limits is not None:
            pairs["u_saturation"] = res.actuator_limits
        for kind, (lo, hi) in pairs.items():
            key = kind.split("_")[0]
            if key not in ("y", "u", "x"):
                continue
            old_lo, old_hi = bands.get(key, (np.full(lo.shape, -np.inf), np.full(hi.shape, np.inf)))
            bands[key] = (np.maximum(old_lo, lo), np.minimum(old_hi, hi))
    return bands


def _exported(controller: Any, **options: Any) -> Export | None:
    """``controller.export(**options)``, or None when it has no parametric problem to export."""
    export = getattr(controller, "export", None)
    if not callable(export):
        return None
    try:
        return export(**options)
    except InvalidParameterError:
        return None


def _loop_break(controller: Any) -> str | None:
    """Where the report breaks the unconstrained loop of a quadratic-cost QP controller, read off its export:
    ``"input"`` when it solves the exported QP itself at the state it is given, ``"output"`` behind the observer
    or integrator its export holds (``extra["augmented"]``, ``extra["integrator"]``); None for the others."""
    terms = controller.cost_terms() if callable(getattr(controller, "cost_terms", None)) else None
    exported = _exported(controller) if terms is not None and terms.kind == "quadratic" else None
    if exported is None:
        return None
    extra = exported.extra
    if "integrator" in extra or "augmented" in extra:
        return "output"
    return "input" if extra.get("controller") is controller and "move" not in extra else None


def _analysis(controller: Any, plant: LinearSystem) -> str:
    """The design analysis of one controller: the unconstrained loop (poles, sensitivity peak) and the
    design review for the linear controllers; the LP certificate for the robust ones."""
    esc = html.escape
    rows: list[str] = []
    try:
        # a controller solving its QP in scaled units: what the solver sees is the scaled LinearMPC
        scaled = _exported(controller, units="scaled") if isinstance(getattr(controller, "scaling", None),
                                                                      Scaling) else None
        at = _loop_break(controller) if scaled is None else None
        if scaled is not None:
            eig = np.linalg.eigvalsh(scaled.qp.H)
            rows.append(_row("condensed Hessian condition number (scaled QP)", [f"{eig.max() / eig.min():.3g}"]))
            findings = review(scaled.extra["controller"], warn=False)
            rows += [_row(f"review (scaled units): {f.check}", [esc(f.message)]) for f in findings] or [
                _row("design review (scaled units)", ["no findings"])]
        elif at is not None:
            poles = closed_loop_poles(controller, plant)
            rows.append(_row("largest |closed-loop pole| (unconstrained loop, simulated plant)",
                             [f"{float(np.abs(poles).max()):.6g}"]))
            S = sensitivity(controller, plant, at=at)
            peak = float(np.max(np.linalg.norm(S.response, ord=2, axis=(1, 2))))
            where = float(S.omega[int(np.argmax(np.linalg.norm(S.response, ord=2, axis=(1, 2))))])
            rows.append(_row(f"peak |S| at the {at} (max singular value)", [f"{peak:.4g} at {where:.3g} rad/s"]))
            findings = review(controller, warn=False)
            if findings:
                rows += [_row(f"review: {f.check}", [esc(f.message)]) for f in findings]
            else:
                rows.append(_row("design review", ["no findings"]))
        elif callable(getattr(controller, "certificate", None)):
            cert = controller.certificate()
            rows.append(_row("robust certificate (LP checks)",
                             [f"{'holds' if cert.ok else 'FAILS'}, worst margin {cert.worst:.3g}"]))
            rows += [_row(c.name, [f"{'ok' if c.ok else 'FAIL'}, margin {c.margin:.3g}"]) for c in cert.checks]
        else:
            return ""
    except RecedeError as exc:  # an analysis that does not apply is reported, not fatal
        rows.append(_row("analysis", [esc(f"not available: {exc}")]))
    return "<h3>Design analysis</h3><table>" + "".join(rows) + "</table>"


def _versions() -> str:
    rows = [_row("python", [html.escape(platform.python_version())])]
    for name in _PACKAGES:
        try:
            version = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            version = "not installed"
        rows.append(_row(name, [html.escape(version)]))
    return f"<table>{''.join(rows)}</table>"


def render_report(spec: Spec, spec_text: str, results: Mapping[str, SimulationResult],
                  metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """The HTML page: summary table, figures, per-controller details, the spec and versions.

    Parameters
    ----------
    spec : Spec
        The validated spec.
    spec_text : str
        The spec file as written (echoed in the report).
    results : mapping of str to SimulationResult
        Each controller's closed loop, by name.
    metrics : mapping of str to dict
        ``results[name].metrics()`` by name.

    Returns
    -------
    str
        A complete, self-contained HTML document.
    """
    first = next(iter(results.values()))
    plant = spec.plant
    units = spec.units
    esc = html.escape
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{esc(spec.title)}</title><style>{_STYLE}</style></head><body><main>",
        f"<h1>{esc(spec.title)}</h1>",
        f"<p class='lead'>{esc(spec.description)}</p>" if spec.description else "",
        f"<p class='meta'>Plant: nx = {plant.nx}, nu = {plant.nu}, ny = {plant.ny}, "
        f"dt = {plant.dt:g} s &middot; {spec.steps} steps ({spec.steps * plant.dt:g} s) &middot; "
        f"{'reference preview' if spec.preview else 'causal reference'} &middot; "
        f"{len(results)} controller{'s' if len(results) > 1 else ''}</p>",
        "<h2>Summary</h2>", _summary(metrics, first, units),
        "<p class='note'>Errors are y − r at the samples; the steady-state window is the last "
        "20 % of the run. Violations are the largest excess over a controller bound (inputs as "
        "commanded, outputs and states as simulated); 0 means satisfied. The closed-loop cost "
        "sums each controller's own stage cost along the run (in its own norm for an LP controller); "
        "n/a where the controller's cost is not a stage cost on x, u and y.</p>",
    ]
    if len(results) > 1:
        bands = _tightest(results.values())
        # constrained states only: the others are usually the outputs again
        keep = np.flatnonzero(np.isfinite(bands["x"][0]) | np.isfinite(bands["x"][1])) \
            if "x" in bands else np.zeros(0, dtype=int)
        if keep.size:
            bands["x"] = (bands["x"][0][keep], bands["x"][1][keep])
        names = {**first.names, "x": tuple(first.names["x"][i] for i in keep)}
        figure_units = {**units, "x": tuple(units["x"][i] for i in keep)} if "x" in units else units
        figure = plot_comparison(
            first.t,
            {name: {"y": res.y, "u": res.u, "x": res.x[:, keep]} for name, res in results.items()},
            bands, names, references={"y": first.r}, groups=("y", "u", "x") if keep.size else ("y", "u"),
            units=figure_units,
            title="Comparison: outputs, applied inputs" + (" and constrained states" if keep.size else ""))
        parts += ["<h2>Comparison</h2>",
                  "<p class='note'>Shaded: the tightest bound any of the controllers imposes "
                  "(including actuator saturation).</p>", _png(figure)]
    for name, res in results.items():
        controller = spec.controllers[name]
        saturation = ""
        if controller.actuator_limits is not None:
            lo, hi = controller.actuator_limits
            saturation = (f"<p class='note'>Actuator saturation between controller and plant: "
                          f"[{', '.join(f'{v:g}' for v in lo)}] .. [{', '.join(f'{v:g}' for v in hi)}]"
                          "; the dotted line is the commanded input.</p>")
        figure = res.plot(units=units, title=name, states=_has_state_bounds(res))
        parts += [
            f"<h2>Controller “{esc(name)}”</h2>", saturation, _png(figure),
            "<h3>Tracking</h3>", _tracking_table(metrics[name], units, res.names["y"]),
            "<h3>Constraints</h3>", _bounds_table(res, metrics[name], units),
            _analysis(controller.controller, plant),
            f"<h3>Controller</h3><pre>{esc(repr(controller.controller))}</pre>",
        ]
    parts += [
        "<h2>Spec</h2>", f"<pre>{esc(spec_text)}</pre>",
        "<h2>Environment</h2>", _versions(),
        "</main></body></html>",
    ]
    return "\n".join(p for p in parts if p)
