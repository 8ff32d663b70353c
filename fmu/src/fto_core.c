/*
 * fto_core.c — the observers of fto_core.h. Equations, initial states and the discretisation mirror the
 * NumPy reference (fto_fmi/observers/), term by term and in the same order of operations.
 */
#include "fto_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Relative slack of the sub-step count (fto_fmi.observers.discrete.SUBSTEP_SLACK). */
#define FTO_SUBSTEP_SLACK 1e-9
/* More Euler sub-steps than this per interval is refused (max_step far too small for h). */
#define FTO_MAX_SUBSTEPS 1000000.0

typedef struct {
    const char *name;
    int family;
    int n_states;
    int n_gains;
    const char *gain_names[FTO_MAX_GAINS];
    double gain_defaults[FTO_MAX_GAINS];
    int has_alpha;
    double alpha_low;
} kind_info;

/* Defaults and names exactly as the reference classes' `gains` dicts (tests check the match). */
static const kind_info KINDS[FTO_N_KINDS] = {
    {"GMO", FTO_FAMILY_MOMENTUM, 1, 1, {"K", NULL, NULL, NULL}, {50.0, 0, 0, 0}, 0, 0.0},
    {"ESO", FTO_FAMILY_MOMENTUM, 2, 2, {"K1", "K2", NULL, NULL}, {200.0, 1.0e4, 0, 0}, 0, 0.0},
    {"FTO", FTO_FAMILY_MOMENTUM, 2, 2, {"K1", "K2", NULL, NULL}, {200.0, 1.0e4, 0, 0}, 1, 0.5},
    {"FTO_reduced", FTO_FAMILY_VELOCITY, 2, 2, {"K1", "K2", NULL, NULL}, {200.0, 1.0e4, 0, 0}, 1, 0.5},
    {"FTO_basic", FTO_FAMILY_VELOCITY, 3, 3, {"K1", "K2", "K3", NULL}, {300.0, 3.0e4, 1.0e6, 0}, 1,
     2.0 / 3.0},
    {"NDOB", FTO_FAMILY_VELOCITY, 1, 1, {"Y", NULL, NULL, NULL}, {4.0, 0, 0, 0}, 0, 0.0},
    {"STA", FTO_FAMILY_MOMENTUM, 2, 4, {"T1", "T2", "S1", "S2"}, {10.0, 200.0, 50.0, 1.0e4}, 0, 0.0},
};

#define FTO_ALPHA_DEFAULT 0.9

int fto_fail(char *msg, size_t msg_len, int code, const char *fmt, ...)
{
    if (msg != NULL && msg_len > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, msg_len, fmt, ap);
        va_end(ap);
    }
    return code;
}

static int kind_ok(int kind) { return kind >= 0 && kind < FTO_N_KINDS; }

/* ------------------------------------------------------------------ metadata */
const char *fto_kind_name(int kind) { return kind_ok(kind) ? KINDS[kind].name : NULL; }

int fto_kind_from_name(const char *name)
{
    int k;
    if (name == NULL) return -1;
    for (k = 0; k < FTO_N_KINDS; ++k)
        if (strcmp(name, KINDS[k].name) == 0) return k;
    return -1;
}

int fto_kind_family(int kind) { return kind_ok(kind) ? KINDS[kind].family : -1; }
int fto_kind_n_states(int kind) { return kind_ok(kind) ? KINDS[kind].n_states : -1; }
int fto_kind_n_gains(int kind) { return kind_ok(kind) ? KINDS[kind].n_gains : -1; }
int fto_kind_has_alpha(int kind) { return kind_ok(kind) ? KINDS[kind].has_alpha : 0; }

const char *fto_gain_name(int kind, int g)
{
    if (!kind_ok(kind) || g < 0 || g >= KINDS[kind].n_gains) return NULL;
    return KINDS[kind].gain_names[g];
}

double fto_gain_default(int kind, int g)
{
    if (!kind_ok(kind) || g < 0 || g >= KINDS[kind].n_gains) return NAN;
    return KINDS[kind].gain_defaults[g];
}

double fto_alpha_low(int kind)
{
    return (kind_ok(kind) && KINDS[kind].has_alpha) ? KINDS[kind].alpha_low : NAN;
}

double fto_alpha_default(int kind)
{
    return (kind_ok(kind) && KINDS[kind].has_alpha) ? FTO_ALPHA_DEFAULT : 1.0;
}

size_t fto_state_size(void) { return sizeof(fto_state); }

int fto_kind_has_implicit(int kind)
{
    return kind == FTO_ESO || kind == FTO_FTO || kind == FTO_FTO_REDUCED || kind == FTO_FTO_BASIC ||
           kind == FTO_STA;
}

const char *fto_scheme_name(int scheme)
{
    static const char *const NAMES[FTO_N_SCHEMES] = {"euler", "implicit"};
    return (scheme >= 0 && scheme < FTO_N_SCHEMES) ? NAMES[scheme] : NULL;
}
int fto_api_version(void) { return FTO_CORE_API_VERSION; }

/* ------------------------------------------------------------------ maths helpers */
double fto_spow(double x, double a)
{
    double ax, mag, sg;
    if (x != x) return x; /* NaN stays NaN */
    sg = (x > 0.0) ? 1.0 : ((x < 0.0) ? -1.0 : 0.0);
    ax = fabs(x);
    if (a == 1.0)
        mag = ax;
    else if (a == 0.5)
        mag = sqrt(ax);
    else if (a == 0.0)
        mag = 1.0;
    else
        mag = pow(ax, a);
    return mag * sg;
}

static double sgn(double x) { return (x > 0.0) ? 1.0 : ((x < 0.0) ? -1.0 : 0.0); }

/* Signed powers of one error e at the chained exponents of the FTO family, expo[i] = a + i·(a − 1)
 * (α, 2α − 1, 3α − 2): one pow per joint, |e|^expo[i] = |e|^expo[i-1] · |e|^α / |e| (≤ ~3 ulp).
 * α = 1 (ESO) and |e| outside [1e-100, 1e100] (no under/overflow of the products) take fto_spow,
 * so exponent 1 stays exact. */
#define FTO_CHAIN_LO 1e-100
#define FTO_CHAIN_HI 1e100
static void spow_chain(double e, const double *expo, int count, double *out)
{
    const double ax = fabs(e);
    int i;
    if (expo[0] == 1.0 || !(ax >= FTO_CHAIN_LO && ax <= FTO_CHAIN_HI)) {
        for (i = 0; i < count; ++i) out[i] = fto_spow(e, expo[i]);
        return;
    }
    {
        const double sg = (e > 0.0) ? 1.0 : -1.0, base = pow(ax, expo[0]);
        double mag = base;
        out[0] = mag * sg;
        for (i = 1; i < count; ++i) {
            mag = mag * base / ax;
            out[i] = mag * sg;
        }
    }
}

/* y = A x for packed row-major n×n A (sum over j in order, as a dot product). */
static void matvec(int n, const double *A, const double *x, double *y)
{
    int i, j;
    for (i = 0; i < n; ++i) {
        double acc = A[i * n] * x[0];
        for (j = 1; j < n; ++j) acc += A[i * n + j] * x[j];
        y[i] = acc;
    }
}

/* ------------------------------------------------------------------ parameters */
int fto_params_default(fto_params *par, int kind, int n, char *msg, size_t msg_len)
{
    int g, j;
    if (par == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_params_default: par is NULL");
    if (!kind_ok(kind))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_core: unknown observer kind %d; use 0..%d", kind,
                    FTO_N_KINDS - 1);
    if (n < 1 || n > FTO_MAX_JOINTS)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                    "fto_core: %s: number of joints must be 1..%d, got %d", KINDS[kind].name,
                    FTO_MAX_JOINTS, n);
    memset(par, 0, sizeof *par);
    par->kind = kind;
    par->n = n;
    par->alpha = fto_alpha_default(kind);
    for (g = 0; g < KINDS[kind].n_gains; ++g)
        for (j = 0; j < n; ++j) par->gain[g][j] = KINDS[kind].gain_defaults[g];
    par->max_step = 0.0;
    par->scheme = FTO_SCHEME_EULER;
    return FTO_OK;
}

int fto_params_check(const fto_params *par, char *msg, size_t msg_len)
{
    const kind_info *ki;
    int g, j;
    if (par == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: parameters are NULL");
    if (!kind_ok(par->kind))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_core: unknown observer kind %d; use 0..%d (GMO..STA)",
                    par->kind, FTO_N_KINDS - 1);
    ki = &KINDS[par->kind];
    if (par->n < 1 || par->n > FTO_MAX_JOINTS)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                    "fto_core: %s: number of joints must be 1..%d, got %d", ki->name, FTO_MAX_JOINTS,
                    par->n);
    if (ki->has_alpha && !(isfinite(par->alpha) && ki->alpha_low < par->alpha && par->alpha <= 1.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM, "fto_core: %s: alpha must satisfy %.4g < alpha <= 1, got %g",
                    ki->name, ki->alpha_low, par->alpha);
    for (g = 0; g < ki->n_gains; ++g)
        for (j = 0; j < par->n; ++j)
            if (!(isfinite(par->gain[g][j]) && par->gain[g][j] > 0.0))
                return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                            "fto_core: %s: gain %s of joint %d must be finite and > 0, got %g", ki->name,
                            ki->gain_names[g], j + 1, par->gain[g][j]);
    if (!(isfinite(par->max_step) && par->max_step >= 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                    "fto_core: %s: max_step must be finite and >= 0 s (0 for none), got %g", ki->name,
                    par->max_step);
    if (fto_scheme_name(par->scheme) == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                    "fto_core: %s: scheme must be %d (euler) or %d (implicit), got %d", ki->name,
                    FTO_SCHEME_EULER, FTO_SCHEME_IMPLICIT, par->scheme);
    return FTO_OK;
}

int fto_init(fto_state *s, const fto_params *par, char *msg, size_t msg_len)
{
    int rc;
    double a;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_init: state is NULL");
    rc = fto_params_check(par, msg, msg_len);
    if (rc != FTO_OK) return rc;
    memset(s, 0, sizeof *s);
    s->par = *par;
    if (!KINDS[par->kind].has_alpha) s->par.alpha = 1.0; /* ESO: the FTO path with alpha = 1 */
    if (!fto_kind_has_implicit(par->kind)) s->par.scheme = FTO_SCHEME_EULER; /* linear: no signed powers */
    s->n_states = KINDS[par->kind].n_states;
    a = s->par.alpha;
    s->expo[0] = a;
    s->expo[1] = 2 * a - 1;
    s->expo[2] = 3 * a - 2;
    return fto_reset(s);
}

int fto_reset(fto_state *s)
{
    if (s == NULL) return FTO_ERR_NULL;
    s->started = 0;
    s->has_held = 0;
    s->t_last = 0.0;
    s->n_samples = 0;
    memset(s->z, 0, sizeof s->z);
    memset(&s->held, 0, sizeof s->held);
    return FTO_OK;
}

/* ------------------------------------------------------------------ terms checks */
static int check_vec(const fto_state *s, const char *what, const double *v, int len, char *msg,
                     size_t msg_len)
{
    int i;
    if (v == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: %s needs the term %s, got NULL",
                    KINDS[s->par.kind].name, what);
    for (i = 0; i < len; ++i)
        if (!isfinite(v[i]))
            return fto_fail(msg, msg_len, FTO_ERR_INPUT,
                        "fto_core: %s: sample %llu: %s[%d] is not finite (%g); clean or crop the record",
                        KINDS[s->par.kind].name, s->n_samples, what, i, v[i]);
    return FTO_OK;
}

static int check_terms(const fto_state *s, const fto_terms *x, char *msg, size_t msg_len)
{
    int n = s->par.n, rc;
    if (x == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: terms are NULL");
    if (KINDS[s->par.kind].family == FTO_FAMILY_MOMENTUM) {
        if ((rc = check_vec(s, "p", x->p, n, msg, msg_len)) != FTO_OK) return rc;
        return check_vec(s, "tau_p", x->tau_p, n, msg, msg_len);
    }
    if ((rc = check_vec(s, "q", x->q, n, msg, msg_len)) != FTO_OK) return rc;
    if ((rc = check_vec(s, "qd", x->qd, n, msg, msg_len)) != FTO_OK) return rc;
    if ((rc = check_vec(s, "tau_a", x->tau_a, n, msg, msg_len)) != FTO_OK) return rc;
    if ((rc = check_vec(s, "M", x->M, n * n, msg, msg_len)) != FTO_OK) return rc;
    return check_vec(s, "Minv", x->Minv, n * n, msg, msg_len);
}

void fto_terms_view(const fto_terms_buf *buf, fto_terms *view)
{
    if (buf == NULL || view == NULL) return;
    view->p = buf->p;
    view->tau_p = buf->tau_p;
    view->q = buf->q;
    view->qd = buf->qd;
    view->tau_a = buf->tau_a;
    view->M = buf->M;
    view->Minv = buf->Minv;
}

static void copy_opt(double *dst, const double *src, int len)
{
    if (src != NULL) memcpy(dst, src, (size_t)len * sizeof *dst);
}

static void hold(fto_state *s, const fto_terms *x)
{
    int n = s->par.n;
    if (KINDS[s->par.kind].family == FTO_FAMILY_MOMENTUM) {
        copy_opt(s->held.p, x->p, n);
        copy_opt(s->held.tau_p, x->tau_p, n);
    } else {
        copy_opt(s->held.q, x->q, n);
        copy_opt(s->held.qd, x->qd, n);
        copy_opt(s->held.tau_a, x->tau_a, n);
        copy_opt(s->held.M, x->M, n * n);
        copy_opt(s->held.Minv, x->Minv, n * n);
    }
}

/* ------------------------------------------------------------------ the observers */
static void initial_state(fto_state *s, const fto_terms *x)
{
    int n = s->par.n, j;
    const double *Y = s->par.gain[0];
    memset(s->z, 0, sizeof s->z);
    switch (s->par.kind) {
    case FTO_GMO: /* I(0) = p(0) */
    case FTO_ESO: /* z1(0) = p(0), z2(0) = 0 */
    case FTO_FTO:
    case FTO_STA: /* p̂(0) = p(0), σ(0) = 0 */
        for (j = 0; j < n; ++j) s->z[0][j] = x->p[j];
        break;
    case FTO_FTO_REDUCED: /* z1(0) = q̇(0), z2(0) = 0 */
        for (j = 0; j < n; ++j) s->z[0][j] = x->qd[j];
        break;
    case FTO_FTO_BASIC: /* z1(0) = q(0), z2(0) = q̇(0), z3(0) = 0 */
        for (j = 0; j < n; ++j) {
            s->z[0][j] = x->q[j];
            s->z[1][j] = x->qd[j];
        }
        break;
    case FTO_NDOB: /* z(0) = −Y q̇(0) */
        for (j = 0; j < n; ++j) s->z[0][j] = -(Y[j] * x->qd[j]);
        break;
    default:
        break;
    }
    s->started = 1;
}

/* ż = f(z, x) into d; minv_tau_a = M⁻¹τ_a of x (velocity family, precomputed per interval). */
static void derivative(const fto_state *s, const double z[FTO_MAX_STATES][FTO_MAX_JOINTS],
                       const fto_terms *x, const double *minv_tau_a, double d[FTO_MAX_STATES][FTO_MAX_JOINTS])
{
    const int n = s->par.n;
    const double(*g)[FTO_MAX_JOINTS] = s->par.gain;
    const double *ex = s->expo;
    double w[FTO_MAX_JOINTS], v[FTO_MAX_JOINTS];
    int j;
    switch (s->par.kind) {
    case FTO_GMO:
        for (j = 0; j < n; ++j) d[0][j] = x->tau_p[j] + g[0][j] * (x->p[j] - z[0][j]);
        break;
    case FTO_ESO:
    case FTO_FTO:
        for (j = 0; j < n; ++j) {
            double sp[2];
            spow_chain(x->p[j] - z[0][j], ex, 2, sp);
            d[0][j] = z[1][j] + x->tau_p[j] + g[0][j] * sp[0];
            d[1][j] = g[1][j] * sp[1];
        }
        break;
    case FTO_FTO_REDUCED:
        for (j = 0; j < n; ++j) {
            double sp[2];
            spow_chain(x->qd[j] - z[0][j], ex, 2, sp);
            d[0][j] = z[1][j] + minv_tau_a[j] + g[0][j] * sp[0];
            d[1][j] = g[1][j] * sp[1];
        }
        break;
    case FTO_FTO_BASIC:
        for (j = 0; j < n; ++j) {
            double sp[3];
            spow_chain(x->q[j] - z[0][j], ex, 3, sp);
            d[0][j] = z[1][j] + g[0][j] * sp[0];
            d[1][j] = z[2][j] + minv_tau_a[j] + g[1][j] * sp[1];
            d[2][j] = g[2][j] * sp[2];
        }
        break;
    case FTO_NDOB: /* ż = −Y M⁻¹ (z + Y q̇ + τ_a) */
        for (j = 0; j < n; ++j) w[j] = z[0][j] + g[0][j] * x->qd[j] + x->tau_a[j];
        matvec(n, x->Minv, w, v);
        for (j = 0; j < n; ++j) d[0][j] = -g[0][j] * v[j];
        break;
    case FTO_STA:
        for (j = 0; j < n; ++j) {
            const double e = x->p[j] - z[0][j];
            d[0][j] = x->tau_p[j] + z[1][j] + g[0][j] * fto_spow(e, 0.5) + g[1][j] * e;
            d[1][j] = g[2][j] * sgn(e) + g[3][j] * e;
        }
        break;
    default:
        break;
    }
}

/* ------------------------------------------------------------------ the implicit scheme
 *
 * Implicit (backward) Euler of the signed-power observers, after the implicit discretisation of
 * sliding-mode / homogeneous systems: Acary & Brogliato, "Implicit Euler numerical scheme and chattering-free
 * implementation of sliding mode systems", Systems & Control Letters 59 (2010); Polyakov, Efimov & Brogliato,
 * "Consistent discretization of finite-time and fixed-time stable systems", SIAM J. Control Optim. 57 (2019);
 * Brogliato, Polyakov & Efimov, "The implicit discretization of the super-twisting sliding-mode control
 * algorithm", IEEE Trans. Autom. Control 65 (2020). The derivation for these observers:
 *
 * FTO / ESO / FTO_reduced (y = p or q̇, u = τ_p or M⁻¹τ_a, held over the step h; e = y − z1):
 *     z1⁺ = z1 + h (z2⁺ + u + K1⌈e⁺⌋^α),   z2⁺ = z2 + h K2⌈e⁺⌋^(2α−1),   e⁺ = y − z1⁺.
 * Eliminating z1⁺ and z2⁺:   e⁺ + hK1⌈e⁺⌋^α + h²K2⌈e⁺⌋^(2α−1) = r,   r = y − z1 − h z2 − h u.
 * FTO_basic (y = q):   e⁺ + hK1⌈e⁺⌋^α + h²K2⌈e⁺⌋^(2α−1) + h³K3⌈e⁺⌋^(3α−2) = y − z1 − h z2 − h² z3 − h² u,
 *     then z3⁺ = z3 + hK3⌈e⁺⌋^(3α−2), z2⁺ = z2 + h (z3⁺ + u + K2⌈e⁺⌋^(2α−1)), z1⁺ = y − e⁺.
 * STA (Brogliato, Polyakov & Efimov 2020): the sgn term is the set-valued Sgn, so
 *     (1 + hT2 + h²S2) e⁺ + hT1⌈e⁺⌋^½ + h²S1 ν = r,  ν ∈ Sgn(e⁺):
 *     |r| <= h²S1 gives e⁺ = 0 exactly with ν = r / (h²S1); else sgn e⁺ = sgn r = ν and the magnitude solves
 *     the same kind of equation with |r| − h²S1. Then σ⁺ = σ + h (S1 ν + S2 e⁺), p̂⁺ = p − e⁺.
 *
 * The left side F(e) is odd, continuous and strictly increasing (every coefficient > 0, every exponent in
 * (0, 1]), F(0) = 0 and |F(e)| >= |e|: one root, with the sign of r and |e⁺| <= |r|. Hence
 *   - consistency: F(e) = e + O(h) and the update is backward Euler, first order in h, so the scheme tends
 *     to the continuous observer as h → 0;
 *   - no chattering at e = 0: |e⁺| <= |r| and near 0 the lowest power dominates, |e⁺| ≈ (|r| / (h^k K))^(1/β)
 *     with 1/β > 1 — the error contracts super-linearly to 0 and cannot overshoot the sign (sgn e⁺ = sgn r);
 *   - exact steady states: a constant disturbance d on an input ramp y = y0 + c t with u = c − d has the
 *     fixed point e = 0, z2 = d for any h (no bias on a moving arm); no sub-steps are needed;
 *   - α = 1 (ESO) makes F linear: e⁺ = r / (1 + hK1 + h²K2) in closed form, the same code path as FTO(α = 1).
 *
 * implicit_root solves Σ c_i x^(a_i) = r for x >= 0 (c_i > 0, 0 < a_i <= 1) by Newton's method on
 * G(L) = log Σ c_i e^(a_i L) − log r, L = log x. G is a log-sum-exp of affine functions: convex and
 * increasing (slope in [min a_i, 1]), so Newton started above the root, at L0 = min_i log(r / c_i) / a_i
 * (every term alone <= r there), decreases monotonically to it, quadratically near it, and is exact in one
 * step when one term dominates (G then affine). It stops after a step <= FTO_IMPLICIT_STEP_TOL (the error
 * left is then ~1e-17 relative), after a step that does not decrease L (rounding level), or after
 * FTO_IMPLICIT_MAX_ITER iterations (bounded, deterministic, no allocation; ~4–8 iterations in practice).
 */
#define FTO_IMPLICIT_MAX_ITER 60
#define FTO_IMPLICIT_STEP_TOL 1e-9
#define FTO_IMPLICIT_MAX_TERMS 4

static double implicit_root(double r, int m, const double *c, const double *a)
{
    double lr, L, csum = 0.0;
    int i, it, linear = 1;
    if (!(r > 0.0)) return 0.0;
    for (i = 0; i < m; ++i) {
        csum += c[i];
        if (a[i] != 1.0) linear = 0;
    }
    if (linear) return r / csum;
    lr = log(r);
    L = HUGE_VAL;
    for (i = 0; i < m; ++i) {
        const double Li = (lr - log(c[i])) / a[i];
        if (Li < L) L = Li;
    }
    for (it = 0; it < FTO_IMPLICIT_MAX_ITER; ++it) {
        double g = 0.0, dg = 0.0, step;
        for (i = 0; i < m; ++i) {
            const double ti = c[i] * exp(a[i] * L);
            g += ti;
            dg += a[i] * ti;
        }
        if (!(g > 0.0 && dg > 0.0 && isfinite(g))) break; /* x underflows: the root is 0 to double range */
        step = (log(g) - lr) * g / dg;
        if (!(step > 0.0)) break;
        L -= step;
        if (step <= FTO_IMPLICIT_STEP_TOL) break;
    }
    return exp(L);
}

/* e⁺ of Σ c_i ⌈e⁺⌋^(a_i) = r (odd in r). */
static double implicit_error(double r, int m, const double *c, const double *a)
{
    const double x = implicit_root(fabs(r), m, c, a);
    return (r < 0.0) ? -x : x;
}

/* One implicit step of length h over z with the terms x held; minv_tau_a = M⁻¹τ_a of x (velocity family). */
static void implicit_step(const fto_state *s, double z[FTO_MAX_STATES][FTO_MAX_JOINTS], const fto_terms *x,
                          const double *minv_tau_a, double h)
{
    const int n = s->par.n;
    const double(*g)[FTO_MAX_JOINTS] = s->par.gain;
    const double *ex = s->expo, hh = h * h;
    double c[FTO_IMPLICIT_MAX_TERMS], a[FTO_IMPLICIT_MAX_TERMS];
    int j;
    switch (s->par.kind) {
    case FTO_ESO:
    case FTO_FTO:
    case FTO_FTO_REDUCED:
        a[0] = 1.0;
        a[1] = ex[0];
        a[2] = ex[1];
        c[0] = 1.0;
        for (j = 0; j < n; ++j) {
            const int mom = s->par.kind != FTO_FTO_REDUCED;
            const double y = mom ? x->p[j] : x->qd[j], u = mom ? x->tau_p[j] : minv_tau_a[j];
            const double r = y - z[0][j] - h * z[1][j] - h * u;
            double e;
            c[1] = h * g[0][j];
            c[2] = hh * g[1][j];
            e = implicit_error(r, 3, c, a);
            z[1][j] = z[1][j] + h * g[1][j] * fto_spow(e, ex[1]);
            z[0][j] = y - e;
        }
        break;
    case FTO_FTO_BASIC:
        a[0] = 1.0;
        a[1] = ex[0];
        a[2] = ex[1];
        a[3] = ex[2];
        c[0] = 1.0;
        for (j = 0; j < n; ++j) {
            const double y = x->q[j], u = minv_tau_a[j];
            const double r = y - z[0][j] - h * z[1][j] - hh * z[2][j] - hh * u;
            double e, z3;
            c[1] = h * g[0][j];
            c[2] = hh * g[1][j];
            c[3] = hh * h * g[2][j];
            e = implicit_error(r, 4, c, a);
            z3 = z[2][j] + h * g[2][j] * fto_spow(e, ex[2]);
            z[1][j] = z[1][j] + h * (z3 + u + g[1][j] * fto_spow(e, ex[1]));
            z[2][j] = z3;
            z[0][j] = y - e;
        }
        break;
    case FTO_STA:
        a[0] = 1.0;
        a[1] = 0.5;
        for (j = 0; j < n; ++j) {
            const double y = x->p[j], u = x->tau_p[j];
            const double r = y - z[0][j] - h * z[1][j] - h * u, th = hh * g[2][j];
            double e, nu;
            if (fabs(r) <= th) {
                e = 0.0;
                nu = r / th;
            } else {
                c[0] = 1.0 + h * g[1][j] + hh * g[3][j];
                c[1] = h * g[0][j];
                nu = sgn(r);
                e = nu * implicit_root(fabs(r) - th, 2, c, a);
            }
            z[1][j] = z[1][j] + h * (g[2][j] * nu + g[3][j] * e);
            z[0][j] = y - e;
        }
        break;
    default:
        break;
    }
}

int fto_start(fto_state *s, const fto_terms *x, char *msg, size_t msg_len)
{
    int rc;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_start: state is NULL");
    if ((rc = check_terms(s, x, msg, msg_len)) != FTO_OK) return rc;
    initial_state(s, x);
    return FTO_OK;
}

/* One step of the scheme (explicit or implicit Euler) over h with x held; x already checked. */
static int advance_checked(fto_state *s, const fto_terms *x, double h, char *msg, size_t msg_len)
{
    const int n = s->par.n, ns = s->n_states;
    const double max_step = s->par.max_step;
    double z[FTO_MAX_STATES][FTO_MAX_JOINTS], d[FTO_MAX_STATES][FTO_MAX_JOINTS];
    double minv_tau_a[FTO_MAX_JOINTS];
    double m = 1.0, hs;
    long r, steps;
    int i, j;
    if (!(isfinite(h) && h > 0.0))
        return fto_fail(msg, msg_len, FTO_ERR_TIME,
                    "fto_core: %s: sample %llu: time step h = %g s must be finite and > 0 (time must increase)",
                    KINDS[s->par.kind].name, s->n_samples, h);
    if (max_step > 0.0 && h > max_step) {
        m = ceil(h / max_step - FTO_SUBSTEP_SLACK);
        if (m < 1.0) m = 1.0;
        if (m > FTO_MAX_SUBSTEPS)
            return fto_fail(msg, msg_len, FTO_ERR_PARAM,
                        "fto_core: %s: max_step = %g s needs %.3g sub-steps for h = %g s (limit %.0f); "
                        "raise max_step", KINDS[s->par.kind].name, max_step, m, h, FTO_MAX_SUBSTEPS);
    }
    steps = (long)m;
    hs = h / m;
    if (KINDS[s->par.kind].family == FTO_FAMILY_VELOCITY) matvec(n, x->Minv, x->tau_a, minv_tau_a);
    /* integrate a copy: a diverged step leaves the state as it was (the caller may reset or go on) */
    memcpy(z, s->z, sizeof z);
    for (r = 0; r < steps; ++r) {
        if (s->par.scheme == FTO_SCHEME_IMPLICIT) {
            implicit_step(s, z, x, minv_tau_a, hs);
            continue;
        }
        derivative(s, (const double(*)[FTO_MAX_JOINTS])z, x, minv_tau_a, d);
        for (i = 0; i < ns; ++i)
            for (j = 0; j < n; ++j) z[i][j] = z[i][j] + hs * d[i][j];
    }
    for (i = 0; i < ns; ++i)
        for (j = 0; j < n; ++j)
            if (!isfinite(z[i][j]))
                return fto_fail(msg, msg_len, FTO_ERR_DIVERGED,
                            "fto_core: %s: sample %llu: the observer state diverged (z%d[%d] = %g); "
                            "lower the gains or set max_step", KINDS[s->par.kind].name, s->n_samples, i + 1,
                            j, z[i][j]);
    memcpy(s->z, z, sizeof z);
    return FTO_OK;
}

int fto_advance(fto_state *s, const fto_terms *x, double h, char *msg, size_t msg_len)
{
    int rc;
    if (s == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_advance: state is NULL");
    if (!s->started)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_core: %s: advance before start; call fto_start first",
                    KINDS[s->par.kind].name);
    if ((rc = check_terms(s, x, msg, msg_len)) != FTO_OK) return rc;
    return advance_checked(s, x, h, msg, msg_len);
}

static void estimate_checked(const fto_state *s, const fto_terms *x, double *out)
{
    const int n = s->par.n;
    const double(*g)[FTO_MAX_JOINTS] = s->par.gain;
    int j;
    switch (s->par.kind) {
    case FTO_GMO:
        for (j = 0; j < n; ++j) out[j] = g[0][j] * (x->p[j] - s->z[0][j]);
        break;
    case FTO_ESO:
    case FTO_FTO:
    case FTO_STA:
        for (j = 0; j < n; ++j) out[j] = s->z[1][j];
        break;
    case FTO_FTO_REDUCED:
        matvec(n, x->M, s->z[1], out);
        break;
    case FTO_FTO_BASIC:
        matvec(n, x->M, s->z[2], out);
        break;
    case FTO_NDOB:
        for (j = 0; j < n; ++j) out[j] = s->z[0][j] + g[0][j] * x->qd[j];
        break;
    default:
        break;
    }
}

int fto_estimate(const fto_state *s, const fto_terms *x, double *out, char *msg, size_t msg_len)
{
    if (s == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_estimate: state or output is NULL");
    if (!s->started)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "fto_core: %s: estimate before start; call fto_start first",
                    KINDS[s->par.kind].name);
    switch (s->par.kind) { /* the terms each output reads */
    case FTO_GMO:
        if (x == NULL || x->p == NULL)
            return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: GMO's estimate needs the term p, got NULL");
        break;
    case FTO_FTO_REDUCED:
    case FTO_FTO_BASIC:
        if (x == NULL || x->M == NULL)
            return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: %s's estimate needs the term M, got NULL",
                        KINDS[s->par.kind].name);
        break;
    case FTO_NDOB:
        if (x == NULL || x->qd == NULL)
            return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_core: NDOB's estimate needs the term qd, got NULL");
        break;
    default:
        break;
    }
    estimate_checked(s, x, out);
    return FTO_OK;
}

int fto_stream_step(fto_state *s, double t, const fto_terms *x, double *out, char *msg, size_t msg_len)
{
    int rc;
    fto_terms held;
    if (s == NULL || out == NULL)
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_stream_step: state or output is NULL");
    if (!isfinite(t))
        return fto_fail(msg, msg_len, FTO_ERR_INPUT, "fto_core: %s: sample %llu: time t = %g is not finite",
                    KINDS[s->par.kind].name, s->n_samples, t);
    if ((rc = check_terms(s, x, msg, msg_len)) != FTO_OK) return rc;
    if (!s->has_held) {
        initial_state(s, x);
    } else {
        fto_terms_view(&s->held, &held);
        rc = advance_checked(s, &held, t - s->t_last, msg, msg_len);
        if (rc != FTO_OK) return rc;
    }
    hold(s, x);
    s->t_last = t;
    s->has_held = 1;
    s->n_samples++;
    estimate_checked(s, x, out);
    return FTO_OK;
}

static void series_row(const fto_series *sr, size_t k, int n, fto_terms *x)
{
    const size_t v = k * (size_t)n, m = k * (size_t)n * (size_t)n;
    x->p = sr->p ? sr->p + v : NULL;
    x->tau_p = sr->tau_p ? sr->tau_p + v : NULL;
    x->q = sr->q ? sr->q + v : NULL;
    x->qd = sr->qd ? sr->qd + v : NULL;
    x->tau_a = sr->tau_a ? sr->tau_a + v : NULL;
    x->M = sr->M ? sr->M + m : NULL;
    x->Minv = sr->Minv ? sr->Minv + m : NULL;
}

/* fto_run's samples k.. for the explicit-Euler momentum observers (GMO, ESO, FTO) after a held sample `prev`
 * (t_prev): per sample exactly the operations of check_terms, advance_checked (one step: h needs no sub-step)
 * and estimate_checked, in their order, on the state kept in locals (no copies of z per sample): the same
 * numbers. Returns the first sample not done — one whose time or terms are not finite, whose step is not > 0
 * or needs sub-steps, or whose state diverges: the general loop does that one and names any problem. s->z
 * and s->n_samples hold the state after the samples done; *prev and *t_prev their last. */
static size_t run_momentum_euler(fto_state *s, size_t k, size_t N, const double *t, const fto_series *sr,
                                 double *out, fto_terms *prev, double *t_prev)
{
    const int n = s->par.n, kind = s->par.kind;
    const double(*g)[FTO_MAX_JOINTS] = (const double(*)[FTO_MAX_JOINTS])s->par.gain;
    const double *ex = s->expo, max_step = s->par.max_step;
    double z0[FTO_MAX_JOINTS], z1[FTO_MAX_JOINTS], p_prev[FTO_MAX_JOINTS], tp_prev[FTO_MAX_JOINTS];
    double n0[FTO_MAX_JOINTS], n1[FTO_MAX_JOINTS];
    double tp = *t_prev;
    size_t start = k;
    int j;
    for (j = 0; j < n; ++j) {
        z0[j] = s->z[0][j];
        z1[j] = s->z[1][j];
        p_prev[j] = prev->p[j];
        tp_prev[j] = prev->tau_p[j];
    }
    for (; k < N; ++k) {
        const double *p = sr->p + k * (size_t)n, *tau_p = sr->tau_p + k * (size_t)n;
        const double h = t[k] - tp;
        int ok = isfinite(t[k]) && isfinite(h) && h > 0.0;
        if (ok && max_step > 0.0 && h > max_step) {
            double m = ceil(h / max_step - FTO_SUBSTEP_SLACK);
            ok = !(m > 1.0);
        }
        for (j = 0; ok && j < n; ++j) ok = isfinite(p[j]) && isfinite(tau_p[j]);
        if (!ok) break;
        if (kind == FTO_GMO) {
            for (j = 0; j < n; ++j) {
                const double d0 = tp_prev[j] + g[0][j] * (p_prev[j] - z0[j]);
                n0[j] = z0[j] + h * d0;
                ok = ok && isfinite(n0[j]);
            }
            if (!ok) break;
            for (j = 0; j < n; ++j) {
                z0[j] = n0[j];
                out[k * (size_t)n + j] = g[0][j] * (p[j] - z0[j]);
            }
        } else {
            for (j = 0; j < n; ++j) {
                double sp[2], d0, d1;
                spow_chain(p_prev[j] - z0[j], ex, 2, sp);
                d0 = z1[j] + tp_prev[j] + g[0][j] * sp[0];
                d1 = g[1][j] * sp[1];
                n0[j] = z0[j] + h * d0;
                n1[j] = z1[j] + h * d1;
                ok = ok && isfinite(n0[j]) && isfinite(n1[j]);
            }
            if (!ok) break;
            for (j = 0; j < n; ++j) {
                z0[j] = n0[j];
                z1[j] = n1[j];
                out[k * (size_t)n + j] = z1[j];
            }
        }
        for (j = 0; j < n; ++j) {
            p_prev[j] = p[j];
            tp_prev[j] = tau_p[j];
        }
        tp = t[k];
        s->n_samples++;
    }
    for (j = 0; j < n; ++j) {
        s->z[0][j] = z0[j];
        if (kind != FTO_GMO) s->z[1][j] = z1[j];
    }
    if (k > start) {
        series_row(sr, k - 1, n, prev);
        *t_prev = tp;
    }
    return k;
}

int fto_run(fto_state *s, size_t N, const double *t, const fto_series *series, double *out,
            size_t *n_done, char *msg, size_t msg_len)
{
    fto_terms prev, cur;
    double t_prev;
    size_t k;
    int rc = FTO_OK, have_prev, n, fast;
    if (n_done != NULL) *n_done = 0;
    if (s == NULL || series == NULL || (N > 0 && (t == NULL || out == NULL)))
        return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_run: state, time, series or output is NULL");
    n = s->par.n;
    have_prev = s->has_held;
    fto_terms_view(&s->held, &prev);
    t_prev = s->t_last;
    fast = s->par.scheme == FTO_SCHEME_EULER && series->p != NULL && series->tau_p != NULL &&
           (s->par.kind == FTO_GMO || s->par.kind == FTO_ESO || s->par.kind == FTO_FTO);
    for (k = 0; k < N; ++k) {
        if (fast && have_prev && (k = run_momentum_euler(s, k, N, t, series, out, &prev, &t_prev)) >= N) break;
        series_row(series, k, n, &cur);
        if (!isfinite(t[k])) {
            rc = fto_fail(msg, msg_len, FTO_ERR_INPUT, "fto_core: %s: sample %llu: time t = %g is not finite",
                      KINDS[s->par.kind].name, s->n_samples, t[k]);
            break;
        }
        if ((rc = check_terms(s, &cur, msg, msg_len)) != FTO_OK) break;
        if (!have_prev) {
            initial_state(s, &cur);
        } else if ((rc = advance_checked(s, &prev, t[k] - t_prev, msg, msg_len)) != FTO_OK) {
            break;
        }
        estimate_checked(s, &cur, out + k * (size_t)n);
        prev = cur;
        t_prev = t[k];
        have_prev = 1;
        s->n_samples++;
    }
    if (have_prev && k > 0) { /* remember the last finished sample for the next block / stream step */
        hold(s, &prev);
        s->t_last = t_prev;
        s->has_held = 1;
    }
    if (n_done != NULL) *n_done = k;
    return rc;
}

/* ------------------------------------------------------------------ a restored state (FMU set/deserialize)
 * `ref` is the state fto_init builds from the parameters the restored state claims (its FMU slots); every
 * parameter-derived field of `got` must equal it, the dynamic fields must be in range and finite. On success
 * the dynamic fields are copied into `ref`, which is the state to use. A field added to fto_state is either
 * derived (rebuilt by fto_init, compared here) or dynamic (copied and checked here). */
static int all_finite(const double *v, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

int fto_adopt_restored(const fto_state *got, fto_state *ref, char *msg, size_t msg_len)
{
    int g, j;
    if (got == NULL || ref == NULL) return fto_fail(msg, msg_len, FTO_ERR_NULL, "fto_adopt_restored: NULL state");
    if (got->par.kind != ref->par.kind || got->par.n != ref->par.n)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core kind %d, n %d, but the parameters give kind %d, n %d",
                        got->par.kind, got->par.n, ref->par.kind, ref->par.n);
    if (got->par.alpha != ref->par.alpha || got->par.max_step != ref->par.max_step)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core alpha %g, max_step %g differ from the parameters' %g, %g",
                        got->par.alpha, got->par.max_step, ref->par.alpha, ref->par.max_step);
    if (got->par.scheme != ref->par.scheme)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core scheme %d differs from the parameters' %d",
                        got->par.scheme, ref->par.scheme);
    for (g = 0; g < FTO_MAX_GAINS; g++)
        for (j = 0; j < FTO_MAX_JOINTS; j++)
            if (got->par.gain[g][j] != ref->par.gain[g][j])
                return fto_fail(msg, msg_len, FTO_ERR_STATE, "core gain %d of joint %d = %g differs from the "
                                "parameters' %g", g + 1, j + 1, got->par.gain[g][j], ref->par.gain[g][j]);
    if (got->n_states != ref->n_states)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core n_states = %d, observer kind %d has %d", got->n_states,
                        ref->par.kind, ref->n_states);
    for (j = 0; j < FTO_MAX_STATES; j++)
        if (got->expo[j] != ref->expo[j])
            return fto_fail(msg, msg_len, FTO_ERR_STATE, "core exponent %d = %g, alpha gives %g", j + 1,
                            got->expo[j], ref->expo[j]);
    if (got->started != 1)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core started = %d in step mode (must be 1)", got->started);
    if (got->has_held != 0 && got->has_held != 1)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core has_held = %d is not 0 or 1", got->has_held);
    if (!isfinite(got->t_last) || (double)got->n_samples > 9007199254740992.0)
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core t_last = %g s, n_samples = %llu out of range",
                        got->t_last, (unsigned long long)got->n_samples);
    if (!all_finite(&got->z[0][0], sizeof got->z / sizeof(double)))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core state z is not finite");
    if (!all_finite(got->held.p, sizeof got->held / sizeof(double)))
        return fto_fail(msg, msg_len, FTO_ERR_STATE, "core held sample is not finite");
    memcpy(ref->z, got->z, sizeof ref->z);
    ref->started = got->started;
    ref->has_held = got->has_held;
    ref->t_last = got->t_last;
    ref->n_samples = got->n_samples;
    ref->held = got->held;
    return FTO_OK;
}
