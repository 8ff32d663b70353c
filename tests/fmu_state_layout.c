/*
 * fmu_state_layout.c — prints where the named fields of an fto-fmi FMU's serialized state lie, as one JSON
 * object: {"model": ..., "size": <serialized bytes>, "fields": {"<name>": [offset, "<kind>", count], ...}}
 * (offset in bytes from the start of the serialized buffer, kind i32 | i64 | u64 | f64, count elements).
 *
 * Built by tests/test_fuzz_fmu.py against the generated model_config.h of one model (-DLAYOUT_ARM for
 * TwoLinkArm), so that the regression states of tests/data/regress/fmu/ name a field, not a byte offset that
 * moves when a struct grows.
 */
#include <stddef.h>
#include <stdio.h>

#include "model_common.h"

#define HEADER 24 /* magic (16) + data size (8), see model_common.c (mc_serialized_size) */
#define BASE (HEADER + offsetof(mc_saved, d))
#define SIZEOF_MEMBER(type, member) sizeof(((type *)0)->member)

static int first = 1;

static void field(const char *name, size_t offset, const char *kind, size_t elem_size, size_t total) {
    printf("%s\n    \"%s\": [%lu, \"%s\", %lu]", first ? "" : ",", name, (unsigned long)(BASE + offset), kind,
           (unsigned long)(total / elem_size));
    first = 0;
}

#define F(name, member, kind, elem)                                                                          \
    field(name, offsetof(mc_data, member), kind, elem, SIZEOF_MEMBER(mc_data, member))

int main(void) {
    printf("{\"model\": \"%s\", \"size\": %lu, \"fields\": {", MODEL_IDENTIFIER_STR,
           (unsigned long)(HEADER + sizeof(mc_saved)));
    F("r", r, "f64", 8);
    F("i", i, "i64", 8);
    F("b", b, "i32", 4);
    F("phase", phase, "i32", 4);
    F("dirty", dirty, "i32", 4);
    F("n_sets", n_sets, "u64", 8);
    F("n_steps", n_steps, "u64", 8);
    F("t_start", t_start, "f64", 8);
    F("h0", h0, "f64", 8);
    F("uniform", uniform, "i32", 4);
    F("t_now", t_now, "f64", 8);
#ifndef LAYOUT_ARM
    F("m.obs.par.kind", m.obs.par.kind, "i32", 4);
    F("m.obs.par.n", m.obs.par.n, "i32", 4);
    F("m.obs.par.alpha", m.obs.par.alpha, "f64", 8);
    F("m.obs.par.gain", m.obs.par.gain, "f64", 8);
    F("m.obs.par.max_step", m.obs.par.max_step, "f64", 8);
    F("m.obs.n_states", m.obs.n_states, "i32", 4);
    F("m.obs.expo", m.obs.expo, "f64", 8);
    F("m.obs.started", m.obs.started, "i32", 4);
    F("m.obs.has_held", m.obs.has_held, "i32", 4);
    F("m.obs.t_last", m.obs.t_last, "f64", 8);
    F("m.obs.n_samples", m.obs.n_samples, "u64", 8);
    F("m.obs.z", m.obs.z, "f64", 8);
    F("m.obs.held", m.obs.held, "f64", 8);
    F("m.arm", m.arm, "f64", 8);
    F("m.x", m.x, "f64", 8);
    F("m.x_valid", m.x_valid, "i32", 4);
    F("m.x_sets", m.x_sets, "u64", 8);
#else
    F("m.plant.par.arm", m.plant.par.arm, "f64", 8);
    F("m.plant.par.dt", m.plant.par.dt, "f64", 8);
    F("m.plant.par.substeps", m.plant.par.substeps, "i32", 4);
    F("m.plant.par.q_start", m.plant.par.q_start, "f64", 8);
    F("m.plant.par.kp", m.plant.par.kp, "f64", 8);
    F("m.plant.par.n_profiles", m.plant.par.n_profiles, "i32", 4);
    F("m.plant.par.profiles.kind", m.plant.par.profiles[0].kind, "i32", 4);
    F("m.plant.par.profiles.joint", m.plant.par.profiles[0].joint, "i32", 4);
    F("m.plant.par.profiles.amplitude", m.plant.par.profiles[0].amplitude, "f64", 8);
    F("m.plant.par.profiles.freq", m.plant.par.profiles[0].freq, "f64", 8);
    F("m.plant.par.profiles.drop", m.plant.par.profiles[0].drop, "i32", 4);
    F("m.plant.par.profiles.1.kind", m.plant.par.profiles[1].kind, "i32", 4);
    F("m.plant.par.profiles.1.joint", m.plant.par.profiles[1].joint, "i32", 4);
    F("m.plant.par.q_var", m.plant.par.q_var, "f64", 8);
    F("m.plant.par.velocity_sensor", m.plant.par.velocity_sensor, "i32", 4);
    F("m.plant.par.seed", m.plant.par.seed, "u64", 8);
    F("m.plant.k", m.plant.k, "u64", 8);
    F("m.plant.x", m.plant.x, "f64", 8);
    F("m.plant.integral", m.plant.integral, "f64", 8);
    F("m.plant.q_m_prev", m.plant.q_m_prev, "f64", 8);
    F("m.plant.rng", m.plant.rng.s, "u64", 8);
    F("m.plant.spare_valid", m.plant.rng.spare_valid, "i32", 4);
    F("m.plant.spare", m.plant.rng.spare, "f64", 8);
    F("m.plant.out", m.plant.out, "f64", 8);
    F("m.plant.reflex", m.plant.reflex, "i32", 4);
    F("m.plant.k_reflex", m.plant.k_reflex, "u64", 8);
    F("m.plant.q_hold", m.plant.q_hold, "f64", 8);
    F("m.plant.path_back", m.plant.path_back, "f64", 8);
#endif
    printf("\n}}\n");
    return 0;
}
