"""The fixed C of the generated steps that take measurements: an estimator, then the QP.

``generate_c`` replaces only the symbol stem ``rcg`` / ``RCG``. Two estimators, sharing their head
(includes, sizes, ``rcg_observer_reset``, ``rcg_estimate``, the finiteness check):

- ``OBSERVER_TEMPLATE``, OffsetFreeMPC's steady-state Kalman filter. It mirrors
  :meth:`recede.OffsetFreeMPC.solve`: from the second call on, a time update with the previous estimate,
  ``u_prev`` (or, when it is NULL, the filter's own last move) and the previous ``v``; a measurement
  update with ``y``; then the QP at the filtered estimate.
- ``PREDICTOR_TEMPLATE``, the Luenberger observer of :class:`recede.OutputFeedbackTubeMPC` (the export's
  ``extra["observer"]``, ``L`` and ``x_hat0``): the first call plans at ``x_hat0``; each later one first
  updates ``x_hat <- A x_hat + B u(t-1) + L (y(t-1) - C x_hat)`` with the previous call's measurement and
  ``u_prev`` (or, when it is NULL, the observer's own last move), then plans at ``x_hat``; the measurement
  of this call is kept for the next update.
"""

from __future__ import annotations

__all__ = ["OBSERVER_TEMPLATE", "PREDICTOR_TEMPLATE"]

_INCLUDES = r"""#include <stddef.h>

#include "rcg.h"
#include "rcg_data.h"

#define NA RCG_NXA
#define NM RCG_NYM

"""

# rcg_observer_reset, rcg_estimate (the estimate is @STATE@) and finite_values
_SHARED = r"""void rcg_observer_reset(void)
{
    int i;
    ob_started = 0;
    ob_has_u = 0;
    for (i = 0; i < NA; ++i) {
        @STATE@[i] = (rcg_float)0;
    }
}

void rcg_estimate(rcg_float *x_hat)
{
    int i;
    for (i = 0; i < NA; ++i) {
        x_hat[i] = @STATE@[i];
    }
}

static int finite_values(const rcg_float *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!(v[i] - v[i] == (rcg_float)0)) {
            return 0;
        }
    }
    return 1;
}

"""


def _estimator(comment: str, state: str, declarations: str, solve: str) -> str:
    return comment + _INCLUDES + declarations + _SHARED.replace("@STATE@", state) + solve


OBSERVER_TEMPLATE = _estimator(r"""/* rcg_observer.c -- steady-state Kalman filter of an offset-free MPC, then the QP.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The filter's matrices live in rcg_data.c. C99, no dynamic memory, no recursion.
 *
 * rcg_solve(y, ...): prior = x0 at the first call, else A x(t-1|t-1) + B u(t-1) + Bv v(t-1);
 * x(t|t) = prior + M (y - C_m prior - Dv_m v(t)); then the QP at x(t|t).
 */
""", "ob_filtered", r"""static rcg_float ob_filtered[NA];
static rcg_float ob_prior[NA];
static rcg_float ob_innovation[NM];
static rcg_float ob_u_last[RCG_NU > 0 ? RCG_NU : 1];
static rcg_float ob_v_last[RCG_NV > 0 ? RCG_NV : 1];
static int ob_started = 0;
static int ob_has_u = 0;

""", r"""int rcg_solve(const rcg_float *y, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v, int nvr,
              rcg_float *z)
{
    rcg_float v_now[RCG_NV > 0 ? RCG_NV : 1];
    int i, j, status;
    for (i = 0; i < RCG_NV; ++i) {
        v_now[i] = v != NULL ? v[i] : (rcg_float)0; /* row 0: v(t) */
    }
    if (!finite_values(y, NM) || (u_prev != NULL && !finite_values(u_prev, RCG_NU)) || !finite_values(v_now, RCG_NV)) {
        return (int)RCG_NUMERICAL_ERROR;
    }
    /* time update */
    for (i = 0; i < NA; ++i) {
        rcg_float s;
        if (!ob_started) {
            ob_prior[i] = rcg_data_obs_x0[i];
            continue;
        }
        s = (rcg_float)0;
        for (j = 0; j < NA; ++j) {
            s += rcg_data_obs_A[i * NA + j] * ob_filtered[j];
        }
        for (j = 0; j < RCG_NU; ++j) {
            rcg_float u_used = u_prev != NULL ? u_prev[j] : (ob_has_u ? ob_u_last[j] : (rcg_float)0);
            s += rcg_data_obs_B[i * RCG_NU + j] * u_used;
        }
        for (j = 0; j < RCG_NV; ++j) {
            s += rcg_data_obs_Bv[i * RCG_NV + j] * ob_v_last[j];
        }
        ob_prior[i] = s;
    }
    /* measurement update */
    for (i = 0; i < NM; ++i) {
        rcg_float s = y[i];
        for (j = 0; j < NA; ++j) {
            s -= rcg_data_obs_C[i * NA + j] * ob_prior[j];
        }
        for (j = 0; j < RCG_NV; ++j) {
            s -= rcg_data_obs_Dv[i * RCG_NV + j] * v_now[j];
        }
        ob_innovation[i] = s;
    }
    for (i = 0; i < NA; ++i) {
        rcg_float s = ob_prior[i];
        for (j = 0; j < NM; ++j) {
            s += rcg_data_obs_M[i * NM + j] * ob_innovation[j];
        }
        ob_filtered[i] = s;
    }
    status = rcg_qp_solve(ob_filtered, r, nr, u_prev, v, nvr, z);
    ob_started = 1;
    if (status == (int)RCG_OPTIMAL) {
        for (i = 0; i < RCG_NU; ++i) {
            ob_u_last[i] = z[rcg_data_u_index[i]];
        }
        ob_has_u = 1;
    } else if (u_prev != NULL) {
        for (i = 0; i < RCG_NU; ++i) {
            ob_u_last[i] = u_prev[i];
        }
        ob_has_u = 1;
    } else {
        ob_has_u = 0;
    }
    for (i = 0; i < RCG_NV; ++i) {
        ob_v_last[i] = v_now[i];
    }
    return status;
}
""")

PREDICTOR_TEMPLATE = _estimator(r"""/* rcg_observer.c -- Luenberger observer of an output-feedback tube MPC, then the QP.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The observer's matrices live in rcg_data.c. C99, no dynamic memory, no recursion.
 *
 * rcg_solve(y, ...): x_hat = x_hat0 at the first call, else A x_hat + B u(t-1) + L (y(t-1) - C x_hat);
 * then the QP at x_hat; y is kept for the next call's update.
 */
""", "ob_x_hat", r"""static rcg_float ob_x_hat[NA];
static rcg_float ob_next[NA];
static rcg_float ob_y_last[NM];
static rcg_float ob_u_last[RCG_NU > 0 ? RCG_NU : 1];
static int ob_started = 0;
static int ob_has_u = 0;

""", r"""int rcg_solve(const rcg_float *y, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v, int nvr,
              rcg_float *z)
{
    int i, j, status;
    if (!finite_values(y, NM) || (u_prev != NULL && !finite_values(u_prev, RCG_NU))) {
        return (int)RCG_NUMERICAL_ERROR;
    }
    if (!ob_started) {
        for (i = 0; i < NA; ++i) {
            ob_x_hat[i] = rcg_data_obs_x0[i];
        }
    } else {
        for (i = 0; i < NA; ++i) {
            rcg_float s = (rcg_float)0;
            for (j = 0; j < NA; ++j) {
                s += rcg_data_obs_A[i * NA + j] * ob_x_hat[j];
            }
            for (j = 0; j < RCG_NU; ++j) {
                rcg_float u_used = u_prev != NULL ? u_prev[j] : (ob_has_u ? ob_u_last[j] : (rcg_float)0);
                s += rcg_data_obs_B[i * RCG_NU + j] * u_used;
            }
            for (j = 0; j < NM; ++j) {
                rcg_float e = ob_y_last[j];
                int k;
                for (k = 0; k < NA; ++k) {
                    e -= rcg_data_obs_C[j * NA + k] * ob_x_hat[k];
                }
                s += rcg_data_obs_L[i * NM + j] * e;
            }
            ob_next[i] = s;
        }
        for (i = 0; i < NA; ++i) {
            ob_x_hat[i] = ob_next[i];
        }
    }
    for (i = 0; i < NM; ++i) {
        ob_y_last[i] = y[i];
    }
    ob_started = 1;
    status = rcg_qp_solve(ob_x_hat, r, nr, u_prev, v, nvr, z);
    if (status == (int)RCG_OPTIMAL) { /* the move, for the next update when u_prev is NULL */
        rcg_move_at(ob_x_hat, z, ob_u_last);
        ob_has_u = 1;
    }
    return status;
}
""")
