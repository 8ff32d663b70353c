/*
 * model_observer.c — FtoObserver: joint state and torque in (q rad, qd rad/s, tau N·m), the disturbance
 * estimate out (tau_ext N·m, p_hat N·m·s, collision flags), by the C observer core over the planar 2-link
 * arm's robot terms.
 *
 * doStep(t, h) is fto_fmi/observers/discrete.py's rule: the inputs set at t are held over h (one step of the
 * parameter `scheme`, explicit or implicit Euler, in equal sub-steps by max_step); the outputs after the step are computed from the advanced state and the inputs
 * set last (the estimate at t + h once the inputs of t + h are set). exitInitializationMode initialises the
 * state from the inputs set then (fto_start).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_common.h"
#include "model_observer_common.h"

#define N MODEL_N_JOINTS

int model_configure(mc_instance *inst) {
    mc_data *d = &inst->d;
    ModelState *m = &d->m;
    char msg[FTO_MSG_LEN];
    int j;
    m->x_valid = 0;
    if (mo_configure(inst, &m->obs) != MC_OK) return MC_ERROR;
    fto_arm_params_default(&m->arm);
    m->arm.l1 = d->r[S_l1];
    m->arm.l2 = d->r[S_l2];
    m->arm.m1 = d->r[S_m1];
    m->arm.m2 = d->r[S_m2];
    m->arm.g0 = d->r[S_g0];
    for (j = 0; j < N; j++) {
        m->arm.Fc[j] = d->r[S_Fc + j];
        m->arm.Fv[j] = d->r[S_Fv + j];
    }
    return mo_report(inst, fto_arm_check(&m->arm, msg, sizeof msg), "arm parameters", msg);
}

/* Robot terms of the current inputs into m->x (recomputed only when a value was set since). */
int mo_terms(mc_instance *inst, fto_terms *view) {
    mc_data *d = &inst->d;
    char msg[FTO_MSG_LEN];
    if (!d->m.x_valid || d->m.x_sets != d->n_sets) {
        int st = fto_arm_terms(&d->m.arm, &d->r[S_q], &d->r[S_qd], &d->r[S_tau], &d->m.x, msg, sizeof msg);
        if (st != FTO_OK) return mo_report(inst, st, "inputs", msg);
        d->m.x_valid = 1;
        d->m.x_sets = d->n_sets;
    }
    fto_terms_view(&d->m.x, view);
    return MC_OK;
}

/* ---- validation of a restored state (model_common.h) ----
 * The parameter-derived part (the core's parameters and what fto_init derives from them, the arm) must
 * equal what model_configure builds from the state's parameter slots; the core state used from then on is
 * that freshly built one, with only the dynamic fields taken from the candidate after their checks
 * (fto_adopt_restored). */
#define FAIL(...) (snprintf(msg, msg_len, __VA_ARGS__), MC_ERROR)

int model_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len) {
    mc_instance scratch; /* the candidate's slots, configured afresh */
    const fto_arm_params *a, *b;
    int j;
    if (mc_configure_scratch(inst, d, &scratch) != MC_OK)
        return FAIL("the parameter slots do not configure observer %d", (int)d->i[S_observer]);
    if (fto_adopt_restored(&d->m.obs, &scratch.d.m.obs, msg, msg_len) != FTO_OK) return MC_ERROR;
    a = &d->m.arm;
    b = &scratch.d.m.arm;
    if (a->l1 != b->l1 || a->l2 != b->l2 || a->m1 != b->m1 || a->m2 != b->m2 || a->g0 != b->g0)
        return FAIL("arm geometry in the model differs from the parameters l1, l2, m1, m2, g0");
    for (j = 0; j < FTO_ARM_N; j++)
        if (a->Fc[j] != b->Fc[j] || a->Fv[j] != b->Fv[j])
            return FAIL("arm friction of joint %d in the model differs from the parameters Fc, Fv", j + 1);
    d->m.obs = scratch.d.m.obs;
    d->m.arm = *b;
    d->m.x_valid = 0;
    return MC_OK;
}
