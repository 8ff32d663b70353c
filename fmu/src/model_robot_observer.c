/*
 * model_robot_observer.c — FtoObserver_<robot>: joint state and torque in (q rad, qd rad/s, tau N·m of the
 * robot's n joints), the disturbance estimate out (tau_ext N·m, p_hat N·m·s, collision flags), by the C
 * observer core over the rigid-body terms of the robot's tables (fto_rbd.c; friction and effort gain from
 * the robot parameter file are in the tables).
 *
 * doStep(t, h) is fto_fmi/observers/discrete.py's rule: the inputs set at t are held over h (the parameter
 * `scheme`, explicit or implicit Euler, in equal sub-steps by max_step); the outputs after the step are computed from the advanced state and the inputs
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
    ModelState *m = &inst->d.m;
    char msg[FTO_MSG_LEN];
    m->x_valid = 0;
    if (mo_configure(inst, &m->obs) != MC_OK) return MC_ERROR;
    model_robot_tables(&m->robot);
    return mo_report(inst, fto_robot_prepare(&m->robot, msg, sizeof msg), "robot tables", msg);
}

/* Robot terms of the current inputs into m->x (recomputed only when a value was set since). */
int mo_terms(mc_instance *inst, fto_terms *view) {
    mc_data *d = &inst->d;
    char msg[FTO_MSG_LEN];
    if (!d->m.x_valid || d->m.x_sets != d->n_sets) {
        /* only the observer's family: a momentum observer needs no M⁻¹ (M may be singular) */
        const int family = fto_kind_family(d->m.obs.par.kind) == FTO_FAMILY_MOMENTUM ? FTO_RBD_MOMENTUM
                                                                                     : FTO_RBD_VELOCITY;
        int st = fto_rbd_terms(&d->m.robot, &d->r[S_q], &d->r[S_qd], &d->r[S_tau], family, &d->m.x, msg,
                               sizeof msg);
        if (st != FTO_OK) return mo_report(inst, st, "inputs", msg);
        d->m.x_valid = 1;
        d->m.x_sets = d->n_sets;
    }
    fto_terms_view(&d->m.x, view);
    return MC_OK;
}

/* ---- validation of a restored state (model_common.h): the core's parameter part must be what the state's
 * parameter slots configure (fto_adopt_restored), the robot's tables are this build's, rebuilt afresh. */
int model_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len) {
    mc_instance scratch; /* the candidate's slots, configured afresh */
    if (mc_configure_scratch(inst, d, &scratch) != MC_OK) {
        snprintf(msg, msg_len, "the parameter slots do not configure observer %d", (int)d->i[S_observer]);
        return MC_ERROR;
    }
    if (fto_adopt_restored(&d->m.obs, &scratch.d.m.obs, msg, msg_len) != FTO_OK) return MC_ERROR;
    d->m.obs = scratch.d.m.obs;
    d->m.robot = scratch.d.m.robot; /* compiled-in tables, prepared: whatever the bytes held */
    d->m.x_valid = 0;
    return MC_OK;
}
