/*
 * model_arm.h — per-model state of the TwoLinkArm FMU: the plant of fto_arm.h (RK4 arm, PID on the quintic,
 * disturbances, seeded noise).
 */
#ifndef MODEL_ARM_H
#define MODEL_ARM_H

#include "fto_arm.h"

typedef struct {
    fto_plant plant;
} ModelState;

#endif /* MODEL_ARM_H */
