/*
 * FMI 3.0 co-simulation entry points of this project's FMU binary.
 *
 * fmi2_python.c includes this file at its end: one translation unit, one binary that exports both
 * standards' functions. An FMI 3.0 instance is the FMI 2.0 one (Instance, with v3 set): the same
 * interpreter search, Python slave, live-instance registry, state machine, argument checks and FMU
 * states; only the signatures, the logger and the names in messages differ. Every function of the
 * FMI 3.0 API is exported (a loader may bind them all); those co-simulation of this FMU does not use
 * return fmi3Error with a log line that says so.
 *
 * Mapping onto the FMI 2.0 states (FMI 3.0, section 4.2, co-simulation):
 *   Instantiated -> S_INSTANTIATED; Initialization Mode -> S_INIT; Step Mode -> S_STEP_COMPLETE;
 *   Event Mode (only when the host instantiated with eventModeUsed) -> S_EVENT; Terminated ->
 *   S_TERMINATED; after fmi3Error -> S_ERROR; after fmi3Fatal -> S_FATAL.
 * fmi3ExitInitializationMode enters Step Mode, or Event Mode with eventModeUsed, where
 * fmi3UpdateDiscreteStates reports no event and fmi3EnterStepMode goes on. An FMU state carries the state
 * it was taken in: one taken in Event Mode is refused (fmi3DeserializeFMUState) by an instance without
 * eventModeUsed, which has no Event Mode. A failed step is fmi3Error (the slave keeps its state from before
 * the step), never fmi3Discard. This FMU never returns early (canReturnEarlyAfterIntermediateUpdate="false")
 * and has no intermediate update mode, clocks, structural parameters, configuration mode or directional
 * derivatives.
 *
 * Variables: every variable of these FMUs is a scalar (vector elements r[1], r[2], ... as in FMI 2.0,
 * with the same value references), so nValues must equal nValueReferences; the independent variable
 * time (Float64, after the declared ones) can be read, never set.
 */

#define BEGIN3(FN, MASK)                                              \
    int lock;                                                         \
    fmi2Status refused;                                               \
    Instance *in = enter_call(instance, FN, MASK, &lock, &refused);   \
    if (!in) return (fmi3Status)refused;                              \
    fmi2Status st = fmi2OK;                                           \
    int next = 0;
#define END3 return (fmi3Status)leave_call(in, lock, st, next);

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n, const fmi3String cats[])
{
    return (fmi3Status)set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn ? 1 : 0, n, cats);
}

/* FMI 3.0's resourcePath: an absolute path with a trailing separator (a file: URI is accepted too), as a
 * folder path without it (malloc'ed). */
static char *resource_folder(const char *path)
{
    if (strncmp(path, "file:", 5) == 0) return uri_to_path(path);
    char *out = strdup(path);
    if (!out) return NULL;
    size_t n = strlen(out);
    while (n > 1 && (out[n - 1] == '/' || out[n - 1] == '\\')) out[--n] = 0;
    return out;
}

static void instantiate3_refused(const char *fn, fmi3String instanceName, fmi3InstanceEnvironment env,
                                 fmi3LogMessageCallback log, const char *msg)
{
    Instance tmp = {0};
    tmp.v3 = 1;
    tmp.instantiate_fn = fn;
    tmp.env3 = env;
    tmp.log3 = log;
    tmp.name = (char *)(instanceName ? instanceName : "(no name)");
    instantiate_failed(&tmp, msg);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* never called: this FMU has no intermediate update mode */
    Instance tmp = {0};
    tmp.v3 = 1;
    tmp.env3 = instanceEnvironment;
    tmp.log3 = logMessage;
    tmp.event_mode_used = eventModeUsed ? 1 : 0;
    tmp.name = (char *)(instanceName ? instanceName : "(no name)");
    if (!instanceName) {
        instantiate_failed(&tmp, "instanceName is NULL");
        return NULL;
    }
    if (!instantiationToken) {
        instantiate_failed(&tmp, "instantiationToken is NULL: give the instantiationToken attribute of the FMU's "
                                 "modelDescription.xml");
        return NULL;
    }
    if (!resourcePath) {
        instantiate_failed(&tmp, "resourcePath is NULL: this FMU needs its resources folder (the absolute path of "
                                 "the extracted FMU's resources/)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        instantiate_failed(&tmp, "requiredIntermediateVariables is not empty: this FMU has no intermediate update "
                                 "mode (providesIntermediateUpdate=\"false\"); pass none");
        return NULL;
    }
    Instance *in = instantiate(&tmp, instantiationToken, resource_folder(resourcePath), visible, loggingOn);
    if (in && earlyReturnAllowed && in->logging_on)
        host_log(in, fmi2OK, "logAll", "earlyReturnAllowed: this FMU never returns early from fmi3DoStep "
                                       "(canReturnEarlyAfterIntermediateUpdate=\"false\")");
    return in;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    instantiate3_refused("fmi3InstantiateModelExchange", instanceName, instanceEnvironment, logMessage,
                         "Model Exchange is not supported: this FMU supports co-simulation only "
                         "(fmi3InstantiateCoSimulation)");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    instantiate3_refused("fmi3InstantiateScheduledExecution", instanceName, instanceEnvironment, logMessage,
                         "Scheduled Execution is not supported: this FMU supports co-simulation only "
                         "(fmi3InstantiateCoSimulation)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free_instance(instance, "fmi3FreeInstance"); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN3("fmi3EnterInitializationMode", S_INSTANTIATED)
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))) {
        char stop[64] = ""; /* the stop time only when it is defined */
        if (stopTimeDefined) snprintf(stop, sizeof stop, ", stopTime %.17g", stopTime);
        host_logf(in, fmi2Error, "fmi3EnterInitializationMode: startTime %.17g%s: the start must be finite and "
                  "the stop time, when defined, finite and not before it", startTime, stop);
        st = fmi2Error;
    } else {
        const double a[5] = {toleranceDefined ? 1 : 0, tolerance, startTime, stopTimeDefined ? 1 : 0, stopTime};
        st = model_simple(in, OP_SETUP, a);
        if (st <= fmi2Warning) {
            fmi2Status s2 = model_simple(in, OP_ENTER_INIT, NULL);
            if (s2 > st) st = s2;
        }
        next = S_INIT;
    }
    END3
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN3("fmi3ExitInitializationMode", S_INIT)
    st = model_simple(in, OP_EXIT_INIT, NULL);
    next = in->event_mode_used ? S_EVENT : S_STEP_COMPLETE;
    END3
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN3("fmi3EnterEventMode", S_STEP_COMPLETE)
    if (!in->event_mode_used) {
        host_logf(in, fmi2Error, "fmi3EnterEventMode: the instance was created with eventModeUsed = false: it has "
                  "no event mode");
        st = fmi2Error;
    } else {
        next = S_EVENT;
    }
    END3
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    BEGIN3("fmi3UpdateDiscreteStates", S_EVENT)
    const char *fn = "fmi3UpdateDiscreteStates";
    if (is_null(in, fn, discreteStatesNeedUpdate, "discreteStatesNeedUpdate") ||
        is_null(in, fn, terminateSimulation, "terminateSimulation") ||
        is_null(in, fn, nominalsOfContinuousStatesChanged, "nominalsOfContinuousStatesChanged") ||
        is_null(in, fn, valuesOfContinuousStatesChanged, "valuesOfContinuousStatesChanged") ||
        is_null(in, fn, nextEventTimeDefined, "nextEventTimeDefined") || is_null(in, fn, nextEventTime, "nextEventTime")) {
        st = fmi2Error;
    } else { /* this FMU has no events: nothing to update, no next event */
        *discreteStatesNeedUpdate = fmi3False;
        *terminateSimulation = fmi3False;
        *nominalsOfContinuousStatesChanged = fmi3False;
        *valuesOfContinuousStatesChanged = fmi3False;
        *nextEventTimeDefined = fmi3False;
        *nextEventTime = 0.0;
    }
    END3
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN3("fmi3EnterStepMode", S_EVENT)
    next = S_STEP_COMPLETE;
    END3
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN3("fmi3Terminate", S_STEP_COMPLETE | S_STEP_FAILED | S_EVENT)
    st = model_simple(in, OP_TERMINATE, NULL);
    next = S_TERMINATED;
    END3
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN3("fmi3Reset", M_LIVE)
    st = model_simple(in, OP_RESET, NULL);
    next = S_INSTANTIATED;
    END3
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN3("fmi3DoStep", S_STEP_COMPLETE)
    const char *fn = "fmi3DoStep";
    if (is_null(in, fn, eventHandlingNeeded, "eventHandlingNeeded") ||
        is_null(in, fn, terminateSimulation, "terminateSimulation") || is_null(in, fn, earlyReturn, "earlyReturn") ||
        is_null(in, fn, lastSuccessfulTime, "lastSuccessfulTime")) {
        st = fmi2Error;
    } else {
        *eventHandlingNeeded = fmi3False;
        *terminateSimulation = fmi3False;
        *earlyReturn = fmi3False; /* never: canReturnEarlyAfterIntermediateUpdate="false" */
        *lastSuccessfulTime = t;
        if (!isfinite(t) || !isfinite(h) || !(h > 0)) {
            host_logf(in, fmi2Error, "fmi3DoStep: currentCommunicationPoint %.17g, communicationStepSize %.17g: both "
                      "must be finite and the step > 0", t, h);
            st = fmi2Error;
        } else {
            st = model_do_step(in, t, h);
            next = st == fmi2Discard ? S_STEP_FAILED : S_STEP_COMPLETE;
            if (st <= fmi2Warning) *lastSuccessfulTime = t + h;
        }
    }
    END3
}

/* Values ---------------------------------------------------------------- */
/* Every variable of this FMU is a scalar: one value per value reference. */
static int scalar_values(Instance *in, const char *fn, size_t nvr, size_t nValues, fmi2Status *st)
{
    if (nValues == nvr) return 1;
    host_logf(in, fmi2Error, "%s: nValues is %zu, nValueReferences %zu: every variable of this FMU is a scalar (one "
              "value per value reference)", fn, nValues, nvr);
    *st = fmi2Error;
    return 0;
}

#define GETTER3(FN, TYPE, CTYPE)                                                                                 \
    fmi3Status FN(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, CTYPE value[], size_t nValues) \
    {                                                                                                            \
        BEGIN3(#FN, M_GET)                                                                                       \
        if (scalar_values(in, #FN, n, nValues, &st) && values_call(in, #FN, vr, n, value, TYPE, 0, &st))          \
            st = model_get(in, TYPE, vr, n, (void *)value, (int)sizeof(CTYPE));                                  \
        END3                                                                                                     \
    }

GETTER3(fmi3GetFloat64, 'R', fmi3Float64)
GETTER3(fmi3GetInt32, 'I', fmi3Int32)
GETTER3(fmi3GetBoolean, 'B', fmi3Boolean)
GETTER3(fmi3GetString, 'S', fmi3String)

#define SETTER3(FN, TYPE, CTYPE)                                                                                 \
    fmi3Status FN(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const CTYPE value[],           \
                  size_t nValues)                                                                                \
    {                                                                                                            \
        BEGIN3(#FN, M_SET)                                                                                       \
        if (scalar_values(in, #FN, n, nValues, &st) && values_call(in, #FN, vr, n, value, TYPE, 1, &st))          \
            st = model_set(in, TYPE, vr, n, (const void *)value, (int)sizeof(CTYPE));                            \
        END3                                                                                                     \
    }

SETTER3(fmi3SetFloat64, 'R', fmi3Float64)
SETTER3(fmi3SetInt32, 'I', fmi3Int32)
SETTER3(fmi3SetBoolean, 'B', fmi3Boolean)
SETTER3(fmi3SetString, 'S', fmi3String)

/* The types no variable of this FMU has: the value references are checked (nValueReferences = 0 is fmi3OK, any
 * value reference is refused naming the variable's own type), nothing else can happen. */
#define NO_VARIABLES3(GET, SET, TYPE, CTYPE)                                                                     \
    fmi3Status GET(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, CTYPE value[], size_t nValues) \
    {                                                                                                            \
        BEGIN3(#GET, M_GET)                                                                                      \
        if (scalar_values(in, #GET, n, nValues, &st) && values_call(in, #GET, vr, n, value, TYPE, 0, &st))        \
            st = fmi2Error;                                                                                      \
        END3                                                                                                     \
    }                                                                                                            \
    fmi3Status SET(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const CTYPE value[],          \
                   size_t nValues)                                                                               \
    {                                                                                                            \
        BEGIN3(#SET, M_SET)                                                                                      \
        if (scalar_values(in, #SET, n, nValues, &st) && values_call(in, #SET, vr, n, value, TYPE, 1, &st))        \
            st = fmi2Error;                                                                                      \
        END3                                                                                                     \
    }

NO_VARIABLES3(fmi3GetFloat32, fmi3SetFloat32, 'f', fmi3Float32)
NO_VARIABLES3(fmi3GetInt8, fmi3SetInt8, '1', fmi3Int8)
NO_VARIABLES3(fmi3GetUInt8, fmi3SetUInt8, '2', fmi3UInt8)
NO_VARIABLES3(fmi3GetInt16, fmi3SetInt16, '3', fmi3Int16)
NO_VARIABLES3(fmi3GetUInt16, fmi3SetUInt16, '4', fmi3UInt16)
NO_VARIABLES3(fmi3GetUInt32, fmi3SetUInt32, '5', fmi3UInt32)
NO_VARIABLES3(fmi3GetInt64, fmi3SetInt64, '6', fmi3Int64)
NO_VARIABLES3(fmi3GetUInt64, fmi3SetUInt64, '7', fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, size_t valueSizes[],
                         fmi3Binary value[], size_t nValues)
{
    BEGIN3("fmi3GetBinary", M_GET)
    if (!scalar_values(in, "fmi3GetBinary", n, nValues, &st))
        ;
    else if (n > 0 && is_null(in, "fmi3GetBinary", valueSizes, "valueSizes"))
        st = fmi2Error;
    else if (values_call(in, "fmi3GetBinary", vr, n, value, 'y', 0, &st))
        st = fmi2Error;
    END3
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const size_t valueSizes[],
                         const fmi3Binary value[], size_t nValues)
{
    BEGIN3("fmi3SetBinary", M_SET)
    if (!scalar_values(in, "fmi3SetBinary", n, nValues, &st))
        ;
    else if (n > 0 && is_null(in, "fmi3SetBinary", valueSizes, "valueSizes"))
        st = fmi2Error;
    else if (values_call(in, "fmi3SetBinary", vr, n, value, 'y', 1, &st))
        st = fmi2Error;
    END3
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Clock value[])
{
    BEGIN3("fmi3GetClock", M_GET)
    if (values_call(in, "fmi3GetClock", vr, n, value, 'k', 0, &st)) st = fmi2Error;
    END3
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Clock value[])
{
    BEGIN3("fmi3SetClock", M_SET)
    if (values_call(in, "fmi3SetClock", vr, n, value, 'k', 1, &st)) st = fmi2Error;
    END3
}

/* FMU states: fmi2_python.c's, looked up and serialised the same way -------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return (fmi3Status)get_fmu_state(instance, "fmi3GetFMUState", state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    return (fmi3Status)set_fmu_state(instance, "fmi3SetFMUState", state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return (fmi3Status)free_fmu_state(instance, "fmi3FreeFMUState", state);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size)
{
    return (fmi3Status)serialized_size(instance, "fmi3SerializedFMUStateSize", state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte out[], size_t size)
{
    return (fmi3Status)serialize_state(instance, "fmi3SerializeFMUState", state, out, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte data[], size_t size, fmi3FMUState *state)
{
    return (fmi3Status)deserialize_state(instance, "fmi3DeserializeFMUState", data, size, state);
}

/* Not supported (the model description says so): fmi3Error with a log line -------------------------- */
#define UNSUPPORTED3(FN, PARAMS, UNUSED, WHY)               \
    fmi3Status FN PARAMS                                    \
    {                                                       \
        UNUSED;                                             \
        return (fmi3Status)unsupported(instance, #FN WHY);  \
    }

UNSUPPORTED3(fmi3GetNumberOfVariableDependencies,
             (fmi3Instance instance, fmi3ValueReference valueReference, size_t *nDependencies),
             (void)valueReference; (void)nDependencies, " (the model description lists every output's dependencies)")
UNSUPPORTED3(fmi3GetVariableDependencies,
             (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
              fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
              fmi3DependencyKind dependencyKinds[], size_t nDependencies),
             (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
             (void)dependencyKinds; (void)nDependencies, " (the model description lists every output's dependencies)")
UNSUPPORTED3(fmi3GetDirectionalDerivative,
             (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
              const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
              fmi3Float64 sensitivity[], size_t nSensitivity),
             (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
             (void)nSensitivity, " (providesDirectionalDerivatives=\"false\")")
UNSUPPORTED3(fmi3GetAdjointDerivative,
             (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
              const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
              fmi3Float64 sensitivity[], size_t nSensitivity),
             (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
             (void)nSensitivity, " (providesAdjointDerivatives=\"false\")")
UNSUPPORTED3(fmi3EnterConfigurationMode, (fmi3Instance instance), (void)0, " (this FMU has no structural parameters)")
UNSUPPORTED3(fmi3ExitConfigurationMode, (fmi3Instance instance), (void)0, " (this FMU has no structural parameters)")
UNSUPPORTED3(fmi3GetIntervalDecimal,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 intervals[],
              fmi3IntervalQualifier qualifiers[]),
             (void)vr; (void)n; (void)intervals; (void)qualifiers, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3GetIntervalFraction,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
              fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]),
             (void)vr; (void)n; (void)counters; (void)resolutions; (void)qualifiers, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3GetShiftDecimal,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[]),
             (void)vr; (void)n; (void)shifts, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3GetShiftFraction,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
              fmi3UInt64 resolutions[]),
             (void)vr; (void)n; (void)counters; (void)resolutions, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3SetIntervalDecimal,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 intervals[]),
             (void)vr; (void)n; (void)intervals, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3SetIntervalFraction,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 counters[],
              const fmi3UInt64 resolutions[]),
             (void)vr; (void)n; (void)counters; (void)resolutions, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3SetShiftDecimal,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 shifts[]),
             (void)vr; (void)n; (void)shifts, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3SetShiftFraction,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 counters[],
              const fmi3UInt64 resolutions[]),
             (void)vr; (void)n; (void)counters; (void)resolutions, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3EvaluateDiscreteStates, (fmi3Instance instance), (void)0, " (this FMU has no clocks)")
UNSUPPORTED3(fmi3ActivateModelPartition,
             (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime),
             (void)clockReference; (void)activationTime, " (Scheduled Execution)")
UNSUPPORTED3(fmi3GetOutputDerivatives,
             (fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Int32 orders[],
              fmi3Float64 values[], size_t nValues),
             (void)vr; (void)n; (void)orders; (void)values; (void)nValues, " (maxOutputDerivativeOrder=\"0\")")

/* Model Exchange: not supported (fmi3InstantiateModelExchange refuses), but exported */
UNSUPPORTED3(fmi3EnterContinuousTimeMode, (fmi3Instance instance), (void)0, " (Model Exchange)")
UNSUPPORTED3(fmi3CompletedIntegratorStep,
             (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *enterEventMode,
              fmi3Boolean *terminateSimulation),
             (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation, " (Model Exchange)")
UNSUPPORTED3(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time), (void)time, " (Model Exchange)")
UNSUPPORTED3(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 x[], size_t n), (void)x; (void)n,
             " (Model Exchange)")
UNSUPPORTED3(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 dx[], size_t n), (void)dx; (void)n,
             " (Model Exchange)")
UNSUPPORTED3(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 z[], size_t n), (void)z; (void)n,
             " (Model Exchange)")
UNSUPPORTED3(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n,
             " (Model Exchange)")
UNSUPPORTED3(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n), (void)x; (void)n,
             " (Model Exchange)")
UNSUPPORTED3(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t *n), (void)n, " (Model Exchange)")
UNSUPPORTED3(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t *n), (void)n, " (Model Exchange)")
