/* refcar_model.h: the interface between a reference-car model (model.c) and the project's
   generic wrappers: FMI 2.0 co-simulation (fmi2_cs.c), FMI 2.0 model exchange (fmi2_cs.c +
   fmi2_me.c) and FMI 3.0 co-simulation / model exchange (../fmi3/fmi3_wrapper.c).
   See docs/fmu-models.md. */
#ifndef REFCAR_MODEL_H
#define REFCAR_MODEL_H

#include <math.h>
#include <stddef.h>
#include "model_vars.h" /* generated: NUM_REALS, NUM_STATES, VR_<name>, MODEL_GUID, ... */

typedef struct ModelInstance {
    double r[NUM_REALS];      /* every variable of the model, indexed by value reference */
    double der[NUM_STATES > 0 ? NUM_STATES : 1]; /* derivatives of the continuous states (model exchange) */
    double time;              /* current (communication or model-exchange) time [s] */
    double start_time;        /* start time of the experiment [s] */
    double last_sample;       /* model exchange, sampled models: time of the last model_step [s] */
    long sample_count;        /* model exchange, sampled models: samples taken since start_time */
    double held[NUM_REALS];   /* model exchange, sampled models: the inputs at the last sample, held over
                                 the sample period as co-simulation holds them over a step */
    int dirty;                /* model exchange: states, time or inputs changed since model_derivatives */
    int interface;            /* 0 co-simulation, 1 model exchange */
    const char *instance_name;
    void *component_env;
    void *logger;             /* fmi2CallbackLogger or fmi3LogMessageCallback */
    int fmi3;                 /* 1 when the logger is FMI 3.0's */
    int logging_on;
    int phase;                /* 0 instantiated, 1 initialisation, 2 stepping / continuous time, 3 terminated,
                                 4 error, 5 event mode (model exchange) */
    char message[512];        /* last error message of the model */
} ModelInstance;

/* Implemented by the model (model.c). Return 0 on success.
   model_setup: after the start values are set (exit of initialisation mode): checks, initial states, outputs.
   model_step: advance from t by h [s] (co-simulation; model exchange of a model without continuous
               states calls it at time events every MODEL_SAMPLE_PERIOD seconds).
   model_derivatives: only for models that declare `states` in variables.toml: from the states held in
               m->r (at their value references) and time t, write the state derivatives to der[] (in
               the order of STATE_VR) and update the outputs. */
int model_setup(ModelInstance *m);
int model_step(ModelInstance *m, double t, double h);
int model_derivatives(ModelInstance *m, double t, double *der);

/* Provided by the wrappers (refcar_sample.h): model exchange of a model without continuous states.
   At a sample time t_k the model steps from t_(k-1) with the inputs of t_(k-1), so that its outputs
   equal the co-simulation's at the same communication points. */
int refcar_sample(ModelInstance *m);
double refcar_next_sample(const ModelInstance *m);
void refcar_hold_inputs(ModelInstance *m);

/* Provided by the wrapper: record an error/info message (printf-style), forwarded to the FMI logger. */
void model_log(ModelInstance *m, const char *fmt, ...);

#endif
