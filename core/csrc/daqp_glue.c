/*
 * ltrmpc's glue to the vendored DAQP (third_party/daqp, unmodified): a heap-allocated,
 * zero-initialised workspace with its own settings, so that the Rust side never needs the layout
 * of DAQPWorkspace or DAQPSettings. The problem data (DAQPProblem and its arrays) are owned by the
 * caller and must stay in place while the workspace refers to them.
 */
#include <stdlib.h>
#include "api.h"

typedef struct {
    DAQPWorkspace work;
    DAQPSettings settings;
} ltrmpc_daqp;

/* A workspace with DAQP's default settings, or NULL if out of memory. */
ltrmpc_daqp *ltrmpc_daqp_new(void) {
    ltrmpc_daqp *s = calloc(1, sizeof(ltrmpc_daqp));
    if (s == NULL) return NULL;
    daqp_default_settings(&s->settings);
    s->work.settings = &s->settings;
    return s;
}

/* The tolerances and limits ltrmpc sets (the others keep DAQP's defaults). */
void ltrmpc_daqp_set(ltrmpc_daqp *s, double primal_tol, double dual_tol, int iter_limit) {
    s->settings.primal_tol = primal_tol;
    s->settings.dual_tol = dual_tol;
    s->settings.iter_limit = iter_limit;
}

/* Allocate the workspace for qp and form its LDP (DAQP's setup_daqp); < 0 is DAQP's exit flag. */
int ltrmpc_daqp_setup(ltrmpc_daqp *s, DAQPProblem *qp) {
    s->work.settings = &s->settings;
    return setup_daqp(qp, &s->work, NULL);
}

/* Re-form the parts of the LDP named by mask (DAQP_UPDATE_*) from qp. */
int ltrmpc_daqp_update(ltrmpc_daqp *s, DAQPProblem *qp, int mask) {
    return daqp_update_ldp(mask, &s->work, qp);
}

/* Solve; x (n) and lam (m) receive the primal and dual solution. Returns DAQP's exit flag. */
int ltrmpc_daqp_solve(ltrmpc_daqp *s, double *x, double *lam, int *iterations) {
    DAQPResult res = {0};
    res.x = x;
    res.lam = lam;
    daqp_solve(&res, &s->work);
    *iterations = res.iter;
    return res.exitflag;
}

/* The constraint states after the last solve (m entries, DAQP_ACTIVE / DAQP_LOWER bits). */
const int *ltrmpc_daqp_sense(const ltrmpc_daqp *s) {
    return s->work.sense;
}

/* Free the workspace (the settings are part of it; the problem data are the caller's). */
void ltrmpc_daqp_free(ltrmpc_daqp *s) {
    if (s == NULL) return;
    s->work.settings = NULL;
    free_daqp_workspace(&s->work);
    free_daqp_ldp(&s->work);
    free(s);
}
