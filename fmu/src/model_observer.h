/*
 * model_observer.h — per-model state of the FtoObserver FMU: the observer core's state, the arm it
 * computes robot terms for, and the terms of the inputs last used.
 */
#ifndef MODEL_OBSERVER_H
#define MODEL_OBSERVER_H

#include "fto_arm.h"
#include "fto_core.h"

typedef struct {
    fto_state obs;      /* observer core state (plain data) */
    fto_arm_params arm; /* l1 l2 m1 m2 g0, friction */
    fto_terms_buf x;    /* robot terms of the inputs q, qd, tau (p, tau_p, tau_a, M, Minv) */
    int x_valid;        /* x holds the terms of the values set up to set number x_sets */
    unsigned long long x_sets;
} ModelState;

#endif /* MODEL_OBSERVER_H */
