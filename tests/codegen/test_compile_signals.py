"""Generated C with what the controller needs beyond (x, r, u_prev): reference previews, measured
disturbances (held and previewed), and the offset-free steady-state Kalman filter (the step takes y)."""

import re
import shutil
import subprocess

import numpy as np
import pytest

import recede as rc
from recede.codegen import CFLAGS, find_compiler
from recede.examples import dc_servo
from support.tolerances import DAQP_PRIMAL_TOL, SAFETY, TIGHT_AGREEMENT, tight

pytestmark = [pytest.mark.numerics,
              pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                 reason="no C compiler found")]


def disturbed_plant():
    """Two states, one input, one output; the measured disturbance v enters the state and the output."""
    return rc.LinearSystem([[0.9, 0.2], [0.0, 0.8]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0, Bv=[[0.5], [0.1]],
                           Dv=[[0.2]])


def disturbed_mpc(**changes):
    args = dict(control_horizon=4, weights=rc.Weights(y=2.0, u=0.1, du=0.3),
                constraints=rc.Constraints(u=(-1, 1), du=(-0.4, 0.4), y=(-1.2, 1.2), soft={"y": 1e3}))
    return rc.LinearMPC(disturbed_plant(), 8, **{**args, **changes})


@pytest.fixture(scope="module")
def with_disturbance():
    mpc = disturbed_mpc()
    return mpc, rc.compile(mpc, prefix="vd")


@pytest.mark.parametrize("preview", [False, True])
def test_measured_disturbance_and_previews_along_closed_loops(with_disturbance, preview):
    mpc, compiled = with_disturbance
    steps = 60
    t = np.arange(steps + 20)
    r = np.sin(0.2 * t)[:, None]
    v = 0.6 * np.cos(0.3 * t)[:, None]
    a = rc.simulate(disturbed_plant(), tight(mpc), np.zeros(2), steps, r=r, v=v, preview=preview)
    compiled.reset()
    b = rc.simulate(disturbed_plant(), compiled, np.zeros(2), steps, r=r, v=v, preview=preview)
    assert a.status == b.status
    assert np.abs(a.u).max() > 0.5 and (preview or a.slack.max() > 0.1)  # held: the soft bound is paid for
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(b.cost, a.cost, rtol=TIGHT_AGREEMENT, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(b.slack, a.slack, rtol=0, atol=TIGHT_AGREEMENT)


def test_previews_of_any_length_with_input_delay():
    """Random states and previews of 1..13 rows (horizon 8; longer rows are ignored) with an input delay."""
    mpc = tight(disturbed_mpc(input_delay=1))
    compiled = rc.compile(mpc, prefix="delay")
    rng = np.random.default_rng(5)
    worst, infeasible = 0.0, 0
    for k in range(150):
        x = rng.standard_normal(mpc.nx) * 2.0
        r = rng.standard_normal((int(rng.integers(1, 14)), 1))
        v = rng.standard_normal((int(rng.integers(1, 14)), 1))
        u_prev = rng.uniform(-1.0, 1.0, 1) if k % 3 else None  # None: the queued input in x
        a, b = mpc.solve(x, r=r, u_prev=u_prev, v=v), compiled.solve(x, r=r, u_prev=u_prev, v=v)
        assert a.status is b.status
        if a.ok:
            worst = max(worst, float(np.abs(a.U - b.U).max()))
            assert b.cost == pytest.approx(a.cost, rel=TIGHT_AGREEMENT, abs=TIGHT_AGREEMENT)
        else:
            infeasible += 1
    assert worst < TIGHT_AGREEMENT
    header = compiled.files["header"].read_text()
    assert re.search(r"int delay_step\(const delay_float \*x, const delay_float \*r, const delay_float \*u_prev, "
                     r"const delay_float \*v, delay_float \*u\);", header)
    assert "int delay_step_preview(const delay_float *x, const delay_float *r, int nr," in header


def test_dc_servo_sine_with_reference_preview():
    ex = dc_servo("sine")
    compiled = rc.compile(ex.controller, prefix="servo")
    a = rc.simulate(ex.plant, tight(ex.controller), ex.x0, 80, r=ex.r, preview=True)
    b = rc.simulate(ex.plant, compiled, ex.x0, 80, r=ex.r, preview=True)
    assert a.status == b.status
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=TIGHT_AGREEMENT * max(1.0, np.abs(a.u).max()))
    assert np.abs(a.u).max() > 100.0  # the voltage limit is reached


# -- offset-free: the steady-state Kalman filter in C ---------------------------------------------------------

# OffsetFreeMPC takes no solver_options: its Python reference runs DAQP at the default primal tolerance.
OFFSET_FREE_TOL = SAFETY * DAQP_PRIMAL_TOL


def tracking_model():
    return rc.LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)


@pytest.fixture(scope="module")
def offset_free():
    ctrl = rc.OffsetFreeMPC(tracking_model(), 10, weights=rc.Weights(y=1.0, du=0.04),
                            constraints=rc.Constraints(u=(-2.0, 2.0), du=(-0.3, 0.3)))
    return ctrl, rc.compile(ctrl, prefix="ofs")


def test_offset_free_closed_loop_with_unmeasured_step_disturbance(offset_free):
    ctrl, compiled = offset_free
    steps = 160
    w = np.zeros((steps, 2))
    w[40:] = [0.05, -0.02]  # an unmeasured step disturbance on the state from step 40
    plant = rc.LinearSystem(tracking_model().A, 1.2 * tracking_model().B, tracking_model().C, dt=0.5)  # mismatch
    python = ctrl.replace()
    a = rc.simulate(plant, python, np.zeros(2), steps, r=[1.0], w=w)
    compiled.reset()
    b = rc.simulate(plant, compiled, np.zeros(2), steps, r=[1.0], w=w)
    assert compiled.measures_outputs and a.status == b.status
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=OFFSET_FREE_TOL)
    np.testing.assert_allclose(b.cost, a.cost, rtol=OFFSET_FREE_TOL, atol=OFFSET_FREE_TOL)
    np.testing.assert_allclose(compiled.estimate, python.estimate, rtol=0, atol=OFFSET_FREE_TOL)
    assert abs(b.y[-1, 0] - 1.0) < 1e-6  # zero offset despite the disturbance and the gain mismatch
    assert np.abs(a.y[45:60, 0] - 1.0).max() > 1e-2  # the disturbance did move the output
    assert np.abs(np.diff(a.u[:, 0])).max() == pytest.approx(0.3, abs=OFFSET_FREE_TOL)  # the slew bound was active


def test_offset_free_without_u_prev_uses_its_own_last_move(offset_free):
    ctrl, compiled = offset_free
    python = ctrl.replace()
    compiled.reset()
    for y in (0.0, 0.1, 0.35, 0.6, 0.8):  # u_prev omitted: the filter's time update uses the last move
        np.testing.assert_allclose(compiled([y], r=[1.0]), python([y], r=[1.0]), rtol=0, atol=OFFSET_FREE_TOL)
    np.testing.assert_allclose(compiled.estimate, python.estimate, rtol=0, atol=OFFSET_FREE_TOL)


def test_offset_free_measured_disturbance_subset_of_outputs_and_float():
    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    model = rc.LinearSystem(A, [[0.5], [1.0]], [[1.0, 0.0], [0.0, 1.0]], dt=0.1, Bv=[[0.2], [0.0]],
                            Dv=[[0.1], [0.0]])
    ctrl = rc.OffsetFreeMPC(model, 6, measured=[0], weights=rc.Weights(y=[1.0, 0.0], du=0.1),
                            constraints=rc.Constraints(u=(-3.0, 3.0)))
    compiled = rc.compile(ctrl, prefix="ofv")
    single = rc.compile(ctrl, prefix="ofv", float_type="float")
    steps = 80
    w = np.zeros((steps, 2))
    w[20:, 0] = 0.03
    v = 0.5 * np.sin(0.1 * np.arange(steps + 1))[:, None]
    a = rc.simulate(model, ctrl.replace(), np.zeros(2), steps, r=[1.0, 0.0], v=v, w=w)
    b = rc.simulate(model, compiled, np.zeros(2), steps, r=[1.0, 0.0], v=v, w=w)
    c = rc.simulate(model, single, np.zeros(2), steps, r=[1.0, 0.0], v=v, w=w)
    assert a.status == b.status == c.status
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=OFFSET_FREE_TOL)
    assert np.abs(c.u - a.u).max() <= 1e-4 * max(1.0, np.abs(a.u).max())
    header = compiled.files["header"].read_text()
    assert "#define OFV_NYM 1 " in header and "#define OFV_OBSERVER 1 " in header
    assert re.search(r"int ofv_step\(const ofv_float \*y, const ofv_float \*r, const ofv_float \*u_prev, "
                     r"const ofv_float \*v, ofv_float \*u\);", header)
    with pytest.raises(rc.errors.DimensionError):
        compiled.solve(np.zeros(3))


OBSERVER_DRIVER = r"""
#include <stdio.h>
#include "obs.h"
int main(void)
{
    obs_float y[1], u[1], u_prev[1] = { 0 }, r[1] = { 1 }, x_hat[OBS_NXA];
    int k, status = 0;
    double plant[2] = { 0, 0 };
    for (k = 0; k < 120; ++k) {
        y[0] = %(c0)r * plant[0] + %(c1)r * plant[1];
        status = obs_step(y, r, u_prev, u);
        if (status != OBS_OPTIMAL) {
            return 2;
        }
        {   /* the plant with an unmeasured constant disturbance */
            double p0 = %(a00)r * plant[0] + %(a01)r * plant[1] + %(b0)r * u[0] + 0.05;
            double p1 = %(a10)r * plant[0] + %(a11)r * plant[1] + %(b1)r * u[0];
            plant[0] = p0;
            plant[1] = p1;
        }
        u_prev[0] = u[0];
    }
    obs_estimate(x_hat);
    printf("%%.17g %%.17g %%s\n", %(c0)r * plant[0] + %(c1)r * plant[1], (double)x_hat[OBS_NXA - 1],
           obs_status_message(status));
    return 0;
}
"""


def test_observer_code_runs_clean_under_sanitizers_and_reaches_zero_offset(tmp_path, offset_free):
    ctrl, _ = offset_free
    files = rc.generate_c(ctrl, tmp_path, prefix="obs")
    assert {p.name for p in files.values()} == {"obs.h", "obs_data.h", "obs_data.c", "obs_qp.c", "obs_observer.c"}
    model = ctrl.model
    (tmp_path / "main.c").write_text(OBSERVER_DRIVER % dict(a00=float(model.A[0, 0]), a01=float(model.A[0, 1]), a10=float(model.A[1, 0]),
                                                            a11=float(model.A[1, 1]), b0=float(model.B[0, 0]),
                                                            b1=float(model.B[1, 0]), c0=float(model.C[0, 0]),
                                                            c1=float(model.C[0, 1])))
    exe = tmp_path / "driver"
    sources = [str(files[k]) for k in ("solver", "observer", "data")]
    command = [find_compiler(), *CFLAGS, "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
               "-o", str(exe), str(tmp_path / "main.c"), *sources, "-lm", f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 and "sanitize" in done.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {done.stderr[:200]}")
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "runtime error" not in out.stderr, out.stderr
    y_end, d_hat, message = out.stdout.split(maxsplit=2)
    assert abs(float(y_end) - 1.0) < 1e-6, out.stdout and abs(float(d_hat)) > 1e-3 and message.strip() == "optimal"
    # the stricter warning set, and every external symbol prefixed
    library = tmp_path / "libobs.so"
    strict = ("-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes")
    done = subprocess.run([find_compiler(), *CFLAGS, *strict, "-shared", "-fPIC", "-o", str(library), *sources,
                           "-lm"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    listing = subprocess.run(["nm", "-g", "--defined-only", str(library)], capture_output=True, text=True).stdout
    ours = {line.split()[-1] for line in listing.splitlines() if line.strip()} - {"_init", "_fini"}
    ours = {s for s in ours if not s.startswith("_")}
    assert {"obs_step", "obs_estimate", "obs_data_obs_M", "obs_qp_solve"} <= ours
    assert all(s.startswith("obs_") for s in ours), sorted(ours)
