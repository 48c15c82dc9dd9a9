"""The fixed, hand-written C of a generated explicit MPC: parameter vector, tree descent, region check, law.

As for the QP solver, ``generate_c`` only replaces the symbol stem ``rcg`` / ``RCG`` by the prefix.
"""

from __future__ import annotations

__all__ = ["EXPLICIT_TEMPLATE"]

EXPLICIT_TEMPLATE = r"""/* rcg_explicit.c -- explicit MPC: point location in a binary search tree, then an affine law.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The region table and the tree live in rcg_data.c. C99, no dynamic memory, no
 * recursion (the descent is a loop).
 *
 * Per step: theta = [x; r_1..r_N; u_prev; v_0..v_{V_ROWS-1}] (the blocks the controller uses;
 * previews hold their last row), then from the root: go left when a' theta <= b, right
 * otherwise, until a leaf; the first candidate region k of the leaf with
 * A_k theta - b_k <= TOL (1 + max |theta_i|) gives u = gain_k theta + offset_k.
 */
#include <stddef.h>

#include "rcg.h"
#include "rcg_data.h"

#define NT RCG_NTHETA

static rcg_float ws_theta[NT > 0 ? NT : 1];
static int ws_region = -1;

static const char *const rcg_messages[] = {
    "optimal",
    "infeasible: the parameter lies outside every region of the explicit law",
    "iteration limit reached",
    "numerical error: non-finite input",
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
    ws_region = -1;
}

int rcg_region(void)
{
    return ws_region;
}

static rcg_float magnitude(rcg_float v)
{
    return v < (rcg_float)0 ? -v : v;
}

static rcg_float dot_theta(const rcg_float *a)
{
    rcg_float s = (rcg_float)0;
    int i;
    for (i = 0; i < NT; ++i) {
        s += a[i] * ws_theta[i];
    }
    return s;
}

#if RCG_THETA_R >= 0 || RCG_THETA_V >= 0
/* rows of an (nrows x width) preview into `rows` rows of the block at ws_theta + start (last row held) */
static void fill_preview(int start, int rows, int width, const rcg_float *values, int nrows)
{
    int k, i;
    for (k = 0; k < rows; ++k) {
        int row = k < nrows ? k : nrows - 1;
        for (i = 0; i < width; ++i) {
            ws_theta[start + k * width + i] = values != NULL ? values[row * width + i] : (rcg_float)0;
        }
    }
}
#endif

int rcg_step_preview(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev,
                     const rcg_float *v, int nvr, rcg_float *u)
{
    int i, j, node = 0, guard = 0;
    rcg_float scale = (rcg_float)0, tol;
    ws_region = -1;
    if (nr < 1) {
        nr = 1;
    }
    if (nvr < 1) {
        nvr = 1;
    }
    for (i = 0; i < RCG_NX; ++i) {
        ws_theta[i] = x[i];
    }
#if RCG_THETA_R >= 0
    fill_preview(RCG_THETA_R, RCG_HORIZON, RCG_NY, r, nr);
#else
    (void)r;
    (void)nr;
#endif
#if RCG_THETA_U_PREV >= 0
    for (i = 0; i < RCG_NU; ++i) {
#if RCG_INPUT_DELAY > 0
        ws_theta[RCG_THETA_U_PREV + i] = u_prev != NULL ? u_prev[i] : x[RCG_NX - RCG_NU + i];
#else
        ws_theta[RCG_THETA_U_PREV + i] = u_prev != NULL ? u_prev[i] : (rcg_float)0;
#endif
    }
#else
    (void)u_prev;
#endif
#if RCG_THETA_V >= 0
    fill_preview(RCG_THETA_V, RCG_V_ROWS, RCG_NV, v, nvr);
#else
    (void)v;
    (void)nvr;
#endif
    for (i = 0; i < NT; ++i) {
        if (!(ws_theta[i] - ws_theta[i] == (rcg_float)0)) {
            return (int)RCG_NUMERICAL_ERROR;
        }
        if (magnitude(ws_theta[i]) > scale) {
            scale = magnitude(ws_theta[i]);
        }
    }
    tol = RCG_TOL_REGION * ((rcg_float)1 + scale);

    /* descent: at most one visit per node */
    while (rcg_data_left[node] >= 0 && guard < RCG_NODES) {
        node = dot_theta(rcg_data_normal + node * NT) <= rcg_data_split[node] ? rcg_data_left[node]
                                                                               : rcg_data_right[node];
        ++guard;
    }
    for (j = rcg_data_leaf_start[node]; j < rcg_data_leaf_start[node] + rcg_data_leaf_count[node]; ++j) {
        int k = rcg_data_leaf_regions[j];
        int row, inside = 1;
        for (row = rcg_data_row_start[k]; row < rcg_data_row_start[k + 1]; ++row) {
            if (dot_theta(rcg_data_A + row * NT) - rcg_data_b[row] > tol) {
                inside = 0;
                break;
            }
        }
        if (inside) {
            for (i = 0; i < RCG_NU; ++i) {
                u[i] = dot_theta(rcg_data_gain + (k * RCG_NU + i) * NT) + rcg_data_offset[k * RCG_NU + i];
            }
            ws_region = k;
            return (int)RCG_OPTIMAL;
        }
    }
    return (int)RCG_INFEASIBLE;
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
