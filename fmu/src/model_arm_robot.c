/*
 * model_arm_robot.c — Arm_<robot>: a URDF robot as a co-simulation plant (fto_plant_n.h over the robot's
 * tables). No inputs; outputs the measured q (rad), qd (rad/s), tau (N·m) and the true disturbance tau_d
 * (N·m) of the robot's n joints at the current sample. Parameters: the motion (q_start, q_end, move_time),
 * the controller (computed torque or PID, bandwidth), two link collisions, a payload, the noise and its seed.
 *
 * The plant runs at its own sample time `dt`; a communication step h must be a whole number of samples
 * (mc_grid_samples), and doStep(t, h) advances h/dt samples, so the outputs after the step are those of the
 * sample at t + h.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model_common.h"

#define N MODEL_N_JOINTS
#define N_COLLISIONS 2

/* Most RK4 steps one doStep may take (samples × substeps): ~20 µs per RK4 step of a 7-joint robot, so well
 * under a second of CPU; 10^4 samples of the default 1 ms with 2 sub-steps (10 s of plant time). */
#define ROBOT_MAX_RK4_PER_STEP 2.0e4

static void add_force(fto_plant_n_params *p, int body, const double *point, const double *force, int kind,
                      double start, double width) {
    fto_link_force *f = &p->forces[p->n_forces++];
    int k;
    memset(f, 0, sizeof *f);
    f->body = body;
    f->rot[0] = f->rot[4] = f->rot[8] = 1.0; /* the point is given in the body frame itself */
    for (k = 0; k < 3; k++) {
        f->point[k] = point[k];
        f->force[k] = force[k];
    }
    f->shape.kind = kind;
    f->shape.amplitude = 1.0;
    f->shape.start = start;
    f->shape.end = INFINITY;
    f->shape.freq = width;
}

int model_configure(mc_instance *inst) {
    mc_data *d = &inst->d;
    fto_plant_n_params *p = &d->m.plant.par;
    fto_robot robot;
    char msg[FTO_MSG_LEN];
    int j, c;
    model_robot_tables(&robot);
    if (fto_plant_n_params_default(p, &robot, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "robot tables: %s", msg);
        return MC_ERROR;
    }
    p->dt = d->r[S_dt];
    p->substeps = (int)d->i[S_substeps];
    p->move_time = d->r[S_move_time];
    for (j = 0; j < N; j++) {
        p->q_start[j] = d->r[S_q_start + j];
        p->q_end[j] = d->r[S_q_end + j];
    }
    p->control = (int)d->i[S_controller] == 2 ? FTO_CONTROL_PID : FTO_CONTROL_COMPUTED_TORQUE;
    p->bandwidth = d->r[S_bandwidth];
    p->zeta = 1.0;
    if (p->control == FTO_CONTROL_PID) {
        p->gravity_compensation = 1;
        if (fto_plant_n_pid_from_bandwidth(p, p->q_start, p->bandwidth) != FTO_OK) {
            mc_log(inst, MC_ERROR, "plant parameters: PID gains from the bandwidth failed");
            return MC_ERROR;
        }
    }
    p->n_forces = 0;
    if (d->b[S_collision_on]) {
        for (c = 0; c < N_COLLISIONS; c++) {
            const int body = (int)d->i[S_collision_body + c];
            if (body == 0) continue;
            if (body < 1 || body > N) {
                mc_log(inst, MC_ERROR, "plant parameters: collision_body[%d] = %d is not a joint 1..%d (or 0: off)",
                       c + 1, body, N);
                return MC_ERROR;
            }
            add_force(p, body - 1, &d->r[S_collision_point + 3 * c], &d->r[S_collision_force + 3 * c],
                      FTO_PROFILE_IMPULSE, d->r[S_collision_onset + c], d->r[S_collision_width + c]);
        }
    }
    if (d->r[S_payload_mass] > 0.0) {
        const int body = (int)d->i[S_payload_body];
        double weight[3];
        if (body < 1 || body > N) {
            mc_log(inst, MC_ERROR, "plant parameters: payload_body = %d is not a joint 1..%d", body, N);
            return MC_ERROR;
        }
        for (j = 0; j < 3; j++) weight[j] = d->r[S_payload_mass] * p->robot.gravity[j];
        add_force(p, body - 1, &d->r[S_payload_point], weight, FTO_PROFILE_STEP, d->r[S_payload_start], 0.0);
    }
    p->q_var = d->r[S_q_var];
    p->qd_var = 0.0;
    p->tau_var = d->r[S_tau_var];
    p->velocity_sensor = 0;
    p->seed = (unsigned long long)d->i[S_seed];
    if (fto_plant_n_check(p, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "plant parameters: %s", msg);
        return MC_ERROR;
    }
    return MC_OK;
}

int model_start(mc_instance *inst) {
    char msg[FTO_MSG_LEN];
    fto_plant_n_params p = inst->d.m.plant.par;
    if (fto_plant_n_init(&inst->d.m.plant, &p, msg, sizeof msg) != FTO_OK) {
        mc_log(inst, MC_ERROR, "%s: %s", mc_fn_name(inst, MC_FN_EXIT_INIT), msg);
        return MC_ERROR;
    }
    return MC_OK;
}

int model_step(mc_instance *inst, double t, double h) {
    fto_plant_n *s = &inst->d.m.plant;
    char msg[FTO_MSG_LEN];
    long long i, n = mc_grid_samples(inst, t, h, s->par.dt, s->k, s->par.substeps, ROBOT_MAX_RK4_PER_STEP);
    if (n < 0) return MC_REJECTED;
    for (i = 0; i < n; i++) {
        if (fto_plant_n_advance(s, msg, sizeof msg) != FTO_OK) {
            mc_log(inst, MC_ERROR, "%s(t = %.9g s, h = %g s): %s", mc_fn_name(inst, MC_FN_DO_STEP), t, h, msg);
            return MC_ERROR;
        }
    }
    return MC_OK;
}

int model_outputs(mc_instance *inst) {
    mc_data *d = &inst->d;
    const fto_plant_n_out *o = &d->m.plant.out;
    int j;
    for (j = 0; j < N; j++) {
        d->r[S_q + j] = o->q_m[j];
        d->r[S_qd + j] = o->qd_m[j];
        d->r[S_tau + j] = o->tau_m[j];
        d->r[S_tau_d + j] = o->tau_d[j];
    }
    return MC_OK;
}

/* ---- validation of a restored state (model_common.h): the plant's parameters (robot tables included) must
 * hold the bytes of those the parameter slots configure; its dynamic state finite and in range, and its
 * sample counter at the FMU's time. */
int model_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len) {
    mc_instance scratch; /* the candidate's slots, configured afresh */
    const fto_plant_n *p = &d->m.plant;
    const char *field;
    if (mc_configure_scratch(inst, d, &scratch) != MC_OK) {
        snprintf(msg, msg_len, "the parameter slots do not configure the plant");
        return MC_ERROR;
    }
    if ((field = fto_plant_n_params_diff(&p->par, &scratch.d.m.plant.par)) != NULL) {
        snprintf(msg, msg_len, "the plant's parameter %s differs from what the parameter values give", field);
        return MC_ERROR;
    }
    if (fto_plant_n_check_state(p, msg, msg_len) != FTO_OK) return MC_ERROR;
    return mc_check_sample_time(d, p->par.dt, p->k, msg, msg_len);
}
