"""The fixed C of a generated OffsetFreeMPC's steady-state Kalman filter (the step takes measurements).

``generate_c`` replaces only the symbol stem ``rcg`` / ``RCG``. The filter mirrors
:meth:`recede.OffsetFreeMPC.solve`: from the second call on, a time update with the previous estimate,
``u_prev`` (or, when it is NULL, the filter's own last move) and the previous ``v``; a measurement
update with ``y``; then the QP at the filtered estimate.
"""

from __future__ import annotations

__all__ = ["OBSERVER_TEMPLATE"]

OBSERVER_TEMPLATE = r"""/* rcg_observer.c -- steady-state Kalman filter of an offset-free MPC, then the QP.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The filter's matrices live in rcg_data.c. C99, no dynamic memory, no recursion.
 *
 * rcg_solve(y, ...): prior = x0 at the first call, else A x(t-1|t-1) + B u(t-1) + Bv v(t-1);
 * x(t|t) = prior + M (y - C_m prior - Dv_m v(t)); then the QP at x(t|t).
 */
#include <stddef.h>

#include "rcg.h"
#include "rcg_data.h"

#define NA RCG_NXA
#define NM RCG_NYM

static rcg_float ob_filtered[NA];
static rcg_float ob_prior[NA];
static rcg_float ob_innovation[NM];
static rcg_float ob_u_last[RCG_NU > 0 ? RCG_NU : 1];
static rcg_float ob_v_last[RCG_NV > 0 ? RCG_NV : 1];
static int ob_started = 0;
static int ob_has_u = 0;

void rcg_observer_reset(void)
{
    int i;
    ob_started = 0;
    ob_has_u = 0;
    for (i = 0; i < NA; ++i) {
        ob_filtered[i] = (rcg_float)0;
    }
}

void rcg_estimate(rcg_float *x_hat)
{
    int i;
    for (i = 0; i < NA; ++i) {
        x_hat[i] = ob_filtered[i];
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

int rcg_solve(const rcg_float *y, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v, int nvr,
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
"""
