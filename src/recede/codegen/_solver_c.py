"""The fixed, hand-written C of the generated controller: a dense dual active-set QP solver.

The text below is written once; ``generate_c`` only replaces the symbol stem ``rcg`` / ``RCG``
by the chosen prefix. It is kept as a Python string (not a package data file) so that it ships
with any install of recede.

Algorithm (Goldfarb and Idnani, 1983, in least-distance form). Offline, ``H = L L'`` and the
substitution ``w = L' z`` turn the QP into ``min 1/2 |w - w0|^2 s.t. n_i' w <= b_i`` with unit
normals ``n_i`` (``w0 = -L^-1 f``). The solver keeps a dual-feasible active set A with the QR
factors of its normals, ``[n_A] = Q1 R``, adds the most violated constraint with a full step
when the primal direction ``Q2 Q2' n`` is nonzero, otherwise (or when a multiplier would turn
negative first) takes a partial step and drops the blocking constraint. No violated constraint
left means optimal; a violated constraint that can be neither reached nor made room for means
the QP is infeasible. A warm start re-adds the last optimal active set and drops constraints with
negative multipliers until the point is dual feasible.
"""

from __future__ import annotations

__all__ = ["SOLVER_TEMPLATE", "SOLVER_CORE", "STEP_TEMPLATE", "SOLVER_HEAD", "QP_SETUP", "ACTIVE_SET", "SOLVE_WRAPPER"]

SOLVER_TEMPLATE = r"""/* rcg_qp.c -- dense dual active-set QP solver (Goldfarb-Idnani, least-distance form).
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The problem data lives in rcg_data.c. C99, no dynamic memory, no recursion.
 *
 * Per step: q = [x; dr; u_prev; dv] (the blocks the controller uses; dr and dv are the row
 * increments of the reference and disturbance previews), w0 = -(g0 + G q),
 * b = b0 + S q; then min 1/2 |w - w0|^2 s.t. n_i' w <= b_i (unit normals n_i), and
 * z = L^-T w. Constraints whose normal vanishes are checked as conditions on q alone.
 */
#include <math.h>
#include <stddef.h>

#include "rcg.h"
#include "rcg_data.h"

#define NZ RCG_NZ
#define NC RCG_NC
#define NQ RCG_NQ
#define WS (NZ > 0 ? NZ : 1)
#define CS (NC > 0 ? NC : 1)

/* static workspaces (internal linkage) */
static rcg_float ws_w[WS];      /* current primal point (transformed) */
static rcg_float ws_w0[WS];     /* unconstrained minimiser */
static rcg_float ws_z[WS];      /* z = L^-T w, for the constraint scan */
static rcg_float ws_b[CS];      /* one-sided bounds at this step */
static rcg_float ws_Q[WS * WS]; /* orthogonal factor, column j at ws_Q[j * NZ] */
static rcg_float ws_R[WS * WS]; /* upper-triangular factor, R(i, j) at ws_R[i + j * NZ] */
static rcg_float ws_lam[WS];    /* multipliers of the active constraints */
static rcg_float ws_d[WS];      /* Q' n */
static rcg_float ws_dir[WS];    /* primal step direction */
static rcg_float ws_rd[WS];     /* dual step direction */
static rcg_float ws_q[NQ > 0 ? NQ : 1];
static int ws_span1;           /* q[0..span1) and q[Q_U_PREV..span2) are the columns in use */
static int ws_span2;
static int ws_act[WS];          /* indices of the active constraints */
static int ws_nact;
static int ws_prev[WS];         /* last optimal active set (warm start) */
static int ws_nprev;
static int ws_reuses;           /* solves since the factors were last built from scratch */
static int ws_is_active[CS];
static int ws_iterations;
static rcg_float ws_objective;   /* 1/2 z'Hz + f'z of the last optimal solve */

static const char *const rcg_messages[] = {
    "optimal",
    "infeasible: no input satisfies the constraints at this state",
    "iteration limit reached",
    "numerical error: non-finite input or a breakdown of the factorisation",
};

const char *rcg_status_message(int status)
{
    if (status < 0 || status > (int)RCG_NUMERICAL_ERROR) {
        return "unknown status";
    }
    return rcg_messages[status];
}

void rcg_reset(void)
{
    ws_nprev = 0;
    ws_reuses = 0;
#if RCG_OBSERVER
    rcg_observer_reset();
#endif
}

int rcg_statistics(int *iterations, rcg_float *objective, int *active_set)
{
    int i;
    if (iterations != NULL) {
        *iterations = ws_iterations;
    }
    if (objective != NULL) {
        *objective = ws_objective;
    }
    if (active_set != NULL) {
        for (i = 0; i < ws_nprev; ++i) {
            active_set[i] = ws_prev[i];
        }
    }
    return ws_nprev;
}

static rcg_float magnitude(rcg_float v)
{
    return v < (rcg_float)0 ? -v : v;
}

static rcg_float dot_row(const rcg_float *a, const rcg_float *b, int n)
{
    rcg_float s = (rcg_float)0;
    int i;
    for (i = 0; i < n; ++i) {
        s += a[i] * b[i];
    }
    return s;
}

/* c, s with c * a + s * b = h >= 0 and -s * a + c * b = 0; returns h */
static rcg_float givens(rcg_float a, rcg_float b, rcg_float *c, rcg_float *s)
{
    rcg_float scale = magnitude(a) > magnitude(b) ? magnitude(a) : magnitude(b);
    rcg_float h, as, bs;
    if (scale == (rcg_float)0) {
        *c = (rcg_float)1;
        *s = (rcg_float)0;
        return (rcg_float)0;
    }
    as = a / scale;
    bs = b / scale;
    h = scale * RCG_SQRT(as * as + bs * bs);
    *c = a / h;
    *s = b / h;
    return h;
}

/* columns j and k of Q <- (c col_j + s col_k, -s col_j + c col_k) */
static void rotate_q(int j, int k, rcg_float c, rcg_float s)
{
    rcg_float *qj = ws_Q + j * NZ;
    rcg_float *qk = ws_Q + k * NZ;
    int i;
    for (i = 0; i < NZ; ++i) {
        rcg_float t1 = qj[i];
        rcg_float t2 = qk[i];
        qj[i] = c * t1 + s * t2;
        qk[i] = -s * t1 + c * t2;
    }
}

/* ws_d = Q' n */
static void project(const rcg_float *n)
{
    int j;
    for (j = 0; j < NZ; ++j) {
        ws_d[j] = dot_row(ws_Q + j * NZ, n, NZ);
    }
}

/* Append the constraint whose Q' n is in ws_d to the factors; returns the new diagonal of R. */
static rcg_float add_to_factors(int index)
{
    int q = ws_nact;
    int j;
    rcg_float c, s;
    for (j = NZ - 1; j > q && j > 0; --j) {
        if (ws_d[j] != (rcg_float)0) {
            ws_d[j - 1] = givens(ws_d[j - 1], ws_d[j], &c, &s);
            ws_d[j] = (rcg_float)0;
            rotate_q(j - 1, j, c, s);
        }
    }
    for (j = 0; j <= q; ++j) {
        ws_R[j + q * NZ] = ws_d[j];
    }
    ws_act[q] = index;
    ws_is_active[index] = 1;
    ws_nact = q + 1;
    return ws_d[q];
}

/* Remove active position k; R is re-triangularised by Givens rotations. */
static void drop_from_factors(int k)
{
    int q = ws_nact;
    int i, j, l;
    rcg_float c, s;
    ws_is_active[ws_act[k]] = 0;
    for (j = k; j < q - 1; ++j) {
        for (i = 0; i <= j + 1; ++i) {
            ws_R[i + j * NZ] = ws_R[i + (j + 1) * NZ];
        }
        ws_act[j] = ws_act[j + 1];
        ws_lam[j] = ws_lam[j + 1];
    }
    for (j = k; j < q - 1; ++j) {
        rcg_float a = ws_R[j + j * NZ];
        rcg_float b = ws_R[(j + 1) + j * NZ];
        ws_R[j + j * NZ] = givens(a, b, &c, &s);
        ws_R[(j + 1) + j * NZ] = (rcg_float)0;
        for (l = j + 1; l < q - 1; ++l) {
            rcg_float t1 = ws_R[j + l * NZ];
            rcg_float t2 = ws_R[(j + 1) + l * NZ];
            ws_R[j + l * NZ] = c * t1 + s * t2;
            ws_R[(j + 1) + l * NZ] = -s * t1 + c * t2;
        }
        rotate_q(j, j + 1, c, s);
    }
    ws_nact = q - 1;
}

/* x = R^-1 y (back substitution on the leading q x q block) */
static void solve_r(const rcg_float *y, rcg_float *x, int q)
{
    int i, j;
    for (i = q - 1; i >= 0; --i) {
        rcg_float s = y[i];
        for (j = i + 1; j < q; ++j) {
            s -= ws_R[i + j * NZ] * x[j];
        }
        x[i] = s / ws_R[i + i * NZ];
    }
}

/* Multipliers of the active set at the point where its constraints hold with equality:
 * R lam = Q1' w0 - R^-T b_A; returns the position of the most negative one, or -1. */
static int active_multipliers(void)
{
    int q = ws_nact;
    int i, j, worst = -1;
    rcg_float most = (rcg_float)0;
    for (i = 0; i < q; ++i) { /* ws_rd = R^-T b_A */
        rcg_float s = ws_b[ws_act[i]];
        for (j = 0; j < i; ++j) {
            s -= ws_R[j + i * NZ] * ws_rd[j];
        }
        ws_rd[i] = s / ws_R[i + i * NZ];
    }
    for (i = 0; i < q; ++i) {
        ws_d[i] = dot_row(ws_Q + i * NZ, ws_w0, NZ) - ws_rd[i];
    }
    solve_r(ws_d, ws_lam, q);
    for (i = 0; i < q; ++i) {
        if (ws_lam[i] < most) {
            most = ws_lam[i];
            worst = i;
        }
    }
    return worst;
}

static int finite_vector(const rcg_float *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!(v[i] - v[i] == (rcg_float)0)) {
            return 0;
        }
    }
    return 1;
}

/* ws_z = L^-T w (L^-T is upper triangular) */
static void primal_z(void)
{
    int i, j;
    for (i = 0; i < NZ; ++i) {
        const rcg_float *row = rcg_data_LinvT + i * NZ;
        rcg_float s = (rcg_float)0;
        for (j = i; j < NZ; ++j) {
            s += row[j] * ws_w[j];
        }
        ws_z[i] = s;
    }
}

/* n_i' w = a_i' z / |n_i| over the nonzero columns of a_i only (a simple bound costs one product) */
static rcg_float scan_row(int i)
{
    const rcg_float *a = rcg_data_scan + rcg_data_scan_start[i];
    const rcg_float *zc = ws_z + rcg_data_scan_lo[i];
    int k, length = rcg_data_scan_start[i + 1] - rcg_data_scan_start[i];
    rcg_float s = (rcg_float)0;
    for (k = 0; k < length; ++k) {
        s += a[k] * zc[k];
    }
    return s;
}

/* dot product of a data row (NQ entries) with q over the columns in use */
static rcg_float dot_q(const rcg_float *row)
{
    rcg_float s = (rcg_float)0;
    int i;
    for (i = 0; i < ws_span1; ++i) {
        s += row[i] * ws_q[i];
    }
    for (i = RCG_Q_U_PREV; i < ws_span2; ++i) {
        s += row[i] * ws_q[i];
    }
    return s;
}

#if RCG_USES_R || RCG_USES_V
/* increments of an (nrows x width) preview into `rows` row blocks of q from `start` (last row held:
 * increments beyond the given rows are zero); returns the number of row blocks written */
static int fill_increments(int start, int rows, int width, const rcg_float *values, int nrows)
{
    int k, i, used = values == NULL ? 0 : (nrows < 1 ? 1 : (nrows > rows ? rows : nrows));
    for (k = 0; k < rows; ++k) {
        for (i = 0; i < width; ++i) {
            rcg_float value = (rcg_float)0;
            if (k < used) {
                value = values[k * width + i] - (k > 0 ? values[(k - 1) * width + i] : (rcg_float)0);
            }
            ws_q[start + k * width + i] = value;
        }
    }
    return used;
}
#endif

int rcg_qp_solve(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v,
                 int nvr, rcg_float *z)
{
    int i, j, k, status = (int)RCG_ITERATION_LIMIT;
    ws_iterations = 0;

    /* q = [x; dr; u_prev; dv] (missing pointers mean zeros, as in Python) */
    for (i = 0; i < RCG_NX; ++i) {
        ws_q[i] = x[i];
    }
    ws_span1 = RCG_NX;
#if RCG_USES_R
    ws_span1 = RCG_NX + RCG_NY * fill_increments(RCG_NX, RCG_HORIZON, RCG_NY, r, nr);
#else
    (void)r;
    (void)nr;
#endif
    ws_span2 = RCG_Q_U_PREV;
#if RCG_USES_U_PREV
    for (i = 0; i < RCG_NU; ++i) {
#if RCG_INPUT_DELAY > 0
        ws_q[RCG_Q_U_PREV + i] = u_prev != NULL ? u_prev[i] : x[RCG_NX - RCG_NU + i];
#else
        ws_q[RCG_Q_U_PREV + i] = u_prev != NULL ? u_prev[i] : (rcg_float)0;
#endif
    }
    ws_span2 = RCG_Q_V;
#else
    (void)u_prev;
#endif
#if RCG_USES_V
    ws_span2 = RCG_Q_V + RCG_NV * fill_increments(RCG_Q_V, RCG_V_ROWS, RCG_NV, v, nvr);
#else
    (void)v;
    (void)nvr;
#endif
    if (!finite_vector(ws_q, ws_span1) || !finite_vector(ws_q + RCG_Q_U_PREV, ws_span2 - RCG_Q_U_PREV)) {
        ws_nprev = 0;
        return (int)RCG_NUMERICAL_ERROR;
    }

    /* conditions on q alone: 0 <= ck0 + Sk q */
    for (i = 0; i < RCG_NCHECK; ++i) {
        rcg_float slack = rcg_data_ck0[i] + dot_q(rcg_data_Sk + i * NQ);
        if (slack < -RCG_TOL_PRIMAL * ((rcg_float)1 + magnitude(rcg_data_ck0[i]))) {
            ws_nprev = 0;
            return (int)RCG_INFEASIBLE;
        }
    }

    for (i = 0; i < NZ; ++i) {
        ws_w0[i] = -(rcg_data_g0[i] + dot_q(rcg_data_G + i * NQ));
        ws_w[i] = ws_w0[i];
    }
    for (i = 0; i < NC; ++i) {
        ws_b[i] = rcg_data_b0[i] + dot_q(rcg_data_S + i * NQ);
        ws_is_active[i] = 0;
    }
    if (ws_nprev > 0 && ws_reuses < RCG_REFACTOR) {
        /* warm start on the kept factors: Q, R still factor the last optimal active set, in order (the
         * normals do not depend on the parameters); refactored from scratch every RCG_REFACTOR solves */
        ++ws_reuses;
        ws_nact = ws_nprev;
        for (k = 0; k < ws_nprev; ++k) {
            ws_act[k] = ws_prev[k];
            ws_is_active[ws_prev[k]] = 1;
        }
    } else {
        ws_reuses = 0;
        for (i = 0; i < NZ * NZ; ++i) {
            ws_Q[i] = (rcg_float)0;
        }
        for (i = 0; i < NZ; ++i) {
            ws_Q[i + i * NZ] = (rcg_float)1;
        }
        ws_nact = 0;
        /* warm start: re-add the last optimal active set (dependent normals skipped) */
        for (k = 0; k < ws_nprev; ++k) {
            project(rcg_data_N + ws_prev[k] * NZ);
            if (ws_nact < NZ) {
                rcg_float nrm = (rcg_float)0;
                for (j = ws_nact; j < NZ; ++j) {
                    nrm += ws_d[j] * ws_d[j];
                }
                if (nrm > RCG_TOL_DEPENDENT * RCG_TOL_DEPENDENT) {
                    (void)add_to_factors(ws_prev[k]);
                }
            }
        }
    }
    /* then restore dual feasibility */
    while (ws_nact > 0) {
        k = active_multipliers();
        if (k < 0) {
            break;
        }
        drop_from_factors(k);
    }
    if (ws_nact > 0) { /* w = w0 - Q1 R lam */
        for (i = 0; i < ws_nact; ++i) {
            rcg_float s = (rcg_float)0;
            for (j = i; j < ws_nact; ++j) {
                s += ws_R[i + j * NZ] * ws_lam[j];
            }
            ws_d[i] = s;
        }
        for (i = 0; i < NZ; ++i) {
            rcg_float s = ws_w0[i];
            for (j = 0; j < ws_nact; ++j) {
                s -= ws_Q[i + j * NZ] * ws_d[j];
            }
            ws_w[i] = s;
        }
    }

    while (ws_iterations < RCG_MAX_ITER) {
        /* the most violated inactive constraint */
        int p = -1;
        rcg_float worst = (rcg_float)0;
        rcg_float lam_p = (rcg_float)0;
        primal_z();
        for (i = 0; i < NC; ++i) {
            if (!ws_is_active[i]) {
                rcg_float viol = scan_row(i) - ws_b[i];
                if (viol > RCG_TOL_PRIMAL * ((rcg_float)1 + magnitude(ws_b[i])) && viol > worst) {
                    worst = viol;
                    p = i;
                }
            }
        }
        if (p < 0) {
            status = (int)RCG_OPTIMAL;
            break;
        }
        /* steps toward constraint p until it is added */
        for (;;) {
            const rcg_float *n = rcg_data_N + p * NZ;
            rcg_float t1 = (rcg_float)-1, t2 = (rcg_float)-1, t, dir2 = (rcg_float)0, viol;
            int block = -1, q = ws_nact;
            ++ws_iterations;
            if (ws_iterations > RCG_MAX_ITER) {
                break;
            }
            project(n);
            for (j = q; j < NZ; ++j) {
                dir2 += ws_d[j] * ws_d[j];
            }
            for (i = 0; i < NZ; ++i) {
                rcg_float s = (rcg_float)0;
                for (j = q; j < NZ; ++j) {
                    s += ws_Q[i + j * NZ] * ws_d[j];
                }
                ws_dir[i] = s;
            }
            solve_r(ws_d, ws_rd, q);
            for (i = 0; i < q; ++i) {
                if (ws_rd[i] > RCG_TOL_DUAL) {
                    rcg_float ratio = ws_lam[i] / ws_rd[i];
                    if (block < 0 || ratio < t1) {
                        t1 = ratio;
                        block = i;
                    }
                }
            }
            viol = dot_row(n, ws_w, NZ) - ws_b[p];
            if (dir2 > RCG_TOL_DEPENDENT * RCG_TOL_DEPENDENT) {
                t2 = viol > (rcg_float)0 ? viol / dir2 : (rcg_float)0;
            }
            if (t2 < (rcg_float)0 && block < 0) {
                ws_nprev = 0;
                return (int)RCG_INFEASIBLE;
            }
            if (t2 >= (rcg_float)0 && (block < 0 || t2 <= t1)) {
                t = t2;
            } else {
                t = t1 > (rcg_float)0 ? t1 : (rcg_float)0;
            }
            if (t2 >= (rcg_float)0) {
                for (i = 0; i < NZ; ++i) {
                    ws_w[i] -= t * ws_dir[i];
                }
            }
            for (i = 0; i < q; ++i) {
                ws_lam[i] -= t * ws_rd[i];
            }
            lam_p += t;
            if (t2 >= (rcg_float)0 && (block < 0 || t2 <= t1)) {
                (void)add_to_factors(p);
                ws_lam[q] = lam_p;
                break;
            }
            ws_lam[block] = (rcg_float)0;
            drop_from_factors(block);
        }
    }

    if (status == (int)RCG_OPTIMAL) {
        for (i = 0; i < NZ; ++i) { /* z = L^-T w */
            z[i] = dot_row(rcg_data_LinvT + i * NZ, ws_w, NZ);
        }
        /* 1/2 z'Hz + f'z = 1/2 |w|^2 - w0'w */
        ws_objective = (rcg_float)0.5 * dot_row(ws_w, ws_w, NZ) - dot_row(ws_w0, ws_w, NZ);
        if (!finite_vector(z, NZ)) {
            ws_nprev = 0;
            return (int)RCG_NUMERICAL_ERROR;
        }
        for (i = 0; i < ws_nact; ++i) {
            ws_prev[i] = ws_act[i];
        }
        ws_nprev = ws_nact;
    } else {
        ws_nprev = 0;
    }
    return status;
}

#if !RCG_OBSERVER
int rcg_solve(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v, int nvr,
              rcg_float *z)
{
    return rcg_qp_solve(x, r, nr, u_prev, v, nvr, z);
}
#endif

int rcg_step_preview(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v,
                     int nvr, rcg_float *u)
{
    static rcg_float z[WS];
    int i;
    int status = rcg_solve(x, r, nr, u_prev, v, nvr, z);
    if (status != (int)RCG_OPTIMAL) {
        return status;
    }
    for (i = 0; i < RCG_NU; ++i) {
        u[i] = z[rcg_data_u_index[i]];
    }
    return status;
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

_STEP_START = "int rcg_step_preview("
#: The solver up to the step functions (what every QP controller's ``<prefix>_qp.c`` starts with) ...
SOLVER_CORE = SOLVER_TEMPLATE[:SOLVER_TEMPLATE.index(_STEP_START)]
#: ... and the step functions of a controller whose move is the first planned input ``z[u_index[0]]``.
STEP_TEMPLATE = SOLVER_TEMPLATE[SOLVER_TEMPLATE.index(_STEP_START):]


def _section(start: str, stop: str) -> str:
    """The text of SOLVER_TEMPLATE from ``start`` (included) to ``stop`` (excluded), each found exactly once."""
    for marker in (start, stop):
        if SOLVER_TEMPLATE.count(marker) != 1:
            raise RuntimeError(f"the solver text must hold the marker {marker!r} exactly once")
    return SOLVER_TEMPLATE[SOLVER_TEMPLATE.index(start):SOLVER_TEMPLATE.index(stop)]


# The pieces the proximal-point solver (``_prox_c``) is assembled from, cut out of the text above so that the
# algorithm is written once and the positive definite solver's file stays exactly as it is.
_QP_START = "int rcg_qp_solve("
_ACTIVE_START = "    if (ws_nprev > 0 && ws_reuses < RCG_REFACTOR) {"
_FINISH_START = "    if (status == (int)RCG_OPTIMAL) {\n        for (i = 0; i < NZ; ++i) { /* z = L^-T w */"
_WRAPPER_START = "#if !RCG_OBSERVER\nint rcg_solve("
#: Everything between the file's opening comment and ``rcg_qp_solve``: the includes, the workspaces, the message
#: table, the factor updates and the scan.
SOLVER_HEAD = _section("#include <math.h>\n", _QP_START)
#: The start of ``rcg_qp_solve``'s body (uses ``i``): q, its checks, then ``ws_w0 = ws_w = -(g0 + G q)``, ``ws_b``,
#: no constraint marked active.
QP_SETUP = _section("    ws_iterations = 0;\n", _ACTIVE_START)
#: The active-set solve at ``ws_w0`` and ``ws_b`` (uses ``i, j, k, status``), warm-started from ``ws_prev``; it
#: returns ``RCG_INFEASIBLE`` itself, else leaves ``status`` OPTIMAL (with ``ws_z = L^-T w``) or ITERATION_LIMIT.
ACTIVE_SET = _section(_ACTIVE_START, _FINISH_START)
#: ``rcg_solve`` (the QP at x) for a step without an observer.
SOLVE_WRAPPER = _section(_WRAPPER_START, _STEP_START)
