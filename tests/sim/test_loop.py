"""The closed-loop kernel simulate and monte_carlo share: the order of a sample and where it stops."""

import numpy as np
from numpy.testing import assert_array_equal

from recede.sim._loop import closed_loop


def test_each_sample_observes_then_decides_with_the_previous_move_then_advances():
    calls = []

    def observe(t, x):
        calls.append(("observe", t, x.copy()))
        return 10.0 * x

    def decide(t, x, seen, u_prev):
        calls.append(("decide", t, seen.copy(), u_prev.copy()))
        return u_prev + 1.0

    def advance(t, x, u):
        calls.append(("advance", t, u.copy()))
        return x + u

    states, moves = closed_loop(3, np.array([0.0]), np.array([5.0]), observe, decide, advance)
    # u_0 = u_{-1} + 1 = 6, x_1 = 6; u_1 = 7, x_2 = 13; u_2 = 8, x_3 = 21
    assert_array_equal(np.concatenate(states), [0.0, 6.0, 13.0, 21.0])
    assert_array_equal(np.concatenate(moves), [6.0, 7.0, 8.0])
    assert [c[:2] for c in calls] == [(k, t) for t in range(3) for k in ("observe", "decide", "advance")]
    assert_array_equal(calls[1][2], [0.0])  # (two statements: the first returns None)
    assert_array_equal(calls[1][3], [5.0])
    assert_array_equal(calls[4][2], [60.0])  # what the controller sees is observe's result


def test_a_decision_of_none_stops_before_the_plant_moves():
    seen_steps = []

    def decide(t, x, seen, u_prev):
        seen_steps.append(t)
        return None if t == 2 else np.array([1.0])

    states, moves = closed_loop(10, np.array([0.0]), np.array([0.0]), lambda t, x: x, decide,
                                lambda t, x, u: x + u)
    assert seen_steps == [0, 1, 2]
    assert len(states) == 3 and len(moves) == 2  # x_0, x_1, x_2 and u_0, u_1: the loop stopped at t = 2
