/*
 * fto_arm.h — the paper's planar 2-link arm in C: rigid-body terms for the observer core, and the
 * TwoLinkArm plant (RK4, quintic reference, PID, step/ramp/sine/impulse disturbances, seeded noise).
 *
 * Mirrors fto_fmi/robots/planar2.py (terms) and fto_fmi/sim/{arm,controller,trajectory}.py (the Python
 * plant, kept as the test oracle); fed the same noise deviates (fto_plant_*_dev) it agrees with
 * `scenario.run_python(seed)` to 1e-9, and `Scenario.run` is this plant (fto_fmi/sim/c_plant.py). The
 * disturbance profiles' maths lives here only (fto_profiles_eval; Python evaluates it through ctypes).
 * C99, no allocation, no globals. Units: m, kg, m/s², rad, rad/s, N·m, s.
 *
 * Arm: M = [[θ1+2θ2c2, θ3+θ2c2], [θ3+θ2c2, θ3]], C = −θ2 s2 [[q̇2, q̇1+q̇2], [−q̇1, 0]],
 * G = [θ4c1 + θ5c12, θ5c12], τ_f = Fc sgn(q̇) + Fv q̇ (angles from the horizontal).
 *
 * Plant, per sample k (t_k = k·dt from the integer counter k):
 *   measure q_m = q + n_q; q̇_m = (q_m − q_m,prev)/dt (0 at k = 0) or q̇ + n_q̇ ("sensor" mode);
 *   τ_k = Kp e + Kd ė + Ki I (+ G(q_m)), then I += e·dt; τ_m = τ_k + n_τ; τ_d(t_k, q, q̇) is the truth;
 *   integrate [t_k, t_k + dt] in `substeps` RK4 steps, τ_k held, τ_d evaluated at the stage times.
 *
 * API changes (announce additions here; existing signatures stay):
 *   v1  initial API.
 *   v1  additions: fto_plant_params_diff, fto_plant_check_state (validation of a restored plant);
 *       fto_plant_advance also fails (FTO_ERR_DIVERGED) when a sample's outputs are not finite.
 *   v2  additions: FTO_PROFILE_CONTACT (a soft joint-space obstacle); noise deviates supplied by the caller
 *       (fto_plant_n_deviates, fto_plant_init_dev, fto_plant_advance_dev, fto_plant_simulate_dev); the
 *       reflexes stop and retract (fto_plant_reflex; fields appended to fto_plant); fto_profiles_eval (the
 *       profiles' maths for any number of joints, the one implementation Python evaluates too);
 *       fto_half_sine; fto_plant_size, fto_plant_output. The paper's values come from the generated
 *       fto_scenario_paper.h (tools/gen_scenario_c.py, from fto_fmi/sim/scenarios.py).
 */
#ifndef FTO_ARM_H
#define FTO_ARM_H

#include <stddef.h>

#include "fto_core.h"
#include "fto_rng.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FTO_ARM_N 2
#define FTO_ARM_MAX_PROFILES 8

typedef struct {
    double l1, l2;   /* link lengths, m (> 0) */
    double m1, m2;   /* point masses, kg (> 0) */
    double g0;       /* gravity, m/s² (>= 0) */
    double Fc[FTO_ARM_N]; /* Coulomb friction, N·m (>= 0) */
    double Fv[FTO_ARM_N]; /* viscous friction, N·m·s/rad (>= 0) */
} fto_arm_params;

/* The paper's arm: l1 = 0.5, l2 = 0.25, m1 = 0.5, m2 = 0.25, g0 = 9.81, no friction. */
void fto_arm_params_default(fto_arm_params *a);
int fto_arm_check(const fto_arm_params *a, char *msg, size_t msg_len);

/* θ1 … θ5 (kg·m², kg·m², kg·m², N·m, N·m). */
void fto_arm_theta(const fto_arm_params *a, double th[5]);
void fto_arm_mass(const fto_arm_params *a, const double q[2], double M[4]);          /* kg·m² */
void fto_arm_coriolis(const fto_arm_params *a, const double q[2], const double qd[2], double C[4]);
void fto_arm_gravity(const fto_arm_params *a, const double q[2], double G[2]);       /* N·m */
void fto_arm_friction(const fto_arm_params *a, const double qd[2], double tf[2]);    /* N·m */
/* q̈ = M⁻¹(τ − Cq̇ − G − τ_f) for the total joint torque τ (include τ_d), rad/s². */
void fto_arm_forward_dynamics(const fto_arm_params *a, const double q[2], const double qd[2],
                              const double tau[2], double qdd[2]);

/* The observer core's terms of one sample from (q, q̇, τ): p, τ_p, q, q̇, τ_a, M, M⁻¹ (n = 2).
 * Returns FTO_ERR_INPUT (message) for non-finite inputs. */
int fto_arm_terms(const fto_arm_params *a, const double q[2], const double qd[2], const double tau[2],
                  fto_terms_buf *out, char *msg, size_t msg_len);
/* The momentum family's terms of one sample only, p = M q̇ and tau_p (N·m), by fto_arm_terms' operations
 * (the same numbers, without the velocity family's tau_a, M and M⁻¹); the same checks and errors. */
int fto_arm_momentum_terms(const fto_arm_params *a, const double q[2], const double qd[2], const double tau[2],
                           double p[2], double tau_p[2], char *msg, size_t msg_len);

/* ---- plant ---- */
typedef enum {
    FTO_PROFILE_NONE = 0,
    FTO_PROFILE_STEP = 1,      /* amplitude on start <= t < end */
    FTO_PROFILE_RAMP = 2,      /* 0 → amplitude over [start, end], then held (0 if drop) */
    FTO_PROFILE_SINE = 3,      /* amplitude sin(2π freq (t − start)) on start <= t < end */
    FTO_PROFILE_IMPULSE = 4,   /* half sine of peak `amplitude`, width `freq` s, from `start` */
    FTO_PROFILE_CONTACT = 5    /* soft obstacle met by joint `joint` at `start` rad: stiffness `amplitude`
                                * (N·m/rad, > 0), damping `freq` (N·m·s/rad, >= 0); `drop` 0: the obstacle
                                * lies at q > start, 1: at q < start. Penetration d = q − start (or start − q);
                                * while d > 0 it pushes back with max(0, k d + c ḋ) N·m, else 0 */
} fto_profile_kind;

typedef struct {
    int kind;          /* fto_profile_kind */
    int joint;         /* 0 or 1 */
    double amplitude;  /* N·m */
    double start, end; /* s (end may be +INFINITY for step/sine) */
    double freq;       /* Hz for SINE; width (s) for IMPULSE */
    int drop;          /* RAMP: back to 0 at t >= end */
} fto_profile;

typedef struct {
    fto_arm_params arm;
    double dt;          /* sample time, s (> 0) */
    int substeps;       /* RK4 steps per sample (>= 1) */
    double q_start[2], q_end[2]; /* rad; the plant starts at rest at q_start */
    double move_time;   /* quintic duration, s (> 0); the reference then holds q_end */
    double kp[2], kd[2], ki[2];  /* PID gains: N·m/rad, N·m·s/rad, N·m/(rad·s) */
    int gravity_compensation;    /* add G(q_m) to the PID torque */
    int n_profiles;
    fto_profile profiles[FTO_ARM_MAX_PROFILES];
    double q_var, qd_var, tau_var; /* noise variances: rad², (rad/s)², (N·m)² (>= 0) */
    int velocity_sensor;           /* 0: backward difference of q_m; 1: q̇ + noise(qd_var) */
    unsigned long long seed;       /* noise seed */
} fto_plant_params;

/* The paper scenario, its values from fto_scenario_paper.h (generated from fto_fmi/sim/scenarios.py by
 * tools/gen_scenario_c.py): arm, 1 ms, 2 RK4 sub-steps, quintic [0, π/4] → [π/3, π/2] in 2 s, PID from
 * bandwidth 20 rad/s, step 5.5 N·m on joint 1 in [1, 1.8) s, ramp 0 → 14 N·m on joint 2 over [0.8, 1.6] s,
 * noise q_var = 7.56e-10/√10, tau_var = 0.01, seed 0. */
void fto_plant_params_paper(fto_plant_params *p);
/* PID gains Kp = w² M_ii(q_ref), Kd = 2w M_ii, Ki = w³/10 M_ii (w rad/s). */
void fto_plant_pid_from_bandwidth(fto_plant_params *p, const double q_ref[2], double w);
int fto_plant_check(const fto_plant_params *p, char *msg, size_t msg_len);

/* Outputs of one sample k. */
typedef struct {
    double t;                  /* k·dt, s */
    double q[2], qd[2];        /* true state */
    double tau[2];             /* commanded torque, N·m */
    double tau_d[2];           /* true external torque, N·m */
    double q_m[2], qd_m[2], tau_m[2]; /* measured */
} fto_plant_out;

typedef struct {
    fto_plant_params par;
    unsigned long long k;      /* sample counter */
    double x[4];               /* q1 q2 qd1 qd2 (true) */
    double integral[2];        /* PID ∫e dt, rad·s */
    double q_m_prev[2];
    fto_rng rng;               /* the measurement noise generator (fto_rng.h) */
    fto_plant_out out;         /* outputs of sample k */
    /* v2: the reflex (fto_plant_reflex); all zero while the arm follows its path */
    int reflex;                   /* fto_reflex */
    unsigned long long k_reflex;  /* first sample computed under the reflex */
    double q_hold[2];             /* stop: the measured pose at sample k_reflex, rad */
    double path_back;             /* retract: path time (s) of the point of the path nearest that pose */
} fto_plant;

typedef enum {
    FTO_REFLEX_NONE = 0,    /* follow the quintic */
    FTO_REFLEX_STOP = 1,    /* hold the pose measured at the reflex's first sample (reference velocity 0) */
    FTO_REFLEX_RETRACT = 2  /* from the path's point nearest the pose measured at the reflex's first sample,
                             * run the quintic backwards (reversed time law) to q_start */
} fto_reflex;

/* Check, then start at rest at q_start and compute sample 0 (outputs in s->out). */
int fto_plant_init(fto_plant *s, const fto_plant_params *p, char *msg, size_t msg_len);
/* Integrate over [t_k, t_k + dt], then compute sample k + 1. FTO_ERR_DIVERGED if the state blows up. */
int fto_plant_advance(fto_plant *s, char *msg, size_t msg_len);
/* τ_d(t, q, q̇) of the profiles, N·m. */
void fto_plant_disturbance(const fto_plant_params *p, double t, const double q[2], const double qd[2],
                           double tau_d[2]);
/* Batch: `steps` samples (k = 0 … steps−1) into arrays of [steps*2] (any may be NULL). */
int fto_plant_simulate(const fto_plant_params *p, size_t steps, double *q, double *qd, double *tau,
                       double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg, size_t msg_len);

/* ---- v2 ---- */
/* sizeof(fto_plant), for callers that hold the plant as opaque memory. */
size_t fto_plant_size(void);
/* Copy the outputs of the current sample. */
int fto_plant_output(const fto_plant *s, fto_plant_out *out);
/* Standard normal deviates one sample draws, in this order: q noise per joint (if q_var > 0), q̇ noise per
 * joint (velocity sensor with qd_var > 0), τ noise per joint (if tau_var > 0); 0 … 6. */
int fto_plant_n_deviates(const fto_plant_params *p);
/* As fto_plant_init / fto_plant_advance, but the new sample's noise uses the fto_plant_n_deviates(p)
 * standard normal deviates at `dev` instead of the plant's generator (dev NULL: the generator). */
int fto_plant_init_dev(fto_plant *s, const fto_plant_params *p, const double *dev, char *msg, size_t msg_len);
int fto_plant_advance_dev(fto_plant *s, const double *dev, char *msg, size_t msg_len);
/* Batch with deviates: row k of `dev` ([steps * fto_plant_n_deviates(p)]) is sample k's (NULL: generator). */
int fto_plant_simulate_dev(const fto_plant_params *p, size_t steps, const double *dev, double *q, double *qd,
                           double *tau, double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg,
                           size_t msg_len);
/* Start a reflex (fto_reflex) from the next sample on: the current sample's outputs (already sent) stay, its
 * torque is held over the coming interval, and sample k + 1 is the first computed under the reflex. A second
 * reflex while one is active is refused (FTO_ERR_STATE); FTO_REFLEX_NONE is refused too (FTO_ERR_PARAM). */
int fto_plant_reflex(fto_plant *s, int reflex, char *msg, size_t msg_len);
/* Unit half-sine pulse: sin(π (t − onset)/width) for onset <= t < onset + width, else 0 (width > 0 s). */
double fto_half_sine(double t, double onset, double width);
/* τ_d of `n_profiles` profiles on an arm of `n_joints` joints at `rows` instants: t [rows] s, q and qd
 * [rows * n_joints] (rad, rad/s; NULL is allowed when no profile is a contact), tau_d [rows * n_joints] N·m
 * (overwritten). Profiles on a joint >= n_joints are refused (FTO_ERR_PARAM). */
int fto_profiles_eval(const fto_profile *profiles, int n_profiles, int n_joints, size_t rows, const double *t,
                      const double *q, const double *qd, double *tau_d, char *msg, size_t msg_len);

/* Standard normal deviates from the plant's seeded generator (for tests of the RNG); NaN from a generator
 * state that yields no deviate (all zero), which the plant reports as diverged. */
double fto_plant_gauss(fto_plant *s);

/* NULL if every field of a and b is equal (profiles up to n_profiles), else the first differing field's name. */
const char *fto_plant_params_diff(const fto_plant_params *a, const fto_plant_params *b);
/* Check a plant state from outside (a restored FMU state): parameters as fto_plant_check, sample counter
 * below 2^53, state, integral, outputs finite, out.t = k·dt, a generator state that is not all zero. */
int fto_plant_check_state(const fto_plant *s, char *msg, size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* FTO_ARM_H */
