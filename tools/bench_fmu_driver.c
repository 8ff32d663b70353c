/*
 * bench_fmu_driver.c — time doStep of an FtoObserver FMU binary loaded with dlopen (tools/bench_fmu.py
 * compiles and runs it).
 *
 * usage: bench_fmu_driver <binary.so> <fmi version 2|3> <token> <observer value 1..7> <steps> <rounds>
 *        <vr list: q qd tau tau_ext observer>
 * FMI 3: the value references of the arrays q, qd, tau, tau_ext and of observer; FMI 2: those of q[1], qd[1],
 * tau[1], tau_ext[1] and observer (array elements are consecutive).
 *
 * Two loops per round, `steps` communication steps of h = 1 ms each, the fastest round kept:
 *   held:  doStep only (inputs set once, held): the observer update alone;
 *   step:  set q, qd, tau (a moving signal, precomputed) + doStep: a step with new inputs (robot terms
 *          computed, observer advanced) — what the benchmark goals are about;
 *   cycle: set q, qd, tau (a moving signal, precomputed) + doStep + get tau_ext — one full master cycle.
 * Prints one JSON object: {"held_us": …, "step_us": …, "cycle_us": …, "checksum": …} (µs per step).
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "bench_fmu_driver: %s not exported\n", name);
        exit(2);
    }
    return p;
}

/* dlsym gives an object pointer; ISO C converts it to a function pointer only through memcpy */
typedef void (*any_fn)(void);
static any_fn fsym(void *lib, const char *name) {
    void *p = sym(lib, name);
    any_fn f;
    memcpy(&f, &p, sizeof f);
    return f;
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env, (void)category;
    if (status >= fmi3Warning) fprintf(stderr, "FMU: %s\n", message);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                 fmi2String message, ...) {
    (void)env, (void)name, (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "FMU: %s\n", message);
}

static void signal_at(double t, double x[6]) {
    x[0] = 0.3 * sin(2.0 * t);
    x[1] = 0.8 + 0.2 * cos(1.5 * t);
    x[2] = 0.6 * cos(2.0 * t);
    x[3] = -0.3 * sin(1.5 * t);
    x[4] = 3.0 + sin(5.0 * t);
    x[5] = 1.0 + 0.5 * cos(3.0 * t);
}

#define NSIG 4096 /* the moving input signal, precomputed (so the timing holds no sin/cos) */
static double sig[NSIG][6];

#define FAIL(what) do { fprintf(stderr, "bench_fmu_driver: %s failed\n", what); exit(3); } while (0)

int main(int argc, char **argv) {
    const char *path, *token;
    int version, kind, r, rounds;
    long k, steps;
    unsigned vq, vqd, vtau, vext, vobs;
    double best_held = INFINITY, best_step = INFINITY, best_cycle = INFINITY, checksum = 0.0, h = 1e-3;
    void *lib;
    if (argc != 12) {
        fprintf(stderr, "usage: %s binary.so version token observer steps rounds vr_q vr_qd vr_tau vr_tau_ext "
                "vr_observer\n", argv[0]);
        return 1;
    }
    path = argv[1];
    version = atoi(argv[2]);
    token = argv[3];
    kind = atoi(argv[4]);
    steps = atol(argv[5]);
    rounds = atoi(argv[6]);
    vq = (unsigned)atoi(argv[7]);
    vqd = (unsigned)atoi(argv[8]);
    vtau = (unsigned)atoi(argv[9]);
    vext = (unsigned)atoi(argv[10]);
    vobs = (unsigned)atoi(argv[11]);
    if ((lib = dlopen(path, RTLD_NOW | RTLD_LOCAL)) == NULL) {
        fprintf(stderr, "bench_fmu_driver: %s\n", dlerror());
        return 2;
    }
    for (k = 0; k < NSIG; k++) signal_at((double)k * h, sig[k]);
    for (r = 0; r < rounds; r++) {
        double x[6], out[2], t0, t1;
        if (version == 3) {
            fmi3InstantiateCoSimulationTYPE *inst = (fmi3InstantiateCoSimulationTYPE *)fsym(lib, "fmi3InstantiateCoSimulation");
            fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)fsym(lib, "fmi3EnterInitializationMode");
            fmi3ExitInitializationModeTYPE *exit_ = (fmi3ExitInitializationModeTYPE *)fsym(lib, "fmi3ExitInitializationMode");
            fmi3SetFloat64TYPE *set = (fmi3SetFloat64TYPE *)fsym(lib, "fmi3SetFloat64");
            fmi3GetFloat64TYPE *get = (fmi3GetFloat64TYPE *)fsym(lib, "fmi3GetFloat64");
            fmi3SetInt64TYPE *seti = (fmi3SetInt64TYPE *)fsym(lib, "fmi3SetInt64");
            fmi3DoStepTYPE *step = (fmi3DoStepTYPE *)fsym(lib, "fmi3DoStep");
            fmi3FreeInstanceTYPE *fr = (fmi3FreeInstanceTYPE *)fsym(lib, "fmi3FreeInstance");
            fmi3Boolean ev, term, early;
            fmi3Float64 last;
            fmi3Int64 kv = kind;
            fmi3ValueReference in[3] = {vq, vqd, vtau};
            fmi3Instance c = inst("bench", token, "", 0, 0, 0, 0, NULL, 0, NULL, logger3, NULL);
            double xs[6];
            if (c == NULL) FAIL("instantiate");
            if (enter(c, 0, 0.0, 0.0, 0, 0.0) || seti(c, &vobs, 1, &kv, 1)) FAIL("init");
            signal_at(0.0, x);
            xs[0] = x[0], xs[1] = x[1], xs[2] = x[2], xs[3] = x[3], xs[4] = x[4], xs[5] = x[5];
            if (set(c, in, 3, xs, 6) || exit_(c)) FAIL("exit init");
            t0 = now();
            for (k = 0; k < steps; k++)
                if (step(c, (double)k * h, h, 1, &ev, &term, &early, &last)) FAIL("doStep");
            t1 = now();
            if ((t1 - t0) / (double)steps < best_held) best_held = (t1 - t0) / (double)steps;
            t0 = now();
            for (k = steps; k < 2 * steps; k++)
                if (set(c, in, 3, sig[k & (NSIG - 1)], 6) || step(c, (double)k * h, h, 1, &ev, &term, &early, &last))
                    FAIL("step");
            t1 = now();
            if ((t1 - t0) / (double)steps < best_step) best_step = (t1 - t0) / (double)steps;
            t0 = now();
            for (k = 2 * steps; k < 3 * steps; k++) {
                if (set(c, in, 3, sig[k & (NSIG - 1)], 6) || step(c, (double)k * h, h, 1, &ev, &term, &early, &last) ||
                    get(c, &vext, 1, out, 2))
                    FAIL("cycle");
                checksum += out[0];
            }
            t1 = now();
            if ((t1 - t0) / (double)steps < best_cycle) best_cycle = (t1 - t0) / (double)steps;
            fr(c);
        } else {
            fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)fsym(lib, "fmi2Instantiate");
            fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)fsym(lib, "fmi2SetupExperiment");
            fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)fsym(lib, "fmi2EnterInitializationMode");
            fmi2ExitInitializationModeTYPE *exit_ = (fmi2ExitInitializationModeTYPE *)fsym(lib, "fmi2ExitInitializationMode");
            fmi2SetRealTYPE *set = (fmi2SetRealTYPE *)fsym(lib, "fmi2SetReal");
            fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)fsym(lib, "fmi2GetReal");
            fmi2SetIntegerTYPE *seti = (fmi2SetIntegerTYPE *)fsym(lib, "fmi2SetInteger");
            fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)fsym(lib, "fmi2DoStep");
            fmi2FreeInstanceTYPE *fr = (fmi2FreeInstanceTYPE *)fsym(lib, "fmi2FreeInstance");
            fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
            fmi2ValueReference in[6] = {vq, vq + 1, vqd, vqd + 1, vtau, vtau + 1}, ext[2] = {vext, vext + 1};
            fmi2Integer kv = kind;
            fmi2Component c = inst("bench", fmi2CoSimulation, token, "", &cb, 0, 0);
            if (c == NULL) FAIL("instantiate");
            if (setup(c, 0, 0.0, 0.0, 0, 0.0) || enter(c) || seti(c, &vobs, 1, &kv)) FAIL("init");
            signal_at(0.0, x);
            if (set(c, in, 6, x) || exit_(c)) FAIL("exit init");
            t0 = now();
            for (k = 0; k < steps; k++)
                if (step(c, (double)k * h, h, 1)) FAIL("doStep");
            t1 = now();
            if ((t1 - t0) / (double)steps < best_held) best_held = (t1 - t0) / (double)steps;
            t0 = now();
            for (k = steps; k < 2 * steps; k++)
                if (set(c, in, 6, sig[k & (NSIG - 1)]) || step(c, (double)k * h, h, 1)) FAIL("step");
            t1 = now();
            if ((t1 - t0) / (double)steps < best_step) best_step = (t1 - t0) / (double)steps;
            t0 = now();
            for (k = 2 * steps; k < 3 * steps; k++) {
                if (set(c, in, 6, sig[k & (NSIG - 1)]) || step(c, (double)k * h, h, 1) || get(c, ext, 2, out)) FAIL("cycle");
                checksum += out[0];
            }
            t1 = now();
            if ((t1 - t0) / (double)steps < best_cycle) best_cycle = (t1 - t0) / (double)steps;
            fr(c);
        }
    }
    printf("{\"held_us\": %.6f, \"step_us\": %.6f, \"cycle_us\": %.6f, \"checksum\": %.17g}\n",
           best_held * 1e6, best_step * 1e6, best_cycle * 1e6, checksum);
    dlclose(lib);
    return 0;
}
