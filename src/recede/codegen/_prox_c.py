"""The fixed C of the QP solver for a positive semidefinite Hessian: proximal-point iterations on the active-set solver.

``generate_c`` writes it as ``<prefix>_qp.c`` (followed by the move step of ``_move_c``) for a QP whose Hessian H is
only positive semidefinite, such as a disturbance-feedback MPC's, whose feedback gains and LP-duality multipliers
carry no cost, when the move is unique on the QP's solution set (``_generate`` checks that). It replaces only
the symbol stem ``rcg`` / ``RCG``. The active-set solver is the one of ``_solver_c``: its pieces are reused, not
copied, so that a positive definite QP's file is unchanged.

Algorithm (the proximal point method on the QP ``min 1/2 z'Hz + f'z s.t. the rows``). Offline,
``H + eps I = L L'``. Per step, from the centre z_0 (the last optimal solution, zeros after a reset or a failure)::

    z_{k+1} = argmin 1/2 z'(H + eps I) z + (f - eps z_k)' z   s.t. the rows

each a strictly convex QP solved by the active-set method in least-distance form at ``w0 = -L^-1 (f - eps z_k)``
(the constraint data does not change, so each solve is warm-started on the factors of the last active set), until
``|z_{k+1} - z_k|_inf <= PROX_TOL (1 + |z_{k+1}|_inf)``, or ``PROX_MAX_OUTER`` iterations (then
``ITERATION_LIMIT``: no move). ``MAX_ITER`` caps the active-set iterations of all the solves of a step together.

Facts this rests on (stated in our words). For a convex QP that has a solution, the iterates of the proximal
point method with a fixed ``eps > 0`` converge to a solution (Rockafellar 1976, "Monotone operators and the
proximal point algorithm", SIAM J. Control Optim. 14(5); the QP's subdifferential is a maximal monotone
operator). The KKT conditions of the subproblem say ``H z_{k+1} + f + A' lam = -eps (z_{k+1} - z_k)`` with
``z_{k+1}`` feasible and ``lam`` complementary, so the stopping rule bounds the stationarity residual of the
original QP by ``eps PROX_TOL (1 + |z|)``. The method terminates finitely when the solution set is a set of weak
sharp minima, for example a linear program (Ferris 1991, "Finite termination of the proximal point algorithm",
Math. Programming 50); a QP with a cost on some variables has none in general, but its subdifferential is
polyhedral, and once the subproblems keep one active set the iteration is linear: on the affine set of that
active set the error shrinks by ``eps / (eps + mu)`` per iteration along each eigenvector of the reduced Hessian
with eigenvalue ``mu > 0``; along its null space the objective is affine, and the iterates move by its slope over
eps per iteration (not at all where it is flat) until a constraint becomes active. Over the solution set of a
convex QP ``H z`` is constant, so a move ``u = S z + ...`` whose rows S lie in the range of H is unique, whichever
solution the iterates reach. The choice of eps and the tolerances, with what was measured, is in docs/codegen.md.
"""

from __future__ import annotations

from ._solver_c import ACTIVE_SET, QP_SETUP, SOLVE_WRAPPER, SOLVER_HEAD

__all__ = ["PROX_CORE"]

_OPENING = r"""/* rcg_qp.c -- proximal-point iterations on a dense dual active-set QP solver (Goldfarb-Idnani,
 * least-distance form), for a QP whose Hessian H is only positive semidefinite.
 *
 * Hand-written and fixed: recede's generator copies this file and changes only the symbol
 * prefix. The problem data lives in rcg_data.c. C99, no dynamic memory, no recursion.
 *
 * Offline, H + eps I = L L' (eps = RCG_PROX_EPS). Per step: q = [x; dr; u_prev; dv] (the blocks the
 * controller uses), b = b0 + S q and, from the centre z_0 (the last optimal solution, zeros after a
 * reset or a failed solve),
 *     z_{k+1} = argmin 1/2 z'(H + eps I) z + (f - eps z_k)' z  subject to the rows,
 * that is min 1/2 |w - w0|^2 s.t. n_i' w <= b_i at w0 = -(g0 + G q) + eps L^-1 z_k and z = L^-T w,
 * each solve warm-started on the factors of the last active set, until
 * |z_{k+1} - z_k|_inf <= RCG_PROX_TOL (1 + |z_{k+1}|_inf) (then H z + f + A' lam = -eps (z_{k+1} - z_k):
 * the KKT conditions of the QP hold to that residual), or RCG_PROX_MAX_OUTER iterations
 * (RCG_ITERATION_LIMIT). RCG_MAX_ITER caps the active-set iterations of the whole step.
 */
"""

_PROX = r"""static rcg_float ws_w_orig[WS]; /* -(g0 + G q): w0 of this step's QP without the proximal term */
static rcg_float ws_centre[WS]; /* the proximal centre z_k */
static int ws_outer;            /* proximal iterations of the last solve */

int rcg_prox_iterations(void)
{
    return ws_outer;
}

/* One least-distance solve at ws_w0 and ws_b (ws_w = ws_w0, no constraint marked active), warm-started from
 * ws_prev; RCG_OPTIMAL leaves ws_z = L^-T w. Its iterations add to those of the step (capped by RCG_MAX_ITER). */
static int active_set_solve(void)
{
    int i, j, k, status = (int)RCG_ITERATION_LIMIT;
%(active)s    return status;
}

int rcg_qp_solve(const rcg_float *x, const rcg_float *r, int nr, const rcg_float *u_prev, const rcg_float *v,
                 int nvr, rcg_float *z)
{
    int i, j, reuses, status = (int)RCG_ITERATION_LIMIT;
    rcg_float step, size;
    ws_outer = 0;
%(setup)s    /* the centre: the last optimal solution while its active set is kept for the warm start, else zeros */
    for (i = 0; i < NZ; ++i) {
        ws_w_orig[i] = ws_w0[i];
        if (ws_nprev == 0) {
            ws_centre[i] = (rcg_float)0;
        }
    }
    for (;;) {
        ++ws_outer;
        /* w0 = -L^-1 (f - eps z_k) = w0_orig + eps L^-1 z_k, where L^-1 = (L^-T)' is lower triangular */
        for (i = 0; i < NZ; ++i) {
            rcg_float s = (rcg_float)0;
            for (j = 0; j <= i; ++j) {
                s += rcg_data_LinvT[j * NZ + i] * ws_centre[j];
            }
            ws_w0[i] = ws_w_orig[i] + RCG_PROX_EPS * s;
            ws_w[i] = ws_w0[i];
        }
        for (i = 0; i < NC; ++i) {
            ws_is_active[i] = 0;
        }
        reuses = ws_reuses;
        status = active_set_solve();
        if (ws_outer > 1 && ws_reuses == reuses + 1) {
            ws_reuses = reuses; /* a step counts once towards the rebuild of the factors every RCG_REFACTOR */
        }
        if (status != (int)RCG_OPTIMAL) {
            break;
        }
        step = (rcg_float)0;
        size = (rcg_float)0;
        for (i = 0; i < NZ; ++i) {
            rcg_float change = magnitude(ws_z[i] - ws_centre[i]);
            if (change > step) {
                step = change;
            }
            if (magnitude(ws_z[i]) > size) {
                size = magnitude(ws_z[i]);
            }
            ws_centre[i] = ws_z[i];
        }
        for (i = 0; i < ws_nact; ++i) { /* the next solve starts from this active set, on its factors */
            ws_prev[i] = ws_act[i];
        }
        ws_nprev = ws_nact;
        if (step <= RCG_PROX_TOL * ((rcg_float)1 + size)) {
            break;
        }
        if (ws_outer >= RCG_PROX_MAX_OUTER) {
            status = (int)RCG_ITERATION_LIMIT;
            break;
        }
    }

    if (status == (int)RCG_OPTIMAL) {
        for (i = 0; i < NZ; ++i) {
            z[i] = ws_centre[i];
        }
        /* 1/2 z'Hz + f'z = 1/2 |w|^2 - eps/2 |z|^2 - w0_orig'w (w = L'z, L L' = H + eps I, w0_orig = -L^-1 f) */
        ws_objective = (rcg_float)0.5 * dot_row(ws_w, ws_w, NZ) - (rcg_float)0.5 * RCG_PROX_EPS * dot_row(z, z, NZ)
            - dot_row(ws_w_orig, ws_w, NZ);
        if (!finite_vector(z, NZ)) {
            ws_nprev = 0;
            return (int)RCG_NUMERICAL_ERROR;
        }
    } else {
        ws_nprev = 0;
    }
    return status;
}

"""

# The scan of the active-set solve skips a row whose twin (the other side of the same equality row) is active: that
# row then holds with equality, and its violation is rounding. Without this, a float build took such a violation
# (3.5e-6 at |w| = 23, above TOL_PRIMAL) for a new constraint, found it dependent on its active twin with a negative
# dual direction, and reported a false INFEASIBLE.
_SCAN = "            if (!ws_is_active[i]) {\n"
_SCAN_TWIN = "            if (!ws_is_active[i] && !(rcg_data_twin[i] >= 0 && ws_is_active[rcg_data_twin[i]])) {\n"
if ACTIVE_SET.count(_SCAN) != 1:
    raise RuntimeError("the active-set solve must hold its scan's activity test exactly once")

#: The solver file of a semidefinite QP up to the step functions (``_move_c``'s step follows it).
PROX_CORE = _OPENING + SOLVER_HEAD + _PROX % {"active": ACTIVE_SET.replace(_SCAN, _SCAN_TWIN), "setup": QP_SETUP} \
    + SOLVE_WRAPPER
