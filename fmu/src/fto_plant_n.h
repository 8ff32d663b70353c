/*
 * fto_plant_n.h — the n-joint plant of any URDF robot (fto_rbd.h tables): the Arm_<robot> FMU's model and
 * the simulator of fto_fmi/sim/nlink.py. The n-DOF twin of the TwoLinkArm plant (fto_arm.h).
 *
 * Per sample k (t_k = k·dt from the integer counter k), as fto_fmi/sim/arm.py:
 *   measure q_m = q + n_q; q̇_m = (q_m − q_m,prev)/dt (0 at k = 0), or q̇ + n_q̇ with the velocity sensor;
 *   control (on the measured state, reference a quintic q_start → q_end over move_time, then held):
 *     computed torque  τ = M(q_m)(q̈_ff + w²e + 2ζw ė) + C(q_m, q̇_m)q̇_m + G(q_m) + τ_f(q̇_m),
 *                      q̈_ff = (q̇_ref,k − q̇_ref,k−1)/dt (0 at k = 0);
 *     PID              τ = Kp e + Kd ė + Ki I (+ G(q_m)), then I += e·dt;
 *   τ_m = τ + n_τ; the truth τ_d(t_k, q, q̇) of the disturbances below;
 *   integrate [t_k, t_k + dt] in `substeps` RK4 steps of q̈ = M⁻¹(τ + τ_d − Cq̇ − G − τ_f), τ held, τ_d at
 *   the stage times and states.
 * Disturbances: joint-torque profiles (fto_profile of fto_arm.h: step, ramp, sine, half-sine impulse), and
 * forces on points of links acting as J(q)ᵀ F(t) (J the point's linear Jacobian): a collision is a force
 * with a half-sine impulse shape, a payload its weight m·g with a step shape (quasi-static, as
 * fto_fmi/sim/nlink.py's LinkPayload). Noise: fto_rng.h (seeded; the TwoLinkArm's generator).
 *
 * C99, no allocation, no globals. Units: rad (m for prismatic joints), rad/s, N·m, N, m, kg, s.
 */
#ifndef FTO_PLANT_N_H
#define FTO_PLANT_N_H

#include <stddef.h>

#include "fto_arm.h"
#include "fto_core.h"
#include "fto_rbd.h"
#include "fto_rng.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FTO_PLANT_N_MAX_PROFILES 8
#define FTO_PLANT_N_MAX_FORCES 4

typedef enum {
    FTO_CONTROL_COMPUTED_TORQUE = 0,
    FTO_CONTROL_PID = 1
} fto_control_kind;

/* A force on a point of a link: τ_d = J(q)ᵀ (shape(t) · force). */
typedef struct {
    int body;          /* the joint (0-based) whose body carries the link */
    double rot[9];     /* the link frame's rotation in the body frame, row-major */
    double trans[3];   /* the link frame's origin in the body frame, m */
    double point[3];   /* point of application in the link frame, m */
    double force[3];   /* world axes, N: a collision's peak, a payload's weight m·g */
    fto_profile shape; /* time shape, amplitude 1 (joint ignored): IMPULSE (onset start, width freq s) or
                        * STEP ([start, end)) */
} fto_link_force;

typedef struct {
    fto_robot robot;   /* the robot's tables, prepared (fto_robot_prepare) */
    double dt;         /* sample time, s (> 0) */
    int substeps;      /* RK4 steps per sample (1 … 1000) */
    double q_start[FTO_RBD_MAX_JOINTS], q_end[FTO_RBD_MAX_JOINTS]; /* rad; starts at rest at q_start */
    double move_time;  /* quintic duration, s (> 0) */
    int control;       /* fto_control_kind */
    double bandwidth, zeta;   /* computed torque: w rad/s (> 0), damping ratio (>= 0) */
    double kp[FTO_RBD_MAX_JOINTS], kd[FTO_RBD_MAX_JOINTS], ki[FTO_RBD_MAX_JOINTS]; /* PID (>= 0) */
    int gravity_compensation; /* PID: add G(q_m) */
    int n_profiles;
    fto_profile profiles[FTO_PLANT_N_MAX_PROFILES]; /* joint torques, N·m (joint 0 … n−1) */
    int n_forces;
    fto_link_force forces[FTO_PLANT_N_MAX_FORCES];
    double q_var, qd_var, tau_var; /* noise variances: rad², (rad/s)², (N·m)² (>= 0) */
    int velocity_sensor;           /* 0: backward difference of q_m; 1: q̇ + noise(qd_var) */
    unsigned long long seed;       /* noise seed */
} fto_plant_n_params;

/* Defaults around a prepared robot (copied in): dt 1 ms, 2 sub-steps, at rest at q = 0 (q_end = q_start),
 * move_time 2 s, computed torque w = 25 rad/s, ζ = 1, PID gains 0, no disturbances, no noise, seed 0.
 * FTO_ERR_* if the robot does not check. */
int fto_plant_n_params_default(fto_plant_n_params *p, const fto_robot *robot, char *msg, size_t msg_len);
/* PID gains Kp = w² M_ii(q_ref), Kd = 2w M_ii, Ki = w³/10 M_ii (w rad/s, q_ref [n] rad). */
int fto_plant_n_pid_from_bandwidth(fto_plant_n_params *p, const double *q_ref, double w);
int fto_plant_n_check(const fto_plant_n_params *p, char *msg, size_t msg_len);

/* Outputs of one sample k (arrays [n] used of FTO_RBD_MAX_JOINTS). */
typedef struct {
    double t;                                                    /* k·dt, s */
    double q[FTO_RBD_MAX_JOINTS], qd[FTO_RBD_MAX_JOINTS];        /* true state */
    double tau[FTO_RBD_MAX_JOINTS];                              /* commanded torque, N·m */
    double tau_d[FTO_RBD_MAX_JOINTS];                            /* true external torque, N·m */
    double q_m[FTO_RBD_MAX_JOINTS], qd_m[FTO_RBD_MAX_JOINTS], tau_m[FTO_RBD_MAX_JOINTS]; /* measured */
} fto_plant_n_out;

typedef struct {
    fto_plant_n_params par;
    unsigned long long k;                  /* sample counter */
    double x[2 * FTO_RBD_MAX_JOINTS];      /* q (n values), then q̇ (n values), true */
    double integral[FTO_RBD_MAX_JOINTS];   /* PID ∫e dt, rad·s */
    double q_m_prev[FTO_RBD_MAX_JOINTS];
    double qd_ref_prev[FTO_RBD_MAX_JOINTS]; /* computed torque: the previous sample's reference velocity */
    fto_rng rng;
    fto_plant_n_out out;                   /* outputs of sample k */
} fto_plant_n;

/* sizeof(fto_plant_n), bytes (a caller that only holds the state, e.g. from a foreign-function interface). */
size_t fto_plant_n_size(void);
/* Sample k's time (s) and what the arm measured and the truth, into `row` [1 + 4n]: t, q_m, q̇_m, τ_m, τ_d. */
int fto_plant_n_measured(const fto_plant_n *s, double *row);
/* Check, then start at rest at q_start and compute sample 0 (outputs in s->out). */
int fto_plant_n_init(fto_plant_n *s, const fto_plant_n_params *p, char *msg, size_t msg_len);
/* Integrate over [t_k, t_k + dt], then compute sample k + 1. FTO_ERR_DIVERGED if the state blows up. */
int fto_plant_n_advance(fto_plant_n *s, char *msg, size_t msg_len);
/* τ_d(t, q, q̇) of the profiles and link forces, N·m ([n]). */
int fto_plant_n_disturbance(const fto_plant_n_params *p, double t, const double *q, const double *qd,
                            double *tau_d, char *msg, size_t msg_len);
/* Batch: `steps` samples (k = 0 … steps−1) into arrays [steps*n] (any may be NULL). */
int fto_plant_n_simulate(const fto_plant_n_params *p, size_t steps, double *q, double *qd, double *tau,
                         double *tau_d, double *q_m, double *qd_m, double *tau_m, char *msg, size_t msg_len);
/* NULL if every field of a and b holds the same bytes (the robot tables, the profiles up to n_profiles and
 * the forces up to n_forces included; padding ignored), else the first differing field's name. */
const char *fto_plant_n_params_diff(const fto_plant_n_params *a, const fto_plant_n_params *b);
/* Check a plant state from outside (a restored FMU state): parameters as fto_plant_n_check, sample counter
 * below 2^53, state, integral and outputs finite, out.t = k·dt, a usable generator. */
int fto_plant_n_check_state(const fto_plant_n *s, char *msg, size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* FTO_PLANT_N_H */
