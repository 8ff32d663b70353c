/*
 * model_common.h — the FMI-version-independent half of every fto-fmi FMU (Reference-FMUs style).
 *
 * Layers:  fmi2_glue.c / fmi3_glue.c  (FMI API, argument checks, value-reference mapping)
 *            └─ model_common.c        (instance, life cycle, variable slots, checks, logging, FMU state)
 *                 └─ model_<x>.c      (the per-model maths: configure, start, step, outputs)
 *
 * The variables live in typed slot arrays (real, int, bool) laid out by the generated model_config.h and
 * described by the generated MODEL_VARS table (both from fmu/variables.toml). All of an instance's run-time
 * data is the plain struct mc_data (no pointers), so FMU state get/set/serialize is a copy.
 *
 * Life cycle (phases): INSTANTIATED → (enter init) INIT → (exit init) STEP → (terminate) TERMINATED;
 * reset → INSTANTIATED from any phase; a model failure in exitInitializationMode/doStep → ERROR (only get,
 * reset, set-state, terminate and free are then accepted). A call in the wrong phase, or a value rejected by
 * a setter, returns an error status with a logged message and leaves the instance unchanged.
 */
#ifndef MODEL_COMMON_H
#define MODEL_COMMON_H

#include <stdarg.h>
#include <stddef.h>

#include "model_config.h"
#include MODEL_HEADER /* the model's ModelState */

typedef enum { MV_FLOAT64 = 0, MV_BOOLEAN = 1, MV_INT32 = 2, MV_ENUM = 3 } mv_type;
typedef enum { MV_PARAMETER = 0, MV_INPUT = 1, MV_OUTPUT = 2 } mv_causality;
typedef enum { MV_FIXED = 0, MV_TUNABLE = 1, MV_CONTINUOUS = 2, MV_DISCRETE = 3 } mv_variability;

typedef struct {
    const char *name;
    int type, causality, variability;
    int size; /* elements */
    int slot; /* first element in the typed slot array */
    int has_min;
    double min;
    int has_max;
    double max;
    int positive; /* value must be > 0 */
} mv_var;

typedef struct {
    int var, elem;
} mv_ref;

/* An observer gain variable: the core's gain slot `gain` when the observer kind (0-based) is `kind`. */
typedef struct {
    int var, kind, gain;
} mv_gain;

extern const mv_var MODEL_VARS[MODEL_N_VARS];
extern const double MODEL_START_REAL[];
extern const long long MODEL_START_INT[];
extern const int MODEL_START_BOOL[];
extern const mv_ref MODEL_FMI2_REFS[MODEL_N_FMI2_VRS];
extern const mv_gain MODEL_GAINS[];

/* The FMI function an mc_* call serves, for messages: fmi2SetReal or fmi3SetFloat64 (mc_fn_name). */
typedef enum {
    MC_FN_ENTER_INIT, MC_FN_EXIT_INIT, MC_FN_DO_STEP, MC_FN_TERMINATE, MC_FN_RESET,
    MC_FN_SET_REAL, MC_FN_SET_INT, MC_FN_SET_ENUM, MC_FN_SET_BOOL,
    MC_FN_GET_REAL, MC_FN_GET_INT, MC_FN_GET_ENUM, MC_FN_GET_BOOL,
    MC_FN_GET_STATE, MC_FN_SET_STATE, MC_FN_SERIALIZE, MC_FN_DESERIALIZE, MC_N_FN
} mc_fn;

/* Status codes: the same numbers as fmi2Status and fmi3Status. */
typedef enum { MC_OK = 0, MC_WARNING = 1, MC_DISCARD = 2, MC_ERROR = 3, MC_FATAL = 4 } mc_status;
/* model_step may return this (after mc_log) to refuse its arguments with the state unchanged: the call
 * fails with MC_ERROR but the instance stays in step mode. */
#define MC_REJECTED (-1)

typedef enum { PH_INSTANTIATED = 1, PH_INIT = 2, PH_STEP = 4, PH_TERMINATED = 8, PH_ERROR = 16 } mc_phase;
#define PH_ANY (PH_INSTANTIATED | PH_INIT | PH_STEP | PH_TERMINATED | PH_ERROR)

#define MC_NZ(n) ((n) > 0 ? (n) : 1)

/* Step counters (n_steps, a model's sample counter) stay below 2^53, where a double counts exactly. */
#define MC_MAX_COUNT 9007199254740992.0

/* Everything an FMU state holds: plain data, copied as a whole. */
typedef struct {
    double r[MC_NZ(MODEL_N_REAL)];
    long long i[MC_NZ(MODEL_N_INT)];
    int b[MC_NZ(MODEL_N_BOOL)];
    int phase;
    int dirty;                  /* outputs must be recomputed before the next get */
    unsigned long long n_sets;  /* values set so far (models cache what they derive from the inputs) */
    unsigned long long n_steps; /* completed doStep calls since initialisation */
    double t_start;             /* s */
    double h0;                  /* s, the first step size */
    int uniform;                /* every step so far had size h0: t = t_start + n_steps * h0 */
    double t_now;               /* s, the FMU's time (from the counter while uniform) */
    ModelState m;
} mc_data;

struct mc_instance;
/* Forward one formatted message to the host's logger (set by the FMI 2 / FMI 3 glue). */
typedef void (*mc_emit_fn)(const struct mc_instance *inst, int status, const char *category, const char *msg);

#define MC_MAGIC 0x46544f31u /* "FTO1" */

typedef struct mc_instance {
    unsigned magic;
    mc_data d;
    char *name;
    int logging_on;
    int fmi_version;         /* 2 or 3 */
    mc_emit_fn emit;
    const void *host;        /* FMI 2: the fmi2CallbackFunctions; FMI 3: the log callback (as data) */
    void *env;               /* the host's instance environment */
    int warned_coarse_step;  /* the coarse-communication-step warning was logged (once per instance) */
} mc_instance;

/* ---- logging ---- */
void mc_log(const mc_instance *inst, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* The name of FMI function fn (mc_fn) in the instance's FMI version, e.g. "fmi2SetReal". */
const char *mc_fn_name(const mc_instance *inst, int fn);

/* Tolerance on times, s: 1e-9·(1 + |t|). A communication point within it of the FMU's time is accepted, and
 * a step whose end lies within it of a sample instant ends on that sample (models with a sample grid cap it
 * at a fraction of their sample time). Why this size: a master that adds up time (t += h, OMSimulator) drifts
 * by at most N·u·t after N steps (u = 2^-53), i.e. t²·u/h; at h = 1 ms that stays below the tolerance for
 * runs up to 9000 s even in the worst case (the drift seen in practice, 3.3e-13 s after 4000 steps of 1 ms, is
 * 15 000 times below the tolerance at t = 4 s), while a step that misses the grid by a real amount
 * (1.5 samples) is still refused. */
double mc_time_tol(double t);

/* ---- plants on a sample grid (TwoLinkArm, Arm_<robot>) ----
 * doStep(t, h) of a plant at sample k (sample time dt s, `substeps` RK4 steps per sample) advances to the
 * sample at t + h: h is a whole number of samples, including none (a master that adds up time ends its run
 * with a step of 1e-13 s), within the time tolerance (capped at 1 % of a sample so that the nearest sample is
 * unambiguous), and at most max_rk4 RK4 steps. Returns the number of samples to advance, or -1 after logging
 * why the step is refused (the model then returns MC_REJECTED: state unchanged). */
long long mc_grid_samples(const mc_instance *inst, double t, double h, double dt, unsigned long long k,
                          int substeps, double max_rk4);

/* ---- instances ---- */
/* Allocate an instance (start values set, phase INSTANTIATED); NULL (after logging through `emit`) on a bad
 * token or no memory. */
mc_instance *mc_new(const char *name, const char *token, int fmi_version, mc_emit_fn emit, const void *host,
                    void *env, int logging_on);
void mc_free(mc_instance *inst);
/* MC_OK if inst is a live instance in one of the `phases` (bit mask); else log "<fn> not allowed …". */
int mc_allowed(const mc_instance *inst, const char *fn, int phases);

/* ---- life cycle ---- */
int mc_enter_init(mc_instance *inst, double t_start);
int mc_exit_init(mc_instance *inst);
int mc_do_step(mc_instance *inst, double t, double h);
int mc_terminate(mc_instance *inst);
int mc_reset(mc_instance *inst);

/* ---- variables (var = variable id, elem = element) ---- */
/* A set is checked whole before anything is written: the glue calls mc_check_* for every value of a call,
 * and only when all pass mc_store_* for every value (which cannot fail). mc_set_* is check + store of one. */
int mc_check_real(mc_instance *inst, int var, int elem, double value);
int mc_check_int(mc_instance *inst, int var, int elem, long long value); /* Int32 and Enumeration */
int mc_check_bool(mc_instance *inst, int var, int elem, int value);
void mc_store_real(mc_instance *inst, int var, int elem, double value);
void mc_store_int(mc_instance *inst, int var, int elem, long long value);
void mc_store_bool(mc_instance *inst, int var, int elem, int value);
int mc_set_real(mc_instance *inst, int var, int elem, double value);
int mc_set_int(mc_instance *inst, int var, int elem, long long value);
int mc_set_bool(mc_instance *inst, int var, int elem, int value);
int mc_get_real(mc_instance *inst, int var, int elem, double *value);
int mc_get_int(mc_instance *inst, int var, int elem, long long *value);
int mc_get_bool(mc_instance *inst, int var, int elem, int *value);
/* The variable id for an FMI 3 value reference (-1 if none; 0 is time) and for an FMI 2 one. */
int mc_var_of_fmi3(unsigned vr);
const mv_ref *mc_ref_of_fmi2(unsigned vr);

/* ---- FMU state ---- */
/* A saved FMU state: the model's token first (so a state of another FMU is recognised), then the data.
 * deserialize and set-state validate every field before the state is used (mc_check_state): the phase, the
 * flags, the step counter and times, every variable slot against the table (finite, bounds, enumeration
 * range, Boolean 0/1), and in step mode the model part (model_check_state). A state that fails is refused
 * with an error and a message naming the field; the instance is left as it was. */
typedef struct {
    char token[48];
    mc_data d;
} mc_saved;

void mc_save(const mc_instance *inst, mc_saved *saved);
size_t mc_serialized_size(void);
int mc_serialize(const mc_instance *inst, const mc_saved *saved, unsigned char *buf, size_t size);
int mc_deserialize(mc_instance *inst, const unsigned char *buf, size_t size, mc_saved *saved);
/* Restore a saved state (refused unless it comes from an instance of this model and passes the checks). */
int mc_restore(mc_instance *inst, const mc_saved *saved);
/* Check a candidate state d for instance inst (see above); may normalise derived data in d (caches, dirty).
 * MC_OK, or MC_ERROR with a message in msg. */
int mc_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len);

/* ---- implemented by each model (model_<x>.c); return MC_OK, or MC_ERROR after mc_log ---- */
int model_configure(mc_instance *inst);            /* parameters → inst->d.m (checked) */
int model_start(mc_instance *inst);                /* initialise the state from the inputs */
int model_step(mc_instance *inst, double t, double h); /* advance over [t, t + h], inputs held */
int model_outputs(mc_instance *inst);              /* outputs from the state and the current inputs */
/* Check the model part d->m of a candidate step-mode state whose common fields and slots already passed
 * mc_check_state: everything the model derives from its parameters must equal what the slots give (rebuild
 * it with model_configure on a scratch instance and compare), the dynamic part must be finite and in range.
 * May reset caches that are recomputed on use. Return MC_OK, or MC_ERROR with a message in msg (no log).
 * Outside step mode the model part is never read (exitInitializationMode and a get in initialization mode
 * rebuild it), so it is not checked there. */
int model_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t msg_len);

/* For model_check_state: the candidate state d's parameter slots configured afresh into *scratch
 * (model_configure of a scratch instance with no logger, so it logs nothing). MC_OK or MC_ERROR. */
int mc_configure_scratch(const mc_instance *inst, const mc_data *d, mc_instance *scratch);

/* For the plants' model_check_state: MC_OK if sample k of period dt (s) is the one nearest the state's FMU
 * time (a master's drift keeps it well inside half a sample), else MC_ERROR with the reason in msg. */
int mc_check_sample_time(const mc_data *d, double dt, unsigned long long k, char *msg, size_t msg_len);

#endif /* MODEL_COMMON_H */
