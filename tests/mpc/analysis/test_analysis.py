"""The unconstrained MPC law and its closed loop, against the QP and against simulate."""

import numpy as np
import pytest
import scipy.signal

import recede as rc
from recede.errors import InvalidParameterError
from recede.mpc import closed_loop, linear_law

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def tracking_mpc(**kw):
    plant = rc.LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)
    return plant, rc.LinearMPC(plant, 10, control_horizon=4, weights=rc.Weights(y=1.0, du=0.04),
                               constraints=rc.Constraints(u=(-5.0, 5.0)), **kw)


def test_law_equals_the_qp_when_no_constraint_is_active():
    plant, mpc = tracking_mpc()
    law = linear_law(mpc)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, r, up = rng.normal(size=2) * 0.3, rng.normal(size=1) * 0.3, rng.normal(size=1) * 0.3
        sol = mpc.solve(x, r=r, u_prev=up)
        assert sol.ok and not any(i >= 0 for i in sol.active_set), sol.active_set
        np.testing.assert_allclose(law.Kx @ x + law.Kr @ r + law.Ku @ up + law.k, sol.u, atol=1e-9)
    preview = rng.normal(size=(10, 1))
    sol = mpc.solve(np.zeros(2), r=preview, u_prev=[0.0])
    np.testing.assert_allclose(law.Kr_preview @ preview.reshape(-1), sol.u, atol=1e-9)


def test_law_with_terminal_lqr_is_the_lqr_gain():
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.0], [1.0]])
    mpc = rc.LinearMPC(rc.LinearSystem(A, B, dt=1.0), 4, weights=rc.Weights(x=1.0, u=0.5, terminal="lqr"))
    K, _ = rc.dlqr(A, B, np.eye(2), np.array([[0.5]]))
    np.testing.assert_allclose(linear_law(mpc).Kx, K, atol=1e-10)


def test_closed_loop_reproduces_simulate_while_constraints_are_inactive():
    plant, mpc = tracking_mpc()
    cl = closed_loop(mpc)
    steps = 60
    sim = rc.simulate(plant, mpc, np.zeros(2), steps, r=[0.5])
    assert np.abs(sim.u).max() < 5.0  # the bounds never bind in this run
    x = np.zeros(cl.nx)
    ys = []
    for _ in range(steps + 1):
        ys.append(cl.output(x, u=[0.5]))
        x = cl.step(x, [0.5])
    np.testing.assert_allclose(np.array(ys), sim.y, atol=1e-9)
    poles = np.linalg.eigvals(cl.A)
    assert np.max(np.abs(poles)) < 1.0
    # frequency response against scipy.signal: DC gain of r -> y is 1 (integral action of the du form)
    num, den = scipy.signal.ss2tf(cl.A, cl.B, cl.C, cl.D)
    w, h = scipy.signal.freqz(num[0], den, worN=[0.0, 0.3])
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-9)
    G = cl.C @ np.linalg.solve(np.exp(1j * 0.3) * np.eye(cl.nx) - cl.A, cl.B) + cl.D
    assert complex(G[0, 0]) == pytest.approx(complex(h[1]), abs=1e-9)


def test_rejections():
    _, mpc = tracking_mpc()
    with pytest.raises(InvalidParameterError, match="LinearMPC"):
        linear_law("mpc")
    with pytest.warns(rc.errors.RecedeWarning, match="Hessian"):  # u_0 cannot move x_1[0]
        singular = rc.LinearMPC(rc.LinearSystem(np.eye(2), [[0.0], [1.0]], dt=1.0), 1, weights=rc.Weights(x=[1.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="positive definite"):
        linear_law(singular)
    with pytest.raises(InvalidParameterError, match="sizes"):
        closed_loop(mpc, rc.LinearSystem(np.eye(3), np.ones((3, 1)), np.ones((1, 3)), dt=0.5))


# -- the controller with its observer as an LTI system ("ss(mpc)"), and its loop ------------------------------

import control  # noqa: E402  (python-control: the independent route for loops and frequency responses)

from recede.estimation import input_disturbance_model  # noqa: E402
from recede.mpc import (IntegralMPC, OffsetFreeMPC, closed_loop_poles, complementary_sensitivity,  # noqa: E402
                        frequency_response, linear_controller, sensitivity)


def tracking_design():
    model = rc.LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)
    return model, rc.Weights(y=1.0, du=0.04), rc.Constraints(u=(-5.0, 5.0))


def afti16_design():
    return rc.examples.afti16_plant(), rc.Weights(y=[100, 100], du=[1e-4, 1e-4]), rc.Constraints(u=(-25, 25))


def mismatched(model, factor=1.2):
    return rc.LinearSystem(model.A, factor * model.B, model.C, dt=model.dt)


def controllers(model, weights, constraints, **kw):
    """One of each observer-based controller, constrained (the LTI forms ignore the constraints)."""
    return {
        "offset_free": OffsetFreeMPC(model, 10, weights=weights, constraints=constraints, **kw),
        "offset_free_input": OffsetFreeMPC(model, 10, weights=weights, constraints=constraints,
                                           disturbance=input_disturbance_model(model), **kw),
        "integral": IntegralMPC(model, 10, weights=weights, constraints=constraints, **kw),
        "integral_state_feedback": IntegralMPC(model, 10, weights=weights, constraints=constraints, observer=None,
                                               **kw),
    }


@pytest.mark.parametrize("design", ["tracking", "afti16"])
def test_lti_controller_reproduces_the_constrained_controller_in_simulation(design):
    if design == "tracking":
        model, weights, constraints = tracking_design()
        r, steps = np.array([0.5]), 60
    else:
        model, weights, constraints = afti16_design()
        r, steps = np.array([0.0, 0.2]), 60  # a small step: |u| stays well inside 25
    plant = mismatched(model)
    d_u = np.full(model.nu, 0.02 * r.max())  # a constant unmeasured input bias as well
    w = np.tile(plant.B @ d_u, (steps, 1))
    for name, ctrl in controllers(model, weights, constraints, control_horizon=3).items():
        sim = rc.simulate(plant, ctrl, np.zeros(model.nx), steps, r=r, w=w)
        assert np.abs(sim.u).max() < 0.9 * constraints.u[1], name  # no constraint is active in this run
        K = linear_controller(ctrl)
        s, x, us, ys = np.zeros(K.nx), np.zeros(model.nx), [], []
        for t in range(steps):
            y = plant.output(x)
            m = y[list(ctrl.measured)] if ctrl.measures_outputs else x
            u = K.output(s, u=np.concatenate([m, r]))
            s = K.step(s, np.concatenate([m, r]))
            us.append(u)
            ys.append(y)
            x = plant.step(x, u, w=w[t])
        np.testing.assert_allclose(np.array(us), sim.u, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(np.array(ys), sim.y[:-1], atol=1e-9, err_msg=name)
        # and the closed loop assembled from it gives the same outputs
        loop = closed_loop(ctrl, plant, disturbances=True)
        z, out = np.zeros(loop.nx), []
        inputs = np.concatenate([r, np.zeros(loop.nu - model.ny - model.nu), d_u])  # [r; d_m = 0; d_u]
        for _ in range(steps):
            out.append(loop.output(z, u=inputs))
            z = loop.step(z, inputs)
        np.testing.assert_allclose(np.array(out)[:, : model.ny], sim.y[:-1], atol=1e-9, err_msg=name)
        np.testing.assert_allclose(np.array(out)[:, model.ny:], sim.u, atol=1e-9, err_msg=name)


def test_closed_loop_matches_simulate_and_its_poles():
    model, weights, constraints = tracking_design()
    plant = mismatched(model)
    for name, ctrl in controllers(model, weights, constraints).items():
        cl = closed_loop(ctrl, plant)
        sim = rc.simulate(plant, ctrl, np.zeros(2), 40, r=[0.5])
        x, ys = np.zeros(cl.nx), []
        for _ in range(41):
            ys.append(cl.output(x, u=[0.5]))
            x = cl.step(x, [0.5])
        np.testing.assert_allclose(np.array(ys), sim.y, atol=1e-9, err_msg=name)
        poles = closed_loop_poles(ctrl, plant)
        np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(cl.A)), atol=1e-12)
        assert np.all(np.diff(np.abs(poles)) <= 1e-12) and np.abs(poles[0]) < 1.0, name
        # integral action: unit DC gain from r to y on the mismatched plant
        dc = cl.C @ np.linalg.solve(np.eye(cl.nx) - cl.A, cl.B) + cl.D
        np.testing.assert_allclose(dc, np.eye(1), atol=1e-9, err_msg=name)


def _python_control_loop(ctrl, plant):
    """S and T at the measured outputs from python-control's own interconnection (negative feedback)."""
    K = linear_controller(ctrl)
    nm = len(ctrl.measured)
    Ky = control.ss(K.A, K.B[:, :nm], K.C, K.D[:, :nm], K.dt)  # u = Ky y_m (+ the reference part)
    rows = list(ctrl.measured)
    P = control.ss(plant.A, plant.B, plant.C[rows], np.zeros((nm, plant.nu)), plant.dt)
    L = -(P * Ky)  # u = Ky y_m is the negative feedback u = -(-Ky) y_m
    S = control.feedback(control.ss([], [], [], np.eye(nm), plant.dt), L)
    T = control.feedback(L, control.ss([], [], [], np.eye(nm), plant.dt))
    return S, T


@pytest.mark.parametrize("design", ["tracking", "afti16"])
def test_sensitivities_against_python_control(design):
    model, weights, constraints = tracking_design() if design == "tracking" else afti16_design()
    plant = mismatched(model)
    omega = np.concatenate([[0.0], np.logspace(-2, np.log10(np.pi / model.dt), 25)])
    for name in ("offset_free", "integral"):
        ctrl = controllers(model, weights, constraints)[name]
        grid, S = sensitivity(ctrl, plant, omega)
        _, T = complementary_sensitivity(ctrl, plant, omega)
        S_ref, T_ref = _python_control_loop(ctrl, plant)
        for i, w in enumerate(grid):
            z = np.exp(1j * w * model.dt)
            np.testing.assert_allclose(S[i], np.atleast_2d(S_ref(z)), atol=1e-8, rtol=1e-8, err_msg=name)
            np.testing.assert_allclose(T[i], np.atleast_2d(T_ref(z)), atol=1e-8, rtol=1e-8, err_msg=name)
        # integral action: S(1) = 0 and T(1) = I (offset-free at DC); S + T = I everywhere
        np.testing.assert_allclose(S[0], 0.0, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(S + T, np.broadcast_to(np.eye(S.shape[1]), S.shape), atol=1e-12)
        assert np.abs(S).max() > 1.0  # the waterbed: |S| peaks above 1 somewhere


def test_frequency_response_against_scipy_signal():
    model, weights, constraints = tracking_design()
    ctrl = controllers(model, weights, constraints)["offset_free"]
    plant = mismatched(model)
    grid, S = sensitivity(ctrl, plant, points=50)
    assert grid.shape == (50,) and np.isclose(grid[-1], np.pi / model.dt) and np.isclose(grid[0], 1e-3 * grid[-1])
    # the same S as a scipy.signal.dlti of its own state-space, from the python-control interconnection
    S_ref, _ = _python_control_loop(ctrl, plant)
    _, h = scipy.signal.dfreqresp(scipy.signal.dlti(S_ref.A, S_ref.B, S_ref.C, S_ref.D, dt=model.dt),
                                  w=grid * model.dt)
    np.testing.assert_allclose(S[:, 0, 0], h, atol=1e-9, rtol=1e-9)
    # and frequency_response of the plant against scipy for every input-output pair of AFTI-16
    afti = rc.examples.afti16_plant()
    grid, H = frequency_response(afti, [0.0, 0.5, 3.0, 60.0])
    for j in range(afti.nu):
        num, den = scipy.signal.ss2tf(afti.A, afti.B, afti.C, afti.D, input=j)
        for i in range(afti.ny):
            _, h = scipy.signal.freqz(num[i], den, worN=grid * afti.dt)
            np.testing.assert_allclose(H[:, i, j], h, rtol=1e-7, atol=1e-9)


def test_input_sensitivity_of_state_feedback_against_python_control():
    model, weights, constraints = tracking_design()
    mpc = rc.LinearMPC(model, 10, weights=weights, constraints=constraints)
    omega = np.array([0.0, 0.3, 2.0, 6.0])
    _, Si = sensitivity(mpc, at="input", omega=omega)
    _, Ti = complementary_sensitivity(mpc, at="input", omega=omega)
    K = linear_controller(mpc)  # (x, r) -> u with the state u(t-1)
    Kx = control.ss(K.A, K.B[:, :2], K.C, K.D[:, :2], K.dt)
    P = control.ss(model.A, model.B, np.eye(2), np.zeros((2, 1)), model.dt)  # u -> x
    L = -(Kx * P)
    S_ref = control.feedback(control.ss([], [], [], np.eye(1), model.dt), L)
    for i, w in enumerate(omega):
        z = np.exp(1j * w * model.dt)
        np.testing.assert_allclose(Si[i], np.atleast_2d(S_ref(z)), atol=1e-9)
    np.testing.assert_allclose(Si + Ti, np.ones_like(Si), atol=1e-12)
    with pytest.raises(InvalidParameterError, match="output-feedback"):
        sensitivity(mpc)


def test_analysis_rejections():
    model, weights, constraints = tracking_design()
    lp = rc.LPMPC(model, 5, weights=rc.Weights(y=1.0, u=0.1))
    with pytest.raises(InvalidParameterError, match="LinearMPC, OffsetFreeMPC or IntegralMPC"):
        linear_controller(lp)
    tv = IntegralMPC(model, 5, weights=weights, observer=rc.estimation.KalmanFilter(model, np.eye(2), 1.0))
    with pytest.raises(InvalidParameterError, match="constant gain"):
        closed_loop(tv)
    ctrl = OffsetFreeMPC(model, 5, weights=weights)
    with pytest.raises(InvalidParameterError, match="omega"):
        sensitivity(ctrl, omega=[-1.0])
    with pytest.raises(InvalidParameterError, match="at"):
        sensitivity(ctrl, at="middle")
    with pytest.raises(InvalidParameterError, match="D = 0"):
        closed_loop(ctrl, rc.LinearSystem(model.A, model.B, model.C, [[1.0]], dt=0.5))
    with pytest.raises(InvalidParameterError, match="constant term"):
        linear_controller(rc.LinearMPC(model, 5, weights=weights.replace(u=0.1), u_ref=[1.0]))


def test_lti_controller_with_a_measured_subset():
    model, weights, constraints = afti16_design()
    pitch_integrator = rc.estimation.DisturbanceModel(np.zeros((4, 1)), [[0.0], [1.0]])
    ctrls = [OffsetFreeMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints, measured=[1],
                           disturbance=pitch_integrator),
             IntegralMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints, measured=[1])]
    plant, r, steps = mismatched(model), np.array([0.0, 0.2]), 40
    for ctrl in ctrls:
        K = linear_controller(ctrl)
        assert K.nu == 1 + 2 and K.names["u"] == ("pitch", "r_attack", "r_pitch")
        sim = rc.simulate(plant, ctrl, np.zeros(4), steps, r=r)
        assert np.abs(sim.u).max() < 20.0
        s, x = np.zeros(K.nx), np.zeros(4)
        for t in range(steps):
            m = np.concatenate([plant.output(x)[1:], r])
            u = K.output(s, u=m)
            np.testing.assert_allclose(u, sim.u[t], atol=1e-9)
            s, x = K.step(s, m), plant.step(x, u)
        _, S = sensitivity(ctrl, plant, [0.0, 1.0])
        assert S.shape == (2, 1, 1) and abs(S[0, 0, 0]) < 1e-9  # integral action on the measured pitch
