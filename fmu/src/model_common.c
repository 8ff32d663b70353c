/*
 * model_common.c — instance, life cycle, variable slots, value checks, logging and FMU state shared by the
 * FMI 2 and FMI 3 glue of every fto-fmi FMU. See model_common.h.
 */
#include "model_common.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *phase_name(int phase) {
    switch (phase) {
    case PH_INSTANTIATED: return "instantiated";
    case PH_INIT: return "initialization mode";
    case PH_STEP: return "step mode";
    case PH_TERMINATED: return "terminated";
    case PH_ERROR: return "error";
    default: return "unknown";
    }
}

static const char *const FN_NAMES[2][MC_N_FN] = {
    {"fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2Terminate", "fmi2Reset",
     "fmi2SetReal", "fmi2SetInteger", "fmi2SetInteger", "fmi2SetBoolean",
     "fmi2GetReal", "fmi2GetInteger", "fmi2GetInteger", "fmi2GetBoolean",
     "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate"},
    {"fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3DoStep", "fmi3Terminate", "fmi3Reset",
     "fmi3SetFloat64", "fmi3SetInt32", "fmi3SetInt64", "fmi3SetBoolean",
     "fmi3GetFloat64", "fmi3GetInt32", "fmi3GetInt64", "fmi3GetBoolean",
     "fmi3GetFMUState", "fmi3SetFMUState", "fmi3SerializeFMUState", "fmi3DeserializeFMUState"},
};

const char *mc_fn_name(const mc_instance *inst, int fn) {
    if (fn < 0 || fn >= MC_N_FN) return "?";
    return FN_NAMES[inst != NULL && inst->fmi_version == 2 ? 0 : 1][fn];
}

double mc_time_tol(double t) { return 1e-9 * (1.0 + fabs(t)); }

/* The sample index at time t_end (from the start) when t_end is on the grid, else -1. */
static double grid_index(const mc_instance *inst, double t_end, double dt) {
    const double pos = (t_end - inst->d.t_start) / dt, k = floor(pos + 0.5);
    double tol = mc_time_tol(t_end);
    if (tol > 0.01 * dt) tol = 0.01 * dt;
    return fabs((t_end - inst->d.t_start) - k * dt) <= tol ? k : -1.0;
}

long long mc_grid_samples(const mc_instance *inst, double t, double h, double dt, unsigned long long k,
                          int substeps, double max_rk4) {
    const char *fn = mc_fn_name(inst, MC_FN_DO_STEP);
    const double samples = h / dt;
    double k_end;
    if (!(floor(samples + 0.5) * (double)substeps <= max_rk4)) {
        mc_log(inst, MC_ERROR, "%s(t = %.9g s): step size h = %g s is %.3g samples of dt = %g s with %d RK4 "
               "steps each; at most %.0f RK4 steps per doStep: use communication steps of at most %g s", fn, t,
               h, samples, dt, substeps, max_rk4, floor(max_rk4 / substeps) * dt);
        return -1;
    }
    k_end = grid_index(inst, t + h, dt);
    if (k_end < (double)k) {
        mc_log(inst, MC_ERROR, "%s(t = %.9g s): step size h = %.17g s does not end on a sample of dt = %g s "
               "(not a whole number of samples); use a communication step that is a multiple of dt", fn, t, h,
               dt);
        return -1;
    }
    return (long long)(k_end - (double)k);
}

void mc_log(const mc_instance *inst, int status, const char *fmt, ...) {
    char raw[512], msg[1024];
    size_t i, j;
    va_list ap;
    if (inst == NULL || inst->emit == NULL) return;
    if (status == MC_OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(raw, sizeof raw, fmt, ap);
    va_end(ap);
    /* FMI 2 loggers treat the message as a printf format: double every '%' */
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof msg; i++) {
        if (raw[i] == '%') msg[j++] = '%';
        msg[j++] = raw[i];
    }
    msg[j] = '\0';
    inst->emit(inst, status,
               status == MC_OK ? "logEvents" : status == MC_WARNING ? "logStatusWarning" : "logStatusError",
               inst->fmi_version == 2 ? msg : raw);
}

static void set_start_values(mc_data *d) {
    memset(d, 0, sizeof *d);
    memcpy(d->r, MODEL_START_REAL, sizeof(double) * (size_t)MODEL_N_REAL);
    memcpy(d->i, MODEL_START_INT, sizeof(long long) * (size_t)MODEL_N_INT);
    memcpy(d->b, MODEL_START_BOOL, sizeof(int) * (size_t)MODEL_N_BOOL);
    d->phase = PH_INSTANTIATED;
    d->dirty = 1;
    d->uniform = 1;
}

mc_instance *mc_new(const char *name, const char *token, int fmi_version, mc_emit_fn emit, const void *host,
                    void *env, int logging_on) {
    mc_instance tmp, *inst;
    size_t len;
    memset(&tmp, 0, sizeof tmp);
    tmp.magic = MC_MAGIC;
    tmp.name = (char *)(name != NULL ? name : "?");
    tmp.emit = emit;
    tmp.host = host;
    tmp.env = env;
    tmp.fmi_version = fmi_version;
    if (name == NULL || name[0] == '\0') {
        mc_log(&tmp, MC_ERROR, "instantiate: the instance name is missing; pass a non-empty name");
        return NULL;
    }
    if (token == NULL || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        mc_log(&tmp, MC_ERROR,
               "instantiate: token %s does not match " MODEL_IDENTIFIER_STR "'s " INSTANTIATION_TOKEN
               "; use the modelDescription.xml of this binary",
               token != NULL ? token : "(null)");
        return NULL;
    }
    inst = (mc_instance *)calloc(1, sizeof *inst);
    len = strlen(name);
    if (inst == NULL || (inst->name = (char *)malloc(len + 1)) == NULL) {
        free(inst);
        mc_log(&tmp, MC_ERROR, "instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->name, name, len + 1);
    inst->magic = MC_MAGIC;
    inst->emit = emit;
    inst->host = host;
    inst->env = env;
    inst->fmi_version = fmi_version;
    inst->logging_on = logging_on;
    set_start_values(&inst->d);
    mc_log(inst, MC_OK, "instantiated " MODEL_IDENTIFIER_STR " (FMI %d)", fmi_version);
    return inst;
}

void mc_free(mc_instance *inst) {
    if (inst == NULL || inst->magic != MC_MAGIC) return;
    inst->magic = 0;
    free(inst->name);
    free(inst);
}

int mc_allowed(const mc_instance *inst, const char *fn, int phases) {
    if (inst == NULL) return MC_ERROR; /* no logger to tell */
    if (inst->magic != MC_MAGIC) return MC_ERROR;
    if ((inst->d.phase & phases) == 0) {
        mc_log(inst, MC_ERROR, "%s: not allowed in %s; see the FMI life cycle (instantiate, enter/exit "
               "initialization mode, doStep …, terminate)", fn, phase_name(inst->d.phase));
        return MC_ERROR;
    }
    return MC_OK;
}

/* ------------------------------------------------------------------------------------------ life cycle */
int mc_enter_init(mc_instance *inst, double t_start) {
    const char *fn = mc_fn_name(inst, MC_FN_ENTER_INIT);
    if (mc_allowed(inst, fn, PH_INSTANTIATED) != MC_OK) return MC_ERROR;
    if (!isfinite(t_start)) {
        mc_log(inst, MC_ERROR, "%s: start time %g is not finite", fn, t_start);
        return MC_ERROR;
    }
    inst->d.t_start = t_start;
    inst->d.t_now = t_start;
    inst->d.phase = PH_INIT;
    inst->d.dirty = 1;
    return MC_OK;
}

int mc_exit_init(mc_instance *inst) {
    if (mc_allowed(inst, mc_fn_name(inst, MC_FN_EXIT_INIT), PH_INIT) != MC_OK) return MC_ERROR;
    if (model_configure(inst) != MC_OK || model_start(inst) != MC_OK) {
        inst->d.phase = PH_ERROR;
        return MC_ERROR;
    }
    inst->d.n_steps = 0;
    inst->d.uniform = 1;
    inst->d.t_now = inst->d.t_start;
    inst->d.phase = PH_STEP;
    inst->d.dirty = 1;
    mc_log(inst, MC_OK, "initialised at t = %.17g s", inst->d.t_start);
    return MC_OK;
}

#if defined(S_max_step) && defined(MODEL_DEFAULT_STEP)
/* A model with a max_step parameter integrates with the communication step (explicit Euler, sub-steps of at
 * most max_step): tell the user once when the master steps coarser than the recommended step (the
 * DefaultExperiment's stepSize) — the estimate then degrades (README, "Accuracy and the master's step"). */
static void warn_coarse_step(mc_instance *inst, double h) {
    const double max_step = inst->d.r[S_max_step];
    double m = 1.0;
    if (inst->warned_coarse_step || !(h > MODEL_DEFAULT_STEP * (1.0 + 1e-9))) return;
    inst->warned_coarse_step = 1;
    if (max_step > 0.0 && h > max_step) m = ceil(h / max_step - 1e-9);
    if (m < 1.0) m = 1.0;
    if (h / m > MODEL_DEFAULT_STEP * (1.0 + 1e-9))
        mc_log(inst, MC_WARNING, "%s: communication step h = %g s is coarser than the recommended %g s and "
               "max_step = %g s, so the observer integrates in steps of %g s and its estimate loses accuracy; "
               "step at %g s (fmpy simulate_fmu: output_interval=%g) or set max_step = %g s (warned once)",
               mc_fn_name(inst, MC_FN_DO_STEP), h, MODEL_DEFAULT_STEP, max_step, h / m, MODEL_DEFAULT_STEP,
               MODEL_DEFAULT_STEP, MODEL_DEFAULT_STEP);
    else
        mc_log(inst, MC_WARNING, "%s: communication step h = %g s is coarser than the recommended %g s: "
               "max_step = %g s sub-steps the observer, but it sees its inputs only every %g s and its estimate "
               "loses accuracy; step at %g s where the data allow it (warned once)",
               mc_fn_name(inst, MC_FN_DO_STEP), h, MODEL_DEFAULT_STEP, max_step, h, MODEL_DEFAULT_STEP);
}
#else
static void warn_coarse_step(mc_instance *inst, double h) {
    (void)inst;
    (void)h;
}
#endif

int mc_do_step(mc_instance *inst, double t, double h) {
    const char *fn = mc_fn_name(inst, MC_FN_DO_STEP);
    mc_data *d;
    int st;
    if (mc_allowed(inst, fn, PH_STEP) != MC_OK) return MC_ERROR;
    d = &inst->d;
    if (!isfinite(t) || !isfinite(h) || !(h > 0) || !isfinite(t + h)) {
        mc_log(inst, MC_ERROR, "%s: need a finite time and a step size > 0 s, got t = %g s, h = %g s", fn, t, h);
        return MC_ERROR;
    }
    if (fabs(t - d->t_now) > mc_time_tol(t)) {
        mc_log(inst, MC_ERROR, "%s: communication point t = %.17g s but the FMU is at t = %.17g s; "
               "step from where the last step ended (or restore a saved FMU state)", fn, t, d->t_now);
        return MC_ERROR;
    }
    if (d->n_steps >= (unsigned long long)MC_MAX_COUNT) {
        mc_log(inst, MC_ERROR, "%s: %.0f communication steps done, the most an instance counts; reset it", fn,
               MC_MAX_COUNT);
        return MC_ERROR;
    }
    st = model_step(inst, t, h);
    if (st != MC_OK) {
        if (st != MC_REJECTED) d->phase = PH_ERROR;
        return MC_ERROR;
    }
    warn_coarse_step(inst, h);
    if (d->n_steps == 0) d->h0 = h;
    else if (h != d->h0) d->uniform = 0;
    d->n_steps++;
    d->t_now = d->uniform ? d->t_start + (double)d->n_steps * d->h0 : t + h;
    d->dirty = 1;
    return MC_OK;
}

static int outputs_finite(mc_instance *inst, const char *fn);

int mc_terminate(mc_instance *inst) {
    const char *fn = mc_fn_name(inst, MC_FN_TERMINATE);
    if (mc_allowed(inst, fn, PH_STEP | PH_ERROR) != MC_OK) return MC_ERROR;
    if (inst->d.phase == PH_STEP && inst->d.dirty) {
        double before[MC_NZ(MODEL_N_REAL)]; /* the outputs stay readable: keep the last finite ones */
        memcpy(before, inst->d.r, sizeof before);
        if (model_outputs(inst) != MC_OK || !outputs_finite(inst, fn)) memcpy(inst->d.r, before, sizeof before);
    }
    inst->d.dirty = 0;
    inst->d.phase = PH_TERMINATED;
    return MC_OK;
}

int mc_reset(mc_instance *inst) {
    if (mc_allowed(inst, mc_fn_name(inst, MC_FN_RESET), PH_ANY) != MC_OK) return MC_ERROR;
    set_start_values(&inst->d);
    return MC_OK;
}

/* ------------------------------------------------------------------------------------------- variables */
static const mv_var *lookup(const mc_instance *inst, const char *fn, int var, int elem, int type) {
    const mv_var *v;
    if (var < 0 || var >= MODEL_N_VARS) {
        mc_log(inst, MC_ERROR, "%s: unknown variable id %d; use the value references of modelDescription.xml",
               fn, var);
        return NULL;
    }
    v = &MODEL_VARS[var];
    if (elem < 0 || elem >= v->size) {
        mc_log(inst, MC_ERROR, "%s: %s has %d element(s), element %d asked for", fn, v->name, v->size, elem);
        return NULL;
    }
    if (!(v->type == type || (type == MV_INT32 && v->type == MV_ENUM))) {
        static const char *names[2][4] = {{"Real", "Boolean", "Integer", "Integer (enumeration)"},
                                          {"Float64", "Boolean", "Int32", "Enumeration"}};
        const int k = inst->fmi_version == 2 ? 0 : 1;
        mc_log(inst, MC_ERROR, "%s: %s is %s, not %s; use the matching get/set function", fn, v->name,
               names[k][v->type], names[k][type]);
        return NULL;
    }
    return v;
}

static int settable(mc_instance *inst, const mv_var *v, const char *fn) {
    int phase = inst->d.phase;
    if (v->causality == MV_OUTPUT) {
        mc_log(inst, MC_ERROR, "%s: %s is an output and cannot be set", fn, v->name);
        return 0;
    }
    if (phase == PH_INSTANTIATED || phase == PH_INIT) return 1;
    if (phase == PH_STEP && (v->causality == MV_INPUT || v->variability == MV_TUNABLE)) return 1;
    mc_log(inst, MC_ERROR, "%s: %s (%s%s) cannot be set in %s", fn, v->name,
           v->causality == MV_INPUT ? "input" : "parameter", v->variability == MV_TUNABLE ? ", tunable" : "",
           phase_name(phase));
    return 0;
}

static int check_bounds(mc_instance *inst, const mv_var *v, int elem, double x, const char *fn) {
    const char *idx = v->size > 1 ? "[" : "";
    if (!isfinite(x)) {
        mc_log(inst, MC_ERROR, "%s: %s%s%d%s = %g is not finite; value rejected (check the signal feeding it)",
               fn, v->name, idx, v->size > 1 ? elem + 1 : 0, v->size > 1 ? "]" : "", x);
        return 0;
    }
    if ((v->positive && !(x > 0)) || (v->has_min && x < v->min) || (v->has_max && x > v->max)) {
        mc_log(inst, MC_ERROR, "%s: %s = %.17g is out of range (%s%g .. %g); value rejected", fn, v->name, x,
               v->positive ? "> 0, " : "", v->has_min ? v->min : -INFINITY, v->has_max ? v->max : INFINITY);
        return 0;
    }
    return 1;
}

int mc_check_real(mc_instance *inst, int var, int elem, double value) {
    const char *fn = mc_fn_name(inst, MC_FN_SET_REAL);
    const mv_var *v;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, fn, var, elem, MV_FLOAT64)) == NULL) return MC_ERROR;
    if (!settable(inst, v, fn) || !check_bounds(inst, v, elem, value, fn)) return MC_ERROR;
    return MC_OK;
}

static int int_fn(int var) {
    return (var >= 0 && var < MODEL_N_VARS && MODEL_VARS[var].type == MV_ENUM) ? MC_FN_SET_ENUM : MC_FN_SET_INT;
}

int mc_check_int(mc_instance *inst, int var, int elem, long long value) {
    const char *fn = mc_fn_name(inst, int_fn(var));
    const mv_var *v;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, fn, var, elem, MV_INT32)) == NULL) return MC_ERROR;
    if (!settable(inst, v, fn) || !check_bounds(inst, v, elem, (double)value, fn)) return MC_ERROR;
    return MC_OK;
}

int mc_check_bool(mc_instance *inst, int var, int elem, int value) {
    const char *fn = mc_fn_name(inst, MC_FN_SET_BOOL);
    const mv_var *v;
    (void)value; /* any value: 0 is false, anything else true */
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, fn, var, elem, MV_BOOLEAN)) == NULL) return MC_ERROR;
    if (!settable(inst, v, fn)) return MC_ERROR;
    return MC_OK;
}

void mc_store_real(mc_instance *inst, int var, int elem, double value) {
    inst->d.r[MODEL_VARS[var].slot + elem] = value;
    inst->d.dirty = 1;
    inst->d.n_sets++;
}

void mc_store_int(mc_instance *inst, int var, int elem, long long value) {
    inst->d.i[MODEL_VARS[var].slot + elem] = value;
    inst->d.dirty = 1;
    inst->d.n_sets++;
}

void mc_store_bool(mc_instance *inst, int var, int elem, int value) {
    inst->d.b[MODEL_VARS[var].slot + elem] = value != 0;
    inst->d.dirty = 1;
    inst->d.n_sets++;
}

int mc_set_real(mc_instance *inst, int var, int elem, double value) {
    if (mc_check_real(inst, var, elem, value) != MC_OK) return MC_ERROR;
    mc_store_real(inst, var, elem, value);
    return MC_OK;
}

int mc_set_int(mc_instance *inst, int var, int elem, long long value) {
    if (mc_check_int(inst, var, elem, value) != MC_OK) return MC_ERROR;
    mc_store_int(inst, var, elem, value);
    return MC_OK;
}

int mc_set_bool(mc_instance *inst, int var, int elem, int value) {
    if (mc_check_bool(inst, var, elem, value) != MC_OK) return MC_ERROR;
    mc_store_bool(inst, var, elem, value);
    return MC_OK;
}

/* A host never reads a non-finite output with status OK: finite inputs can still overflow a model's maths. */
static int outputs_finite(mc_instance *inst, const char *fn) {
    int k, e;
    for (k = 0; k < MODEL_N_VARS; k++) {
        const mv_var *v = &MODEL_VARS[k];
        if (v->causality != MV_OUTPUT || v->type != MV_FLOAT64) continue;
        for (e = 0; e < v->size; e++)
            if (!isfinite(inst->d.r[v->slot + e])) {
                mc_log(inst, MC_ERROR, "%s: output %s[%d] = %g is not finite (the inputs overflow the model); "
                       "check the inputs", fn, v->name, e + 1, inst->d.r[v->slot + e]);
                return 0;
            }
    }
    return 1;
}

/* Make the outputs current before a get: in initialization mode from a provisional start, in step mode from
 * the state and the inputs set since the last step. */
static int refresh(mc_instance *inst, const mv_var *v, const char *fn) {
    mc_data *d = &inst->d;
    if (d->phase == PH_INSTANTIATED) {
        mc_log(inst, MC_ERROR, "%s: %s cannot be read before %s", fn, v->name, mc_fn_name(inst, MC_FN_ENTER_INIT));
        return 0;
    }
    if (v->causality != MV_OUTPUT || !d->dirty) return 1;
    if (d->phase == PH_INIT) {
        if (model_configure(inst) != MC_OK || model_start(inst) != MC_OK) return 0;
    } else if (d->phase != PH_STEP) {
        return 1; /* terminated / error: the last values */
    }
    if (model_outputs(inst) != MC_OK || !outputs_finite(inst, fn)) return 0;
    d->dirty = 0;
    return 1;
}

int mc_get_real(mc_instance *inst, int var, int elem, double *value) {
    const char *fn = mc_fn_name(inst, MC_FN_GET_REAL);
    const mv_var *v;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, fn, var, elem, MV_FLOAT64)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, fn)) return MC_ERROR;
    *value = inst->d.r[v->slot + elem];
    return MC_OK;
}

int mc_get_int(mc_instance *inst, int var, int elem, long long *value) {
    const char *fn = mc_fn_name(inst, int_fn(var) == MC_FN_SET_ENUM ? MC_FN_GET_ENUM : MC_FN_GET_INT);
    const mv_var *v;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, fn, var, elem, MV_INT32)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, fn)) return MC_ERROR;
    *value = inst->d.i[v->slot + elem];
    return MC_OK;
}

int mc_get_bool(mc_instance *inst, int var, int elem, int *value) {
    const char *fn = mc_fn_name(inst, MC_FN_GET_BOOL);
    const mv_var *v;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, fn, var, elem, MV_BOOLEAN)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, fn)) return MC_ERROR;
    *value = inst->d.b[v->slot + elem];
    return MC_OK;
}

int mc_var_of_fmi3(unsigned vr) {
    return (vr >= 1 && vr <= (unsigned)MODEL_N_VARS) ? (int)vr - 1 : -1;
}

const mv_ref *mc_ref_of_fmi2(unsigned vr) {
    return (vr >= 1 && vr <= (unsigned)MODEL_N_FMI2_VRS) ? &MODEL_FMI2_REFS[vr - 1] : NULL;
}

/* ------------------------------------------------------------------------------------------- FMU state */
#define STATE_MAGIC "fto-fmi-state-2"
#define STATE_HEADER (16 + 8) /* magic, data size; then the mc_saved (token + data) */

static int token_ok(const mc_saved *saved) {
    return memchr(saved->token, '\0', sizeof saved->token) != NULL && strcmp(saved->token, INSTANTIATION_TOKEN) == 0;
}

void mc_save(const mc_instance *inst, mc_saved *saved) {
    memset(saved->token, 0, sizeof saved->token);
    memcpy(saved->token, INSTANTIATION_TOKEN, strlen(INSTANTIATION_TOKEN));
    saved->d = inst->d;
}

size_t mc_serialized_size(void) { return STATE_HEADER + sizeof(mc_saved); }

int mc_serialize(const mc_instance *inst, const mc_saved *saved, unsigned char *buf, size_t size) {
    const char *fn = mc_fn_name(inst, MC_FN_SERIALIZE);
    unsigned long long n = sizeof(mc_saved);
    if (saved == NULL || !token_ok(saved)) {
        mc_log(inst, MC_ERROR, "%s: not a state of " MODEL_IDENTIFIER_STR "; pass one from %s", fn,
               mc_fn_name(inst, MC_FN_GET_STATE));
        return MC_ERROR;
    }
    if (buf == NULL || size < mc_serialized_size()) {
        mc_log(inst, MC_ERROR, "%s: buffer of %lu bytes, need %lu (ask for the serialized state size)", fn,
               (unsigned long)size, (unsigned long)mc_serialized_size());
        return MC_ERROR;
    }
    memset(buf, 0, STATE_HEADER);
    memcpy(buf, STATE_MAGIC, sizeof STATE_MAGIC);
    memcpy(buf + 16, &n, 8);
    memcpy(buf + STATE_HEADER, saved, sizeof(mc_saved));
    return MC_OK;
}

/* ---- validation of a state before it is used ---- */
static int bad(char *msg, size_t len, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

static int bad(char *msg, size_t len, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, len, fmt, ap);
    va_end(ap);
    return MC_ERROR;
}

/* Every slot of every variable as a set would accept it (outputs: finite; Int32 in range; Boolean 0/1). */
static int check_slots(const mc_data *d, char *msg, size_t len) {
    int k, e;
    for (k = 0; k < MODEL_N_VARS; k++) {
        const mv_var *v = &MODEL_VARS[k];
        for (e = 0; e < v->size; e++) {
            double x;
            if (v->type == MV_BOOLEAN) {
                if (d->b[v->slot + e] != 0 && d->b[v->slot + e] != 1)
                    return bad(msg, len, "%s[%d] = %d is not a Boolean (0 or 1)", v->name, e, d->b[v->slot + e]);
                continue;
            }
            if (v->type == MV_FLOAT64) {
                x = d->r[v->slot + e];
                if (!isfinite(x)) return bad(msg, len, "%s[%d] = %g is not finite", v->name, e, x);
            } else {
                long long i = d->i[v->slot + e];
                if (i < -2147483647LL - 1 || i > 2147483647LL)
                    return bad(msg, len, "%s[%d] = %lld is not an Int32", v->name, e, i);
                x = (double)i;
            }
            if (v->causality == MV_OUTPUT) continue;
            if ((v->positive && !(x > 0)) || (v->has_min && x < v->min) || (v->has_max && x > v->max))
                return bad(msg, len, "%s[%d] = %.17g is out of its range (%s%g .. %g)", v->name, e, x,
                           v->positive ? "> 0, " : "", v->has_min ? v->min : -INFINITY,
                           v->has_max ? v->max : INFINITY);
        }
    }
    return MC_OK;
}

int mc_check_state(const mc_instance *inst, mc_data *d, char *msg, size_t len) {
    const int ph = d->phase;
    if (ph != PH_INSTANTIATED && ph != PH_INIT && ph != PH_STEP && ph != PH_TERMINATED && ph != PH_ERROR)
        return bad(msg, len, "phase = %d is not a life-cycle phase", ph);
    if (d->dirty != 0 && d->dirty != 1) return bad(msg, len, "dirty = %d is not 0 or 1", d->dirty);
    if (d->uniform != 0 && d->uniform != 1) return bad(msg, len, "uniform = %d is not 0 or 1", d->uniform);
    if (!isfinite(d->t_start) || !isfinite(d->t_now) || !isfinite(d->h0) || d->h0 < 0)
        return bad(msg, len, "times not finite (t_start = %g s, t_now = %g s, h0 = %g s)", d->t_start, d->t_now,
                   d->h0);
    if ((double)d->n_steps > MC_MAX_COUNT)
        return bad(msg, len, "n_steps = %llu is beyond the counter's range (2^53)", d->n_steps);
    if ((ph == PH_INSTANTIATED || ph == PH_INIT) && d->n_steps != 0)
        return bad(msg, len, "n_steps = %llu before initialisation ended", d->n_steps);
    if (ph != PH_INSTANTIATED) {
        if (d->n_steps == 0 && (!d->uniform || d->t_now != d->t_start))
            return bad(msg, len, "no step done but t_now = %.17g s differs from t_start = %.17g s", d->t_now,
                       d->t_start);
        if (d->n_steps > 0 && !(d->h0 > 0))
            return bad(msg, len, "%llu steps done but the first step h0 = %g s", d->n_steps, d->h0);
        if (d->n_steps > 0 && d->uniform && d->t_now != d->t_start + (double)d->n_steps * d->h0)
            return bad(msg, len, "t_now = %.17g s is not t_start + n_steps * h0 = %.17g s", d->t_now,
                       d->t_start + (double)d->n_steps * d->h0);
        if (d->t_now < d->t_start - mc_time_tol(d->t_start))
            return bad(msg, len, "t_now = %.17g s is before t_start = %.17g s", d->t_now, d->t_start);
    }
    if (check_slots(d, msg, len) != MC_OK) return MC_ERROR;
    if (ph == PH_STEP) {
        if (model_check_state(inst, d, msg, len) != MC_OK) return MC_ERROR;
        d->dirty = 1; /* outputs recomputed from the checked state before the next get */
    }
    return MC_OK;
}

/* Check a candidate state; on failure log "<fn>: forged or corrupt state of <model>: <what>". */
static int validate(const mc_instance *inst, int fn, mc_data *d) {
    char msg[512];
    msg[0] = '\0';
    if (mc_check_state(inst, d, msg, sizeof msg) == MC_OK) return MC_OK;
    mc_log(inst, MC_ERROR, "%s: forged or corrupt state of " MODEL_IDENTIFIER_STR ": %s; state refused, the "
           "instance is unchanged", mc_fn_name(inst, fn), msg);
    return MC_ERROR;
}

int mc_deserialize(mc_instance *inst, const unsigned char *buf, size_t size, mc_saved *saved) {
    const char *fn = mc_fn_name(inst, MC_FN_DESERIALIZE);
    unsigned long long n = 0;
    mc_saved tmp;
    if (buf == NULL || saved == NULL || size != mc_serialized_size()) {
        mc_log(inst, MC_ERROR, "%s: %lu bytes given, a state of " MODEL_IDENTIFIER_STR " has %lu", fn,
               (unsigned long)size, (unsigned long)mc_serialized_size());
        return MC_ERROR;
    }
    memcpy(&n, buf + 16, 8);
    memcpy(&tmp, buf + STATE_HEADER, sizeof tmp);
    if (memcmp(buf, STATE_MAGIC, sizeof STATE_MAGIC) != 0 || n != sizeof(mc_saved) || !token_ok(&tmp)) {
        mc_log(inst, MC_ERROR, "%s: the bytes are not a state of this " MODEL_IDENTIFIER_STR
               " build; serialize it with the same FMU", fn);
        return MC_ERROR;
    }
    if (validate(inst, MC_FN_DESERIALIZE, &tmp.d) != MC_OK) return MC_ERROR;
    *saved = tmp;
    return MC_OK;
}

int mc_restore(mc_instance *inst, const mc_saved *saved) {
    const char *fn = mc_fn_name(inst, MC_FN_SET_STATE);
    mc_data tmp;
    if (mc_allowed(inst, fn, PH_ANY) != MC_OK) return MC_ERROR;
    if (saved == NULL || !token_ok(saved)) {
        mc_log(inst, MC_ERROR, "%s: not a state of " MODEL_IDENTIFIER_STR "; pass one from its %s", fn,
               mc_fn_name(inst, MC_FN_GET_STATE));
        return MC_ERROR;
    }
    tmp = saved->d;
    if (validate(inst, MC_FN_SET_STATE, &tmp) != MC_OK) return MC_ERROR;
    inst->d = tmp;
    return MC_OK;
}

int mc_configure_scratch(const mc_instance *inst, const mc_data *d, mc_instance *scratch) {
    memset(scratch, 0, sizeof *scratch);
    scratch->magic = MC_MAGIC;
    scratch->fmi_version = inst != NULL ? inst->fmi_version : 3;
    scratch->d = *d;
    return model_configure(scratch);
}

int mc_check_sample_time(const mc_data *d, double dt, unsigned long long k, char *msg, size_t msg_len) {
    if (floor((d->t_now - d->t_start) / dt + 0.5) == (double)k) return MC_OK;
    snprintf(msg, msg_len, "plant sample %llu is not the FMU's time t = %.17g s (t_start %.17g s, dt %g s)", k,
             d->t_now, d->t_start, dt);
    return MC_ERROR;
}
