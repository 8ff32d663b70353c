/*
 * fto_live.h — one C call per sample for a live listener: the robot terms of one sample and the stream step
 * of every observer on them (fto_fmi/pipeline.py StreamingEstimator), and the planar arm's terms of N samples
 * (so the batch and the per-sample paths of the 2-link arm compute the very same numbers).
 *
 * C99, no allocation, no globals, no I/O; every function checks its pointers and returns an fto_status
 * (fto_core.h) with a one-line message in `msg` (msg_len bytes, may be NULL / 0) on error.
 *
 * An fto_live is plain data the caller owns (fto_live_size() bytes; Python allocates it and never reads
 * its fields): it points at the robot (a tree robot fto_robot of fto_rbd.h, or the planar arm
 * fto_arm_params of fto_arm.h) and at the observer states (fto_state of fto_core.h), which the caller keeps
 * alive and may reset (fto_reset) between steps.
 *
 * Units: t s; x = [q (rad) | q̇ (rad/s) | effort (N·m, or the effort the robot's effort_gain scales)], 3n
 * doubles; out = the estimates τ̂_ext (N·m), n doubles per observer, observer after observer.
 */
#ifndef FTO_LIVE_H
#define FTO_LIVE_H

#include <stddef.h>

#include "fto_arm.h"
#include "fto_core.h"
#include "fto_rbd.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FTO_LIVE_MAX_OBSERVERS 8
/* fto_live.magic after fto_live_init: a context a foreign caller hands back is recognised as one */
#define FTO_LIVE_MAGIC 0x46544f4cu

typedef struct {
    unsigned magic;                /* FTO_LIVE_MAGIC once initialised */
    const fto_robot *robot;        /* the tree robot, or NULL */
    const fto_arm_params *arm;     /* the planar 2-link arm, or NULL (exactly one of the two is set) */
    int n;                         /* joints */
    int families;                  /* FTO_RBD_MOMENTUM | FTO_RBD_VELOCITY: the terms the observers read */
    int n_obs;
    fto_state *obs[FTO_LIVE_MAX_OBSERVERS];
    int failed;                    /* after an error: -2 input, -1 terms, k >= 0 observer k */
    const double *x;               /* fto_live_bind: the input buffer (3n), */
    double *out;                   /* the output buffer (n_obs * n), */
    char *msg;                     /* the message buffer */
    size_t msg_len;
    fto_terms_buf terms;           /* the last sample's terms */
} fto_live;

size_t fto_live_size(void);        /* sizeof(fto_live), bytes */

/* Point `lv` at a robot: `robot` (prepared, see fto_robot_prepare) or `arm` (checked), not both; no
 * observers yet. */
int fto_live_init(fto_live *lv, const fto_robot *robot, const fto_arm_params *arm, char *msg, size_t msg_len);

/* Append an observer (initialised by fto_init, for the robot's n joints); its family joins `families`. */
int fto_live_add(fto_live *lv, fto_state *s, char *msg, size_t msg_len);

/* One sample: checks x finite, computes the terms the observers need, steps every observer
 * (fto_stream_step). On error `failed` says where (fto_live_failed). */
int fto_live_step(fto_live *lv, double t, const double *x, double *out, char *msg, size_t msg_len);

/* fto_live_step with the sample's rows apart: q, qd, tau (n doubles each); the same numbers, bit for bit. */
int fto_live_step3(fto_live *lv, double t, const double *q, const double *qd, const double *tau, double *out,
                   char *msg, size_t msg_len);

/* Bind fixed input/output/message buffers for fto_live_run (the caller keeps them alive). */
int fto_live_bind(fto_live *lv, const double *x, double *out, char *msg, size_t msg_len);

/* fto_live_step on the bound buffers: the cheapest call from a foreign-function interface (two arguments). */
int fto_live_run(fto_live *lv, double t);

/* Where the last fto_live_step failed: -2 the sample (not finite), -1 the terms (e.g. M not positive
 * definite), k >= 0 observer k. */
int fto_live_failed(const fto_live *lv);

/* The planar arm's observer terms of N samples (inputs [N*2]; outputs p, tau_p, tau_a [N*2], M, Minv
 * [N*4], any may be NULL): sample k equals fto_arm_terms of sample k, bit for bit. On error *n_done (may be
 * NULL) is the number of samples finished. */
int fto_arm_series(const fto_arm_params *a, size_t N, const double *q, const double *qd, const double *tau,
                   double *p, double *tau_p, double *tau_a, double *M, double *Minv, size_t *n_done, char *msg,
                   size_t msg_len);

#ifdef __cplusplus
}
#endif

#endif /* FTO_LIVE_H */
