"""Checks on computed sets that do not rest on one CPU's round-off."""

from typing import Any

import numpy as np
from scipy.optimize import linprog


def facet_margins(P: Any) -> np.ndarray:
    """How far each row of ``P`` (``A x <= b``) is from redundant: ``max a_i x`` over the other rows, minus ``b_i``.

    A facet count is a property of the set only where every margin is well above the tolerance the set was
    computed to (a row within that tolerance of redundant may be kept on one machine and dropped on another).
    SciPy's HiGHS LPs: an independent route from the set code's own.
    """
    A, b = np.asarray(P.A, float), np.asarray(P.b, float)
    out = np.empty(len(b))
    for i in range(len(b)):
        others = np.arange(len(b)) != i
        res = linprog(-A[i], A_ub=A[others], b_ub=b[others], bounds=[(None, None)] * A.shape[1], method="highs")
        out[i] = np.inf if res.status == 3 else -res.fun - b[i]
    return out
