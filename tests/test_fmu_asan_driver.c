/*
 * test_fmu_asan_driver.c — hostile use of an fto-fmi FMU, linked statically with the FMI glue, the model and
 * the core, built with -fsanitize=address,undefined by tests/test_fmu_hostile.py.
 *
 * Compile with -DDRIVER_FMI=2 or 3 and the model's generated model_config.h on the include path; the
 * FtoObserver cases run unless -DDRIVER_ARM (TwoLinkArm). Every case that must fail is checked to return an
 * error status AND to have logged an error message; the driver prints "driver ok <checks>" and exits 0, or
 * prints the failed check and exits 1. Memory errors and undefined behaviour abort through the sanitizers.
 * Besides wrong calls and values: forged FMU states (one field each, serialized and in memory) refused with a
 * message and the instance stepping on, refused sets that change nothing, capped step counts, a master that
 * adds up time, messages that name this FMI version's functions.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_common.h" /* the generated tables (model_config.h) */

#if DRIVER_FMI == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

static int n_errors_logged = 0, n_checks = 0;
static char last_message[1024];

static void fail(const char *what, int line) {
    fprintf(stderr, "driver: check failed at line %d: %s (last message: %s)\n", line, what, last_message);
    exit(1);
}

#define CHECK(cond) do { n_checks++; if (!(cond)) fail(#cond, __LINE__); } while (0)
/* the call must fail and log an error */
#define MUST_FAIL(call) do {                                                                               \
        int before_ = n_errors_logged;                                                                     \
        int st_ = (int)(call);                                                                             \
        n_checks++;                                                                                        \
        if (st_ < 3) fail("expected an error status: " #call, __LINE__);                                 \
        if (n_errors_logged == before_) fail("expected a logged error: " #call, __LINE__);               \
    } while (0)
#define MUST_PASS(call) do { int st_ = (int)(call); n_checks++; if (st_ != 0) fail(#call, __LINE__); } while (0)

#if DRIVER_FMI == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env, (void)name, (void)category;
    if (status >= fmi2Error) n_errors_logged++;
    snprintf(last_message, sizeof last_message, "%s", message != NULL ? message : "");
}
static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
typedef fmi2Component inst_t;
typedef fmi2ValueReference vr_t;

static inst_t make(const char *token) {
    return fmi2Instantiate("driver", fmi2CoSimulation, token, "", &callbacks, fmi2False, fmi2False);
}
static int enter(inst_t c) {
    int st = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    return st != 0 ? st : (int)fmi2EnterInitializationMode(c);
}
/* FMI 2 value reference of element elem of variable var: the generated table, searched */
static vr_t vr2(int var, int elem) {
    int vr;
    for (vr = 1; vr <= MODEL_N_FMI2_VRS; vr++)
        if (MODEL_FMI2_REFS[vr - 1].var == var && MODEL_FMI2_REFS[vr - 1].elem == elem) return (vr_t)vr;
    return 0;
}
static int set_real(inst_t c, int var, int elem, double v) {
    vr_t r = vr2(var, elem);
    return fmi2SetReal(c, &r, 1, &v);
}
static int set_enum(inst_t c, int var, long long v) {
    vr_t r = vr2(var, 0);
    fmi2Integer x = (fmi2Integer)v;
    return fmi2SetInteger(c, &r, 1, &x);
}
static int get_real(inst_t c, int var, int elem, double *v) {
    vr_t r = vr2(var, elem);
    return fmi2GetReal(c, &r, 1, v);
}
static int step(inst_t c, double t, double h) { return fmi2DoStep(c, t, h, fmi2True); }
#define EXIT_INIT fmi2ExitInitializationMode
#define TERMINATE fmi2Terminate
#define RESET fmi2Reset
#define FREE fmi2FreeInstance
typedef fmi2FMUstate state_t;
static int get_state(inst_t c, state_t *s) { return fmi2GetFMUstate(c, s); }
static int set_state(inst_t c, state_t s) { return fmi2SetFMUstate(c, s); }
static int free_state(inst_t c, state_t *s) { return fmi2FreeFMUstate(c, s); }
static int state_size(inst_t c, state_t s, size_t *n) { return fmi2SerializedFMUstateSize(c, s, n); }
static int serialize(inst_t c, state_t s, unsigned char *b, size_t n) {
    return fmi2SerializeFMUstate(c, s, (fmi2Byte *)b, n);
}
static int deserialize(inst_t c, const unsigned char *b, size_t n, state_t *s) {
    return fmi2DeSerializeFMUstate(c, (const fmi2Byte *)b, n, s);
}
#define PREFIX "fmi2"

#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env, (void)category;
    if (status >= fmi3Error) n_errors_logged++;
    snprintf(last_message, sizeof last_message, "%s", message != NULL ? message : "");
}
typedef fmi3Instance inst_t;
typedef fmi3ValueReference vr_t;

static inst_t make(const char *token) {
    return fmi3InstantiateCoSimulation("driver", token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                       NULL, logger, NULL);
}
static int enter(inst_t c) { return fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0); }
/* FMI 3: arrays are written whole; set element elem by read-modify-write */
static int set_real(inst_t c, int var, int elem, double v) {
    vr_t r = (vr_t)(var + 1);
    double vals[MODEL_N_JOINTS] = {0};
    size_t n = 1;
    if (var == V_q || var == V_qd || var == V_tau
#ifndef DRIVER_ARM
        || var == V_K1 || var == V_threshold
#endif
    )
        n = MODEL_N_JOINTS;
    if (n > 1) {
        size_t k;
        for (k = 0; k < n; k++) vals[k] = 0.1;
    }
    vals[elem] = v;
    return fmi3SetFloat64(c, &r, 1, vals, n);
}
static int set_enum(inst_t c, int var, long long v) {
    vr_t r = (vr_t)(var + 1);
    fmi3Int64 x = v;
    return fmi3SetInt64(c, &r, 1, &x, 1);
}
static int get_real(inst_t c, int var, int elem, double *v) {
    vr_t r = (vr_t)(var + 1);
    double vals[MODEL_N_JOINTS];
    int st = fmi3GetFloat64(c, &r, 1, vals, MODEL_N_JOINTS);
    if (st == 0) *v = vals[elem];
    return st;
}
static int step(inst_t c, double t, double h) {
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    return fmi3DoStep(c, t, h, fmi3True, &ev, &term, &early, &last);
}
#define EXIT_INIT fmi3ExitInitializationMode
#define TERMINATE fmi3Terminate
#define RESET fmi3Reset
#define FREE fmi3FreeInstance
typedef fmi3FMUState state_t;
static int get_state(inst_t c, state_t *s) { return fmi3GetFMUState(c, s); }
static int set_state(inst_t c, state_t s) { return fmi3SetFMUState(c, s); }
static int free_state(inst_t c, state_t *s) { return fmi3FreeFMUState(c, s); }
static int state_size(inst_t c, state_t s, size_t *n) { return fmi3SerializedFMUStateSize(c, s, n); }
static int serialize(inst_t c, state_t s, unsigned char *b, size_t n) {
    return fmi3SerializeFMUState(c, s, (fmi3Byte *)b, n);
}
static int deserialize(inst_t c, const unsigned char *b, size_t n, state_t *s) {
    return fmi3DeserializeFMUState(c, (const fmi3Byte *)b, n, s);
}
#define PREFIX "fmi3"
#endif

/* The error message just logged names a function of this FMI version. */
#define NAMED_FOR_VERSION() CHECK(strncmp(last_message, PREFIX, 4) == 0)

/* Forge one field of a genuine state (serialized, and in memory): both must be refused with a message naming
 * the forgery, and the instance must step on from where it was (at t_now). */
typedef void (*forge_fn)(mc_saved *);
static void forged_states(inst_t c, double t_now, const forge_fn *forges, int n_forges) {
    state_t genuine = NULL, mem = NULL, got = NULL;
    size_t size = 0;
    unsigned char *buf, *bad;
    mc_saved tmp;
    int k;
    MUST_PASS(get_state(c, &genuine));
    MUST_PASS(state_size(c, genuine, &size));
    CHECK(size == 24 + sizeof(mc_saved));
    buf = (unsigned char *)malloc(size);
    bad = (unsigned char *)malloc(size);
    CHECK(buf != NULL && bad != NULL);
    MUST_PASS(serialize(c, genuine, buf, size));
    for (k = 0; k < n_forges; k++) {
        memcpy(bad, buf, size);
        memcpy(&tmp, bad + 24, sizeof tmp);
        forges[k](&tmp);
        memcpy(bad + 24, &tmp, sizeof tmp);
        got = NULL;
        MUST_FAIL(deserialize(c, bad, size, &got));
        CHECK(got == NULL);
        CHECK(strstr(last_message, "forged or corrupt state") != NULL);
        NAMED_FOR_VERSION();
        mem = NULL;
        MUST_PASS(get_state(c, &mem));
        forges[k]((mc_saved *)mem); /* white box: the state handle is an mc_saved */
        MUST_FAIL(set_state(c, mem));
        CHECK(strstr(last_message, "forged or corrupt state") != NULL);
        MUST_PASS(free_state(c, &mem));
    }
    MUST_PASS(deserialize(c, buf, size, &got)); /* the genuine bytes still pass */
    MUST_PASS(set_state(c, got));
    MUST_PASS(free_state(c, &got));
    MUST_PASS(free_state(c, &genuine));
    MUST_PASS(step(c, t_now, 1e-3));
    free(buf);
    free(bad);
}

#ifndef DRIVER_ARM
static void f_kind(mc_saved *s) { s->d.m.obs.par.kind = 0x7fffffff; }
static void f_n_states(mc_saved *s) { s->d.m.obs.n_states = 0x7fffffff; }
static void f_n_joints(mc_saved *s) { s->d.m.obs.par.n = FTO_MAX_JOINTS + 1; }
static void f_z_nan(mc_saved *s) { s->d.m.obs.z[1][0] = NAN; }
static void f_expo(mc_saved *s) { s->d.m.obs.expo[1] = NAN; }
static void f_gain(mc_saved *s) { s->d.m.obs.par.gain[0][1] = -1.0; }
static void f_started(mc_saved *s) { s->d.m.obs.started = 7; }
static void f_phase(mc_saved *s) { s->d.phase = 3; }
static void f_n_steps(mc_saved *s) { s->d.n_steps = 1ULL << 60; }
static void f_slot_kind(mc_saved *s) { s->d.i[S_observer] = 99; }
static void f_slot_output(mc_saved *s) { s->d.r[S_tau_ext] = NAN; }
static void f_slot_bool(mc_saved *s) { s->d.b[S_collision] = 5; }
static const forge_fn OBSERVER_FORGES[] = {f_kind, f_n_states, f_n_joints, f_z_nan, f_expo, f_gain, f_started,
                                           f_phase, f_n_steps, f_slot_kind, f_slot_output, f_slot_bool};

static void observer_hardening(void) {
    inst_t c = make(INSTANTIATION_TOKEN);
    double v, t;
    int k;
    CHECK(c != NULL);
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    for (k = 0, t = 0.0; k < 20; k++, t += 1e-3) {
        MUST_PASS(set_real(c, V_q, 0, 0.01 * k));
        MUST_PASS(step(c, t, 1e-3));
    }
    forged_states(c, t, OBSERVER_FORGES, (int)(sizeof OBSERVER_FORGES / sizeof OBSERVER_FORGES[0]));
    t += 1e-3;
    /* a refused set changes nothing */
    MUST_PASS(get_real(c, V_q, 0, &v));
#if DRIVER_FMI == 2
    {
        fmi2ValueReference r[2] = {vr2(V_q, 0), vr2(V_q, 1)};
        fmi2Real bad[2] = {0.3, NAN}, now;
        MUST_FAIL(fmi2SetReal(c, r, 2, bad));
        NAMED_FOR_VERSION();
        MUST_PASS(fmi2GetReal(c, r, 1, &now));
        CHECK(now == v);
    }
#else
    {
        fmi3ValueReference thr = V_threshold + 1, q = V_q + 1;
        fmi3Float64 three[3] = {5.0, 6.0, 7.0}, two[2], bad[2] = {0.3, NAN};
        MUST_FAIL(fmi3SetFloat64(c, &thr, 1, three, 3));
        NAMED_FOR_VERSION();
        MUST_PASS(fmi3GetFloat64(c, &thr, 1, two, 2));
        CHECK(two[0] == 2.0 && two[1] == 2.0);
        MUST_FAIL(fmi3SetFloat64(c, &q, 1, bad, 2));
        MUST_PASS(fmi3GetFloat64(c, &q, 1, two, 2));
        CHECK(two[0] == v);
    }
#endif
    /* huge and tiny steps: errors or finite results, never a crash */
    MUST_FAIL(step(c, t, INFINITY));
    NAMED_FOR_VERSION();
    if (step(c, t, 1e300) == 0) t += 1e300;
    MUST_PASS(RESET(c));
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    MUST_PASS(step(c, 0.0, 1e-13));
    MUST_PASS(step(c, 1e-13, 4e-3)); /* coarse: a warning, not an error */
    FREE(c);
}

static void observer_cases(void) {
    inst_t c, many[300];
    double v, t;
    int k, i;

    /* wrong token, missing name */
    CHECK(make("{not-the-token}") == NULL);
    CHECK(n_errors_logged > 0 && strstr(last_message, "does not match") != NULL);

    c = make(INSTANTIATION_TOKEN);
    CHECK(c != NULL);
    /* calls in the wrong state */
    MUST_FAIL(step(c, 0.0, 1e-3));
    MUST_FAIL(get_real(c, V_tau_ext, 0, &v));
    MUST_FAIL(EXIT_INIT(c));
    /* invalid parameters and inputs are rejected at set */
    MUST_FAIL(set_real(c, V_alpha, 0, 0.4));
    MUST_FAIL(set_real(c, V_alpha, 0, NAN));
    MUST_FAIL(set_real(c, V_K1, 1, -5.0));
    MUST_FAIL(set_real(c, V_tau_ext, 0, 1.0));
    MUST_FAIL(set_enum(c, V_observer, 0));
    MUST_FAIL(set_enum(c, V_observer, 99));
    MUST_PASS(enter(c));
    MUST_FAIL(set_real(c, V_q, 0, NAN));
    MUST_FAIL(set_real(c, V_qd, 1, INFINITY));
    MUST_FAIL(set_real(c, V_tau, 0, -INFINITY));
    /* FTO_basic with alpha 0.6 passes the table's range but not the observer's: exit init fails */
    MUST_PASS(set_enum(c, V_observer, 5));
    MUST_PASS(set_real(c, V_alpha, 0, 0.6));
    MUST_FAIL(EXIT_INIT(c));
    MUST_FAIL(step(c, 0.0, 1e-3)); /* error state */
    MUST_PASS(RESET(c));
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    MUST_FAIL(set_real(c, V_alpha, 0, 0.8)); /* fixed parameter in step mode */
    MUST_PASS(set_real(c, V_threshold, 0, 3.0)); /* tunable */
    MUST_FAIL(step(c, 0.0, 0.0));
    MUST_FAIL(step(c, 0.0, -1e-3));
    MUST_FAIL(step(c, 0.0, NAN));
    MUST_FAIL(step(c, 5.0, 1e-3)); /* not where the FMU is */
    /* wild but finite inputs: the state may diverge (error) but never crashes */
    for (k = 0, t = 0.0; k < 2000; k++) {
        double x = (k % 7 == 0) ? 1e300 : (k % 3 == 0 ? -1e-300 : (double)k);
        set_real(c, V_q, k % 2, x);
        set_real(c, V_tau, k % 2, -x);
        if (step(c, t, (k % 5 + 1) * 1e-3) != 0) break;
        t += (k % 5 + 1) * 1e-3;
        get_real(c, V_tau_ext, 0, &v);
    }
    MUST_PASS(RESET(c));
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    MUST_PASS(step(c, 0.0, 1e-3));
    MUST_PASS(get_real(c, V_tau_ext, 1, &v));
    CHECK(isfinite(v));
    MUST_PASS(TERMINATE(c));
    MUST_FAIL(set_real(c, V_q, 0, 0.1)); /* set after terminate */
    MUST_FAIL(step(c, 1e-3, 1e-3));
    MUST_PASS(get_real(c, V_tau_ext, 0, &v)); /* outputs stay readable */
    MUST_FAIL(TERMINATE(c));
#if DRIVER_FMI == 2
    {
        fmi2ValueReference bad = 100000;
        fmi2FMUstate s = NULL;
        size_t size = 0;
        fmi2Byte small[8];
        MUST_FAIL(fmi2GetReal(c, &bad, 1, &v));
        MUST_FAIL(fmi2GetReal(c, NULL, 1, &v));
        MUST_FAIL(fmi2GetFMUstate(c, NULL));
        MUST_PASS(fmi2GetFMUstate(c, &s));
        MUST_PASS(fmi2SerializedFMUstateSize(c, s, &size));
        MUST_FAIL(fmi2SerializeFMUstate(c, s, small, sizeof small));
        memset(small, 0x5a, sizeof small);
        MUST_FAIL(fmi2DeSerializeFMUstate(c, small, sizeof small, &s));
        {
            fmi2Byte *buf = (fmi2Byte *)calloc(1, size);
            CHECK(buf != NULL);
            MUST_PASS(fmi2SerializeFMUstate(c, s, buf, size));
            buf[20] ^= 1; /* corrupt the token */
            MUST_FAIL(fmi2DeSerializeFMUstate(c, buf, size, &s));
            free(buf);
        }
        MUST_FAIL(fmi2SetFMUstate(c, NULL));
        {
            unsigned char *junk = (unsigned char *)calloc(1, 64); /* not a state: refused, never read past */
            CHECK(junk != NULL);
            memset(junk, 'x', 63);
            MUST_FAIL(fmi2SetFMUstate(c, (fmi2FMUstate)junk));
            free(junk);
        }
        MUST_PASS(fmi2FreeFMUstate(c, &s));
        MUST_FAIL(fmi2Instantiate("me", fmi2ModelExchange, INSTANTIATION_TOKEN, "", &callbacks, 0, 0) == NULL ? 3 : 0);
        CHECK(fmi2DoStep(NULL, 0.0, 1e-3, fmi2True) >= fmi2Error);
        CHECK(fmi2GetReal(NULL, &bad, 1, &v) >= fmi2Error);
    }
#else
    {
        fmi3ValueReference bad = 100000, q = V_q + 1;
        fmi3FMUState s = NULL;
        size_t size = 0;
        fmi3Byte small[8];
        double two[2];
        MUST_FAIL(fmi3GetFloat64(c, &bad, 1, &v, 1));
        MUST_FAIL(fmi3GetFloat64(c, &q, 1, two, 1)); /* an array needs 2 values */
        MUST_FAIL(fmi3GetFloat64(c, &q, 1, NULL, 2));
        MUST_FAIL(fmi3GetInt32(c, &q, 1, NULL, 0));
        MUST_FAIL(fmi3GetFMUState(c, NULL));
        MUST_PASS(fmi3GetFMUState(c, &s));
        MUST_PASS(fmi3SerializedFMUStateSize(c, s, &size));
        MUST_FAIL(fmi3SerializeFMUState(c, s, small, sizeof small));
        memset(small, 0x5a, sizeof small);
        MUST_FAIL(fmi3DeserializeFMUState(c, small, sizeof small, &s));
        MUST_FAIL(fmi3SetFMUState(c, NULL));
        {
            unsigned char *junk = (unsigned char *)calloc(1, 64); /* not a state: refused, never read past */
            CHECK(junk != NULL);
            memset(junk, 'x', 63);
            MUST_FAIL(fmi3SetFMUState(c, (fmi3FMUState)junk));
            free(junk);
        }
        MUST_PASS(fmi3FreeFMUState(c, &s));
        MUST_FAIL(fmi3EnterEventMode(c));
        CHECK(fmi3InstantiateModelExchange("me", INSTANTIATION_TOKEN, "", 0, 0, NULL, logger) == NULL);
        CHECK(fmi3DoStep(NULL, 0.0, 1e-3, fmi3True, NULL, NULL, NULL, NULL) >= fmi3Error);
        CHECK(fmi3GetFloat64(NULL, &q, 1, two, 2) >= fmi3Error);
    }
#endif
    FREE(c);
    FREE(NULL);

    /* many instances alive at once, stepped, freed in another order */
    for (i = 0; i < 300; i++) {
        many[i] = make(INSTANTIATION_TOKEN);
        CHECK(many[i] != NULL);
        MUST_PASS(enter(many[i]));
        MUST_PASS(set_enum(many[i], V_observer, 1 + i % 7));
        MUST_PASS(EXIT_INIT(many[i]));
        MUST_PASS(step(many[i], 0.0, 1e-3));
    }
    for (i = 299; i >= 0; i -= 2) FREE(many[i]);
    for (i = 0; i < 300; i += 2) FREE(many[i]);
    observer_hardening();
}
#else
static void a_n_profiles(mc_saved *s) { s->d.m.plant.par.n_profiles = 0x7fffffff; }
static void a_joint0(mc_saved *s) { s->d.m.plant.par.profiles[0].joint = 0x7fffffff; }
static void a_joint1(mc_saved *s) { s->d.m.plant.par.profiles[1].joint = 0x7fffffff; }
static void a_substeps(mc_saved *s) { s->d.m.plant.par.substeps = 0x7fffffff; }
static void a_dt(mc_saved *s) { s->d.m.plant.par.dt = 1e-9; }
static void a_rng(mc_saved *s) { memset(s->d.m.plant.rng.s, 0, sizeof s->d.m.plant.rng.s); }
static void a_integral(mc_saved *s) { s->d.m.plant.integral[0] = NAN; }
static void a_q_m_prev(mc_saved *s) { s->d.m.plant.q_m_prev[1] = NAN; }
static void a_k(mc_saved *s) { s->d.m.plant.k = 1ULL << 60; }
static void a_k_off(mc_saved *s) { s->d.m.plant.k += 1; }
static void a_out(mc_saved *s) { s->d.m.plant.out.tau_m[0] = INFINITY; }
static const forge_fn ARM_FORGES[] = {a_n_profiles, a_joint0, a_joint1, a_substeps, a_dt, a_rng,
                                      a_integral, a_q_m_prev, a_k, a_k_off, a_out};

static void arm_cases(void) {
    inst_t c = make(INSTANTIATION_TOKEN);
    double v;
    (void)set_enum; /* no enumerations in the arm */
    CHECK(c != NULL);
    MUST_FAIL(set_real(c, V_dt, 0, 0.0));
    MUST_FAIL(set_real(c, V_l1, 0, -1.0));
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    MUST_FAIL(step(c, 0.0, 1.5e-3)); /* not a whole number of samples */
    MUST_PASS(step(c, 0.0, 2e-3));
    MUST_PASS(get_real(c, V_q, 0, &v));
    CHECK(isfinite(v));
    /* step counts capped: refused with the state unchanged */
    MUST_FAIL(step(c, 2e-3, 1e9));
    NAMED_FOR_VERSION();
    CHECK(strstr(last_message, "RK4 steps per doStep") != NULL);
    MUST_FAIL(step(c, 2e-3, 18446744073709551616.0 * 1e-3)); /* h/dt = 2^64: beyond any integer type */
    MUST_FAIL(step(c, 2e-3, 1e300));
    MUST_PASS(step(c, 2e-3, 1e-3));
    forged_states(c, 3e-3, ARM_FORGES, (int)(sizeof ARM_FORGES / sizeof ARM_FORGES[0]));
    MUST_PASS(TERMINATE(c));
    FREE(c);
    /* a master that adds up time: 40 steps of 1 ms end short of 0.04 s, then a step of ~1e-16 s */
    c = make(INSTANTIATION_TOKEN);
    CHECK(c != NULL);
    MUST_PASS(enter(c));
    MUST_PASS(EXIT_INIT(c));
    {
        double t = 0.0, h;
        int n = 0;
        while (t < 0.04 && n < 100) {
            h = 0.04 - t < 1e-3 ? 0.04 - t : 1e-3;
            MUST_PASS(step(c, t, h));
            t += h;
            n++;
        }
        CHECK(n >= 40);
    }
    MUST_PASS(get_real(c, V_q, 0, &v));
    CHECK(isfinite(v));
    FREE(c);
}
#endif

int main(void) {
#ifndef DRIVER_ARM
    observer_cases();
#else
    arm_cases();
#endif
    printf("driver ok %d\n", n_checks);
    return 0;
}
