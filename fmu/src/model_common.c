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
    if (mc_allowed(inst, "enterInitializationMode", PH_INSTANTIATED) != MC_OK) return MC_ERROR;
    if (!isfinite(t_start)) {
        mc_log(inst, MC_ERROR, "enterInitializationMode: start time %g is not finite", t_start);
        return MC_ERROR;
    }
    inst->d.t_start = t_start;
    inst->d.t_now = t_start;
    inst->d.phase = PH_INIT;
    inst->d.dirty = 1;
    return MC_OK;
}

int mc_exit_init(mc_instance *inst) {
    if (mc_allowed(inst, "exitInitializationMode", PH_INIT) != MC_OK) return MC_ERROR;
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

int mc_do_step(mc_instance *inst, double t, double h) {
    mc_data *d;
    double tol;
    int st;
    if (mc_allowed(inst, "doStep", PH_STEP) != MC_OK) return MC_ERROR;
    d = &inst->d;
    if (!isfinite(t) || !isfinite(h) || !(h > 0)) {
        mc_log(inst, MC_ERROR, "doStep: need a finite time and a step size > 0 s, got t = %g s, h = %g s", t, h);
        return MC_ERROR;
    }
    tol = 1e-9 * (1.0 + fabs(t));
    if (fabs(t - d->t_now) > tol) {
        mc_log(inst, MC_ERROR, "doStep: communication point t = %.17g s but the FMU is at t = %.17g s; "
               "step from where the last step ended (or restore a saved FMU state)", t, d->t_now);
        return MC_ERROR;
    }
    st = model_step(inst, t, h);
    if (st != MC_OK) {
        if (st != MC_REJECTED) d->phase = PH_ERROR;
        return MC_ERROR;
    }
    if (d->n_steps == 0) d->h0 = h;
    else if (h != d->h0) d->uniform = 0;
    d->n_steps++;
    d->t_now = d->uniform ? d->t_start + (double)d->n_steps * d->h0 : t + h;
    d->dirty = 1;
    return MC_OK;
}

int mc_terminate(mc_instance *inst) {
    if (mc_allowed(inst, "terminate", PH_STEP | PH_ERROR) != MC_OK) return MC_ERROR;
    if (inst->d.phase == PH_STEP && inst->d.dirty) model_outputs(inst);
    inst->d.dirty = 0;
    inst->d.phase = PH_TERMINATED;
    return MC_OK;
}

int mc_reset(mc_instance *inst) {
    if (mc_allowed(inst, "reset", PH_ANY) != MC_OK) return MC_ERROR;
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
        static const char *names[] = {"Float64", "Boolean", "Int32", "Enumeration"};
        mc_log(inst, MC_ERROR, "%s: %s is %s, not %s; use the matching get/set function", fn, v->name,
               names[v->type], names[type]);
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

int mc_set_real(mc_instance *inst, int var, int elem, double value) {
    const mv_var *v;
    if (mc_allowed(inst, "setFloat64", PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, "setFloat64", var, elem, MV_FLOAT64)) == NULL) return MC_ERROR;
    if (!settable(inst, v, "setFloat64") || !check_bounds(inst, v, elem, value, "setFloat64")) return MC_ERROR;
    inst->d.r[v->slot + elem] = value;
    inst->d.dirty = 1;
    inst->d.n_sets++;
    return MC_OK;
}

int mc_set_int(mc_instance *inst, int var, int elem, long long value) {
    const mv_var *v;
    if (mc_allowed(inst, "setInteger", PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, "setInteger", var, elem, MV_INT32)) == NULL) return MC_ERROR;
    if (!settable(inst, v, "setInteger") || !check_bounds(inst, v, elem, (double)value, "setInteger"))
        return MC_ERROR;
    inst->d.i[v->slot + elem] = value;
    inst->d.dirty = 1;
    inst->d.n_sets++;
    return MC_OK;
}

int mc_set_bool(mc_instance *inst, int var, int elem, int value) {
    const mv_var *v;
    if (mc_allowed(inst, "setBoolean", PH_ANY) != MC_OK) return MC_ERROR;
    if ((v = lookup(inst, "setBoolean", var, elem, MV_BOOLEAN)) == NULL) return MC_ERROR;
    if (!settable(inst, v, "setBoolean")) return MC_ERROR;
    inst->d.b[v->slot + elem] = value != 0;
    inst->d.dirty = 1;
    inst->d.n_sets++;
    return MC_OK;
}

/* Make the outputs current before a get: in initialization mode from a provisional start, in step mode from
 * the state and the inputs set since the last step. */
static int refresh(mc_instance *inst, const mv_var *v, const char *fn) {
    mc_data *d = &inst->d;
    if (d->phase == PH_INSTANTIATED) {
        mc_log(inst, MC_ERROR, "%s: %s cannot be read before enterInitializationMode", fn, v->name);
        return 0;
    }
    if (v->causality != MV_OUTPUT || !d->dirty) return 1;
    if (d->phase == PH_INIT) {
        if (model_configure(inst) != MC_OK || model_start(inst) != MC_OK) return 0;
    } else if (d->phase != PH_STEP) {
        return 1; /* terminated / error: the last values */
    }
    if (model_outputs(inst) != MC_OK) return 0;
    d->dirty = 0;
    return 1;
}

int mc_get_real(mc_instance *inst, int var, int elem, double *value) {
    const mv_var *v;
    if (mc_allowed(inst, "getFloat64", PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, "getFloat64", var, elem, MV_FLOAT64)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, "getFloat64")) return MC_ERROR;
    *value = inst->d.r[v->slot + elem];
    return MC_OK;
}

int mc_get_int(mc_instance *inst, int var, int elem, long long *value) {
    const mv_var *v;
    if (mc_allowed(inst, "getInteger", PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, "getInteger", var, elem, MV_INT32)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, "getInteger")) return MC_ERROR;
    *value = inst->d.i[v->slot + elem];
    return MC_OK;
}

int mc_get_bool(mc_instance *inst, int var, int elem, int *value) {
    const mv_var *v;
    if (mc_allowed(inst, "getBoolean", PH_ANY) != MC_OK) return MC_ERROR;
    if (value == NULL || (v = lookup(inst, "getBoolean", var, elem, MV_BOOLEAN)) == NULL) return MC_ERROR;
    if (!refresh(inst, v, "getBoolean")) return MC_ERROR;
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
    unsigned long long n = sizeof(mc_saved);
    if (saved == NULL || !token_ok(saved)) {
        mc_log(inst, MC_ERROR, "serializeFMUState: not a state of " MODEL_IDENTIFIER_STR "; pass one from getFMUState");
        return MC_ERROR;
    }
    if (buf == NULL || size < mc_serialized_size()) {
        mc_log(inst, MC_ERROR, "serializeFMUState: buffer of %lu bytes, need %lu (ask serializedFMUStateSize)",
               (unsigned long)size, (unsigned long)mc_serialized_size());
        return MC_ERROR;
    }
    memset(buf, 0, STATE_HEADER);
    memcpy(buf, STATE_MAGIC, sizeof STATE_MAGIC);
    memcpy(buf + 16, &n, 8);
    memcpy(buf + STATE_HEADER, saved, sizeof(mc_saved));
    return MC_OK;
}

int mc_deserialize(mc_instance *inst, const unsigned char *buf, size_t size, mc_saved *saved) {
    unsigned long long n = 0;
    mc_saved tmp;
    if (buf == NULL || saved == NULL || size != mc_serialized_size()) {
        mc_log(inst, MC_ERROR, "deserializeFMUState: %lu bytes given, a state of " MODEL_IDENTIFIER_STR
               " has %lu", (unsigned long)size, (unsigned long)mc_serialized_size());
        return MC_ERROR;
    }
    memcpy(&n, buf + 16, 8);
    memcpy(&tmp, buf + STATE_HEADER, sizeof tmp);
    if (memcmp(buf, STATE_MAGIC, sizeof STATE_MAGIC) != 0 || n != sizeof(mc_saved) || !token_ok(&tmp)) {
        mc_log(inst, MC_ERROR, "deserializeFMUState: the bytes are not a state of this " MODEL_IDENTIFIER_STR
               " build; serialize it with the same FMU");
        return MC_ERROR;
    }
    if ((tmp.d.phase & PH_ANY) == 0) {
        mc_log(inst, MC_ERROR, "deserializeFMUState: corrupt state (phase %d)", tmp.d.phase);
        return MC_ERROR;
    }
    *saved = tmp;
    return MC_OK;
}

int mc_restore(mc_instance *inst, const mc_saved *saved) {
    if (mc_allowed(inst, "setFMUState", PH_ANY) != MC_OK) return MC_ERROR;
    if (saved == NULL || !token_ok(saved) || (saved->d.phase & PH_ANY) == 0) {
        mc_log(inst, MC_ERROR, "setFMUState: not a state of " MODEL_IDENTIFIER_STR "; pass one from its getFMUState");
        return MC_ERROR;
    }
    inst->d = saved->d;
    return MC_OK;
}
