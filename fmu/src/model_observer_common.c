/*
 * model_observer_common.c — the observer half of the observer FMUs (model_observer_common.h): parameters,
 * outputs, and model_start / model_step / model_outputs over the model's mo_terms.
 */
#include "model_observer_common.h"

#include <math.h>

#include "model_common.h"

#define N MODEL_N_JOINTS

int mo_report(struct mc_instance *inst, int status, const char *where, const char *msg) {
    if (status == FTO_OK) return MC_OK;
    mc_log(inst, MC_ERROR, "%s: %s", where, msg);
    return MC_ERROR;
}

int mo_configure(mc_instance *inst, fto_state *obs) {
    mc_data *d = &inst->d;
    fto_params par;
    char msg[FTO_MSG_LEN];
    int kind = (int)d->i[S_observer] - 1, k, j, st;
    const char *kind_name = fto_kind_name(kind);
    st = fto_params_default(&par, kind, N, msg, sizeof msg);
    if (st != FTO_OK) {
        mc_log(inst, MC_ERROR, "observer: %s", msg);
        return MC_ERROR;
    }
    if (fto_kind_has_alpha(kind)) par.alpha = d->r[S_alpha];
    for (k = 0; k < MODEL_N_GAINS; k++) {
        const mv_gain *g = &MODEL_GAINS[k];
        if (g->kind != kind) continue;
        for (j = 0; j < N; j++) par.gain[g->gain][j] = d->r[MODEL_VARS[g->var].slot + j];
    }
    par.max_step = d->r[S_max_step];
    par.scheme = (int)d->i[S_scheme] - 1; /* FMI enumeration 1..2 -> fto_scheme 0..1 */
    st = fto_init(obs, &par, msg, sizeof msg);
    if (st != FTO_OK) {
        mc_log(inst, MC_ERROR, "parameters of observer %s: %s", kind_name != NULL ? kind_name : "?", msg);
        return MC_ERROR;
    }
    return MC_OK;
}

int mo_outputs(mc_instance *inst, const fto_state *s, const fto_terms *x) {
    mc_data *d = &inst->d;
    char msg[FTO_MSG_LEN];
    double est[N], v[N];
    const double *vel = NULL;
    int i, j;
    if (fto_estimate(s, x, est, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "outputs: %s", msg);
        return MC_ERROR;
    }
    /* p_hat: the momentum estimate (momentum family: z1 / I; velocity family: M(q) times the velocity
     * estimate; NDOB has none and reports M(q) qd) */
    switch (s->par.kind) {
    case FTO_FTO_REDUCED: vel = s->z[0]; break;
    case FTO_FTO_BASIC: vel = s->z[1]; break;
    case FTO_NDOB: vel = &d->r[S_qd]; break;
    default: break;
    }
    for (i = 0; i < N; i++) {
        if (vel == NULL) {
            v[i] = s->z[0][i];
        } else {
            v[i] = 0.0;
            for (j = 0; j < N; j++) v[i] += x->M[i * N + j] * vel[j];
        }
    }
    for (i = 0; i < N; i++) {
        d->r[S_tau_ext + i] = est[i];
        d->r[S_p_hat + i] = v[i];
        d->b[S_collision + i] = fabs(est[i]) > d->r[S_threshold + i];
    }
    return MC_OK;
}

int model_start(mc_instance *inst) {
    fto_terms x;
    char msg[FTO_MSG_LEN];
    if (mo_terms(inst, &x) != MC_OK) return MC_ERROR;
    return mo_report(inst, fto_start(&inst->d.m.obs, &x, msg, sizeof msg), mc_fn_name(inst, MC_FN_EXIT_INIT),
                     msg);
}

int model_step(mc_instance *inst, double t, double h) {
    fto_terms x;
    char msg[FTO_MSG_LEN];
    if (mo_terms(inst, &x) != MC_OK) return MC_ERROR;
    if (fto_advance(&inst->d.m.obs, &x, h, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "%s(t = %.9g s, h = %g s): %s", mc_fn_name(inst, MC_FN_DO_STEP), t, h, msg);
        return MC_ERROR;
    }
    return MC_OK;
}

int model_outputs(mc_instance *inst) {
    fto_terms x;
    if (mo_terms(inst, &x) != MC_OK) return MC_ERROR;
    return mo_outputs(inst, &inst->d.m.obs, &x);
}
