/* fmi3_wrapper.c: the project's generic FMI 3.0 wrapper (co-simulation and model exchange) for
 * reference-car models: the same model interface (refcar_model.h), variables.toml and model.c as the
 * FMI 2.0 wrapper (../fmi2/fmi2_cs.c, fmi2_me.c).
 *
 * Every variable is a Float64 held in ModelInstance.r; value reference 0 is the independent variable
 * `time`, variable i of variables.toml has value reference i + 1, and the derivative of continuous
 * state i has NUM_REALS + 1 + i. Co-simulation steps the model as in FMI 2.0; model exchange
 * integrates the declared states (model_derivatives) or samples a model without states at time
 * events (refcar_sample.c). Other variable types, clocks, scheduled execution and directional
 * derivatives are not provided: those calls return fmi3Error with a message.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "refcar_model.h"

#define VR_OFFSET 1u /* value reference of variable i is i + 1 (0 is time) */

static void wrapper_log(ModelInstance *m, fmi3Status status, const char *category, const char *msg) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)m->logger;
    if (logger && (m->logging_on || status != fmi3OK)) logger(m->component_env, status, category, msg);
}

void model_log(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, sizeof(m->message), fmt, ap);
    va_end(ap);
    wrapper_log(m, fmi3Error, "logStatusError", m->message);
}

static fmi3Status fail(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m->message, sizeof(m->message), fmt, ap);
    va_end(ap);
    wrapper_log(m, fmi3Error, "logStatusError", m->message);
    m->phase = 4;
    return fmi3Error;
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

static int refresh(ModelInstance *m) {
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

static fmi3Status check_outputs(ModelInstance *m) {
    for (int i = 0; i < NUM_REALS; i++) {
        if (VAR_IS_OUTPUT[i] && !isfinite(m->r[i]))
            return fail(m, "output '%s' is %g at t = %g s", VAR_NAMES[i], m->r[i], m->time);
    }
    return fmi3OK;
}

static ModelInstance *instantiate(fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                                  fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, int interface) {
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) {
        if (logger) {
            char msg[256];
            snprintf(msg, sizeof msg, "instantiation token mismatch: got %s, expected %s", token ? token : "(null)",
                     MODEL_GUID);
            logger(env, fmi3Error, "logStatusError", msg);
        }
        return NULL;
    }
    ModelInstance *m = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (!m) return NULL;
    m->instance_name = name ? strdup(name) : strdup("instance");
    m->component_env = env;
    m->logger = (void *)logger;
    m->fmi3 = 1;
    m->logging_on = loggingOn;
    m->interface = interface;
    load_start_values(m);
    return m;
}

/* ---- inquire version, logging, instantiation ---- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t n, const fmi3String cats[]) {
    (void)n; (void)cats;
    ((ModelInstance *)c)->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    if (!FMU_HAS_ME) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no model exchange interface");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!FMU_HAS_CS || eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       FMU_HAS_CS ? "event mode is not supported" : "no co-simulation interface");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no scheduled execution interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    if (!m) return;
    free((void *)m->instance_name);
    free(m);
}

/* ---- initialisation, termination, reset ---- */
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ModelInstance *m = (ModelInstance *)c;
    m->time = startTime;
    m->start_time = startTime;
    m->last_sample = startTime;
    m->phase = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    if (model_setup(m) != 0) {
        m->phase = 4;
        return fmi3Error;
    }
    m->phase = m->interface == 1 ? 5 : 2;
    m->dirty = 1;
    m->last_sample = m->time;
    m->sample_count = 0;
    refcar_hold_inputs(m);
    return check_outputs(m);
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->interface != 1) return fail(m, "fmi3EnterEventMode: event mode is not supported in co-simulation");
    if (m->phase != 2 && m->phase != 5) return fail(m, "fmi3EnterEventMode called outside continuous-time mode");
    m->phase = 5;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    ((ModelInstance *)c)->phase = 3;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    load_start_values(m);
    m->message[0] = '\0';
    m->phase = 0;
    return fmi3OK;
}

/* ---- Float64 ---- */
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    ModelInstance *m = (ModelInstance *)c;
    if (nValues != nvr) return fail(m, "fmi3GetFloat64: %zu values for %zu scalar variables", nValues, nvr);
    if (refresh(m)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 0) values[i] = m->time;
        else if (vr[i] <= NUM_REALS) values[i] = m->r[vr[i] - VR_OFFSET];
        else if (vr[i] <= NUM_REALS + NUM_STATES) values[i] = m->der[vr[i] - VR_OFFSET - NUM_REALS];
        else return fail(m, "fmi3GetFloat64: value reference %u out of range", vr[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    ModelInstance *m = (ModelInstance *)c;
    if (nValues != nvr) return fail(m, "fmi3SetFloat64: %zu values for %zu scalar variables", nValues, nvr);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 0 || vr[i] > NUM_REALS) return fail(m, "fmi3SetFloat64: value reference %u cannot be set", vr[i]);
        unsigned k = vr[i] - VR_OFFSET;
        if ((m->phase == 2 || m->phase == 5) && !VAR_IS_INPUT[k] && !VAR_IS_TUNABLE[k])
            return fail(m, "fmi3SetFloat64: '%s' cannot be set after initialisation", VAR_NAMES[k]);
        m->r[k] = values[i];
    }
    m->dirty = 1;
    return fmi3OK;
}

/* ---- other types: the models have none ---- */
#define NO_GET(T, NAME) \
    fmi3Status fmi3Get##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues) { \
        (void)vr; (void)values; (void)nValues; \
        return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3Get" #NAME ": the model has no " #NAME " variables"); \
    }
#define NO_SET(T, NAME) \
    fmi3Status fmi3Set##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const T values[], size_t nValues) { \
        (void)vr; (void)values; (void)nValues; \
        return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3Set" #NAME ": the model has no " #NAME " variables"); \
    }
#define NO_TYPE(T, NAME) NO_GET(T, NAME) NO_SET(T, NAME)
NO_TYPE(fmi3Float32, Float32)
NO_TYPE(fmi3Int8, Int8)
NO_TYPE(fmi3UInt8, UInt8)
NO_TYPE(fmi3Int16, Int16)
NO_TYPE(fmi3UInt16, UInt16)
NO_TYPE(fmi3Int32, Int32)
NO_TYPE(fmi3UInt32, UInt32)
NO_TYPE(fmi3Int64, Int64)
NO_TYPE(fmi3UInt64, UInt64)
NO_TYPE(fmi3Boolean, Boolean)
NO_TYPE(fmi3String, String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3GetBinary: the model has no Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3SetBinary: the model has no Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3GetClock: the model has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3SetClock: the model has no clocks");
}

/* ---- dependencies, FMU state ---- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return fail((ModelInstance *)c, "fmi3GetNumberOfVariableDependencies is not provided");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return fail((ModelInstance *)c, "fmi3GetVariableDependencies is not provided");
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    ModelInstance *m = (ModelInstance *)c;
    ModelInstance *s = *state ? (ModelInstance *)*state : (ModelInstance *)malloc(sizeof(ModelInstance));
    if (!s) return fail(m, "fmi3GetFMUState: out of memory");
    memcpy(s, m, sizeof(ModelInstance));
    *state = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    ModelInstance *m = (ModelInstance *)c;
    const ModelInstance *s = (const ModelInstance *)state;
    if (!s) return fail(m, "fmi3SetFMUState: null state");
    memcpy(m->r, s->r, sizeof(m->r));
    memcpy(m->der, s->der, sizeof(m->der));
    memcpy(m->held, s->held, sizeof(m->held));
    m->time = s->time;
    m->start_time = s->start_time;
    m->last_sample = s->last_sample;
    m->sample_count = s->sample_count;
    m->phase = s->phase;
    m->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    if (state && *state) { free(*state); *state = NULL; }
    return fmi3OK;
}

#define STATE_BYTES (sizeof(double) * (2 * NUM_REALS + 4) + sizeof(int))

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)c; (void)state;
    *size = STATE_BYTES;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    const ModelInstance *s = (const ModelInstance *)state;
    if (size < STATE_BYTES) return fail((ModelInstance *)c, "fmi3SerializeFMUState: buffer too small");
    double extra[4] = {s->time, s->start_time, s->last_sample, (double)s->sample_count};
    memcpy(bytes, s->r, sizeof(double) * NUM_REALS);
    memcpy(bytes + sizeof(double) * NUM_REALS, s->held, sizeof(double) * NUM_REALS);
    memcpy(bytes + sizeof(double) * 2 * NUM_REALS, extra, sizeof extra);
    memcpy(bytes + sizeof(double) * (2 * NUM_REALS + 4), &s->phase, sizeof(int));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    ModelInstance *m = (ModelInstance *)c;
    if (size < STATE_BYTES) return fail(m, "fmi3DeserializeFMUState: buffer too small");
    ModelInstance *s = *state ? (ModelInstance *)*state : (ModelInstance *)malloc(sizeof(ModelInstance));
    if (!s) return fail(m, "fmi3DeserializeFMUState: out of memory");
    double extra[4];
    memcpy(s, m, sizeof(ModelInstance));
    memcpy(s->r, bytes, sizeof(double) * NUM_REALS);
    memcpy(s->held, bytes + sizeof(double) * NUM_REALS, sizeof(double) * NUM_REALS);
    memcpy(extra, bytes + sizeof(double) * 2 * NUM_REALS, sizeof extra);
    memcpy(&s->phase, bytes + sizeof(double) * (2 * NUM_REALS + 4), sizeof(int));
    s->time = extra[0];
    s->start_time = extra[1];
    s->last_sample = extra[2];
    s->sample_count = (long)extra[3];
    s->dirty = 1;
    *state = s;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return fail((ModelInstance *)c, "fmi3GetDirectionalDerivative is not provided");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return fail((ModelInstance *)c, "fmi3GetAdjointDerivative is not provided");
}

/* ---- configuration mode and clocks: not provided ---- */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return fail((ModelInstance *)c, "fmi3EnterConfigurationMode: the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return fail((ModelInstance *)c, "fmi3ExitConfigurationMode: the model has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return fail((ModelInstance *)c, "fmi3GetIntervalDecimal: the model has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return fail((ModelInstance *)c, "fmi3GetIntervalFraction: the model has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return fail((ModelInstance *)c, "fmi3GetShiftDecimal: the model has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return fail((ModelInstance *)c, "fmi3GetShiftFraction: the model has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return fail((ModelInstance *)c, "fmi3SetIntervalDecimal: the model has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return fail((ModelInstance *)c, "fmi3SetIntervalFraction: the model has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return fail((ModelInstance *)c, "fmi3SetShiftDecimal: the model has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return fail((ModelInstance *)c, "fmi3SetShiftFraction: the model has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 5) return fail(m, "fmi3UpdateDiscreteStates called outside event mode");
    if (refcar_sample(m) != 0) {
        m->phase = 4;
        return fmi3Error;
    }
    m->dirty = 1;
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = NUM_STATES == 0 ? fmi3True : fmi3False;
    *nextEventTime = NUM_STATES == 0 ? refcar_next_sample(m) : 0.0;
    return fmi3OK;
}

/* ---- model exchange ---- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    if (m->phase != 5) return fail(m, "fmi3EnterContinuousTimeMode called outside event mode");
    m->phase = 2;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    ModelInstance *m = (ModelInstance *)c;
    m->time = time;
    m->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return fail(m, "fmi3SetContinuousStates: %zu states given; the model has %d", nx, NUM_STATES);
    for (size_t i = 0; i < nx; i++) m->r[STATE_VR[i]] = x[i];
    m->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return fail(m, "fmi3GetContinuousStateDerivatives: %zu states asked; the model has %d", nx,
                                      NUM_STATES);
    if (refresh(m)) return fmi3Error;
    for (size_t i = 0; i < nx; i++) derivatives[i] = m->der[i];
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    (void)eventIndicators;
    return ni == 0 ? fmi3OK : fail((ModelInstance *)c, "fmi3GetEventIndicators: the model has none");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return fail(m, "fmi3GetContinuousStates: %zu states asked; the model has %d", nx, NUM_STATES);
    for (size_t i = 0; i < nx; i++) x[i] = m->r[STATE_VR[i]];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    ModelInstance *m = (ModelInstance *)c;
    if (nx != NUM_STATES) return fail(m, "fmi3GetNominalsOfContinuousStates: wrong number of states");
    for (size_t i = 0; i < nx; i++) nominals[i] = STATE_NOMINAL[i];
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)c;
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)c;
    *n = NUM_STATES;
    return fmi3OK;
}

/* ---- co-simulation ---- */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    return fail((ModelInstance *)c, "fmi3EnterStepMode: event mode is not supported in co-simulation");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return fail((ModelInstance *)c, "fmi3GetOutputDerivatives is not provided");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelInstance *m = (ModelInstance *)c;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->time;
    if (m->phase != 2 || m->interface != 0) return fail(m, "fmi3DoStep called outside step mode");
    if (!(communicationStepSize > 0.0)) return fail(m, "fmi3DoStep: step size %g <= 0", communicationStepSize);
    if (model_step(m, currentCommunicationPoint, communicationStepSize) != 0) {
        m->phase = 4;
        return fmi3Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    *lastSuccessfulTime = m->time;
    return check_outputs(m);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return fail((ModelInstance *)c, "fmi3ActivateModelPartition: no scheduled execution interface");
}
