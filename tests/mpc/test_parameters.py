"""ParameterBuilder (mpc/_parameters.py): theta in a scratch buffer must never leak into what a step returns."""

import numpy as np

import recede as rc


def test_a_later_step_does_not_change_an_earlier_solution_or_its_theta():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    mpc = rc.LinearMPC(plant, 5, weights=rc.Weights(y=1.0, du=0.1), constraints=rc.Constraints(u=(-0.2, 0.2)))
    first = mpc.solve([0.5, 0.0], r=[1.0], u_prev=[0.0])
    kept = (first.u.copy(), first.U.copy(), mpc.replace().solve([0.5, 0.0], r=[1.0], u_prev=[0.0]).X, first.cost)
    mpc([-2.0, 1.0], r=[-1.0], u_prev=[0.2])  # the __call__ path reuses the scratch buffer
    mpc.solve([3.0, -1.0], r=[0.0], u_prev=[-0.2])
    np.testing.assert_array_equal(first.u, kept[0])
    np.testing.assert_array_equal(first.U, kept[1])
    # X is computed on first access, after the later steps: at its own theta, not the buffer's last content
    np.testing.assert_allclose(first.X, kept[2], atol=1e-12)
    assert first.cost == kept[3]
    # and the same call in a fresh controller gives the same first move (no state carried through theta)
    np.testing.assert_allclose(mpc.replace().solve([0.5, 0.0], r=[1.0], u_prev=[0.0]).u, kept[0], atol=1e-12)
