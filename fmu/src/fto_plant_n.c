/*
 * fto_plant_n.c — the n-joint robot plant of fto_plant_n.h. Every formula follows the Python code it
 * mirrors (fto_fmi/sim/arm.py, nlink.py, controller.py, trajectory.py) in the same order of operations, so
 * that with noise off the two agree to rounding; the rigid-body terms are fto_rbd.c's, the disturbance
 * profiles fto_arm.c's (fto_plant_disturbance), the generator fto_rng.c's.
 */
#include "fto_plant_n.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define NJ FTO_RBD_MAX_JOINTS

static double clip01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

static int finite_n(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ------------------------------------------------------------------ parameters */
int fto_plant_n_params_default(fto_plant_n_params *p, const fto_robot *robot, char *msg, size_t msg_len)
{
    fto_robot r;
    int rc;
    if (p == NULL || robot == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n_params_default: NULL argument");
    r = *robot;
    if ((rc = fto_robot_prepare(&r, msg, msg_len)) != FTO_OK) return rc;
    memset(p, 0, sizeof *p);
    p->robot = r;
    p->dt = 1e-3;
    p->substeps = 2;
    p->move_time = 2.0;
    p->control = FTO_CONTROL_COMPUTED_TORQUE;
    p->bandwidth = 25.0;
    p->zeta = 1.0;
    return FTO_OK;
}

int fto_plant_n_pid_from_bandwidth(fto_plant_n_params *p, const double *q_ref, double w)
{
    double M[NJ * NJ];
    int j, n, rc;
    if (p == NULL || q_ref == NULL) return FTO_ERR_NULL;
    if ((rc = fto_rbd_mass_matrix(&p->robot, q_ref, M)) != FTO_OK) return rc;
    n = p->robot.n;
    for (j = 0; j < n; ++j) {
        const double m = M[j * n + j];
        p->kp[j] = w * w * m;
        p->kd[j] = 2 * w * m;
        p->ki[j] = w * w * w / 10 * m;
    }
    return FTO_OK;
}

/* A time profile (fto_arm.h) acting on joint `joint` of n; `what` names it in messages. */
static int check_profile(const fto_profile *pr, int n, const char *what, int i, char *msg, size_t msg_len)
{
    if (pr->kind < FTO_PROFILE_STEP || pr->kind > FTO_PROFILE_IMPULSE)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: %s %d has unknown kind %d", what, i, pr->kind);
    if (n > 0 && (pr->joint < 0 || pr->joint >= n))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: %s %d acts on joint %d, the robot has %d",
                        what, i, pr->joint, n);
    if (!isfinite(pr->amplitude) || isnan(pr->start) || isnan(pr->end) || !isfinite(pr->freq) ||
        (pr->drop != 0 && pr->drop != 1))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant_n: %s %d: amplitude and freq must be finite, start/end not NaN, drop 0/1",
                        what, i);
    if (pr->kind == FTO_PROFILE_RAMP && !(isfinite(pr->start) && isfinite(pr->end) && pr->end > pr->start))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: %s %d (ramp) needs finite start < end", what, i);
    if (pr->kind == FTO_PROFILE_IMPULSE && !(pr->freq > 0.0 && isfinite(pr->start)))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant_n: %s %d (impulse) needs a width (freq field) > 0 s and a finite onset", what, i);
    return FTO_OK;
}

int fto_plant_n_check(const fto_plant_n_params *p, char *msg, size_t msg_len)
{
    int rc, j, i, n;
    if (p == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n: parameters are NULL");
    if ((rc = fto_robot_check(&p->robot, msg, msg_len)) != FTO_OK) return rc;
    if (p->robot.prepared != 1)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: robot tables not prepared");
    n = p->robot.n;
    if (!(isfinite(p->dt) && p->dt > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: dt must be finite and > 0 s, got %g", p->dt);
    if (p->substeps < 1 || p->substeps > 1000)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: substeps must be 1..1000, got %d", p->substeps);
    if (!(isfinite(p->move_time) && p->move_time > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: move_time must be finite and > 0 s, got %g",
                        p->move_time);
    if (p->control != FTO_CONTROL_COMPUTED_TORQUE && p->control != FTO_CONTROL_PID)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: control must be 0 (computed torque) or 1 "
                        "(PID), got %d", p->control);
    if (!(isfinite(p->bandwidth) && p->bandwidth > 0.0 && isfinite(p->zeta) && p->zeta >= 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: bandwidth must be finite and > 0 rad/s, "
                        "zeta finite and >= 0 (got %g, %g)", p->bandwidth, p->zeta);
    if (p->gravity_compensation != 0 && p->gravity_compensation != 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: gravity_compensation must be 0 or 1");
    for (j = 0; j < n; ++j)
        if (!(isfinite(p->q_start[j]) && isfinite(p->q_end[j]) && isfinite(p->kp[j]) && p->kp[j] >= 0.0 &&
              isfinite(p->kd[j]) && p->kd[j] >= 0.0 && isfinite(p->ki[j]) && p->ki[j] >= 0.0))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: joint %d: q_start and q_end must be "
                            "finite, the PID gains finite and >= 0", j + 1);
    if (!(isfinite(p->q_var) && p->q_var >= 0.0 && isfinite(p->qd_var) && p->qd_var >= 0.0 &&
          isfinite(p->tau_var) && p->tau_var >= 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant_n: noise variances must be finite and >= 0 (q_var %g, qd_var %g, tau_var %g)",
                        p->q_var, p->qd_var, p->tau_var);
    if (p->velocity_sensor != 0 && p->velocity_sensor != 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: velocity_sensor must be 0 or 1");
    if (p->n_profiles < 0 || p->n_profiles > FTO_PLANT_N_MAX_PROFILES)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: n_profiles must be 0..%d, got %d",
                        FTO_PLANT_N_MAX_PROFILES, p->n_profiles);
    for (i = 0; i < p->n_profiles; ++i)
        if ((rc = check_profile(&p->profiles[i], n, "profile", i, msg, msg_len)) != FTO_OK) return rc;
    if (p->n_forces < 0 || p->n_forces > FTO_PLANT_N_MAX_FORCES)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: n_forces must be 0..%d, got %d",
                        FTO_PLANT_N_MAX_FORCES, p->n_forces);
    for (i = 0; i < p->n_forces; ++i) {
        const fto_link_force *f = &p->forces[i];
        if (f->body < 0 || f->body >= n)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: force %d acts on body %d, the robot has "
                            "0..%d", i, f->body, n - 1);
        if (!(finite_n(f->rot, 9) && finite_n(f->trans, 3) && finite_n(f->point, 3) && finite_n(f->force, 3)))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: force %d: placement, point and force "
                            "must be finite", i);
        if (f->shape.kind != FTO_PROFILE_STEP && f->shape.kind != FTO_PROFILE_IMPULSE)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: force %d: shape must be a step (payload) "
                            "or an impulse (collision), got kind %d", i, f->shape.kind);
        if ((rc = check_profile(&f->shape, 0, "force shape", i, msg, msg_len)) != FTO_OK) return rc;
    }
    return FTO_OK;
}

/* ------------------------------------------------------------------ pieces */
/* The value of one profile at t, by fto_arm.c's fto_plant_disturbance (the profile maths live there once):
 * a parameter block of that one profile on joint 0 (fto_plant_disturbance reads only the profiles). */
static double profile_value(const fto_profile *pr, double t)
{
    static const double zero[2] = {0.0, 0.0};
    fto_plant_params one; /* only n_profiles and profiles[0] are read: not cleared (a hot path) */
    double td[2];
    one.n_profiles = 1;
    one.profiles[0] = *pr;
    one.profiles[0].joint = 0;
    fto_plant_disturbance(&one, t, zero, zero, td);
    return td[0];
}

int fto_plant_n_disturbance(const fto_plant_n_params *p, double t, const double *q, const double *qd,
                            double *tau_d, char *msg, size_t msg_len)
{
    double J[3 * NJ];
    int i, j, n, rc;
    if (p == NULL || q == NULL || qd == NULL || tau_d == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n_disturbance: NULL argument");
    n = p->robot.n;
    if (n < 1 || n > NJ) return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_n: bad joint count %d", n);
    for (j = 0; j < n; ++j) tau_d[j] = 0.0;
    for (i = 0; i < p->n_profiles && i < FTO_PLANT_N_MAX_PROFILES; ++i) {
        const fto_profile *pr = &p->profiles[i];
        if (pr->joint >= 0 && pr->joint < n) tau_d[pr->joint] += profile_value(pr, t);
    }
    for (i = 0; i < p->n_forces && i < FTO_PLANT_N_MAX_FORCES; ++i) {
        const fto_link_force *f = &p->forces[i];
        const double s = profile_value(&f->shape, t);
        double F[3];
        if (s == 0.0) continue;
        rc = fto_rbd_point_jacobian(&p->robot, q, f->body, f->rot, f->trans, f->point, J, msg, msg_len);
        if (rc != FTO_OK) return rc;
        F[0] = s * f->force[0];
        F[1] = s * f->force[1];
        F[2] = s * f->force[2];
        for (j = 0; j < n; ++j) tau_d[j] += J[0 * n + j] * F[0] + J[1 * n + j] * F[1] + J[2 * n + j] * F[2];
    }
    return FTO_OK;
}

/* Quintic reference at t: position (rad) and velocity (rad/s), then held at q_end. */
static void reference(const fto_plant_n_params *p, double t, double *q_ref, double *qd_ref)
{
    const double T = p->move_time, s = clip01(t / T);
    const double s2 = s * s, s3 = pow(s, 3.0), s4 = pow(s, 4.0), s5 = pow(s, 5.0);
    const double pos = 10 * s3 - 15 * s4 + 6 * s5;
    const double vel = (30 * s2 - 60 * s3 + 30 * s4) / T;
    int j;
    for (j = 0; j < p->robot.n; ++j) {
        const double dq = p->q_end[j] - p->q_start[j];
        q_ref[j] = p->q_start[j] + dq * pos;
        qd_ref[j] = dq * vel;
    }
}

/* The controller's torque for sample k from the reference and the measured state (updates I, q̇_ref,prev). */
static int control(fto_plant_n *s, const double *q_ref, const double *qd_ref, char *msg, size_t msg_len)
{
    const fto_plant_n_params *p = &s->par;
    fto_plant_n_out *o = &s->out;
    const int n = p->robot.n;
    double M[NJ * NJ], nle[NJ], tf[NJ], a[NJ], e[NJ];
    int i, j, rc;
    if (p->control == FTO_CONTROL_COMPUTED_TORQUE) {
        const double w = p->bandwidth;
        if ((rc = fto_rbd_mass_matrix(&p->robot, o->q_m, M)) != FTO_OK ||
            (rc = fto_rbd_nle(&p->robot, o->q_m, o->qd_m, nle)) != FTO_OK ||
            (rc = fto_rbd_friction(&p->robot, o->qd_m, tf)) != FTO_OK)
            return fto_fail(msg, msg_len, rc, "fto_plant_n: robot terms failed at t=%.4f s", o->t);
        for (j = 0; j < n; ++j) {
            const double qdd_ff = s->k == 0 ? 0.0 : (qd_ref[j] - s->qd_ref_prev[j]) / p->dt;
            a[j] = qdd_ff + w * w * (q_ref[j] - o->q_m[j]) + 2 * p->zeta * w * (qd_ref[j] - o->qd_m[j]);
            s->qd_ref_prev[j] = qd_ref[j];
        }
        for (i = 0; i < n; ++i) {
            double acc = 0.0;
            for (j = 0; j < n; ++j) acc += M[i * n + j] * a[j];
            o->tau[i] = acc + nle[i] + tf[i];
        }
        return FTO_OK;
    }
    if (p->gravity_compensation && (rc = fto_rbd_gravity(&p->robot, o->q_m, nle)) != FTO_OK)
        return fto_fail(msg, msg_len, rc, "fto_plant_n: gravity failed at t=%.4f s", o->t);
    for (j = 0; j < n; ++j) {
        e[j] = q_ref[j] - o->q_m[j];
        o->tau[j] = p->kp[j] * e[j] + p->kd[j] * (qd_ref[j] - o->qd_m[j]) + p->ki[j] * s->integral[j];
        s->integral[j] = s->integral[j] + e[j] * p->dt;
        if (p->gravity_compensation) o->tau[j] = o->tau[j] + nle[j];
    }
    return FTO_OK;
}

/* Measure, control and record sample k (the state x is that at t_k). */
static int sample(fto_plant_n *s, char *msg, size_t msg_len)
{
    const fto_plant_n_params *p = &s->par;
    fto_plant_n_out *o = &s->out;
    const int n = p->robot.n;
    const double t = (double)s->k * p->dt;
    const double sd_q = sqrt(p->q_var), sd_qd = sqrt(p->qd_var), sd_tau = sqrt(p->tau_var);
    double q_ref[NJ], qd_ref[NJ];
    int j, rc;
    o->t = t;
    for (j = 0; j < n; ++j) {
        o->q[j] = s->x[j];
        o->qd[j] = s->x[n + j];
    }
    for (j = 0; j < n; ++j) o->q_m[j] = sd_q > 0.0 ? o->q[j] + sd_q * fto_rng_gauss(&s->rng) : o->q[j];
    for (j = 0; j < n; ++j) {
        if (!p->velocity_sensor)
            o->qd_m[j] = (s->k == 0) ? 0.0 : (o->q_m[j] - s->q_m_prev[j]) / p->dt;
        else
            o->qd_m[j] = sd_qd > 0.0 ? o->qd[j] + sd_qd * fto_rng_gauss(&s->rng) : o->qd[j];
    }
    for (j = 0; j < n; ++j) s->q_m_prev[j] = o->q_m[j];
    reference(p, t, q_ref, qd_ref);
    if ((rc = control(s, q_ref, qd_ref, msg, msg_len)) != FTO_OK) return rc;
    for (j = 0; j < n; ++j)
        o->tau_m[j] = sd_tau > 0.0 ? o->tau[j] + sd_tau * fto_rng_gauss(&s->rng) : o->tau[j];
    return fto_plant_n_disturbance(p, t, o->q, o->qd, o->tau_d, msg, msg_len);
}

static int out_finite(const fto_plant_n_out *o, int n)
{
    return isfinite(o->t) && finite_n(o->q, n) && finite_n(o->qd, n) && finite_n(o->tau, n) &&
           finite_n(o->tau_d, n) && finite_n(o->q_m, n) && finite_n(o->qd_m, n) && finite_n(o->tau_m, n);
}

int fto_plant_n_init(fto_plant_n *s, const fto_plant_n_params *p, char *msg, size_t msg_len)
{
    int rc, j, n;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n_init: state is NULL");
    if ((rc = fto_plant_n_check(p, msg, msg_len)) != FTO_OK) return rc;
    memset(s, 0, sizeof *s);
    s->par = *p;
    n = p->robot.n;
    fto_rng_seed(&s->rng, p->seed);
    for (j = 0; j < n; ++j) s->x[j] = p->q_start[j];
    if ((rc = sample(s, msg, msg_len)) != FTO_OK) return rc;
    if (!out_finite(&s->out, n))
        return fto_fail(msg, msg_len, FTO_ERR_DIVERGED, "fto_plant_n: the first sample is not finite");
    return FTO_OK;
}

/* ẋ = f(t, x) of the plant with the commanded torque tau held. */
static int plant_f(const fto_plant_n_params *p, double t, const double *x, const double *tau, double *dx,
                   char *msg, size_t msg_len)
{
    const int n = p->robot.n;
    double td[NJ], tt[NJ];
    int j, rc;
    if ((rc = fto_plant_n_disturbance(p, t, x, x + n, td, msg, msg_len)) != FTO_OK) return rc;
    for (j = 0; j < n; ++j) tt[j] = tau[j] + td[j];
    if ((rc = fto_rbd_forward_dynamics(&p->robot, x, x + n, tt, dx + n, msg, msg_len)) != FTO_OK) return rc;
    for (j = 0; j < n; ++j) dx[j] = x[n + j];
    return FTO_OK;
}

static int rk4(const fto_plant_n_params *p, double t, double *x, double h, const double *tau, char *msg,
               size_t msg_len)
{
    double k1[2 * NJ], k2[2 * NJ], k3[2 * NJ], k4[2 * NJ], xs[2 * NJ];
    const int m = 2 * p->robot.n;
    int i, rc;
    if ((rc = plant_f(p, t, x, tau, k1, msg, msg_len)) != FTO_OK) return rc;
    for (i = 0; i < m; ++i) xs[i] = x[i] + h / 2 * k1[i];
    if ((rc = plant_f(p, t + h / 2, xs, tau, k2, msg, msg_len)) != FTO_OK) return rc;
    for (i = 0; i < m; ++i) xs[i] = x[i] + h / 2 * k2[i];
    if ((rc = plant_f(p, t + h / 2, xs, tau, k3, msg, msg_len)) != FTO_OK) return rc;
    for (i = 0; i < m; ++i) xs[i] = x[i] + h * k3[i];
    if ((rc = plant_f(p, t + h, xs, tau, k4, msg, msg_len)) != FTO_OK) return rc;
    for (i = 0; i < m; ++i) x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    return FTO_OK;
}

int fto_plant_n_advance(fto_plant_n *s, char *msg, size_t msg_len)
{
    double t, hs, x[2 * NJ];
    int j, n, rc;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n_advance: state is NULL");
    n = s->par.robot.n;
    if (n < 1 || n > NJ || s->par.substeps < 1)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n_advance: the plant is not initialised");
    t = (double)s->k * s->par.dt;
    hs = s->par.dt / s->par.substeps;
    memcpy(x, s->x, sizeof x);
    for (j = 0; j < s->par.substeps; ++j) {
        if ((rc = rk4(&s->par, t + j * hs, x, hs, s->out.tau, msg, msg_len)) != FTO_OK) {
            if (rc == FTO_ERR_INPUT) rc = FTO_ERR_DIVERGED; /* a non-finite or singular stage state */
            return fto_fail(msg, msg_len, rc, "fto_plant_n: the plant diverged at t=%.4f s; lower dt or the "
                            "gains", t);
        }
    }
    if (!finite_n(x, 2 * n))
        return fto_fail(msg, msg_len, FTO_ERR_DIVERGED, "fto_plant_n: the plant diverged at t=%.4f s; lower dt or "
                        "the gains", t);
    memcpy(s->x, x, sizeof x);
    s->k++;
    if ((rc = sample(s, msg, msg_len)) != FTO_OK) return rc;
    if (!out_finite(&s->out, n))
        return fto_fail(msg, msg_len, FTO_ERR_DIVERGED, "fto_plant_n: the plant's outputs are not finite at "
                        "t=%.4f s; lower dt or the gains", s->out.t);
    return FTO_OK;
}

static void put(double *dst, size_t k, const double *v, int n)
{
    if (dst != NULL) memcpy(dst + k * (size_t)n, v, (size_t)n * sizeof *v);
}

int fto_plant_n_simulate(const fto_plant_n_params *p, size_t steps, double *q, double *qd, double *tau,
                         double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg, size_t msg_len)
{
    fto_plant_n s;
    size_t k;
    int rc, n;
    if (steps == 0) return fto_plant_n_check(p, msg, msg_len);
    if ((rc = fto_plant_n_init(&s, p, msg, msg_len)) != FTO_OK) return rc;
    n = s.par.robot.n;
    for (k = 0; k < steps; ++k) {
        if (k > 0 && (rc = fto_plant_n_advance(&s, msg, msg_len)) != FTO_OK) return rc;
        put(q, k, s.out.q, n);
        put(qd, k, s.out.qd, n);
        put(tau, k, s.out.tau, n);
        put(tau_d, k, s.out.tau_d, n);
        put(q_m, k, s.out.q_m, n);
        put(qd_m, k, s.out.qd_m, n);
        put(tau_m, k, s.out.tau_m, n);
    }
    return FTO_OK;
}

int fto_plant_n_check_state(const fto_plant_n *s, char *msg, size_t msg_len)
{
    int rc, n;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_n: state is NULL");
    if ((rc = fto_plant_n_check(&s->par, msg, msg_len)) != FTO_OK) return rc;
    n = s->par.robot.n;
    if (!((double)s->k < 9007199254740992.0))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: sample counter %llu is not below 2^53", s->k);
    if (!(finite_n(s->x, 2 * n) && finite_n(s->integral, n) && finite_n(s->q_m_prev, n) &&
          finite_n(s->qd_ref_prev, n)))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: state, integral or held values not finite");
    if (!out_finite(&s->out, n))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: outputs not finite");
    if (s->out.t != (double)s->k * s->par.dt)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: output time %.17g s is not sample %llu",
                        s->out.t, s->k);
    if (!fto_rng_usable(&s->rng))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_n: the noise generator's state is unusable");
    return FTO_OK;
}

/* ------------------------------------------------------------------ checks from outside */
#define SAME(x)                                                                                              \
    do {                                                                                                     \
        if (memcmp(&a->x, &b->x, sizeof a->x) != 0) return #x;                                               \
    } while (0)
#define SAME_PROFILE(x)                                                                                      \
    do {                                                                                                     \
        SAME(x.kind);                                                                                        \
        SAME(x.joint);                                                                                       \
        SAME(x.amplitude);                                                                                   \
        SAME(x.start);                                                                                       \
        SAME(x.end);                                                                                         \
        SAME(x.freq);                                                                                        \
        SAME(x.drop);                                                                                        \
    } while (0)

const char *fto_plant_n_params_diff(const fto_plant_n_params *a, const fto_plant_n_params *b)
{
    int i;
    if (a == NULL || b == NULL) return "NULL";
    SAME(robot.n); SAME(robot.parent); SAME(robot.type); SAME(robot.axis); SAME(robot.rot); SAME(robot.trans);
    SAME(robot.mass); SAME(robot.com); SAME(robot.inertia); SAME(robot.gravity); SAME(robot.fc); SAME(robot.fv);
    SAME(robot.effort_gain); SAME(robot.prepared); SAME(robot.Q); SAME(robot.K); SAME(robot.t0); SAME(robot.h);
    SAME(robot.inertia_o);
    SAME(dt); SAME(substeps); SAME(q_start); SAME(q_end); SAME(move_time); SAME(control); SAME(bandwidth);
    SAME(zeta); SAME(kp); SAME(kd); SAME(ki); SAME(gravity_compensation); SAME(n_profiles); SAME(n_forces);
    SAME(q_var); SAME(qd_var); SAME(tau_var); SAME(velocity_sensor); SAME(seed);
    for (i = 0; i < a->n_profiles && i < FTO_PLANT_N_MAX_PROFILES; ++i) SAME_PROFILE(profiles[i]);
    for (i = 0; i < a->n_forces && i < FTO_PLANT_N_MAX_FORCES; ++i) {
        SAME(forces[i].body); SAME(forces[i].rot); SAME(forces[i].trans); SAME(forces[i].point);
        SAME(forces[i].force);
        SAME_PROFILE(forces[i].shape);
    }
    return NULL;
}

size_t fto_plant_n_size(void) { return sizeof(fto_plant_n); }

int fto_plant_n_measured(const fto_plant_n *s, double *row)
{
    int j, n;
    if (s == NULL || row == NULL)
        return FTO_ERR_NULL;
    n = s->par.robot.n;
    row[0] = s->out.t;
    for (j = 0; j < n; ++j) {
        row[1 + j] = s->out.q_m[j];
        row[1 + n + j] = s->out.qd_m[j];
        row[1 + 2 * n + j] = s->out.tau_m[j];
        row[1 + 3 * n + j] = s->out.tau_d[j];
    }
    return FTO_OK;
}
