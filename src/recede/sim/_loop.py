"""The closed loop that ``simulate`` and ``monte_carlo`` both run: observe, decide, advance.

The order of one sample is written here once; the callers say what each part does (what the controller sees,
how a failure is handled, how the plant moves) and what they record.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["closed_loop"]


def closed_loop(steps: int, x0: FloatArray, u0: FloatArray,
                observe: Callable[[int, FloatArray], FloatArray],
                decide: Callable[[int, FloatArray, FloatArray, FloatArray], FloatArray | None],
                advance: Callable[[int, FloatArray, FloatArray], FloatArray],
                ) -> tuple[list[FloatArray], list[FloatArray]]:
    """Run ``x_{t+1} = advance(t, x_t, u_t)`` with ``u_t = decide(t, x_t, observe(t, x_t), u_{t-1})``.

    Parameters
    ----------
    steps : int
        The samples t = 0..steps-1.
    x0, u0 : ndarray
        The initial state and the move before the first sample (``u_{-1}``, what the controller gets as
        ``u_prev`` at t = 0).
    observe : callable ``(t, x_t) -> seen``
        What the controller is given at t (the state or the outputs, with any noise).
    decide : callable ``(t, x_t, seen, u_prev) -> u_t or None``
        The controller's move; None stops the loop (the controller failed and ``decide`` recorded why).
    advance : callable ``(t, x_t, u_t) -> x_{t+1}``
        The plant's step (saturation and disturbance included).

    Returns
    -------
    (states, moves)
        ``x_0..x_k`` and ``u_0..u_{k-1}``, k the samples completed (``steps`` unless ``decide`` stopped).
    """
    states, moves = [x0], []
    x, u = x0, u0
    for t in range(steps):
        move = decide(t, x, observe(t, x), u)
        if move is None:
            break
        x = advance(t, x, move)
        states.append(x)
        moves.append(move)
        u = move
    return states, moves
