/* fmi2_cs.c: the project's generic FMI 2.0 wrapper for reference-car models: the common functions and
 * co-simulation. Model exchange adds fmi2_me.c (its functions), built when model_vars.h says
 * FMU_HAS_ME.
 *
 * Every variable is a Real held in ModelInstance.r (indexed by value reference); the model
 * provides model_setup() and model_step() (see refcar_model.h and docs/fmu-models.md), and
 * model_derivatives() when it declares continuous states. The derivatives of the states have the
 * value references NUM_REALS + i. FMU state = a copy of the instance, so get/set/serialise FMU state
 * and reset are exact.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "refcar_model.h"

static void wrapper_log(ModelInstance *m, fmi2Status status, const char *category, const char *msg) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)m->logger;
    if (logger && (m->logging_on || status != fmi2OK)) {
        logger(m->component_env, m->instance_name, status, category, "%s", msg);
    }
}

void model_log(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, sizeof(m->message), fmt, ap);
    va_end(ap);
    wrapper_log(m, fmi2Error, "logStatusError", m->message);
}

static fmi2Status fail(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, sizeof(m->message), fmt, ap);
    va_end(ap);
    wrapper_log(m, fmi2Error, "logStatusError", m->message);
    m->phase = 4;
    return fmi2Error;
}

static void load_start_values(ModelInstance *m) {
    for (int i = 0; i < NUM_REALS; i++) m->r[i] = VAR_START[i];
    for (int i = 0; i < NUM_STATES; i++) m->der[i] = 0.0;
    m->time = 0.0;
    m->start_time = 0.0;
    m->last_sample = 0.0;
    m->sample_count = 0;
    m->dirty = 1;
}

/* model exchange: bring derivatives and outputs up to date with the states, time and inputs */
int refcar_refresh(ModelInstance *m) {
#if NUM_STATES > 0
    if (m->interface == 1 && m->dirty && (m->phase == 2 || m->phase == 5)) {
        if (model_derivatives(m, m->time, m->der) != 0) {
            m->phase = 4;
            return 1;
        }
        m->dirty = 0;
    }
#else
    (void)m;
#endif
    return 0;
}

static fmi2Status check_outputs(ModelInstance *m) {
    for (int i = 0; i < NUM_REALS; i++) {
        if (VAR_IS_OUTPUT[i] && !isfinite(m->r[i])) {
            return fail(m, "output '%s' is %g at t = %g s", VAR_NAMES[i], m->r[i], m->time);
        }
    }
    return fmi2OK;
}

/* ---- common functions ---- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    ((ModelInstance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)resourceLocation; (void)visible;
    if (!((fmuType == fmi2CoSimulation && FMU_HAS_CS) || (fmuType == fmi2ModelExchange && FMU_HAS_ME))) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate: interface type %d not provided by this FMU", (int)fmuType);
        return NULL;
    }
    if (guid == NULL || strcmp(guid, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "GUID mismatch: got %s, expected %s", guid ? guid : "(null)", MODEL_GUID);
        return NULL;
    }
    ModelInstance *m = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (!m) return NULL;
    m->instance_name = instanceName ? strdup(instanceName) : strdup("instance");
    m->component_env = functions ? functions->componentEnvironment : NULL;
    m->logger = functions ? (void *)functions->logger : NULL;
    m->logging_on = loggingOn;
    m->interface = fmuType == fmi2ModelExchange ? 1 : 0;
    load_start_values(m);
    m->phase = 0;
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (!m) return;
    free((void *)m->instance_name);
    free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ModelInstance *m = (ModelInstance *)c;
    m->time = startTime;
    m->start_time = startTime;
    m->last_sample = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((ModelInstance *)c)->phase = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (model_setup(m) != 0) {
        m->phase = 4;
        return fmi2Error;
    }
    m->phase = m->interface == 1 ? 5 : 2; /* model exchange: initialisation ends in event mode */
    m->dirty = 1;
    m->last_sample = m->time;
    m->sample_count = 0;
    refcar_hold_inputs(m);
    return check_outputs(m);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((ModelInstance *)c)->phase = 3;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    load_start_values(m);
    m->message[0] = '\0';
    m->phase = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ModelInstance *m = (ModelInstance *)c;
    if (refcar_refresh(m)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_REALS + NUM_STATES) return fail(m, "fmi2GetReal: value reference %u out of range", vr[i]);
        value[i] = vr[i] < NUM_REALS ? m->r[vr[i]] : m->der[vr[i] - NUM_REALS];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2GetInteger: model has no Integer variables");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2GetBoolean: model has no Boolean variables");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2GetString: model has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ModelInstance *m = (ModelInstance *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_REALS) return fail(m, "fmi2SetReal: value reference %u out of range", vr[i]);
        if ((m->phase == 2 || m->phase == 5) && !VAR_IS_INPUT[vr[i]] && !VAR_IS_TUNABLE[vr[i]])
            return fail(m, "fmi2SetReal: '%s' cannot be set after initialisation", VAR_NAMES[vr[i]]);
        m->r[vr[i]] = value[i];
    }
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2SetInteger: model has no Integer variables");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2SetBoolean: model has no Boolean variables");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fail((ModelInstance *)c, "fmi2SetString: model has no String variables");
}

/* ---- FMU state: a copy of the instance ---- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ModelInstance *m = (ModelInstance *)c;
    ModelInstance *s = *state ? (ModelInstance *)*state : (ModelInstance *)malloc(sizeof(ModelInstance));
    if (!s) return fail(m, "fmi2GetFMUstate: out of memory");
    memcpy(s, m, sizeof(ModelInstance));
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    ModelInstance *m = (ModelInstance *)c;
    const ModelInstance *s = (const ModelInstance *)state;
    if (!s) return fail(m, "fmi2SetFMUstate: null state");
    memcpy(m->r, s->r, sizeof(m->r));
    memcpy(m->der, s->der, sizeof(m->der));
    m->time = s->time;
    m->start_time = s->start_time;
    m->last_sample = s->last_sample;
    m->sample_count = s->sample_count;
    m->phase = s->phase;
    m->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state && *state) { free(*state); *state = NULL; }
    return fmi2OK;
}

#define STATE_BYTES (sizeof(double) * (NUM_REALS + 4) + sizeof(int))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = STATE_BYTES;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    const ModelInstance *s = (const ModelInstance *)state;
    if (size < STATE_BYTES) return fail((ModelInstance *)c, "fmi2SerializeFMUstate: buffer too small");
    double extra[4] = {s->time, s->start_time, s->last_sample, (double)s->sample_count};
    memcpy(bytes, s->r, sizeof(double) * NUM_REALS);
    memcpy(bytes + sizeof(double) * NUM_REALS, extra, sizeof extra);
    memcpy(bytes + sizeof(double) * (NUM_REALS + 4), &s->phase, sizeof(int));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    ModelInstance *m = (ModelInstance *)c;
    if (size < STATE_BYTES) return fail(m, "fmi2DeSerializeFMUstate: buffer too small");
    ModelInstance *s = *state ? (ModelInstance *)*state : (ModelInstance *)malloc(sizeof(ModelInstance));
    if (!s) return fail(m, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, m, sizeof(ModelInstance));
    double extra[4];
    memcpy(s->r, bytes, sizeof(double) * NUM_REALS);
    memcpy(extra, bytes + sizeof(double) * NUM_REALS, sizeof extra);
    memcpy(&s->phase, bytes + sizeof(double) * (NUM_REALS + 4), sizeof(int));
    s->time = extra[0];
    s->start_time = extra[1];
    s->last_sample = extra[2];
    s->sample_count = (long)extra[3];
    s->dirty = 1;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nU,
                                        const fmi2ValueReference vKnown[], size_t nK, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown; (void)nU; (void)vKnown; (void)nK; (void)dvKnown; (void)dvUnknown;
    return fail((ModelInstance *)c, "fmi2GetDirectionalDerivative is not provided");
}

/* ---- co-simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail((ModelInstance *)c, "fmi2SetRealInputDerivatives is not provided");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return fail((ModelInstance *)c, "fmi2GetRealOutputDerivatives is not provided");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 2 || m->interface != 0) return fail(m, "fmi2DoStep called outside step mode");
    if (!(communicationStepSize > 0.0)) return fail(m, "fmi2DoStep: step size %g <= 0", communicationStepSize);
    if (model_step(m, currentCommunicationPoint, communicationStepSize) != 0) {
        m->phase = 4;
        return fmi2Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    return check_outputs(m);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((ModelInstance *)c, "fmi2CancelStep: steps are synchronous");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK; return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *m = (ModelInstance *)c;
    if (s == fmi2LastSuccessfulTime) { *value = m->time; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
