/*
 * fto_rbd.c — rigid-body terms of a tree robot (see fto_rbd.h for the model, frames and units).
 *
 * Everything lives on the stack (arrays of FTO_RBD_MAX_JOINTS bodies): no allocation, no globals.
 */
#include "fto_rbd.h"

#include <math.h>
#include <string.h>

#define NJ FTO_RBD_MAX_JOINTS

/* ---------------------------------------------------------------- 3-vectors and 3×3 matrices */
static inline void cross3(const double a[3], const double b[3], double out[3])
{
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

static inline double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* out = A x */
static inline void mv3(const double A[9], const double x[3], double out[3])
{
    double y0 = A[0] * x[0] + A[1] * x[1] + A[2] * x[2];
    double y1 = A[3] * x[0] + A[4] * x[1] + A[5] * x[2];
    double y2 = A[6] * x[0] + A[7] * x[1] + A[8] * x[2];
    out[0] = y0;
    out[1] = y1;
    out[2] = y2;
}

/* out = Aᵀ x */
static inline void mtv3(const double A[9], const double x[3], double out[3])
{
    double y0 = A[0] * x[0] + A[3] * x[1] + A[6] * x[2];
    double y1 = A[1] * x[0] + A[4] * x[1] + A[7] * x[2];
    double y2 = A[2] * x[0] + A[5] * x[1] + A[8] * x[2];
    out[0] = y0;
    out[1] = y1;
    out[2] = y2;
}

/* out = A B (out must not alias A or B) */
static void mm3(const double A[9], const double B[9], double out[9])
{
    int i, j;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j)
            out[i * 3 + j] = A[i * 3] * B[j] + A[i * 3 + 1] * B[3 + j] + A[i * 3 + 2] * B[6 + j];
}

/* ---------------------------------------------------------------- kinematics */
/* Pose of body i in its parent's frame: x_parent = E x_i + t. */
typedef struct {
    double E[9];
    double t[3];
} rbd_xform;

/* In the prepared (axis-aligned) body frames every joint axis is z: E = K Rz(q), t = t0 (revolute) or
 * E = K, t = t0 + K z q (prismatic), with K, t0 from fto_robot_prepare. */
static inline void joint_xform(const fto_robot *r, int i, double qi, rbd_xform *X)
{
    const double *K = r->K[i], *t0 = r->t0[i];
    if (r->type[i] == FTO_JOINT_PRISMATIC) {
        memcpy(X->E, K, sizeof X->E);
        X->t[0] = t0[0] + K[2] * qi;
        X->t[1] = t0[1] + K[5] * qi;
        X->t[2] = t0[2] + K[8] * qi;
    } else {
        const double c = cos(qi), sn = sin(qi);
        int row;
        for (row = 0; row < 3; ++row) { /* columns: c K0 + s K1, −s K0 + c K1, K2 */
            const double k0 = K[row * 3], k1 = K[row * 3 + 1];
            X->E[row * 3] = c * k0 + sn * k1;
            X->E[row * 3 + 1] = c * k1 - sn * k0;
            X->E[row * 3 + 2] = K[row * 3 + 2];
        }
        memcpy(X->t, t0, sizeof X->t);
    }
}

/* Motion vector (w, v) of the parent → body frame: w' = Eᵀ w, v' = Eᵀ (v + w × t). */
static inline void motion_to_body(const rbd_xform *X, const double w[3], const double v[3], double wo[3], double vo[3])
{
    double wt[3], tmp[3];
    cross3(w, X->t, wt);
    tmp[0] = v[0] + wt[0];
    tmp[1] = v[1] + wt[1];
    tmp[2] = v[2] + wt[2];
    mtv3(X->E, w, wo);
    mtv3(X->E, tmp, vo);
}

/* Force (n, f) of the body → parent frame, added into (np_, fp): f' = E f, n' = E n + t × f'. */
static inline void force_to_parent_add(const rbd_xform *X, const double n[3], const double f[3], double np_[3],
                                double fp[3])
{
    double fo[3], no[3], tf[3];
    mv3(X->E, f, fo);
    mv3(X->E, n, no);
    cross3(X->t, fo, tf);
    np_[0] += no[0] + tf[0];
    np_[1] += no[1] + tf[1];
    np_[2] += no[2] + tf[2];
    fp[0] += fo[0];
    fp[1] += fo[1];
    fp[2] += fo[2];
}

/* Spatial inertia of body i times motion (w, v): n = Ī w + h × v, f = m v − h × w, with h = m c and
 * Ī = I_c + m(|c|² 1 − c cᵀ) the rotational inertia about the body origin. */
static inline void body_inertia_apply(const fto_robot *r, int i, const double w[3], const double v[3], double n[3],
                               double f[3])
{
    const double m = r->mass[i], *h = r->h[i];
    double Iw[3], hv[3], hw[3];
    mv3(r->inertia_o[i], w, Iw);
    cross3(h, v, hv);
    cross3(h, w, hw);
    n[0] = Iw[0] + hv[0];
    n[1] = Iw[1] + hv[1];
    n[2] = Iw[2] + hv[2];
    f[0] = m * v[0] - hw[0];
    f[1] = m * v[1] - hw[1];
    f[2] = m * v[2] - hw[2];
}

/* S·(n, f): the joint's share of a force (S = z: revolute n_z, prismatic f_z). */
static inline double joint_dot(const fto_robot *r, int i, const double n[3], const double f[3])
{
    return r->type[i] == FTO_JOINT_PRISMATIC ? f[2] : n[2];
}

static int check_ptrs3(const void *a, const void *b, const void *c)
{
    return a == NULL || b == NULL || c == NULL;
}

/* A prepared table whose indices are in range (cheap, every call: a table restored from bytes, e.g. an
 * FMU state, cannot make the passes index outside their arrays). */
static int rbd_usable(const fto_robot *r)
{
    int i;
    if (r->prepared != 1 || r->n < 1 || r->n > NJ)
        return 0;
    for (i = 0; i < r->n; ++i)
        if (r->parent[i] < -1 || r->parent[i] >= i ||
            (r->type[i] != FTO_JOINT_REVOLUTE && r->type[i] != FTO_JOINT_PRISMATIC))
            return 0;
    return 1;
}

#define RBD_REQUIRE_PREPARED(r)      \
    do {                             \
        if (!rbd_usable(r))          \
            return FTO_ERR_STATE;    \
    } while (0)

/* ---------------------------------------------------------------- momentum pass */
/* The momentum pass of a usable table (no checks: the callers did them), p/ctqd/g may be NULL. One joint
 * transform per body, everything else in scalars: per body the three products Eᵀ· of the way out (angular
 * and linear velocity, gravity) and the three E· of the way back (subtree momentum n, f and first moment),
 * each written out. The arithmetic is that of the helpers above, term for term and in the same order
 * (motion_to_body, body_inertia_apply, force_to_parent_add), so the results are the same to the bit. */
static void momentum_pass(const fto_robot *r, const double *q, const double *qd, double *p, double *ctqd,
                          double *g)
{
    double E[NJ][9], T[NJ][3];                /* joint transforms: x_parent = E x + T */
    double w[NJ][3], v[NJ][3], gv[NJ][3];     /* body velocity, gravity in body frames */
    double Hn[NJ][3], Hf[NJ][3];              /* subtree momentum */
    double ms[NJ], hs[NJ][3];                 /* subtree mass and first moment (its gravity wrench) */
    const int n = r->n;
    int i;
    for (i = 0; i < n; ++i) {
        const int par = r->parent[i];
        const int prismatic = r->type[i] == FTO_JOINT_PRISMATIC;
        const double *K = r->K[i], *t0 = r->t0[i], *I = r->inertia_o[i], *h = r->h[i];
        const double m = r->mass[i];
        double *e = E[i], *t = T[i];
        double a0, a1, a2, b0, b1, b2, c0, c1, c2; /* parent's w, v + w × t, gravity (parent frame) */
        double w0, w1, w2, v0, v1, v2;
        if (prismatic) {
            memcpy(e, K, 9 * sizeof(double));
            t[0] = t0[0] + K[2] * q[i];
            t[1] = t0[1] + K[5] * q[i];
            t[2] = t0[2] + K[8] * q[i];
        } else {
            const double c = cos(q[i]), sn = sin(q[i]);
            e[0] = c * K[0] + sn * K[1];
            e[1] = c * K[1] - sn * K[0];
            e[2] = K[2];
            e[3] = c * K[3] + sn * K[4];
            e[4] = c * K[4] - sn * K[3];
            e[5] = K[5];
            e[6] = c * K[6] + sn * K[7];
            e[7] = c * K[7] - sn * K[6];
            e[8] = K[8];
            t[0] = t0[0];
            t[1] = t0[1];
            t[2] = t0[2];
        }
        if (par < 0) {
            a0 = a1 = a2 = 0.0;
            /* v + w × t with v = w = 0, as motion_to_body computes it */
            b0 = 0.0 + (0.0 * t[2] - 0.0 * t[1]);
            b1 = 0.0 + (0.0 * t[0] - 0.0 * t[2]);
            b2 = 0.0 + (0.0 * t[1] - 0.0 * t[0]);
            c0 = r->gravity[0];
            c1 = r->gravity[1];
            c2 = r->gravity[2];
        } else {
            const double *wp = w[par], *vp = v[par], *gp = gv[par];
            a0 = wp[0];
            a1 = wp[1];
            a2 = wp[2];
            b0 = vp[0] + (a1 * t[2] - a2 * t[1]);
            b1 = vp[1] + (a2 * t[0] - a0 * t[2]);
            b2 = vp[2] + (a0 * t[1] - a1 * t[0]);
            c0 = gp[0];
            c1 = gp[1];
            c2 = gp[2];
        }
        /* into this body's frame: Eᵀ· */
        w0 = e[0] * a0 + e[3] * a1 + e[6] * a2;
        w1 = e[1] * a0 + e[4] * a1 + e[7] * a2;
        w2 = e[2] * a0 + e[5] * a1 + e[8] * a2;
        v0 = e[0] * b0 + e[3] * b1 + e[6] * b2;
        v1 = e[1] * b0 + e[4] * b1 + e[7] * b2;
        v2 = e[2] * b0 + e[5] * b1 + e[8] * b2;
        gv[i][0] = e[0] * c0 + e[3] * c1 + e[6] * c2;
        gv[i][1] = e[1] * c0 + e[4] * c1 + e[7] * c2;
        gv[i][2] = e[2] * c0 + e[5] * c1 + e[8] * c2;
        if (prismatic)
            v2 += qd[i];
        else
            w2 += qd[i];
        w[i][0] = w0;
        w[i][1] = w1;
        w[i][2] = w2;
        v[i][0] = v0;
        v[i][1] = v1;
        v[i][2] = v2;
        /* body momentum: n = Ī w + h × v, f = m v − h × w */
        Hn[i][0] = (I[0] * w0 + I[1] * w1 + I[2] * w2) + (h[1] * v2 - h[2] * v1);
        Hn[i][1] = (I[3] * w0 + I[4] * w1 + I[5] * w2) + (h[2] * v0 - h[0] * v2);
        Hn[i][2] = (I[6] * w0 + I[7] * w1 + I[8] * w2) + (h[0] * v1 - h[1] * v0);
        Hf[i][0] = m * v0 - (h[1] * w2 - h[2] * w1);
        Hf[i][1] = m * v1 - (h[2] * w0 - h[0] * w2);
        Hf[i][2] = m * v2 - (h[0] * w1 - h[1] * w0);
        ms[i] = m;
        hs[i][0] = h[0];
        hs[i][1] = h[1];
        hs[i][2] = h[2];
    }
    for (i = n - 1; i >= 0; --i) {
        const int par = r->parent[i];
        const int prismatic = r->type[i] == FTO_JOINT_PRISMATIC;
        const double *wi = w[i], *vi = v[i], *hn = Hn[i], *hf = Hf[i];
        if (p != NULL)
            p[i] = prismatic ? hf[2] : hn[2];
        if (g != NULL) {
            /* subtree gravity wrench (h × g, m g): revolute −(h × g)_z, prismatic −m g_z */
            if (prismatic)
                g[i] = -ms[i] * gv[i][2];
            else
                g[i] = -(hs[i][0] * gv[i][1] - hs[i][1] * gv[i][0]);
        }
        if (ctqd != NULL) {
            /* (v × S)·H with w × z = (w_y, −w_x, 0): revolute S = (z, 0): (w × z)·n + (v × z)·f;
             * prismatic S = (0, z): (w × z)·f */
            if (prismatic)
                ctqd[i] = wi[1] * hf[0] - wi[0] * hf[1];
            else
                ctqd[i] = wi[1] * hn[0] - wi[0] * hn[1] + vi[1] * hf[0] - vi[0] * hf[1];
        }
        if (par >= 0) {
            /* into the parent: f' = E f, n' = E n + t × f', h' = E h + m t */
            const double *e = E[i], *t = T[i];
            const double f0 = e[0] * hf[0] + e[1] * hf[1] + e[2] * hf[2];
            const double f1 = e[3] * hf[0] + e[4] * hf[1] + e[5] * hf[2];
            const double f2 = e[6] * hf[0] + e[7] * hf[1] + e[8] * hf[2];
            const double n0 = e[0] * hn[0] + e[1] * hn[1] + e[2] * hn[2];
            const double n1 = e[3] * hn[0] + e[4] * hn[1] + e[5] * hn[2];
            const double n2 = e[6] * hn[0] + e[7] * hn[1] + e[8] * hn[2];
            const double *hi = hs[i];
            const double h0 = e[0] * hi[0] + e[1] * hi[1] + e[2] * hi[2];
            const double h1 = e[3] * hi[0] + e[4] * hi[1] + e[5] * hi[2];
            const double h2 = e[6] * hi[0] + e[7] * hi[1] + e[8] * hi[2];
            Hn[par][0] += n0 + (t[1] * f2 - t[2] * f1);
            Hn[par][1] += n1 + (t[2] * f0 - t[0] * f2);
            Hn[par][2] += n2 + (t[0] * f1 - t[1] * f0);
            Hf[par][0] += f0;
            Hf[par][1] += f1;
            Hf[par][2] += f2;
            ms[par] += ms[i];
            hs[par][0] += h0 + ms[i] * t[0];
            hs[par][1] += h1 + ms[i] * t[1];
            hs[par][2] += h2 + ms[i] * t[2];
        }
    }
}

int fto_rbd_momentum(const fto_robot *r, const double *q, const double *qd, double *p, double *ctqd,
                     double *g)
{
    if (check_ptrs3(r, q, qd))
        return FTO_ERR_NULL;
    RBD_REQUIRE_PREPARED(r);
    momentum_pass(r, q, qd, p, ctqd, g);
    return FTO_OK;
}

/* ---------------------------------------------------------------- recursive Newton–Euler, q̈ = 0 */
int fto_rbd_nle(const fto_robot *r, const double *q, const double *qd, double *nle)
{
    rbd_xform X[NJ];
    double w[NJ][3], v[NJ][3], aw[NJ][3], av[NJ][3];
    double fn[NJ][3], ff[NJ][3];
    int i, n;
    if (check_ptrs3(r, q, qd) || nle == NULL)
        return FTO_ERR_NULL;
    RBD_REQUIRE_PREPARED(r);
    n = r->n;
    for (i = 0; i < n; ++i) {
        const int par = r->parent[i];
        double hn[3], hf[3], in_[3], if_[3], t1[3], t2[3], t3[3];
        joint_xform(r, i, q[i], &X[i]);
        if (par < 0) {
            double zero[3] = {0.0, 0.0, 0.0};
            double up[3] = {-r->gravity[0], -r->gravity[1], -r->gravity[2]};
            motion_to_body(&X[i], zero, zero, w[i], v[i]);
            motion_to_body(&X[i], zero, up, aw[i], av[i]);
        } else {
            motion_to_body(&X[i], w[par], v[par], w[i], v[i]);
            motion_to_body(&X[i], aw[par], av[par], aw[i], av[i]);
        }
        /* a += v × S q̇ (S × S = 0, so v before or after adding S q̇ gives the same) */
        /* with S = z: w × z = (w_y, −w_x, 0) */
        if (r->type[i] == FTO_JOINT_PRISMATIC) {
            av[i][0] += w[i][1] * qd[i];
            av[i][1] -= w[i][0] * qd[i];
            v[i][2] += qd[i];
        } else {
            aw[i][0] += w[i][1] * qd[i];
            aw[i][1] -= w[i][0] * qd[i];
            av[i][0] += v[i][1] * qd[i];
            av[i][1] -= v[i][0] * qd[i];
            w[i][2] += qd[i];
        }
        /* f = I a + v ×* (I v), with (w, v) ×* (n, f) = (w × n + v × f, w × f) */
        body_inertia_apply(r, i, w[i], v[i], hn, hf);
        body_inertia_apply(r, i, aw[i], av[i], in_, if_);
        cross3(w[i], hn, t1);
        cross3(v[i], hf, t2);
        cross3(w[i], hf, t3);
        fn[i][0] = in_[0] + t1[0] + t2[0];
        fn[i][1] = in_[1] + t1[1] + t2[1];
        fn[i][2] = in_[2] + t1[2] + t2[2];
        ff[i][0] = if_[0] + t3[0];
        ff[i][1] = if_[1] + t3[1];
        ff[i][2] = if_[2] + t3[2];
    }
    for (i = n - 1; i >= 0; --i) {
        const int par = r->parent[i];
        nle[i] = joint_dot(r, i, fn[i], ff[i]);
        if (par >= 0)
            force_to_parent_add(&X[i], fn[i], ff[i], fn[par], ff[par]);
    }
    return FTO_OK;
}

int fto_rbd_gravity(const fto_robot *r, const double *q, double *g)
{
    double zero[NJ];
    if (r == NULL || q == NULL || g == NULL)
        return FTO_ERR_NULL;
    memset(zero, 0, sizeof zero);
    return fto_rbd_momentum(r, q, zero, NULL, NULL, g);
}

/* ---------------------------------------------------------------- composite rigid bodies */
/* A spatial inertia as mass m, first moment h = m c (m·kg) and rotational inertia I about the origin. */
typedef struct {
    double m, h[3], I[9];
} rbd_inertia;

static void skew3(const double a[3], double S[9])
{
    S[0] = 0.0;
    S[1] = -a[2];
    S[2] = a[1];
    S[3] = a[2];
    S[4] = 0.0;
    S[5] = -a[0];
    S[6] = -a[1];
    S[7] = a[0];
    S[8] = 0.0;
}

/* Inertia of body i about its origin, body frame. */
static void body_inertia(const fto_robot *r, int i, rbd_inertia *out)
{
    out->m = r->mass[i];
    memcpy(out->h, r->h[i], sizeof out->h);
    memcpy(out->I, r->inertia_o[i], sizeof out->I);
}

/* Add the inertia Y (body frame) expressed in the parent frame into acc:
 * h' = E h + m t,  I' = E I Eᵀ − [E h]×[t]× − [t]×[E h]× − m [t]×[t]×. */
static void inertia_to_parent_add(const rbd_xform *X, const rbd_inertia *Y, rbd_inertia *acc)
{
    double Eh[3], EI[9], EIEt[9], Sh[9], St[9], A[9], B[9], C[9];
    int a, b, k;
    mv3(X->E, Y->h, Eh);
    mm3(X->E, Y->I, EI);
    for (a = 0; a < 3; ++a)
        for (b = 0; b < 3; ++b) {
            double s = 0.0;
            for (k = 0; k < 3; ++k)
                s += EI[a * 3 + k] * X->E[b * 3 + k];
            EIEt[a * 3 + b] = s;
        }
    skew3(Eh, Sh);
    skew3(X->t, St);
    mm3(Sh, St, A);
    mm3(St, Sh, B);
    mm3(St, St, C);
    acc->m += Y->m;
    for (a = 0; a < 3; ++a)
        acc->h[a] += Eh[a] + Y->m * X->t[a];
    for (a = 0; a < 9; ++a)
        acc->I[a] += EIEt[a] - A[a] - B[a] - Y->m * C[a];
}

int fto_rbd_mass_matrix(const fto_robot *r, const double *q, double *M)
{
    rbd_xform X[NJ];
    rbd_inertia Ic[NJ];
    int i, j, n;
    if (r == NULL || q == NULL || M == NULL)
        return FTO_ERR_NULL;
    RBD_REQUIRE_PREPARED(r);
    n = r->n;
    for (i = 0; i < n; ++i) {
        joint_xform(r, i, q[i], &X[i]);
        body_inertia(r, i, &Ic[i]);
    }
    for (i = n - 1; i >= 0; --i)
        if (r->parent[i] >= 0)
            inertia_to_parent_add(&X[i], &Ic[i], &Ic[r->parent[i]]);
    for (i = 0; i < n * n; ++i)
        M[i] = 0.0;
    for (i = 0; i < n; ++i) {
        /* F = Ic S: revolute S = (z, 0): n = I z, f = z × h; prismatic S = (0, z): n = h × z, f = m z */
        const rbd_inertia *Y = &Ic[i];
        double fn[3], ff[3];
        if (r->type[i] == FTO_JOINT_PRISMATIC) {
            fn[0] = Y->h[1];
            fn[1] = -Y->h[0];
            fn[2] = 0.0;
            ff[0] = 0.0;
            ff[1] = 0.0;
            ff[2] = Y->m;
        } else {
            fn[0] = Y->I[2];
            fn[1] = Y->I[5];
            fn[2] = Y->I[8];
            ff[0] = -Y->h[1];
            ff[1] = Y->h[0];
            ff[2] = 0.0;
        }
        M[i * n + i] = joint_dot(r, i, fn, ff);
        j = i;
        while (r->parent[j] >= 0) {
            double pn[3] = {0.0, 0.0, 0.0}, pf[3] = {0.0, 0.0, 0.0};
            force_to_parent_add(&X[j], fn, ff, pn, pf);
            memcpy(fn, pn, sizeof fn);
            memcpy(ff, pf, sizeof ff);
            j = r->parent[j];
            M[i * n + j] = M[j * n + i] = joint_dot(r, j, fn, ff);
        }
    }
    return FTO_OK;
}

/* ---------------------------------------------------------------- friction, Cholesky */
/* τ_f of a usable table (no checks). */
static void friction_pass(const fto_robot *r, const double *qd, double *tau_f)
{
    int i;
    for (i = 0; i < r->n; ++i) {
        const double sgn = (qd[i] > 0.0) - (qd[i] < 0.0);
        tau_f[i] = r->fc[i] * sgn + r->fv[i] * qd[i];
    }
}

int fto_rbd_friction(const fto_robot *r, const double *qd, double *tau_f)
{
    if (r == NULL || qd == NULL || tau_f == NULL)
        return FTO_ERR_NULL;
    RBD_REQUIRE_PREPARED(r);
    friction_pass(r, qd, tau_f);
    return FTO_OK;
}

int fto_rbd_cholesky(int n, const double *A, double *L, char *msg, size_t msg_len)
{
    int i, j, k;
    if (A == NULL || L == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_cholesky: NULL matrix");
    if (n < 1 || n > NJ)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_rbd_cholesky: n = %d outside 1..%d", n, NJ);
    for (i = 0; i < n; ++i) {
        for (j = 0; j <= i; ++j) {
            double s = A[i * n + j];
            for (k = 0; k < j; ++k)
                s -= L[i * n + k] * L[j * n + k];
            if (i == j) {
                if (!(s > 0.0) || !isfinite(s))
                    return fto_fail(msg, msg_len, FTO_ERR_INPUT,
                                    "the mass matrix is not positive definite at joint %d (pivot %g): a joint "
                                    "moves no mass or the robot tables are wrong", i + 1, s);
                L[i * n + i] = sqrt(s);
            } else {
                L[i * n + j] = s / L[j * n + j];
            }
        }
        for (j = i + 1; j < n; ++j)
            L[i * n + j] = 0.0;
    }
    return FTO_OK;
}

int fto_rbd_cholesky_solve(int n, const double *L, const double *b, double *x)
{
    int i, k;
    if (L == NULL || b == NULL || x == NULL)
        return FTO_ERR_NULL;
    if (n < 1 || n > NJ)
        return FTO_ERR_PARAM;
    for (i = 0; i < n; ++i) { /* L y = b */
        double s = b[i];
        for (k = 0; k < i; ++k)
            s -= L[i * n + k] * x[k];
        x[i] = s / L[i * n + i];
    }
    for (i = n - 1; i >= 0; --i) { /* Lᵀ x = y */
        double s = x[i];
        for (k = i + 1; k < n; ++k)
            s -= L[k * n + i] * x[k];
        x[i] = s / L[i * n + i];
    }
    return FTO_OK;
}

int fto_rbd_cholesky_inverse(int n, const double *L, double *Ainv)
{
    double Li[NJ * NJ]; /* L⁻¹, lower */
    int i, j, k;
    if (L == NULL || Ainv == NULL)
        return FTO_ERR_NULL;
    if (n < 1 || n > NJ)
        return FTO_ERR_PARAM;
    for (j = 0; j < n; ++j) {
        for (i = 0; i < j; ++i)
            Li[i * n + j] = 0.0;
        Li[j * n + j] = 1.0 / L[j * n + j];
        for (i = j + 1; i < n; ++i) {
            double s = 0.0;
            for (k = j; k < i; ++k)
                s -= L[i * n + k] * Li[k * n + j];
            Li[i * n + j] = s / L[i * n + i];
        }
    }
    for (i = 0; i < n; ++i) /* A⁻¹ = L⁻ᵀ L⁻¹ */
        for (j = 0; j <= i; ++j) {
            double s = 0.0;
            for (k = i; k < n; ++k)
                s += Li[k * n + i] * Li[k * n + j];
            Ainv[i * n + j] = Ainv[j * n + i] = s;
        }
    return FTO_OK;
}

int fto_rbd_forward_dynamics(const fto_robot *r, const double *q, const double *qd, const double *tau,
                             double *qdd, char *msg, size_t msg_len)
{
    double M[NJ * NJ], L[NJ * NJ], nle[NJ], tf[NJ], b[NJ];
    int i, rc;
    if (r == NULL || q == NULL || qd == NULL || tau == NULL || qdd == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_forward_dynamics: NULL argument");
    if (!rbd_usable(r))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "robot tables not prepared (call fto_robot_prepare)");
    fto_rbd_mass_matrix(r, q, M);
    fto_rbd_nle(r, q, qd, nle);
    fto_rbd_friction(r, qd, tf);
    rc = fto_rbd_cholesky(r->n, M, L, msg, msg_len);
    if (rc != FTO_OK)
        return rc;
    for (i = 0; i < r->n; ++i)
        b[i] = tau[i] - nle[i] - tf[i];
    return fto_rbd_cholesky_solve(r->n, L, b, qdd);
}

/* ---------------------------------------------------------------- observer terms */
int fto_rbd_terms(const fto_robot *r, const double *q, const double *qd, const double *effort, int families,
                  fto_terms_buf *out, char *msg, size_t msg_len)
{
    double tf[NJ], ctqd[NJ], g[NJ], nle[NJ], L[NJ * NJ];
    int i, n, rc;
    if (r == NULL || q == NULL || qd == NULL || effort == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_terms: NULL argument");
    if (!rbd_usable(r))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "robot tables not prepared (call fto_robot_prepare)");
    n = r->n;
    friction_pass(r, qd, tf);
    if (families & FTO_RBD_MOMENTUM) {
        momentum_pass(r, q, qd, out->p, ctqd, g);
        for (i = 0; i < n; ++i)
            out->tau_p[i] = r->effort_gain[i] * effort[i] + ctqd[i] - g[i] - tf[i];
    }
    if (families & FTO_RBD_VELOCITY) {
        double M[NJ * NJ], Minv[NJ * NJ];
        int a, b;
        fto_rbd_nle(r, q, qd, nle);
        fto_rbd_mass_matrix(r, q, M);
        rc = fto_rbd_cholesky(n, M, L, msg, msg_len);
        if (rc != FTO_OK)
            return rc;
        fto_rbd_cholesky_inverse(n, L, Minv);
        for (i = 0; i < n; ++i) {
            out->q[i] = q[i];
            out->qd[i] = qd[i];
            out->tau_a[i] = r->effort_gain[i] * effort[i] - nle[i] - tf[i];
        }
        /* the buffer's matrices are packed n×n, as fto_core reads them */
        for (a = 0; a < n; ++a)
            for (b = 0; b < n; ++b) {
                out->M[a * n + b] = M[a * n + b];
                out->Minv[a * n + b] = Minv[a * n + b];
            }
    }
    return FTO_OK;
}

int fto_rbd_series(const fto_robot *r, size_t N, const double *q, const double *qd, const double *effort,
                   double *p, double *tau_p, double *tau_a, double *M, double *Minv, size_t *n_done,
                   char *msg, size_t msg_len)
{
    double tf[NJ], ctqd[NJ], g[NJ], nle[NJ], L[NJ * NJ], Mk[NJ * NJ];
    size_t k;
    int i, n, rc;
    if (n_done != NULL)
        *n_done = 0;
    if (r == NULL || (N > 0 && (q == NULL || qd == NULL || effort == NULL)))
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_series: NULL argument");
    if ((tau_p != NULL || tau_a != NULL) && effort == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_series: NULL effort");
    if (!rbd_usable(r))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "robot tables not prepared (call fto_robot_prepare)");
    n = r->n;
    for (k = 0; k < N; ++k) {
        const double *qk = q + k * (size_t)n, *qdk = qd + k * (size_t)n, *ek = effort + k * (size_t)n;
        const size_t v = k * (size_t)n, m = k * (size_t)n * (size_t)n;
        friction_pass(r, qdk, tf);
        if (p != NULL || tau_p != NULL) {
            momentum_pass(r, qk, qdk, p == NULL ? NULL : p + v, ctqd, g);
            if (tau_p != NULL)
                for (i = 0; i < n; ++i)
                    tau_p[v + i] = r->effort_gain[i] * ek[i] + ctqd[i] - g[i] - tf[i];
        }
        if (tau_a != NULL) {
            fto_rbd_nle(r, qk, qdk, nle);
            for (i = 0; i < n; ++i)
                tau_a[v + i] = r->effort_gain[i] * ek[i] - nle[i] - tf[i];
        }
        if (M != NULL || Minv != NULL) {
            double *Mout = M == NULL ? Mk : M + m;
            fto_rbd_mass_matrix(r, qk, Mout);
            if (Minv != NULL) {
                rc = fto_rbd_cholesky(n, Mout, L, msg, msg_len);
                if (rc != FTO_OK)
                    return rc;
                fto_rbd_cholesky_inverse(n, L, Minv + m);
            }
        }
        if (n_done != NULL)
            *n_done = k + 1;
    }
    return FTO_OK;
}

int fto_rbd_batch(const fto_robot *r, size_t N, const double *q, const double *qd, double *p, double *ctqd,
                  double *g, double *nle, double *M)
{
    double zero[NJ];
    size_t k, n;
    if (r == NULL || (N > 0 && q == NULL))
        return FTO_ERR_NULL;
    if (qd == NULL && (p != NULL || ctqd != NULL || nle != NULL))
        return FTO_ERR_NULL;
    RBD_REQUIRE_PREPARED(r);
    memset(zero, 0, sizeof zero);
    n = (size_t)r->n;
    for (k = 0; k < N; ++k) {
        const double *qk = q + k * n, *qdk = qd == NULL ? zero : qd + k * n;
        if (p != NULL || ctqd != NULL || g != NULL)
            fto_rbd_momentum(r, qk, qdk, p == NULL ? NULL : p + k * n, ctqd == NULL ? NULL : ctqd + k * n,
                             g == NULL ? NULL : g + k * n);
        if (nle != NULL)
            fto_rbd_nle(r, qk, qdk, nle + k * n);
        if (M != NULL)
            fto_rbd_mass_matrix(r, qk, M + k * n * n);
    }
    return FTO_OK;
}

int fto_rbd_forward_dynamics_batch(const fto_robot *r, size_t N, const double *q, const double *qd,
                                   const double *tau, double *qdd, size_t *n_done, char *msg, size_t msg_len)
{
    size_t k, n;
    int rc;
    if (n_done != NULL)
        *n_done = 0;
    if (r == NULL || (N > 0 && (q == NULL || qd == NULL || tau == NULL || qdd == NULL)))
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_forward_dynamics_batch: NULL argument");
    n = (size_t)r->n;
    for (k = 0; k < N; ++k) {
        rc = fto_rbd_forward_dynamics(r, q + k * n, qd + k * n, tau + k * n, qdd + k * n, msg, msg_len);
        if (rc != FTO_OK)
            return rc;
        if (n_done != NULL)
            *n_done = k + 1;
    }
    return FTO_OK;
}

/* ---------------------------------------------------------------- point Jacobian */
int fto_rbd_point_jacobian(const fto_robot *r, const double *q, int body, const double *place_rot,
                           const double *place_trans, const double *point, double *J, char *msg,
                           size_t msg_len)
{
    double Rw[NJ][9], pw[NJ][3], x[3], loc[3];
    rbd_xform X;
    int i, j, n;
    if (r == NULL || q == NULL || place_rot == NULL || place_trans == NULL || point == NULL || J == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_rbd_point_jacobian: NULL argument");
    if (!rbd_usable(r))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "robot tables not prepared (call fto_robot_prepare)");
    n = r->n;
    if (body < 0 || body >= n)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_rbd_point_jacobian: body %d outside 0..%d", body,
                        n - 1);
    for (i = 0; i <= body; ++i) {
        const int par = r->parent[i];
        joint_xform(r, i, q[i], &X);
        if (par < 0) {
            memcpy(Rw[i], X.E, sizeof Rw[i]);
            memcpy(pw[i], X.t, sizeof pw[i]);
        } else {
            double Rt[3];
            mm3(Rw[par], X.E, Rw[i]);
            mv3(Rw[par], X.t, Rt);
            pw[i][0] = pw[par][0] + Rt[0];
            pw[i][1] = pw[par][1] + Rt[1];
            pw[i][2] = pw[par][2] + Rt[2];
        }
    }
    mv3(place_rot, point, loc);
    loc[0] += place_trans[0];
    loc[1] += place_trans[1];
    loc[2] += place_trans[2];
    mv3(r->Q[body], loc, x); /* the link frame's offsets are in the URDF body frame: into the aligned one */
    memcpy(loc, x, sizeof loc);
    mv3(Rw[body], loc, x);
    x[0] += pw[body][0];
    x[1] += pw[body][1];
    x[2] += pw[body][2];
    for (i = 0; i < 3 * n; ++i)
        J[i] = 0.0;
    for (j = body; j >= 0; j = r->parent[j]) {
        double col[3], aw[3] = {Rw[j][2], Rw[j][5], Rw[j][8]}; /* the world axis: the aligned frame's z */
        if (r->type[j] == FTO_JOINT_PRISMATIC) {
            memcpy(col, aw, sizeof col);
        } else {
            double d[3] = {x[0] - pw[j][0], x[1] - pw[j][1], x[2] - pw[j][2]};
            cross3(aw, d, col);
        }
        J[0 * n + j] = col[0];
        J[1 * n + j] = col[1];
        J[2 * n + j] = col[2];
    }
    return FTO_OK;
}

/* ---------------------------------------------------------------- table check */
static int finite_all(const double *x, int count)
{
    int i;
    for (i = 0; i < count; ++i)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

int fto_robot_check(const fto_robot *r, char *msg, size_t msg_len)
{
    int i, a, b;
    if (r == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_robot_check: NULL robot");
    if (r->n < 1 || r->n > NJ)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot: n = %d joints, the core handles 1..%d", r->n, NJ);
    if (!finite_all(r->gravity, 3))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot: gravity is not finite");
    for (i = 0; i < r->n; ++i) {
        const int j = i + 1; /* joints numbered from 1 in messages */
        double an;
        if (r->parent[i] < -1 || r->parent[i] >= i)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                            "robot joint %d: parent %d must be -1 (base) or an earlier joint 0..%d", j,
                            r->parent[i], i - 1);
        if (r->type[i] != FTO_JOINT_REVOLUTE && r->type[i] != FTO_JOINT_PRISMATIC)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: type %d is neither revolute (0) nor "
                            "prismatic (1)", j, r->type[i]);
        if (!finite_all(r->axis[i], 3) || !finite_all(r->rot[i], 9) || !finite_all(r->trans[i], 3) ||
            !finite_all(r->com[i], 3) || !finite_all(r->inertia[i], 9) || !isfinite(r->mass[i]) ||
            !isfinite(r->fc[i]) || !isfinite(r->fv[i]) || !isfinite(r->effort_gain[i]))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: a table value is not finite", j);
        an = sqrt(dot3(r->axis[i], r->axis[i]));
        if (fabs(an - 1.0) > 1e-9)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: axis has length %.17g, not 1", j, an);
        for (a = 0; a < 3; ++a)
            for (b = 0; b < 3; ++b) {
                const double *R = r->rot[i];
                const double rrt = R[a * 3] * R[b * 3] + R[a * 3 + 1] * R[b * 3 + 1] + R[a * 3 + 2] * R[b * 3 + 2];
                if (fabs(rrt - (a == b ? 1.0 : 0.0)) > 1e-9)
                    return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: placement rotation is not "
                                    "orthonormal", j);
                if (fabs(r->inertia[i][a * 3 + b] - r->inertia[i][b * 3 + a]) >
                    1e-12 * (1.0 + fabs(r->inertia[i][a * 3 + b])))
                    return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: inertia is not symmetric", j);
            }
        if (r->mass[i] < 0.0)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: mass %g kg < 0", j, r->mass[i]);
        if (r->fc[i] < 0.0 || r->fv[i] < 0.0)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: friction fc = %g, fv = %g must be >= 0",
                            j, r->fc[i], r->fv[i]);
        if (!(r->effort_gain[i] > 0.0))
            return fto_fail(msg, msg_len, FTO_ERR_PARAM, "robot joint %d: effort_gain %g must be > 0", j,
                            r->effort_gain[i]);
    }
    return FTO_OK;
}

/* A proper rotation Q with Q a = z (rows u, a × u, a) for a unit axis a. */
static void axis_basis(const double a[3], double Q[9])
{
    double helper[3] = {0.0, 0.0, 0.0}, u[3], w[3], norm;
    helper[fabs(a[0]) < 0.9 ? 0 : 1] = 1.0;
    cross3(a, helper, u);
    norm = sqrt(dot3(u, u));
    u[0] /= norm;
    u[1] /= norm;
    u[2] /= norm;
    cross3(a, u, w);
    memcpy(Q, u, 3 * sizeof(double));
    memcpy(Q + 3, w, 3 * sizeof(double));
    memcpy(Q + 6, a, 3 * sizeof(double));
}

int fto_robot_prepare(fto_robot *r, char *msg, size_t msg_len)
{
    int i, a, b, rc;
    if (r == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_robot_prepare: NULL robot");
    r->prepared = 0;
    rc = fto_robot_check(r, msg, msg_len);
    if (rc != FTO_OK)
        return rc;
    for (i = 0; i < r->n; ++i)
        axis_basis(r->axis[i], r->Q[i]);
    for (i = 0; i < r->n; ++i) {
        /* aligned frame x' = Q x: K = Q_parent rot Q_iᵀ, t0 = Q_parent trans (Q_base = 1) */
        static const double eye[9] = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};
        const double *Qp = r->parent[i] < 0 ? eye : r->Q[r->parent[i]], *Qi = r->Q[i];
        const double m = r->mass[i];
        double QpR[9], c[3], cc, IQt[9];
        mm3(Qp, r->rot[i], QpR);
        for (a = 0; a < 3; ++a)
            for (b = 0; b < 3; ++b)
                r->K[i][a * 3 + b] = QpR[a * 3] * Qi[b * 3] + QpR[a * 3 + 1] * Qi[b * 3 + 1] +
                                     QpR[a * 3 + 2] * Qi[b * 3 + 2];
        mv3(Qp, r->trans[i], r->t0[i]);
        mv3(Qi, r->com[i], c);
        cc = dot3(c, c);
        for (a = 0; a < 3; ++a) /* IQt = I_c Qᵀ */
            for (b = 0; b < 3; ++b)
                IQt[a * 3 + b] = r->inertia[i][a * 3] * Qi[b * 3] + r->inertia[i][a * 3 + 1] * Qi[b * 3 + 1] +
                                 r->inertia[i][a * 3 + 2] * Qi[b * 3 + 2];
        for (a = 0; a < 3; ++a) {
            r->h[i][a] = m * c[a];
            for (b = 0; b < 3; ++b) {
                const double QIQt = Qi[a * 3] * IQt[b] + Qi[a * 3 + 1] * IQt[3 + b] + Qi[a * 3 + 2] * IQt[6 + b];
                r->inertia_o[i][a * 3 + b] = QIQt + m * ((a == b ? cc : 0.0) - c[a] * c[b]);
            }
        }
    }
    r->prepared = 1;
    return FTO_OK;
}
