/* refcar_model.h: the interface between a reference-car model (model.c) and the project's
   generic FMI 2.0 co-simulation wrapper (fmi2_cs.c). See docs/fmu-models.md. */
#ifndef REFCAR_MODEL_H
#define REFCAR_MODEL_H

#include <math.h>
#include <stddef.h>
#include "model_vars.h" /* generated: NUM_REALS, VR_<name>, MODEL_GUID, ... */

typedef struct ModelInstance {
    double r[NUM_REALS];      /* every variable of the model, indexed by value reference */
    double time;              /* current communication time [s] */
    const char *instance_name;
    void *component_env;
    void *logger;             /* fmi2CallbackLogger */
    int logging_on;
    int phase;                /* 0 instantiated, 1 initialisation, 2 stepping, 3 terminated, 4 error */
    char message[512];        /* last error message of the model */
} ModelInstance;

/* Implemented by the model (model.c). Return 0 on success. */
int model_setup(ModelInstance *m);
int model_step(ModelInstance *m, double t, double h);

/* Provided by the wrapper: record an error/info message (printf-style), forwarded to the FMI logger. */
void model_log(ModelInstance *m, const char *fmt, ...);

#endif
