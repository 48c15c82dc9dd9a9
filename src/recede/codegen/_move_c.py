"""The fixed C of the step of a controller whose move is an affine map of its QP solution and the state.

``generate_c`` appends it to the QP solver (``SOLVER_CORE``) in place of the first-planned-input step, for an export with
``extra["move"]`` (a tube MPC's ``u = ubar_0 + K (x - xbar_0)``, say), and replaces only the symbol stem ``rcg`` /
``RCG``. With an observer before the QP (``_observer_c``) the map is applied at its estimate. The map's matrices
``move_S``, ``move_T``, ``move_c`` live in ``rcg_data.c``.
"""

from __future__ import annotations

__all__ = ["MOVE_STEP_TEMPLATE"]

MOVE_STEP_TEMPLATE = r"""/* The move of the export's map at the QP solution z and the state x: u = S z + T x + c.
 * The QP is in theta = x (with an observer, theta = its estimate), so the QP keeps no state between steps besides the
 * solver's warm start. */
void rcg_move_at(const rcg_float *x, const rcg_float *z, rcg_float *u)
{
    int i, j;
    for (i = 0; i < RCG_NU; ++i) {
        rcg_float s = rcg_data_move_c[i];
        for (j = 0; j < NZ; ++j) {
            s += rcg_data_move_S[i * NZ + j] * z[j];
        }
        for (j = 0; j < RCG_NX; ++j) {
            s += rcg_data_move_T[i * RCG_NX + j] * x[j];
        }
        u[i] = s;
    }
}

int rcg_solve_move(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v,
                   int nvr, rcg_float *z, rcg_float *u)
{
#if RCG_OBSERVER
    rcg_float x_hat[RCG_NX];
#endif
    int status = rcg_solve(x, r, nr, u_prev, v, nvr, z);
    if (status != (int)RCG_OPTIMAL) {
        return status;
    }
#if RCG_OBSERVER
    rcg_estimate(x_hat); /* x is the measurement y: the move is at the observer's estimate */
    rcg_move_at(x_hat, z, u);
#else
    rcg_move_at(x, z, u);
#endif
    return status;
}

int rcg_step_preview(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v,
                     int nvr, rcg_float *u)
{
    static rcg_float z[WS];
    return rcg_solve_move(x, r, nr, u_prev, v, nvr, z, u);
}

#if RCG_NV > 0
int rcg_step(const rcg_float *x, const rcg_float *r, const rcg_float *u_prev, const rcg_float *v, rcg_float *u)
{
    return rcg_step_preview(x, r, 1, u_prev, v, 1, u);
}
#else
int rcg_step(const rcg_float *x, const rcg_float *r, const rcg_float *u_prev, rcg_float *u)
{
    return rcg_step_preview(x, r, 1, u_prev, NULL, 1, u);
}
#endif
"""
