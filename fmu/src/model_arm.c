/*
 * model_arm.c — TwoLinkArm: the paper's planar 2-link arm as a co-simulation plant. No inputs; outputs the
 * measured q (rad), qd (rad/s), tau (N·m) and the true disturbance tau_d (N·m) of the current sample.
 *
 * The plant runs at its own sample time `dt` (measurement, PID and noise per sample, RK4 in `substeps`
 * between samples, fto_arm.h); a communication step h must be a whole number of samples, and doStep(t, h)
 * advances h/dt samples, so the outputs after the step are those of the sample at t + h.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_common.h"

static void add_profile(fto_plant_params *p, int kind, int joint, double amplitude, double start, double end) {
    fto_profile *f;
    if (amplitude == 0.0 || p->n_profiles >= FTO_ARM_MAX_PROFILES) return;
    f = &p->profiles[p->n_profiles++];
    f->kind = kind;
    f->joint = joint;
    f->amplitude = amplitude;
    f->start = start;
    f->end = end;
    f->freq = 0.0;
    f->drop = 0;
}

int model_configure(mc_instance *inst) {
    mc_data *d = &inst->d;
    fto_plant_params *p = &d->m.plant.par;
    char msg[FTO_MSG_LEN];
    int j;
    fto_plant_params_paper(p);
    p->arm.l1 = d->r[S_l1];
    p->arm.l2 = d->r[S_l2];
    p->arm.m1 = d->r[S_m1];
    p->arm.m2 = d->r[S_m2];
    p->arm.g0 = d->r[S_g0];
    for (j = 0; j < 2; j++) {
        p->arm.Fc[j] = d->r[S_Fc + j];
        p->arm.Fv[j] = d->r[S_Fv + j];
        p->q_start[j] = d->r[S_q_start + j];
        p->q_end[j] = d->r[S_q_end + j];
    }
    p->dt = d->r[S_dt];
    p->substeps = (int)d->i[S_substeps];
    p->move_time = d->r[S_move_time];
    p->gravity_compensation = d->b[S_gravity_compensation];
    if (fto_arm_check(&p->arm, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "arm parameters: %s", msg);
        return MC_ERROR;
    }
    fto_plant_pid_from_bandwidth(p, p->q_start, d->r[S_pid_bandwidth]);
    p->n_profiles = 0;
    for (j = 0; j < 2; j++) {
        add_profile(p, FTO_PROFILE_STEP, j, d->r[S_step_amplitude + j], d->r[S_step_start + j],
                    d->r[S_step_end + j]);
        add_profile(p, FTO_PROFILE_RAMP, j, d->r[S_ramp_amplitude + j], d->r[S_ramp_start + j],
                    d->r[S_ramp_end + j]);
    }
    p->q_var = d->r[S_q_var];
    p->qd_var = 0.0;
    p->tau_var = d->r[S_tau_var];
    p->velocity_sensor = 0;
    p->seed = (unsigned long long)d->i[S_seed];
    if (fto_plant_check(p, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "plant parameters: %s", msg);
        return MC_ERROR;
    }
    return MC_OK;
}

int model_start(mc_instance *inst) {
    char msg[FTO_MSG_LEN];
    fto_plant_params p = inst->d.m.plant.par;
    if (fto_plant_init(&inst->d.m.plant, &p, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "%s: %s", mc_fn_name(inst, MC_FN_EXIT_INIT), msg);
        return MC_ERROR;
    }
    return MC_OK;
}

/* Most RK4 steps one doStep may take (samples × substeps): well under a second of CPU (~1.5 µs per RK4 step
 * with measurement, PID and noise); 10^5 samples of the default 1 ms with 2 sub-steps, i.e. 100 s of plant
 * time. A longer step is refused (state unchanged) with the longest step allowed. */
#define ARM_MAX_RK4_PER_STEP 2.0e5

/* doStep(t, h) advances from the current sample to the sample at t + h (mc_grid_samples). */
int model_step(mc_instance *inst, double t, double h) {
    fto_plant *s = &inst->d.m.plant;
    char msg[FTO_MSG_LEN];
    long long i, n = mc_grid_samples(inst, t, h, s->par.dt, s->k, s->par.substeps, ARM_MAX_RK4_PER_STEP);
    if (n < 0) return MC_REJECTED;
    for (i = 0; i < n; i++) {
        if (fto_plant_advance(s, msg, sizeof msg) != FTO_OK) {
            mc_log(inst, MC_ERROR, "%s(t = %.9g s, h = %g s): %s", mc_fn_name(inst, MC_FN_DO_STEP), t, h, msg);
            return MC_ERROR;
        }
    }
    return MC_OK;
}

int model_outputs(mc_instance *inst) {
    mc_data *d = &inst->d;
    const fto_plant_out *o = &d->m.plant.out;
    int j;
    for (j = 0; j < 2; j++) {
        d->r[S_q + j] = o->q_m[j];
        d->r[S_qd + j] = o->qd_m[j];
        d->r[S_tau + j] = o->tau_m[j];
        d->r[S_tau_d + j] = o->tau_d[j];
    }
    return MC_OK;
}

/* ---- validation of a restored state (model_common.h): the plant's parameters must be those the parameter
 * slots configure, its dynamic state finite and in range, and its sample counter at the FMU's time. */
int model_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len) {
    mc_instance scratch; /* the candidate's slots, configured afresh */
    const fto_plant *p = &d->m.plant;
    const char *field;
    if (mc_configure_scratch(inst, d, &scratch) != MC_OK) {
        snprintf(msg, msg_len, "the parameter slots do not configure the plant");
        return MC_ERROR;
    }
    if ((field = fto_plant_params_diff(&p->par, &scratch.d.m.plant.par)) != NULL) {
        snprintf(msg, msg_len, "the plant's parameter %s differs from what the parameter values give", field);
        return MC_ERROR;
    }
    if (fto_plant_check_state(p, msg, msg_len) != FTO_OK) return MC_ERROR;
    return mc_check_sample_time(d, p->par.dt, p->k, msg, msg_len);
}
