/*
 * model_observer_common.h — the observer half that every observer FMU shares (FtoObserver with the planar
 * arm's terms, FtoObserver_<robot> with fto_rbd.c's): the core's parameters from the parameter slots, and
 * the outputs from the core's state. Compiled into each observer model (its slots: model_config.h).
 */
#ifndef MODEL_OBSERVER_COMMON_H
#define MODEL_OBSERVER_COMMON_H

#include "fto_core.h"

struct mc_instance;

/* MC_OK for status FTO_OK, else MC_ERROR after logging "where: msg". */
int mo_report(struct mc_instance *inst, int status, const char *where, const char *msg);

/* The robot terms of the current inputs into *view (recomputed only when a value was set since); defined by
 * each observer model (the planar arm's closed form, or fto_rbd.c over the robot's tables). MC_OK, or
 * MC_ERROR after logging. model_start, model_step and model_outputs (model_observer_common.c) use it. */
int mo_terms(struct mc_instance *inst, fto_terms *view);

/* fto_init(obs) with the parameters of the slots observer, alpha, the gains, max_step and scheme.
 * MC_OK, or MC_ERROR after logging. */
int mo_configure(struct mc_instance *inst, fto_state *obs);

/* The outputs tau_ext (N·m), p_hat (N·m·s) and collision from the core state s and the terms x of the current
 * inputs (x's M used for the velocity family's momentum). MC_OK, or MC_ERROR after logging. */
int mo_outputs(struct mc_instance *inst, const fto_state *s, const fto_terms *x);

#endif /* MODEL_OBSERVER_COMMON_H */
