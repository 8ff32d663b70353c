/*
 * fto_arm.c — the planar 2-link arm of fto_arm.h: terms for the observer core and the TwoLinkArm plant.
 * Every formula follows the Python code it mirrors (robots/planar2.py; sim/arm.py, controller.py,
 * trajectory.py, disturbances.py) in the same order of operations, so that with noise off the two agree
 * to rounding.
 */
#include "fto_arm.h"
#include "fto_scenario_paper.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static double sgn(double x) { return (x > 0.0) ? 1.0 : ((x < 0.0) ? -1.0 : 0.0); }

static double clip01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

/* ------------------------------------------------------------------ arm terms */
void fto_arm_params_default(fto_arm_params *a)
{
    if (a == NULL) return;
    memset(a, 0, sizeof *a);
    a->l1 = FTO_PAPER_L1;
    a->l2 = FTO_PAPER_L2;
    a->m1 = FTO_PAPER_M1;
    a->m2 = FTO_PAPER_M2;
    a->g0 = FTO_PAPER_G0;
}

int fto_arm_check(const fto_arm_params *a, char *msg, size_t msg_len)
{
    int j;
    if (a == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_arm: parameters are NULL");
    if (!(isfinite(a->l1) && a->l1 > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: l1 must be finite and > 0 m, got %g", a->l1);
    if (!(isfinite(a->l2) && a->l2 > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: l2 must be finite and > 0 m, got %g", a->l2);
    if (!(isfinite(a->m1) && a->m1 > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: m1 must be finite and > 0 kg, got %g", a->m1);
    if (!(isfinite(a->m2) && a->m2 > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: m2 must be finite and > 0 kg, got %g", a->m2);
    if (!(isfinite(a->g0) && a->g0 >= 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: g0 must be finite and >= 0 m/s^2, got %g", a->g0);
    for (j = 0; j < FTO_ARM_N; ++j) {
        if (!(isfinite(a->Fc[j]) && a->Fc[j] >= 0.0))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_arm: Fc of joint %d must be finite and >= 0 N.m, got %g",
                        j + 1, a->Fc[j]);
        if (!(isfinite(a->Fv[j]) && a->Fv[j] >= 0.0))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_arm: Fv of joint %d must be finite and >= 0 N.m.s/rad, got %g", j + 1, a->Fv[j]);
    }
    return FTO_OK;
}

void fto_arm_theta(const fto_arm_params *a, double th[5])
{
    const double l1 = a->l1, l2 = a->l2, m1 = a->m1, m2 = a->m2, g0 = a->g0;
    th[0] = l2 * l2 * m2 + l1 * l1 * (m1 + m2);
    th[1] = l1 * l2 * m2;
    th[2] = l2 * l2 * m2;
    th[3] = (m1 + m2) * l1 * g0;
    th[4] = m2 * l2 * g0;
}

static void mass_th(const double th[5], const double q[2], double M[4])
{
    const double c2 = cos(q[1]);
    M[0] = th[0] + 2 * th[1] * c2;
    M[1] = M[2] = th[2] + th[1] * c2;
    M[3] = th[2];
}

static void coriolis_th(const double th[5], const double q[2], const double qd[2], double C[4])
{
    const double h = -th[1] * sin(q[1]);
    C[0] = h * qd[1];
    C[1] = h * (qd[0] + qd[1]);
    C[2] = -h * qd[0];
    C[3] = 0.0;
}

static void gravity_th(const double th[5], const double q[2], double G[2])
{
    const double c12 = cos(q[0] + q[1]);
    G[0] = th[3] * cos(q[0]) + th[4] * c12;
    G[1] = th[4] * c12;
}

void fto_arm_mass(const fto_arm_params *a, const double q[2], double M[4])
{
    double th[5];
    fto_arm_theta(a, th);
    mass_th(th, q, M);
}

void fto_arm_coriolis(const fto_arm_params *a, const double q[2], const double qd[2], double C[4])
{
    double th[5];
    fto_arm_theta(a, th);
    coriolis_th(th, q, qd, C);
}

void fto_arm_gravity(const fto_arm_params *a, const double q[2], double G[2])
{
    double th[5];
    fto_arm_theta(a, th);
    gravity_th(th, q, G);
}

void fto_arm_friction(const fto_arm_params *a, const double qd[2], double tf[2])
{
    int j;
    for (j = 0; j < FTO_ARM_N; ++j) tf[j] = a->Fc[j] * sgn(qd[j]) + a->Fv[j] * qd[j];
}

/* τ_a = τ − Cq̇ − G − τ_f (N·m), given θ. */
static void tau_a_th(const fto_arm_params *a, const double th[5], const double q[2], const double qd[2],
                     const double tau[2], double out[2])
{
    double C[4], G[2], tf[2];
    coriolis_th(th, q, qd, C);
    gravity_th(th, q, G);
    fto_arm_friction(a, qd, tf);
    out[0] = tau[0] - (C[0] * qd[0] + C[1] * qd[1]) - G[0] - tf[0];
    out[1] = tau[1] - (C[2] * qd[0] + C[3] * qd[1]) - G[1] - tf[1];
}

/* x = A⁻¹ b for a 2×2 A by LU with partial pivoting (as LAPACK's gesv). */
static void solve2(const double A[4], const double b[2], double x[2])
{
    double a00 = A[0], a01 = A[1], a10 = A[2], a11 = A[3], b0 = b[0], b1 = b[1];
    double l, u11, y1;
    if (fabs(a10) > fabs(a00)) { /* swap the rows */
        double t;
        t = a00; a00 = a10; a10 = t;
        t = a01; a01 = a11; a11 = t;
        t = b0; b0 = b1; b1 = t;
    }
    l = a10 * (1.0 / a00);
    u11 = a11 - l * a01;
    y1 = b1 - l * b0;
    x[1] = y1 / u11;
    x[0] = (b0 - a01 * x[1]) / a00;
}

void fto_arm_forward_dynamics(const fto_arm_params *a, const double q[2], const double qd[2],
                              const double tau[2], double qdd[2])
{
    double th[5], M[4], ta[2];
    fto_arm_theta(a, th);
    mass_th(th, q, M);
    tau_a_th(a, th, q, qd, tau, ta);
    solve2(M, ta, qdd);
}

/* FTO_OK when every joint's q, qd and tau are finite, else FTO_ERR_INPUT with the first joint that is not named in msg. */
static int check_inputs(const double q[2], const double qd[2], const double tau[2], char *msg, size_t msg_len)
{
    int j;
    for (j = 0; j < FTO_ARM_N; ++j)
        if (!(isfinite(q[j]) && isfinite(qd[j]) && isfinite(tau[j])))
            return fto_fail(msg, msg_len, FTO_ERR_INPUT,
                            "fto_arm: joint %d input is not finite (q = %g, qd = %g, tau = %g)", j + 1, q[j], qd[j],
                            tau[j]);
    return FTO_OK;
}

int fto_arm_terms(const fto_arm_params *a, const double q[2], const double qd[2], const double tau[2],
                  fto_terms_buf *out, char *msg, size_t msg_len)
{
    double th[5], C[4], G[2], tf[2], e[2], col[2];
    int j;
    if (a == NULL || q == NULL || qd == NULL || tau == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_arm_terms: a pointer argument is NULL");
    if (check_inputs(q, qd, tau, msg, msg_len) != FTO_OK)
        return FTO_ERR_INPUT;
    fto_arm_theta(a, th);
    mass_th(th, q, out->M);
    coriolis_th(th, q, qd, C);
    gravity_th(th, q, G);
    fto_arm_friction(a, qd, tf);
    for (j = 0; j < FTO_ARM_N; ++j) {
        out->q[j] = q[j];
        out->qd[j] = qd[j];
        out->p[j] = out->M[2 * j] * qd[0] + out->M[2 * j + 1] * qd[1];                       /* M q̇ */
        out->tau_p[j] = tau[j] + (C[j] * qd[0] + C[2 + j] * qd[1]) - G[j] - tf[j];            /* Cᵀq̇ */
        out->tau_a[j] = tau[j] - (C[2 * j] * qd[0] + C[2 * j + 1] * qd[1]) - G[j] - tf[j];    /* C q̇ */
    }
    for (j = 0; j < FTO_ARM_N; ++j) { /* M⁻¹ column by column */
        e[0] = (j == 0) ? 1.0 : 0.0;
        e[1] = (j == 1) ? 1.0 : 0.0;
        solve2(out->M, e, col);
        out->Minv[j] = col[0];
        out->Minv[2 + j] = col[1];
    }
    return FTO_OK;
}

int fto_arm_momentum_terms(const fto_arm_params *a, const double q[2], const double qd[2], const double tau[2],
                           double p[2], double tau_p[2], char *msg, size_t msg_len)
{
    double th[5], M[4], C[4], G[2], tf[2];
    int j;
    if (a == NULL || q == NULL || qd == NULL || tau == NULL || p == NULL || tau_p == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_arm_momentum_terms: a pointer argument is NULL");
    if (check_inputs(q, qd, tau, msg, msg_len) != FTO_OK)
        return FTO_ERR_INPUT;
    fto_arm_theta(a, th);
    mass_th(th, q, M);
    coriolis_th(th, q, qd, C);
    gravity_th(th, q, G);
    fto_arm_friction(a, qd, tf);
    for (j = 0; j < FTO_ARM_N; ++j) {
        p[j] = M[2 * j] * qd[0] + M[2 * j + 1] * qd[1];                               /* M q̇ */
        tau_p[j] = tau[j] + (C[j] * qd[0] + C[2 + j] * qd[1]) - G[j] - tf[j];         /* Cᵀq̇ */
    }
    return FTO_OK;
}

/* ------------------------------------------------------------------ plant: parameters */
void fto_plant_pid_from_bandwidth(fto_plant_params *p, const double q_ref[2], double w)
{
    double M[4];
    int j;
    if (p == NULL || q_ref == NULL) return;
    fto_arm_mass(&p->arm, q_ref, M);
    for (j = 0; j < FTO_ARM_N; ++j) {
        const double m = M[3 * j]; /* M_jj */
        p->kp[j] = pow(w, 2.0) * m;
        p->kd[j] = 2 * w * m;
        p->ki[j] = pow(w, 3.0) / 10 * m;
    }
}

void fto_plant_params_paper(fto_plant_params *p)
{
    static const fto_profile profiles[] = FTO_PAPER_PROFILES;
    int i;
    if (p == NULL) return;
    memset(p, 0, sizeof *p);
    fto_arm_params_default(&p->arm);
    p->dt = FTO_PAPER_DT;
    p->substeps = FTO_PAPER_SUBSTEPS;
    p->q_start[0] = FTO_PAPER_Q_START_0;
    p->q_start[1] = FTO_PAPER_Q_START_1;
    p->q_end[0] = FTO_PAPER_Q_END_0;
    p->q_end[1] = FTO_PAPER_Q_END_1;
    p->move_time = FTO_PAPER_MOVE_TIME;
    fto_plant_pid_from_bandwidth(p, p->q_start, FTO_PAPER_PID_BANDWIDTH);
    p->gravity_compensation = FTO_PAPER_GRAVITY_COMPENSATION;
    p->n_profiles = FTO_PAPER_N_PROFILES;
    for (i = 0; i < FTO_PAPER_N_PROFILES && i < FTO_ARM_MAX_PROFILES; ++i) p->profiles[i] = profiles[i];
    p->q_var = FTO_PAPER_Q_VAR;
    p->qd_var = FTO_PAPER_QD_VAR;
    p->tau_var = FTO_PAPER_TAU_VAR;
    p->velocity_sensor = FTO_PAPER_VELOCITY_SENSOR;
    p->seed = 0;
}

int fto_plant_check(const fto_plant_params *p, char *msg, size_t msg_len)
{
    int rc, j, i;
    if (p == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant: parameters are NULL");
    if ((rc = fto_arm_check(&p->arm, msg, msg_len)) != FTO_OK) return rc;
    if (!(isfinite(p->dt) && p->dt > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: dt must be finite and > 0 s, got %g", p->dt);
    if (p->substeps < 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: substeps must be >= 1, got %d", p->substeps);
    if (!(isfinite(p->move_time) && p->move_time > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: move_time must be finite and > 0 s, got %g",
                    p->move_time);
    for (j = 0; j < FTO_ARM_N; ++j)
        if (!(isfinite(p->q_start[j]) && isfinite(p->q_end[j]) && isfinite(p->kp[j]) && isfinite(p->kd[j]) &&
              isfinite(p->ki[j])))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant: joint %d: q_start, q_end and the PID gains must be finite", j + 1);
    if (!(isfinite(p->q_var) && p->q_var >= 0.0 && isfinite(p->qd_var) && p->qd_var >= 0.0 &&
          isfinite(p->tau_var) && p->tau_var >= 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                    "fto_plant: noise variances must be finite and >= 0 (q_var %g, qd_var %g, tau_var %g)",
                    p->q_var, p->qd_var, p->tau_var);
    if (p->n_profiles < 0 || p->n_profiles > FTO_ARM_MAX_PROFILES)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: n_profiles must be 0..%d, got %d",
                    FTO_ARM_MAX_PROFILES, p->n_profiles);
    for (i = 0; i < p->n_profiles; ++i) {
        const fto_profile *pr = &p->profiles[i];
        if (pr->kind < FTO_PROFILE_NONE || pr->kind > FTO_PROFILE_CONTACT)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: profile %d has unknown kind %d", i, pr->kind);
        if (pr->joint < 0 || pr->joint >= FTO_ARM_N)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: profile %d acts on joint %d, the arm has 2",
                        i, pr->joint);
        if (!isfinite(pr->amplitude) || isnan(pr->start) || isnan(pr->end) || !isfinite(pr->freq))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant: profile %d: amplitude and freq must be finite, start/end not NaN", i);
        if (pr->kind == FTO_PROFILE_RAMP && !(isfinite(pr->start) && isfinite(pr->end) && pr->end > pr->start))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: ramp profile %d needs finite start < end", i);
        if (pr->kind == FTO_PROFILE_IMPULSE && !(pr->freq > 0.0 && isfinite(pr->start)))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant: impulse profile %d needs a width (freq field) > 0 s and a finite onset", i);
        if (pr->kind == FTO_PROFILE_CONTACT &&
            !(pr->amplitude > 0.0 && pr->freq >= 0.0 && isfinite(pr->start) && (pr->drop == 0 || pr->drop == 1)))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_plant: contact profile %d needs a stiffness > 0 N.m/rad, a damping >= 0 N.m.s/rad, "
                        "a finite position and side 0 or 1", i);
    }
    return FTO_OK;
}

/* ------------------------------------------------------------------ plant: pieces */
double fto_half_sine(double t, double onset, double width)
{
    const double phase = (t - onset) / width;
    return (phase >= 0.0 && phase < 1.0) ? sin(M_PI * clip01(phase)) : 0.0;
}

/* τ_d of one profile (N·m) at t on its joint at (q, q̇) of that joint: the one implementation of the maths. */
static double profile_value(const fto_profile *pr, double t, double q, double qd)
{
    switch (pr->kind) {
    case FTO_PROFILE_STEP:
        return (t >= pr->start && t < pr->end) ? pr->amplitude : 0.0;
    case FTO_PROFILE_RAMP: {
        const double v = pr->amplitude * clip01((t - pr->start) / (pr->end - pr->start));
        return (pr->drop && t >= pr->end) ? 0.0 : v;
    }
    case FTO_PROFILE_SINE:
        return (t >= pr->start && t < pr->end) ? pr->amplitude * sin(2 * M_PI * pr->freq * (t - pr->start)) : 0.0;
    case FTO_PROFILE_IMPULSE:
        return pr->amplitude * fto_half_sine(t, pr->start, pr->freq);
    case FTO_PROFILE_CONTACT: {
        const double side = pr->drop ? -1.0 : 1.0, depth = side * (q - pr->start);
        double push;
        if (!(depth > 0.0)) return 0.0;
        push = pr->amplitude * depth + pr->freq * side * qd;
        return push > 0.0 ? -side * push : 0.0;
    }
    default:
        return 0.0;
    }
}

void fto_plant_disturbance(const fto_plant_params *p, double t, const double q[2], const double qd[2],
                           double tau_d[2])
{
    int i;
    tau_d[0] = 0.0;
    tau_d[1] = 0.0;
    for (i = 0; i < p->n_profiles; ++i) {
        const fto_profile *pr = &p->profiles[i];
        tau_d[pr->joint] += profile_value(pr, t, q[pr->joint], qd[pr->joint]);
    }
}

int fto_profiles_eval(const fto_profile *profiles, int n_profiles, int n_joints, size_t rows, const double *t,
                      const double *q, const double *qd, double *tau_d, char *msg, size_t msg_len)
{
    size_t r;
    int i, contact = 0;
    if ((profiles == NULL && n_profiles > 0) || t == NULL || tau_d == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_profiles_eval: a pointer argument is NULL");
    if (n_profiles < 0 || n_joints < 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_profiles_eval: need n_profiles >= 0 and n_joints >= 1, "
                        "got %d, %d", n_profiles, n_joints);
    for (i = 0; i < n_profiles; ++i) {
        if (profiles[i].joint < 0 || profiles[i].joint >= n_joints)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_profiles_eval: profile %d acts on joint %d, the arm "
                            "has %d", i, profiles[i].joint, n_joints);
        contact |= profiles[i].kind == FTO_PROFILE_CONTACT;
    }
    if (contact && (q == NULL || qd == NULL))
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_profiles_eval: a contact profile needs q and qd");
    for (r = 0; r < rows; ++r) {
        double *out = tau_d + r * (size_t)n_joints;
        int j;
        for (j = 0; j < n_joints; ++j) out[j] = 0.0;
        for (i = 0; i < n_profiles; ++i) {
            const size_t at = r * (size_t)n_joints + (size_t)profiles[i].joint;
            out[profiles[i].joint] += profile_value(&profiles[i], t[r], q != NULL ? q[at] : 0.0,
                                                    qd != NULL ? qd[at] : 0.0);
        }
    }
    return FTO_OK;
}

/* Quintic reference at path time t: position (rad) and velocity (rad/s, times `rate`), held at the ends. */
static void quintic(const fto_plant_params *p, double t, double rate, double q_ref[2], double qd_ref[2])
{
    const double T = p->move_time, s = clip01(t / T);
    const double s2 = s * s, s3 = pow(s, 3.0), s4 = pow(s, 4.0), s5 = pow(s, 5.0);
    const double pos = 10 * s3 - 15 * s4 + 6 * s5;
    const double vel = (30 * s2 - 60 * s3 + 30 * s4) / T;
    int j;
    for (j = 0; j < FTO_ARM_N; ++j) {
        const double dq = p->q_end[j] - p->q_start[j];
        q_ref[j] = p->q_start[j] + dq * pos;
        qd_ref[j] = rate * (dq * vel);
    }
}

/* Path time (s) of the point of the quintic nearest the pose q (projection on the straight joint-space
 * path, then the quintic's time law inverted by bisection: 60 halvings of [0, 1] reach double precision). */
static double path_time_of(const fto_plant_params *p, const double q[2])
{
    double dq2 = 0.0, u = 0.0, lo = 0.0, hi = 1.0;
    int j, i;
    for (j = 0; j < FTO_ARM_N; ++j) {
        const double dq = p->q_end[j] - p->q_start[j];
        dq2 += dq * dq;
        u += (q[j] - p->q_start[j]) * dq;
    }
    if (!(dq2 > 0.0)) return 0.0;
    u = clip01(u / dq2);
    for (i = 0; i < 60; ++i) {
        const double s = 0.5 * (lo + hi), pos = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        if (pos < u) lo = s; else hi = s;
    }
    return 0.5 * (lo + hi) * p->move_time;
}

/* The reference of sample k of plant s (its reflex decides): the quintic at t_k, the held pose, or the
 * quintic run backwards from where it was when the reflex began. */
static void reference(const fto_plant *s, double t, double q_ref[2], double qd_ref[2])
{
    const fto_plant_params *p = &s->par;
    if (s->reflex == FTO_REFLEX_STOP) {
        q_ref[0] = s->q_hold[0];
        q_ref[1] = s->q_hold[1];
        qd_ref[0] = qd_ref[1] = 0.0;
    } else if (s->reflex == FTO_REFLEX_RETRACT) {
        const double back = s->path_back - (double)(s->k - s->k_reflex) * p->dt;
        quintic(p, back, (back > 0.0 && back < p->move_time) ? -1.0 : 0.0, q_ref, qd_ref);
    } else {
        quintic(p, t, 1.0, q_ref, qd_ref);
    }
}

double fto_plant_gauss(fto_plant *s)
{
    return s == NULL ? NAN : fto_rng_gauss(&s->rng);
}

/* The next noise deviate: from the caller's row (advancing *dev) or from the generator. */
static double deviate(fto_plant *s, const double **dev)
{
    if (*dev != NULL) return *(*dev)++;
    return fto_plant_gauss(s);
}

/* Measure, control and record sample k (the state x is that at t_k); noise from dev (NULL: the generator). */
static void sample(fto_plant *s, const double *dev)
{
    const fto_plant_params *p = &s->par;
    fto_plant_out *o = &s->out;
    const double t = (double)s->k * p->dt;
    const double sd_q = sqrt(p->q_var), sd_qd = sqrt(p->qd_var), sd_tau = sqrt(p->tau_var);
    double q_ref[2], qd_ref[2], e[2], G[2];
    int j;
    o->t = t;
    for (j = 0; j < FTO_ARM_N; ++j) {
        o->q[j] = s->x[j];
        o->qd[j] = s->x[2 + j];
    }
    for (j = 0; j < FTO_ARM_N; ++j) o->q_m[j] = sd_q > 0.0 ? o->q[j] + sd_q * deviate(s, &dev) : o->q[j];
    for (j = 0; j < FTO_ARM_N; ++j) {
        if (!p->velocity_sensor)
            o->qd_m[j] = (s->k == 0) ? 0.0 : (o->q_m[j] - s->q_m_prev[j]) / p->dt;
        else
            o->qd_m[j] = sd_qd > 0.0 ? o->qd[j] + sd_qd * deviate(s, &dev) : o->qd[j];
    }
    for (j = 0; j < FTO_ARM_N; ++j) s->q_m_prev[j] = o->q_m[j];
    if (s->reflex == FTO_REFLEX_STOP && s->k == s->k_reflex) {
        s->q_hold[0] = o->q_m[0];
        s->q_hold[1] = o->q_m[1];
    }
    if (s->reflex == FTO_REFLEX_RETRACT && s->k == s->k_reflex) s->path_back = path_time_of(p, o->q_m);
    reference(s, t, q_ref, qd_ref);
    fto_arm_gravity(&p->arm, o->q_m, G);
    for (j = 0; j < FTO_ARM_N; ++j) {
        e[j] = q_ref[j] - o->q_m[j];
        o->tau[j] = p->kp[j] * e[j] + p->kd[j] * (qd_ref[j] - o->qd_m[j]) + p->ki[j] * s->integral[j];
        s->integral[j] = s->integral[j] + e[j] * p->dt;
        if (p->gravity_compensation) o->tau[j] = o->tau[j] + G[j];
    }
    for (j = 0; j < FTO_ARM_N; ++j) o->tau_m[j] = sd_tau > 0.0 ? o->tau[j] + sd_tau * deviate(s, &dev) : o->tau[j];
    fto_plant_disturbance(p, t, o->q, o->qd, o->tau_d);
}

int fto_plant_init(fto_plant *s, const fto_plant_params *p, char *msg, size_t msg_len)
{
    return fto_plant_init_dev(s, p, NULL, msg, msg_len);
}

int fto_plant_init_dev(fto_plant *s, const fto_plant_params *p, const double *dev, char *msg, size_t msg_len)
{
    int rc, j;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_init: state is NULL");
    if ((rc = fto_plant_check(p, msg, msg_len)) != FTO_OK) return rc;
    memset(s, 0, sizeof *s);
    s->par = *p;
    fto_rng_seed(&s->rng, p->seed);
    for (j = 0; j < FTO_ARM_N; ++j) {
        s->x[j] = p->q_start[j];
        s->x[2 + j] = 0.0;
    }
    sample(s, dev);
    return FTO_OK;
}

/* ẋ = f(t, x) of the plant with the commanded torque tau held. */
static void plant_f(const fto_plant_params *p, double t, const double x[4], const double tau[2], double dx[4])
{
    double td[2], tt[2], qdd[2];
    fto_plant_disturbance(p, t, x, x + 2, td);
    tt[0] = tau[0] + td[0];
    tt[1] = tau[1] + td[1];
    fto_arm_forward_dynamics(&p->arm, x, x + 2, tt, qdd);
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = qdd[0];
    dx[3] = qdd[1];
}

static void rk4(const fto_plant_params *p, double t, double x[4], double h, const double tau[2])
{
    double k1[4], k2[4], k3[4], k4[4], xs[4];
    int i;
    plant_f(p, t, x, tau, k1);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + h / 2 * k1[i];
    plant_f(p, t + h / 2, xs, tau, k2);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + h / 2 * k2[i];
    plant_f(p, t + h / 2, xs, tau, k3);
    for (i = 0; i < 4; ++i) xs[i] = x[i] + h * k3[i];
    plant_f(p, t + h, xs, tau, k4);
    for (i = 0; i < 4; ++i) x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
}

static int finite_n(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int out_finite(const fto_plant_out *o)
{
    return isfinite(o->t) && finite_n(o->q, 2) && finite_n(o->qd, 2) && finite_n(o->tau, 2) &&
           finite_n(o->tau_d, 2) && finite_n(o->q_m, 2) && finite_n(o->qd_m, 2) && finite_n(o->tau_m, 2);
}

int fto_plant_advance(fto_plant *s, char *msg, size_t msg_len)
{
    return fto_plant_advance_dev(s, NULL, msg, msg_len);
}

int fto_plant_advance_dev(fto_plant *s, const double *dev, char *msg, size_t msg_len)
{
    double t, hs;
    int j;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_advance: state is NULL");
    t = (double)s->k * s->par.dt;
    hs = s->par.dt / s->par.substeps;
    for (j = 0; j < s->par.substeps; ++j) rk4(&s->par, t + j * hs, s->x, hs, s->out.tau);
    for (j = 0; j < 4; ++j)
        if (!isfinite(s->x[j]))
            return fto_fail(msg, msg_len, FTO_ERR_DIVERGED,
                        "fto_plant: the plant diverged at t=%.4f s; lower dt or the gains", t);
    s->k++;
    sample(s, dev);
    if (!out_finite(&s->out))
        return fto_fail(msg, msg_len, FTO_ERR_DIVERGED,
                    "fto_plant: the plant's outputs are not finite at t=%.4f s; lower dt or the gains", s->out.t);
    return FTO_OK;
}

/* ------------------------------------------------------------------ plant: checks from outside */
/* Compare one field; on a difference return its name. */
#define SAME(x)                                                                                              \
    do {                                                                                                     \
        if (!(a->x == b->x)) return #x;                                                                      \
    } while (0)
const char *fto_plant_params_diff(const fto_plant_params *a, const fto_plant_params *b)
{
    int j, i;
    if (a == NULL || b == NULL) return "(NULL)";
    SAME(arm.l1); SAME(arm.l2); SAME(arm.m1); SAME(arm.m2); SAME(arm.g0);
    SAME(dt); SAME(substeps); SAME(move_time); SAME(gravity_compensation);
    SAME(q_var); SAME(qd_var); SAME(tau_var); SAME(velocity_sensor); SAME(seed);
    for (j = 0; j < FTO_ARM_N; ++j) {
        SAME(arm.Fc[j]); SAME(arm.Fv[j]); SAME(q_start[j]); SAME(q_end[j]);
        SAME(kp[j]); SAME(kd[j]); SAME(ki[j]);
    }
    SAME(n_profiles);
    if (a->n_profiles < 0 || a->n_profiles > FTO_ARM_MAX_PROFILES) return "n_profiles";
    for (i = 0; i < a->n_profiles; ++i) {
        SAME(profiles[i].kind); SAME(profiles[i].joint); SAME(profiles[i].amplitude); SAME(profiles[i].start);
        SAME(profiles[i].end); SAME(profiles[i].freq); SAME(profiles[i].drop);
    }
    return NULL;
}
#undef SAME

int fto_plant_check_state(const fto_plant *s, char *msg, size_t msg_len)
{
    int rc;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_check_state: state is NULL");
    if ((rc = fto_plant_check(&s->par, msg, msg_len)) != FTO_OK) return rc;
    if (s->par.gravity_compensation != 0 && s->par.gravity_compensation != 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: gravity_compensation = %d is not 0 or 1",
                    s->par.gravity_compensation);
    if (s->par.velocity_sensor != 0 && s->par.velocity_sensor != 1)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant: velocity_sensor = %d is not 0 or 1",
                    s->par.velocity_sensor);
    if (s->reflex < FTO_REFLEX_NONE || s->reflex > FTO_REFLEX_RETRACT)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant: reflex = %d is not 0, 1 or 2", s->reflex);
    if (s->reflex != FTO_REFLEX_NONE
            ? !(s->k_reflex >= 1 && s->k_reflex <= s->k + 1 && finite_n(s->q_hold, 2) && s->path_back >= 0.0 &&
                s->path_back <= s->par.move_time)
            : (s->k_reflex != 0 || s->q_hold[0] != 0.0 || s->q_hold[1] != 0.0 || s->path_back != 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant: reflex sample %llu or held pose inconsistent "
                        "with reflex %d at sample %llu", s->k_reflex, s->reflex, s->k);
    if ((double)s->k >= 9007199254740992.0)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant: sample counter k = %llu is beyond 2^53", s->k);
    if (!(finite_n(s->x, 4) && finite_n(s->integral, 2) && finite_n(s->q_m_prev, 2)))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant: state or integral values not finite");
    if (!fto_rng_usable(&s->rng))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant: the noise generator state is unusable (all zero, "
                        "spare_valid %d not 0 or 1, or a spare deviate not finite)", s->rng.spare_valid);
    if (!out_finite(&s->out) || s->out.t != (double)s->k * s->par.dt)
        return fto_fail(msg, msg_len, FTO_ERR_STATE,
                    "fto_plant: outputs of sample %llu not finite or not at t = k*dt (t = %g s)", s->k, s->out.t);
    return FTO_OK;
}

static void put2(double *dst, size_t k, const double v[2])
{
    if (dst != NULL) {
        dst[2 * k] = v[0];
        dst[2 * k + 1] = v[1];
    }
}

int fto_plant_simulate(const fto_plant_params *p, size_t steps, double *q, double *qd, double *tau,
                       double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg, size_t msg_len)
{
    return fto_plant_simulate_dev(p, steps, NULL, q, qd, tau, tau_d, q_m, qd_m, tau_m, msg, msg_len);
}

int fto_plant_simulate_dev(const fto_plant_params *p, size_t steps, const double *dev, double *q, double *qd,
                           double *tau, double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg,
                           size_t msg_len)
{
    fto_plant s;
    size_t k, m;
    int rc;
    if (p == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_simulate: parameters are NULL");
    m = (size_t)fto_plant_n_deviates(p);
    if ((rc = fto_plant_init_dev(&s, p, dev, msg, msg_len)) != FTO_OK) return rc;
    for (k = 0; k < steps; ++k) {
        if (k > 0 && (rc = fto_plant_advance_dev(&s, dev != NULL ? dev + k * m : NULL, msg, msg_len)) != FTO_OK)
            return rc;
        put2(q, k, s.out.q);
        put2(qd, k, s.out.qd);
        put2(tau, k, s.out.tau);
        put2(tau_d, k, s.out.tau_d);
        put2(q_m, k, s.out.q_m);
        put2(qd_m, k, s.out.qd_m);
        put2(tau_m, k, s.out.tau_m);
    }
    return FTO_OK;
}

size_t fto_plant_size(void) { return sizeof(fto_plant); }

int fto_plant_output(const fto_plant *s, fto_plant_out *out)
{
    if (s == NULL || out == NULL) return FTO_ERR_NULL;
    *out = s->out;
    return FTO_OK;
}

int fto_plant_n_deviates(const fto_plant_params *p)
{
    if (p == NULL) return 0;
    return FTO_ARM_N * ((p->q_var > 0.0) + (p->velocity_sensor && p->qd_var > 0.0) + (p->tau_var > 0.0));
}

int fto_plant_reflex(fto_plant *s, int reflex, char *msg, size_t msg_len)
{
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_plant_reflex: state is NULL");
    if (reflex != FTO_REFLEX_STOP && reflex != FTO_REFLEX_RETRACT)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_plant_reflex: reflex must be stop (1) or retract (2), "
                        "got %d", reflex);
    if (s->reflex != FTO_REFLEX_NONE)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_plant_reflex: a reflex is already active since sample "
                        "%llu", s->k_reflex);
    s->reflex = reflex;
    s->k_reflex = s->k + 1;
    return FTO_OK;
}
