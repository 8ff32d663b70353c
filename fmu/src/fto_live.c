/* fto_live.c — see fto_live.h. */
#include "fto_live.h"

#include <math.h>
#include <string.h>

size_t fto_live_size(void) { return sizeof(fto_live); }

int fto_live_init(fto_live *lv, const fto_robot *robot, const fto_arm_params *arm, char *msg, size_t msg_len)
{
    int rc;
    if (lv == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_live_init: NULL argument");
    if ((robot == NULL) == (arm == NULL))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_live_init: give exactly one of robot and arm");
    memset(lv, 0, sizeof *lv);
    if (robot != NULL) {
        if (!robot->prepared)
            return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_live_init: robot tables not prepared");
        lv->n = robot->n;
    } else {
        rc = fto_arm_check(arm, msg, msg_len);
        if (rc != FTO_OK)
            return rc;
        lv->n = FTO_ARM_N;
    }
    lv->magic = FTO_LIVE_MAGIC;
    lv->robot = robot;
    lv->arm = arm;
    lv->failed = -1;
    return FTO_OK;
}

int fto_live_add(fto_live *lv, fto_state *s, char *msg, size_t msg_len)
{
    int family;
    if (lv == NULL || s == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_live_add: NULL argument");
    if (lv->n_obs >= FTO_LIVE_MAX_OBSERVERS)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_live_add: at most %d observers",
                        FTO_LIVE_MAX_OBSERVERS);
    if (s->par.n != lv->n)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_live_add: observer for %d joints, robot has %d",
                        s->par.n, lv->n);
    family = fto_kind_family(s->par.kind);
    if (family < 0)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_live_add: observer state not initialised");
    lv->families |= family == FTO_FAMILY_MOMENTUM ? FTO_RBD_MOMENTUM : FTO_RBD_VELOCITY;
    lv->obs[lv->n_obs++] = s;
    return FTO_OK;
}

int fto_live_failed(const fto_live *lv) { return lv == NULL ? -1 : lv->failed; }

int fto_live_step(fto_live *lv, double t, const double *x, double *out, char *msg, size_t msg_len)
{
    if (lv == NULL || x == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_live_step: NULL argument");
    return fto_live_step3(lv, t, x, x + lv->n, x + 2 * lv->n, out, msg, msg_len);
}

int fto_live_step3(fto_live *lv, double t, const double *q, const double *qd, const double *tau, double *out,
                   char *msg, size_t msg_len)
{
    const double *row[3];
    fto_terms v;
    int i, j, k, n, rc;
    if (lv == NULL || q == NULL || qd == NULL || tau == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_live_step: NULL argument");
    n = lv->n;
    lv->failed = -2;
    if (!isfinite(t))
        return fto_fail(msg, msg_len, FTO_ERR_INPUT, "sample time is not finite");
    row[0] = q;
    row[1] = qd;
    row[2] = tau;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < n; ++j)
            if (!isfinite(row[i][j]))
                return fto_fail(msg, msg_len, FTO_ERR_INPUT, "joint %d %s is not finite", j + 1,
                                i == 0 ? "q" : (i == 1 ? "qd" : "tau"));
    lv->failed = -1;
    if (lv->arm != NULL)
        rc = fto_arm_terms(lv->arm, q, qd, tau, &lv->terms, msg, msg_len);
    else
        rc = fto_rbd_terms(lv->robot, q, qd, tau, lv->families, &lv->terms, msg, msg_len);
    if (rc != FTO_OK)
        return rc;
    v.p = lv->terms.p;
    v.tau_p = lv->terms.tau_p;
    v.q = lv->terms.q;
    v.qd = lv->terms.qd;
    v.tau_a = lv->terms.tau_a;
    v.M = lv->terms.M;
    v.Minv = lv->terms.Minv;
    for (k = 0; k < lv->n_obs; ++k) {
        rc = fto_stream_step(lv->obs[k], t, &v, out + (size_t)k * (size_t)n, msg, msg_len);
        if (rc != FTO_OK) {
            lv->failed = k;
            return rc;
        }
    }
    return FTO_OK;
}

int fto_live_bind(fto_live *lv, const double *x, double *out, char *msg, size_t msg_len)
{
    if (lv == NULL || x == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_live_bind: NULL argument");
    lv->x = x;
    lv->out = out;
    lv->msg = msg;
    lv->msg_len = msg_len;
    return FTO_OK;
}

int fto_live_run(fto_live *lv, double t)
{
    if (lv == NULL)
        return FTO_ERR_NULL;
    if (lv->x == NULL || lv->out == NULL)
        return fto_fail(lv->msg, lv->msg_len, FTO_ERR_STATE, "fto_live_run: no buffers bound (fto_live_bind)");
    return fto_live_step(lv, t, lv->x, lv->out, lv->msg, lv->msg_len);
}

int fto_arm_series(const fto_arm_params *a, size_t N, const double *q, const double *qd, const double *tau,
                   double *p, double *tau_p, double *tau_a, double *M, double *Minv, size_t *n_done, char *msg,
                   size_t msg_len)
{
    fto_terms_buf b;
    size_t k;
    int j, rc;
    if (n_done != NULL)
        *n_done = 0;
    if (a == NULL || (N > 0 && (q == NULL || qd == NULL || tau == NULL)))
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_arm_series: NULL argument");
    if (p != NULL && tau_p != NULL && tau_a == NULL && M == NULL && Minv == NULL) { /* the momentum family only */
        for (k = 0; k < N; ++k) {
            rc = fto_arm_momentum_terms(a, q + 2 * k, qd + 2 * k, tau + 2 * k, p + 2 * k, tau_p + 2 * k, msg,
                                        msg_len);
            if (rc != FTO_OK)
                return rc;
            if (n_done != NULL)
                *n_done = k + 1;
        }
        return FTO_OK;
    }
    for (k = 0; k < N; ++k) {
        rc = fto_arm_terms(a, q + 2 * k, qd + 2 * k, tau + 2 * k, &b, msg, msg_len);
        if (rc != FTO_OK)
            return rc;
        for (j = 0; j < FTO_ARM_N; ++j) {
            if (p != NULL) p[2 * k + j] = b.p[j];
            if (tau_p != NULL) tau_p[2 * k + j] = b.tau_p[j];
            if (tau_a != NULL) tau_a[2 * k + j] = b.tau_a[j];
        }
        for (j = 0; j < 4; ++j) {
            if (M != NULL) M[4 * k + j] = b.M[j];
            if (Minv != NULL) Minv[4 * k + j] = b.Minv[j];
        }
        if (n_done != NULL)
            *n_done = k + 1;
    }
    return FTO_OK;
}
