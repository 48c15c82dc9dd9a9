"""The fixed C of a stochastic MPC's nominal state: the step before the QP in theta = (x, z_0, tau).

``generate_c`` replaces only the symbol stem ``rcg`` / ``RCG``. It mirrors :class:`recede.StochasticMPC`'s step
(the export's ``extra["nominal"]`` and ``extra["tightening"]``): the QP is tried at ``z_0 = x`` with error age 0
when there is no nominal state yet (the first call, or the first after ``rcg_reset()``) or with
``initialization="reset"`` (``RCG_RESET_FIRST``), then at the carried nominal state and age; the first optimal
try is taken (else the last try's status is returned). ``tau`` is row ``min(age, RCG_AGES)`` of the tightening
table. After an optimal solve the nominal state moves on, ``z_0 <- A z_0 + B v_0``, and the age by one.
"""

from __future__ import annotations

__all__ = ["NOMINAL_TEMPLATE"]

NOMINAL_TEMPLATE = r"""/* rcg_observer.c -- the nominal state and error age of a stochastic MPC, then the QP.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The tightening table and the nominal model live in rcg_data.c. C99, no dynamic memory.
 *
 * rcg_solve(x, ...): theta = (x, z_0, tau(min(age, AGES))); tried at (z_0, age) = (x, 0) without a
 * nominal state (or always first with RCG_RESET_FIRST), then at the carried one; on the first optimal
 * try, z_0 <- A z_0 + B v_0 and age <- age + 1 for the next call.
 */
#include <stddef.h>

#include "rcg.h"
#include "rcg_data.h"

#define NS RCG_NXS

static rcg_float nm_theta[RCG_NX]; /* theta of the last try: x, z_0, tau */
static rcg_float nm_nominal[NS];
static int nm_age = 0;
static int nm_has = 0;

void rcg_observer_reset(void)
{
    nm_has = 0;
    nm_age = 0;
}

void rcg_estimate(rcg_float *theta)
{
    int i;
    for (i = 0; i < RCG_NX; ++i) {
        theta[i] = nm_theta[i];
    }
}

static int try_at(const rcg_float *x, const rcg_float *z0, int age, rcg_float *z)
{
    int i;
    int row = age < RCG_AGES ? age : RCG_AGES;
    for (i = 0; i < NS; ++i) {
        nm_theta[i] = x[i];
        nm_theta[NS + i] = z0[i];
    }
    for (i = 0; i < RCG_NTAU; ++i) {
        nm_theta[2 * NS + i] = rcg_data_nom_tau[row * RCG_NTAU + i];
    }
    return rcg_qp_solve(nm_theta, NULL, 1, NULL, NULL, 1, z);
}

int rcg_solve(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v, int nvr,
              rcg_float *z)
{
    rcg_float z0[NS];
    int i, j, age = 0, status = (int)RCG_INFEASIBLE;
    (void)r;
    (void)nr;
    (void)u_prev;
    (void)v;
    (void)nvr;
    for (i = 0; i < NS; ++i) {
        if (!(x[i] - x[i] == (rcg_float)0)) {
            return (int)RCG_NUMERICAL_ERROR;
        }
    }
    if (!nm_has || RCG_RESET_FIRST) {
        status = try_at(x, x, 0, z);
    }
    if (status != (int)RCG_OPTIMAL && nm_has) {
        status = try_at(x, nm_nominal, nm_age, z);
        age = nm_age;
    }
    if (status == (int)RCG_OPTIMAL) {
        for (i = 0; i < NS; ++i) {
            z0[i] = nm_theta[NS + i];
        }
        for (i = 0; i < NS; ++i) {
            rcg_float s = (rcg_float)0;
            for (j = 0; j < NS; ++j) {
                s += rcg_data_nom_A[i * NS + j] * z0[j];
            }
            for (j = 0; j < RCG_NU; ++j) {
                s += rcg_data_nom_B[i * RCG_NU + j] * z[rcg_data_u_index[j]];
            }
            nm_nominal[i] = s;
        }
        nm_age = age + 1;
        nm_has = 1;
    }
    return status;
}
"""
