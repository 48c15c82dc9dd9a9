"""The recede command: run, examples, exit codes and the files a run writes."""

import html
import json
import tomllib

import numpy as np
import pytest

from recede.cli import build_spec, bundled_specs, main, run_spec
from support.cli_specs import BASE, BUNDLED, ROOT


def test_bundled_specs_are_listed_and_demo_spec_matches():
    assert set(BUNDLED) >= {"afti16", "double_integrator", "tracking_amplitude", "tracking_slew",
                            "dc_servo_step", "dc_servo_sine", "tracking_lp", "afti16_offset_free",
                            "tracking_offset_free", "tube_mayne"}
    assert (ROOT / "examples" / "afti16.toml").read_text() == bundled_specs()["afti16"][1]


@pytest.mark.parametrize("name", BUNDLED)
def test_each_bundled_spec_runs(name, tmp_path):
    out = tmp_path / name
    assert main(["run", name, "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    spec = tomllib.loads(bundled_specs()[name][1])
    names = list(build_spec(spec).controllers)  # an example plant alone brings its own controllers
    steps = build_spec(spec).steps
    if len(names) > 1:
        assert list(metrics) == names
        for n in names:
            assert (out / f"trajectory-{n}.csv").is_file()
            assert metrics[n]["status"]["OPTIMAL"] == steps
    else:
        assert (out / "trajectory.csv").is_file()
        assert metrics["status"]["OPTIMAL"] == steps
    report = (out / "report.html").read_text()
    assert report.count("<img") >= len(names) and "data:image/png;base64," in report
    assert "<table" in report and "Environment" in report and "numpy" in report
    kinds = {table.get("type", "LinearMPC") for table in [spec.get("controller", {}),
                                                         *spec.get("controllers", {}).values()] if table}
    assert all(f"{kind}(" in report for kind in kinds) and html.escape(spec["title"]) in report
    if name in OFFSET_FREE:
        check_zero_offset(metrics, spec, report, OFFSET_FREE[name])
    if name in ROBUST:
        for n in names:  # every vertex of W hits the loop, and no constraint is violated
            assert max(metrics[n]["violation"].values()) <= 1e-9, (n, metrics[n]["violation"])


# the offset-free specs: largest final |y - r| of the two routes. AFTI-16's residual is the phugoid's slow
# tail (|z| = 0.99952 in the loop); tests/mpc/linear/test_offset_free.py and test_integral.py show that the exact
# steady state of its loop has zero offset.
OFFSET_FREE = {"tracking_offset_free": 1e-6, "afti16_offset_free": 1e-3}
ROBUST = {"tube_mayne"}


def check_zero_offset(metrics, spec, report, exact):
    """A 20 % input-gain error and an unmeasured input bias: both offset-free routes remove the offset,
    plain LinearMPC keeps one, and the report shows it."""
    assert spec["simulation"]["mismatch"]["input_gain"] == 1.2 and "disturbance" in spec["simulation"]
    routes = [n for n in metrics if n != "plain"]
    assert len(routes) == 2
    for route in routes:
        for track in metrics[route]["tracking"].values():
            assert abs(track["final"]) < exact and track["steady_state_max_abs"] < 10 * exact, (route, track)
    assert max(abs(t["final"]) for t in metrics["plain"]["tracking"].values()) > 1e-2
    assert "OffsetFreeMPC(" in report and "IntegralMPC(" in report
    assert "input_gain = 1.2" in report and "final error" in report  # the spec is echoed, the errors tabled


def test_afti16_spec_agrees_with_the_example(tmp_path):
    from recede.examples import afti16

    results = run_spec(bundled_specs()["afti16"][1], tmp_path)
    direct = afti16().run()
    for name in ("constrained", "saturated"):
        np.testing.assert_allclose(results[name].y, direct[name].y, rtol=1e-9)
    assert abs(results["constrained"].y[-1, 1] - 10) < 0.1


def test_run_a_file_path_prints_a_summary(tmp_path, capsys):
    spec = tmp_path / "small.toml"
    spec.write_text(BASE)
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "mpc: final error" in out and "report.html" in out
    csv = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()
    assert csv[0].split(",")[:2] == ["t", "x1"] and len(csv) == 10


def test_examples_and_version(capsys):
    assert main(["examples"]) == 0
    listing = capsys.readouterr().out
    for name in BUNDLED:
        assert name in listing
    assert "AFTI-16 pitch step" in listing
    assert main(["--version"]) == 0
    assert "recede" in capsys.readouterr().out
    assert main([]) == 2


def test_bad_spec_exits_2_without_traceback(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text(BASE.replace("weights = { y = 1,", "weights = { y = [1, 2],"))
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "controller.weights.y" in err and "Traceback" not in err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2
    assert "no such spec" in capsys.readouterr().err
    spec.write_text("[plant\nA = 1")
    assert main(["run", str(spec)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_failed_simulation_exits_1_naming_the_step(tmp_path, capsys):
    spec = tmp_path / "infeasible.toml"
    spec.write_text(bundled_specs()["double_integrator"][1].replace("x0 = [10, 0]", "x0 = [0, -5]"))
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "step 0" in err and "INFEASIBLE" in err and "Traceback" not in err


def test_lp_spec_shows_the_less_smooth_lp_input(tmp_path):
    # the notes: LP-based MPC's small-signal response is less smooth than QP-based MPC's
    results = run_spec(bundled_specs()["tracking_lp"][1], tmp_path)
    variation = {name: float(np.abs(np.diff(res.u[10:, 0])).sum()) for name, res in results.items()}
    assert variation["lp_inf"] > 5 * variation["qp"], variation



def test_reports_carry_a_design_analysis(tmp_path):
    """Linear controllers: poles, sensitivity peak and review; robust ones: the certificate; scaled: the QP."""
    import numpy as np
    import recede as rc

    run_spec(bundled_specs()["pid_matching"][1], tmp_path / "pid")
    report = (tmp_path / "pid" / "report.html").read_text()
    assert "Design analysis" in report and "largest |closed-loop pole|" in report
    pid = rc.examples.pid_matching()
    expected = float(np.abs(rc.mpc.closed_loop_poles(pid.mpc)).max())
    assert f"{expected:.6g}" in report  # the matched MPC's loop is the PID's: radius 0.738
    run_spec(bundled_specs()["tube_mayne"][1], tmp_path / "tube")
    report = (tmp_path / "tube" / "report.html").read_text()
    assert "robust certificate (LP checks)" in report and "holds" in report and "FAIL" not in report
    run_spec(bundled_specs()["scaling"][1], tmp_path / "scaling")
    report = (tmp_path / "scaling" / "report.html").read_text()
    assert "condensed Hessian condition number (scaled QP)" in report
    assert "review: hessian_condition" in report  # the unscaled controller is flagged, the scaled one not
    assert "review (scaled units): hessian_condition" not in report


def test_codegen_command_writes_the_specs_controller_as_c(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["codegen", "afti16", "--out", str(out), "--prefix", "afti", "--controller", "saturated"]) == 0
    header = (out / "afti.h").read_text()
    assert "afti_step" in header and (out / "afti_data.c").is_file()
    assert "saturated" in capsys.readouterr().out
    assert main(["codegen", "afti16", "--out", str(out), "--controller", "nope"]) == 2
    assert "has no such controller" in capsys.readouterr().err
    assert main(["codegen", "tube_mayne", "--out", str(out / "tube")]) == 0  # the tube QP and its move map
    assert "controller 'tube'" in capsys.readouterr().out
    assert "mpc_solve_move(" in (out / "tube" / "mpc.h").read_text()
    # its QP has multipliers without cost: a semidefinite Hessian, solved by proximal-point iterations in the C
    assert main(["codegen", "tube_mayne", "--out", str(out / "df"), "--controller", "disturbance_feedback"]) == 0
    assert "controller 'disturbance_feedback'" in capsys.readouterr().out
    assert "mpc_prox_iterations(" in (out / "df" / "mpc.h").read_text()


def test_a_controller_without_cost_terms_gets_n_a_not_a_cost(tmp_path):
    """MRAC has no cost of DESIGN.md's form: metrics.json holds null, the report's cost row says n/a (it used to
    print 0); an MPC's row keeps its number."""
    out = tmp_path / "mrac"
    assert main(["run", "mrac", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert all(m["cost"] is None for m in metrics.values())
    html = (out / "report.html").read_text()
    row = html[html.index("closed-loop cost (controller&#x27;s weights)") if "&#x27;" in html
               else html.index("closed-loop cost (controller's weights)"):]
    row = row[:row.index("</tr>")]
    assert row.count(">n/a<") == len(metrics)
    out = tmp_path / "hybrid"
    assert main(["run", "hybrid_pwa", "--out", str(out)]) == 0
    costs = [m["cost"]["total"] for m in json.loads((out / "metrics.json").read_text()).values()]
    assert all(c > 1.0 for c in costs)  # the hybrid loops' real closed-loop costs (57.08 and 12.84), not 0
