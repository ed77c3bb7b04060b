/*
 * pmarm_shim3.c - the FMI 3.0 edition of pmarm_shim.c, for pythonfmu3 FMUs.
 *
 * It becomes binaries/x86_64-linux/<modelIdentifier>.so, in front of pythonfmu3's
 * library (kept beside it under PMARM_ORIGINAL_NAME), and shares pmarm_shim.c's
 * libpython search, its refusal flag and its exit handler (that file is included with
 * PMARM_SHIM_COMMON_ONLY: everything but its FMI 2.0 parts, which live in pmarm_states.c).
 *
 * What it adds to pythonfmu3 0.3.4 (whose fmi_functions.cpp it replaces as the
 * exported API):
 *   - every FMI 3.0 function is exported. Those the unit does not support (Model
 *     Exchange, Scheduled Execution, event mode, configuration mode, clocks, the
 *     types the unit has no variables of, derivatives, per-element dependencies)
 *     answer fmi3Error (NULL for the two instantiations) after one log line naming
 *     the function; pythonfmu3 throws a C++ exception out of extern "C" there,
 *     which aborts the host;
 *   - the start time of fmi3EnterInitializationMode is kept for the forwarded call
 *     (pythonfmu3 drops it): the unit asks for it through pmarm_shim_start_time;
 *   - fmi3DoStep's eventHandlingNeeded, terminateSimulation and earlyReturn are
 *     set (false) before the call (pythonfmu3 leaves the first and the last unset);
 *   - statuses and refusals as in pmarm_shim.c: pythonfmu3's per-instance
 *     fmi3Fatal (a Python exception, after which it has released the instance's
 *     Python objects) becomes fmi3Error, the instance is refused every later call
 *     and its free leaves it to the process; a call the unit refuses (unknown value
 *     reference, setting an output or a fixed parameter, a state that is not the
 *     unit's) calls pmarm_shim_call_failed and answers fmi3Error, the instance
 *     staying usable;
 *   - FMU states are the Python objects pythonfmu3 hands out: the shim keeps the
 *     list of those alive, and a state pointer that is not on it (another FMU's, a
 *     freed one) is refused with fmi3Error instead of being read as a Python object.
 *
 * Build (see shim.py):
 *   cc -shared -fPIC -O2 -fvisibility=hidden -Ifmi2 -Ifmi3 pmarm_shim3.c -o shim3.so \
 *      -Wl,-z,nodelete -ldl -pthread
 */
#define PMARM_SHIM_COMMON_ONLY
#include "pmarm_shim.c"

#include "fmi3Functions.h"

/* Functions forwarded to pythonfmu3 as they are: X(name, params, args). */
#define PMARM3_FORWARDED(X)                                                                   \
    X(SetDebugLogging, (fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]),  \
      (c, on, n, cat))                                                                        \
    X(ExitInitializationMode, (fmi3Instance c), (c))                                         \
    X(Terminate, (fmi3Instance c), (c))                                                      \
    X(Reset, (fmi3Instance c), (c))                                                          \
    X(GetFloat64, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                \
                   fmi3Float64 v[], size_t nv), (c, vr, nvr, v, nv))                          \
    X(GetInt32, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                  \
                 fmi3Int32 v[], size_t nv), (c, vr, nvr, v, nv))                              \
    X(GetBoolean, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                \
                   fmi3Boolean v[], size_t nv), (c, vr, nvr, v, nv))                          \
    X(GetString, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                 \
                  fmi3String v[], size_t nv), (c, vr, nvr, v, nv))                            \
    X(SetFloat64, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                \
                   const fmi3Float64 v[], size_t nv), (c, vr, nvr, v, nv))                    \
    X(SetInt32, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                  \
                 const fmi3Int32 v[], size_t nv), (c, vr, nvr, v, nv))                        \
    X(SetBoolean, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                \
                   const fmi3Boolean v[], size_t nv), (c, vr, nvr, v, nv))                    \
    X(SetString, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                 \
                  const fmi3String v[], size_t nv), (c, vr, nvr, v, nv))

/* The other entry points of pythonfmu3 the shim calls. */
#define PMARM3_WRAPPED(X)                                                                     \
    X(InstantiateCoSimulation) X(FreeInstance) X(EnterInitializationMode) X(DoStep)          \
    X(GetFMUState) X(SetFMUState) X(FreeFMUState) X(SerializedFMUStateSize)                  \
    X(SerializeFMUState) X(DeserializeFMUState)

static struct {
#define PMARM3_FIELD(name, params, args) fmi3##name##TYPE* name;
#define PMARM3_FIELD1(name) fmi3##name##TYPE* name;
    PMARM3_FORWARDED(PMARM3_FIELD)
    PMARM3_WRAPPED(PMARM3_FIELD1)
#undef PMARM3_FIELD1
#undef PMARM3_FIELD
} orig3;

/* ---- instances whose Python side pythonfmu3 has released (see "statuses") ----------- */

#define PMARM3_MAX_BROKEN 256
static fmi3Instance broken[PMARM3_MAX_BROKEN];
static size_t n_broken;
static pthread_mutex_t broken_lock = PTHREAD_MUTEX_INITIALIZER; /* also guards loggers and states */

static int is_broken(fmi3Instance c)
{
    int found = 0;
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_broken && !found; ++i) found = broken[i] == c;
    pthread_mutex_unlock(&broken_lock);
    return found;
}

static void mark_broken(fmi3Instance c)
{
    pthread_mutex_lock(&broken_lock);
    if (n_broken < PMARM3_MAX_BROKEN) broken[n_broken++] = c;
    pthread_mutex_unlock(&broken_lock);
}

/* Forget c (after its free): the allocator may hand its address out again. */
static void forget_broken(fmi3Instance c)
{
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_broken; ++i) {
        if (broken[i] == c) {
            broken[i] = broken[--n_broken];
            break;
        }
    }
    pthread_mutex_unlock(&broken_lock);
}

/* ---- loggers, for the lines the shim writes itself ------------------------------ */

#define PMARM3_MAX_LOGGERS 1024
static struct logger3 {
    fmi3Instance c;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} loggers3[PMARM3_MAX_LOGGERS];
static size_t n_loggers3;

static void remember_logger3(fmi3Instance c, fmi3LogMessageCallback log, fmi3InstanceEnvironment env)
{
    if (!c || !log) return;
    pthread_mutex_lock(&broken_lock);
    if (n_loggers3 < PMARM3_MAX_LOGGERS) loggers3[n_loggers3++] = (struct logger3){c, log, env};
    pthread_mutex_unlock(&broken_lock);
}

static void forget_logger3(fmi3Instance c)
{
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_loggers3; ++i) {
        if (loggers3[i].c == c) {
            loggers3[i] = loggers3[--n_loggers3];
            break;
        }
    }
    pthread_mutex_unlock(&broken_lock);
}

/* The unit's name: this library's file name without ".so". */
static const char* unit_name(void)
{
    static char name[256];
    if (!*name) {
        Dl_info info;
        const char* file = dladdr(load_error, &info) && info.dli_fname ? info.dli_fname : "unit.so";
        const char* slash = strrchr(file, '/');
        snprintf(name, sizeof name, "%s", slash ? slash + 1 : file);
        char* dot = strstr(name, ".so");
        if (dot) *dot = '\0';
    }
    return name;
}

/* One line for instance c, through its logger (stderr when it has none). */
static void log3(fmi3Instance c, fmi3Status status, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
static void log3(fmi3Instance c, fmi3Status status, const char* fmt, ...)
{
    char message[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(message, sizeof message, fmt, ap);
    va_end(ap);
    struct logger3 r = {0};
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_loggers3; ++i)
        if (loggers3[i].c == c) r = loggers3[i];
    pthread_mutex_unlock(&broken_lock);
    if (r.log) {
        r.log(r.env, status, status >= fmi3Error ? "logStatusError" : "logAll", message);
    } else {
        fprintf(stderr, "%s\n", message);
    }
}

/* fmi3Error for a call the unit refused (pmarm_shim_call_failed); the unit's message,
 * if it gave one, logged with its '%' no longer doubled (FMI 3.0 messages are text). */
static fmi3Status refused3(fmi3Instance c, fmi3Status s)
{
    call_failed = 0;
    if (call_failure[0]) {
        char text[sizeof call_failure];
        size_t j = 0;
        for (size_t i = 0; call_failure[i] && j + 1 < sizeof text; ++i) {
            text[j++] = call_failure[i];
            if (call_failure[i] == '%' && call_failure[i + 1] == '%') ++i;
        }
        text[j] = '\0';
        call_failure[0] = '\0';
        log3(c, fmi3Error, "%s", text);
    }
    return s < fmi3Error ? fmi3Error : s;
}

/* pythonfmu3's per-instance fmi3Fatal becomes fmi3Error (see pmarm_shim.c "Statuses"). */
static fmi3Status instance_status3(fmi3Instance c, fmi3Status s)
{
    if (s != fmi3Fatal) return s;
    mark_broken(c);
    return fmi3Error;
}

/* Before and after each forwarded call. */
#define PMARM3_BEGIN(c)                          \
    if (!loaded || !(c) || is_broken(c)) return fmi3Error; \
    call_failed = 0;                             \
    call_failure[0] = '\0'
#define PMARM3_END(c, status) end3((c), (status)) /* status: evaluated before the flag is read */

static fmi3Status end3(fmi3Instance c, fmi3Status s)
{
    s = instance_status3(c, s);
    return call_failed ? refused3(c, s) : s;
}

/* ---- FMU states handed out by pythonfmu3 (Python objects) ----------------------- */

static fmi3FMUState* live_states;
static size_t n_states, cap_states;

static int is_live_state(fmi3FMUState s)
{
    int found = 0;
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_states && !found; ++i) found = live_states[i] == s;
    pthread_mutex_unlock(&broken_lock);
    return found;
}

static int add_state(fmi3FMUState s)
{
    int ok = 0;
    pthread_mutex_lock(&broken_lock);
    if (n_states == cap_states) {
        size_t cap = cap_states ? 2 * cap_states : 64;
        fmi3FMUState* grown = realloc(live_states, cap * sizeof *grown);
        if (grown) {
            live_states = grown;
            cap_states = cap;
        }
    }
    if (n_states < cap_states) {
        live_states[n_states++] = s;
        ok = 1;
    }
    pthread_mutex_unlock(&broken_lock);
    return ok;
}

static void remove_state(fmi3FMUState s)
{
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_states; ++i) {
        if (live_states[i] == s) {
            live_states[i] = live_states[--n_states];
            break;
        }
    }
    pthread_mutex_unlock(&broken_lock);
}

static fmi3Status foreign_state(fmi3Instance c, const char* function, fmi3FMUState s)
{
    log3(c, fmi3Error, "%s %s: the FMU state %p is not a live state of this unit (one of its "
         "fmi3GetFMUState or fmi3DeserializeFMUState that was not freed); refused",
         unit_name(), function, (void*)s);
    return fmi3Error;
}

/* ---- loading -------------------------------------------------------------------- */

static void load_all3(void)
{
    char path[PMARM_PATH_MAX];
    if (load_python() != 0) return;
    if (shim_dir(path, sizeof path - strlen(PMARM_ORIGINAL_NAME)) != 0) {
        snprintf(load_error, sizeof load_error, "pmarm shim: cannot locate its own directory");
        return;
    }
    strcat(path, PMARM_ORIGINAL_NAME);
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        const char* why = dlerror();
        snprintf(load_error, sizeof load_error, "pmarm shim: cannot load '%s': %s", path,
                 why ? why : "unknown error");
        return;
    }
#define PMARM3_RESOLVE(name)                                                  \
    if (!(*(void**)&orig3.name = dlsym(handle, "fmi3" #name))) {              \
        snprintf(load_error, sizeof load_error,                               \
                 "pmarm shim: '%s' does not export fmi3" #name, path);        \
        dlclose(handle);                                                      \
        return;                                                               \
    }
#define PMARM3_RESOLVE_X(name, params, args) PMARM3_RESOLVE(name)
    PMARM3_FORWARDED(PMARM3_RESOLVE_X)
    PMARM3_WRAPPED(PMARM3_RESOLVE)
#undef PMARM3_RESOLVE_X
#undef PMARM3_RESOLVE
    original = handle;
    atexit(release_python_state); /* pythonfmu3 has the same static interpreter state */
    loaded = 1;
}

/* ---- the start time of fmi3EnterInitializationMode ------------------------------ */

static __thread int start_time_given;
static __thread double start_time;

/* For the unit (ctypes), during a forwarded fmi3EnterInitializationMode: 1 and the
 * start time in *t; 0 outside of it. */
FMI3_Export int pmarm_shim_start_time(double* t)
{
    if (start_time_given && t) *t = start_time;
    return start_time_given;
}

/* ---- exported FMI 3.0 API: forwarded -------------------------------------------- */

FMI3_Export const char* fmi3GetVersion(void)
{
    return fmi3Version;
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    pthread_once(&load_once, load_all3);
    if (!loaded) {
        if (logMessage) logMessage(env, fmi3Fatal, "logStatusFatal", load_error);
        else fprintf(stderr, "%s\n", load_error);
        return NULL;
    }
    if (eventModeUsed || earlyReturnAllowed || nRequiredIntermediateVariables) {
        const char* what = eventModeUsed ? "eventModeUsed" : earlyReturnAllowed ? "earlyReturnAllowed"
                                                                                : "intermediate variables";
        if (logMessage) {
            char line[512];
            snprintf(line, sizeof line, "pmarm shim: %s '%s': fmi3InstantiateCoSimulation with %s is not "
                     "supported (hasEventMode and canReturnEarlyAfterIntermediateUpdate are false)",
                     unit_name(), instanceName ? instanceName : "", what);
            logMessage(env, fmi3Error, "logStatusError", line);
        }
        return NULL;
    }
    if (embedded && loggingOn && logMessage) {
        char line[PMARM_PATH_MAX + 256];
        const char* home = getenv("PYTHONHOME");
        snprintf(line, sizeof line, "pmarm shim: embedded Python from '%s' (%s), PYTHONHOME=%s", loaded_lib,
                 found_by, home ? home : "");
        logMessage(env, fmi3OK, "logAll", line);
    }
    fmi3Instance c = orig3.InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible,
                                                   loggingOn, fmi3False, fmi3False, requiredIntermediateVariables,
                                                   0, env, logMessage, intermediateUpdate);
    remember_logger3(c, logMessage, env);
    return c;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance c)
{
    if (!loaded || !c) return;
    forget_logger3(c);
    if (is_broken(c)) {
        forget_broken(c); /* its Python objects are gone: freeing would release them again */
        return;
    }
    orig3.FreeInstance(c);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                                   fmi3Float64 startTime, fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime)
{
    PMARM3_BEGIN(c);
    start_time_given = 1;
    start_time = startTime;
    fmi3Status s = orig3.EnterInitializationMode(c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    start_time_given = 0;
    return PMARM3_END(c, s);
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePrior,
                                  fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                                  fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime)
{
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    PMARM3_BEGIN(c);
    fmi3Status s = orig3.DoStep(c, t, h, noSetFMUStatePrior, &event, &terminate, &early, &last);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = terminate;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = last;
    return PMARM3_END(c, s);
}

#define PMARM3_FORWARD(name, params, args)                 \
    FMI3_Export fmi3Status fmi3##name params               \
    {                                                      \
        PMARM3_BEGIN(c);                                   \
        return PMARM3_END(c, orig3.name args);             \
    }
PMARM3_FORWARDED(PMARM3_FORWARD)
#undef PMARM3_FORWARD

/* ---- FMU states ------------------------------------------------------------------ */

FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState* state)
{
    PMARM3_BEGIN(c);
    if (!state) return fmi3Error;
    if (*state) { /* overwrite: pythonfmu3 makes a new one, the old one is freed */
        if (!is_live_state(*state)) return foreign_state(c, "fmi3GetFMUState", *state);
        fmi3FMUState old = *state;
        fmi3Status s = orig3.FreeFMUState(c, &old);
        if (s != fmi3OK) return PMARM3_END(c, s);
        remove_state(*state);
        *state = NULL;
    }
    fmi3FMUState made = NULL;
    fmi3Status s = orig3.GetFMUState(c, &made);
    if (s <= fmi3Warning && made && !add_state(made)) {
        orig3.FreeFMUState(c, &made);
        log3(c, fmi3Error, "%s fmi3GetFMUState: out of memory for the list of live states", unit_name());
        return fmi3Error;
    }
    *state = s <= fmi3Warning ? made : NULL;
    return PMARM3_END(c, s);
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state)
{
    PMARM3_BEGIN(c);
    if (!is_live_state(state)) return foreign_state(c, "fmi3SetFMUState", state);
    return PMARM3_END(c, orig3.SetFMUState(c, state));
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState* state)
{
    PMARM3_BEGIN(c);
    if (!state || !*state) return fmi3OK;
    if (!is_live_state(*state)) return foreign_state(c, "fmi3FreeFMUState", *state);
    remove_state(*state);
    fmi3Status s = orig3.FreeFMUState(c, state);
    *state = NULL;
    return PMARM3_END(c, s);
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t* size)
{
    PMARM3_BEGIN(c);
    if (!is_live_state(state)) return foreign_state(c, "fmi3SerializedFMUStateSize", state);
    return PMARM3_END(c, orig3.SerializedFMUStateSize(c, state, size));
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    PMARM3_BEGIN(c);
    if (!is_live_state(state)) return foreign_state(c, "fmi3SerializeFMUState", state);
    size_t needed = 0;
    fmi3Status s = orig3.SerializedFMUStateSize(c, state, &needed);
    if (s > fmi3Warning) return PMARM3_END(c, s);
    if (size < needed) {
        log3(c, fmi3Error, "%s fmi3SerializeFMUState: the buffer holds %zu bytes, the state needs %zu "
             "(fmi3SerializedFMUStateSize)", unit_name(), size, needed);
        return fmi3Error;
    }
    return PMARM3_END(c, orig3.SerializeFMUState(c, state, bytes, needed));
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                               fmi3FMUState* state)
{
    PMARM3_BEGIN(c);
    if (!state) return fmi3Error;
    fmi3FMUState made = NULL;
    fmi3Status s = orig3.DeserializeFMUState(c, bytes, size, &made);
    int refused_here = call_failed;
    s = PMARM3_END(c, s);
    if (made && (s > fmi3Warning || refused_here || !add_state(made))) {
        fmi3FMUState drop = made; /* not a state of the unit: what pythonfmu3 made is released */
        if (!is_broken(c)) orig3.FreeFMUState(c, &drop);
        made = NULL;
        if (s <= fmi3Warning) s = fmi3Error;
    }
    *state = made;
    return s;
}

/* ---- exported FMI 3.0 API: not supported by the unit ------------------------------ */

static fmi3Status unsupported(fmi3Instance c, const char* function, const char* why)
{
    log3(c, fmi3Error, "%s: %s is not supported: %s", unit_name(), function, why);
    return fmi3Error;
}

#define PMARM3_NO_TYPE "the unit has no variables of this type"
#define PMARM3_NO_CLOCK "the unit has no clocks"
#define PMARM3_NO_EVENT "the unit has no event mode (hasEventMode=\"false\")"
#define PMARM3_NO_ME "the unit is a Co-Simulation FMU only"
#define PMARM3_NO_DER "the unit provides no derivatives"

#define PMARM3_UNSUPPORTED(name, params, why) \
    FMI3_Export fmi3Status fmi3##name params { return unsupported(instance, "fmi3" #name, why); }
#define PMARM3_GETSET(T)                                                                            \
    PMARM3_UNSUPPORTED(Get##T, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,   \
                                fmi3##T values[], size_t nv), PMARM3_NO_TYPE)                       \
    PMARM3_UNSUPPORTED(Set##T, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,   \
                                const fmi3##T values[], size_t nv), PMARM3_NO_TYPE)

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
PMARM3_GETSET(Float32)
PMARM3_GETSET(Int8)
PMARM3_GETSET(UInt8)
PMARM3_GETSET(Int16)
PMARM3_GETSET(UInt16)
PMARM3_GETSET(UInt32)
PMARM3_GETSET(Int64)
PMARM3_GETSET(UInt64)
PMARM3_UNSUPPORTED(GetBinary, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                               fmi3Binary values[], size_t nv), PMARM3_NO_TYPE)
PMARM3_UNSUPPORTED(SetBinary, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const size_t sizes[], const fmi3Binary values[], size_t nv), PMARM3_NO_TYPE)
PMARM3_UNSUPPORTED(GetClock, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                              fmi3Clock values[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(SetClock, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                              const fmi3Clock values[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                        fmi3Float64 intervals[], fmi3IntervalQualifier q[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                         fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                         fmi3IntervalQualifier q[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     fmi3Float64 shifts[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3UInt64 counters[], fmi3UInt64 resolutions[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                        const fmi3Float64 intervals[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                         const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),
                   PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const fmi3Float64 shifts[]), PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),
                   PMARM3_NO_CLOCK)
PMARM3_UNSUPPORTED(ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clock,
                                            fmi3Float64 activationTime), "the unit has no model partitions "
                   "(Scheduled Execution)")
PMARM3_UNSUPPORTED(GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference vr, size_t* n),
                   "the dependencies are those of modelDescription.xml's ModelStructure")
PMARM3_UNSUPPORTED(GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent,
                                             size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                             size_t elementIndicesOfIndependents[],
                                             fmi3DependencyKind dependencyKinds[], size_t n),
                   "the dependencies are those of modelDescription.xml's ModelStructure")
PMARM3_UNSUPPORTED(GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[],
                                              size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                              const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                              size_t nSensitivity), PMARM3_NO_DER)
PMARM3_UNSUPPORTED(GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[],
                                          size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                          const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                          size_t nSensitivity), PMARM3_NO_DER)
PMARM3_UNSUPPORTED(GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                          const fmi3Int32 orders[], fmi3Float64 values[], size_t nv),
                   PMARM3_NO_DER " (maxOutputDerivativeOrder=\"0\")")
PMARM3_UNSUPPORTED(EnterConfigurationMode, (fmi3Instance instance), "the unit has no structural parameters")
PMARM3_UNSUPPORTED(ExitConfigurationMode, (fmi3Instance instance), "the unit has no structural parameters")
PMARM3_UNSUPPORTED(EnterEventMode, (fmi3Instance instance), PMARM3_NO_EVENT)
PMARM3_UNSUPPORTED(EnterStepMode, (fmi3Instance instance), PMARM3_NO_EVENT ": it is in Step Mode from "
                   "fmi3ExitInitializationMode on")
PMARM3_UNSUPPORTED(EvaluateDiscreteStates, (fmi3Instance instance), PMARM3_NO_EVENT)
PMARM3_UNSUPPORTED(UpdateDiscreteStates, (fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                          fmi3Boolean* terminateSimulation,
                                          fmi3Boolean* nominalsOfContinuousStatesChanged,
                                          fmi3Boolean* valuesOfContinuousStatesChanged,
                                          fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime),
                   PMARM3_NO_EVENT)
PMARM3_UNSUPPORTED(EnterContinuousTimeMode, (fmi3Instance instance), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(CompletedIntegratorStep, (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                             fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation),
                   PMARM3_NO_ME)
PMARM3_UNSUPPORTED(SetTime, (fmi3Instance instance, fmi3Float64 time), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(SetContinuousStates, (fmi3Instance instance, const fmi3Float64 x[], size_t n), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 dx[], size_t n),
                   PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetEventIndicators, (fmi3Instance instance, fmi3Float64 z[], size_t n), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetContinuousStates, (fmi3Instance instance, fmi3Float64 x[], size_t n), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 nominals[], size_t n),
                   PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetNumberOfEventIndicators, (fmi3Instance instance, size_t* n), PMARM3_NO_ME)
PMARM3_UNSUPPORTED(GetNumberOfContinuousStates, (fmi3Instance instance, size_t* n), PMARM3_NO_ME)

/* No instance exists for these: the line goes to the logger given. */
FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                                      fmi3LogMessageCallback logMessage)
{
    char line[512];
    snprintf(line, sizeof line, "%s '%s': fmi3InstantiateModelExchange is not supported: " PMARM3_NO_ME,
             unit_name(), instanceName ? instanceName : "");
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", line);
    else fprintf(stderr, "%s\n", line);
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    char line[512];
    snprintf(line, sizeof line, "%s '%s': fmi3InstantiateScheduledExecution is not supported: " PMARM3_NO_ME,
             unit_name(), instanceName ? instanceName : "");
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", line);
    else fprintf(stderr, "%s\n", line);
    return NULL;
}
#pragma GCC diagnostic pop
