/* fmi2_me.c: FMI 2.0 model exchange functions of the project's generic wrapper (with fmi2_cs.c, which
 * holds the common functions, and refcar_sample.c).
 *
 * A model that declares continuous states (variables.toml [model] states) is integrated by the
 * importer: the states are the variables at STATE_VR, their derivatives come from model_derivatives().
 * A model without continuous states is a sampled model: a time event every MODEL_SAMPLE_PERIOD
 * seconds steps it (refcar_sample.c), as co-simulation would with that communication step.
 */
#include <string.h>

#include "fmi2Functions.h"
#include "refcar_model.h"

int refcar_refresh(ModelInstance *m);

static fmi2Status me_fail(ModelInstance *m, const char *what) {
    model_log(m, "%s", what);
    m->phase = 4;
    return fmi2Error;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 2 && m->phase != 5) return me_fail(m, "fmi2EnterEventMode called outside continuous-time mode");
    m->phase = 5;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 5) return me_fail(m, "fmi2NewDiscreteStates called outside event mode");
    if (refcar_sample(m) != 0) {
        m->phase = 4;
        return fmi2Error;
    }
    m->dirty = 1;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = NUM_STATES == 0 ? fmi2True : fmi2False;
    info->nextEventTime = NUM_STATES == 0 ? refcar_next_sample(m) : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 5) return me_fail(m, "fmi2EnterContinuousTimeMode called outside event mode");
    m->phase = 2;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ModelInstance *m = (ModelInstance *)c;
    m->time = time;
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return me_fail(m, "fmi2SetContinuousStates: wrong number of states");
    for (size_t i = 0; i < nx; i++) m->r[STATE_VR[i]] = x[i];
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return me_fail(m, "fmi2GetDerivatives: wrong number of states");
    if (refcar_refresh(m)) return fmi2Error;
    for (size_t i = 0; i < nx; i++) derivatives[i] = m->der[i];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    return ni == 0 ? fmi2OK : me_fail((ModelInstance *)c, "fmi2GetEventIndicators: the model has none");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return me_fail(m, "fmi2GetContinuousStates: wrong number of states");
    for (size_t i = 0; i < nx; i++) x[i] = m->r[STATE_VR[i]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return me_fail(m, "fmi2GetNominalsOfContinuousStates: wrong number of states");
    for (size_t i = 0; i < nx; i++) x_nominal[i] = STATE_NOMINAL[i];
    return fmi2OK;
}
