/*
 * pmarm_shim.c - make pythonfmu FMUs loadable by hosts that are not Python.
 *
 * pythonfmu's FMU binary (libpythonfmu-export.so) leaves every Python C-API
 * symbol undefined and expects the host process to provide them.  A plain C
 * or C++ host (FMI Compliance Checker, ecos, ...) therefore fails with
 * "undefined symbol: _Py_NoneStruct".
 *
 * This shim becomes binaries/linux64/<modelIdentifier>.so.  On the first
 * fmi2Instantiate it
 *   1. checks whether Python is already in the process
 *      (dlsym(RTLD_DEFAULT, "Py_IsInitialized")); if so it does nothing else,
 *   2. otherwise dlopens libpython RTLD_NOW|RTLD_GLOBAL (path recorded at
 *      build time, overridable with $PMARM_LIBPYTHON) and, if the interpreter
 *      is not initialized yet, points the embedded interpreter at the build
 *      interpreter: PYTHONHOME (unless the user set it) and the recorded
 *      site-packages appended to PYTHONPATH,
 *   3. dlopens pythonfmu's original library, kept beside the shim under
 *      PMARM_ORIGINAL_NAME, and forwards every FMI 2.0 co-simulation call.
 * Nothing is ever unloaded (see release_python_state for the exit path).
 *
 * Statuses. pythonfmu 0.7 turns any Python exception of one instance into
 * fmi2Fatal after releasing that instance's Python objects (without clearing
 * the pointers, so even its fmi2FreeInstance would release them twice). The
 * other instances and the interpreter are unharmed: by FMI 2.0 this is
 * fmi2Error ("the simulation cannot be continued with this FMU instance").
 * The shim reports it so, answers fmi2Error to every later call on that
 * instance without entering pythonfmu, and makes its fmi2FreeInstance safe
 * (the broken instance is left to the process, a small leak).
 *
 * Refused calls. pythonfmu 0.7 has no way for the Python side to answer
 * fmi2Error and keep the instance: a call the unit refuses (unknown value
 * reference, setting an output or a fixed parameter, a state buffer that is
 * not the unit's; see fmus/_access.py) returns normally and calls
 * pmarm_shim_call_failed(message) (ctypes) during the forwarded call. The
 * shim then answers that call fmi2Error and leaves the instance usable; a
 * non-NULL message (a printf format without arguments) is logged by the shim
 * through the instance's logger (the unit logs its own otherwise). The flag is per thread and cleared before
 * every forwarded call.
 *
 * Build (see shim.py):
 *   cc -shared -fPIC -O2 -fvisibility=hidden -Ifmi2 \
 *      -DPMARM_LIBPYTHON='"..."' -DPMARM_PYTHONHOME='"..."' \
 *      -DPMARM_SITE_PACKAGES='"..."' pmarm_shim.c -o shim.so \
 *      -Wl,-z,nodelete -ldl -pthread
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef PMARM_LIBPYTHON
#define PMARM_LIBPYTHON "libpython3.so"
#endif
#ifndef PMARM_PYTHONHOME
#define PMARM_PYTHONHOME ""
#endif
#ifndef PMARM_SITE_PACKAGES
#define PMARM_SITE_PACKAGES ""
#endif
#ifndef PMARM_ORIGINAL_NAME
#define PMARM_ORIGINAL_NAME "pythonfmu-export.so"
#endif

#define PMARM_OVERRIDE_VAR "PMARM_LIBPYTHON"

/* Co-simulation functions returning fmi2Status: X(name, params, args). */
#define PMARM_STATUS_FUNCTIONS(X)                                                              \
    X(SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),  \
      (c, on, n, cat))                                                                         \
    X(SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,       \
                        fmi2Boolean stopDef, fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1))  \
    X(EnterInitializationMode, (fmi2Component c), (c))                                        \
    X(ExitInitializationMode, (fmi2Component c), (c))                                         \
    X(Terminate, (fmi2Component c), (c))                                                      \
    X(Reset, (fmi2Component c), (c))                                                          \
    X(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),      \
      (c, vr, n, v))                                                                           \
    X(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),\
      (c, vr, n, v))                                                                           \
    X(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),\
      (c, vr, n, v))                                                                           \
    X(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),  \
      (c, vr, n, v))                                                                           \
    X(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),\
      (c, vr, n, v))                                                                           \
    X(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                  \
                   const fmi2Integer v[]), (c, vr, n, v))                                      \
    X(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                  \
                   const fmi2Boolean v[]), (c, vr, n, v))                                      \
    X(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                   \
                  const fmi2String v[]), (c, vr, n, v))                                        \
    X(GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))                                \
    X(SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))                                 \
    X(FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (c, s))                               \
    X(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* size), (c, s, size))  \
    X(SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size),        \
      (c, s, b, size))                                                                         \
    X(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t size,                 \
                            fmi2FMUstate* s), (c, b, size, s))                                 \
    X(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,    \
                                 const fmi2ValueReference k[], size_t nk,                      \
                                 const fmi2Real dk[], fmi2Real du[]),                          \
      (c, u, nu, k, nk, dk, du))                                                               \
    X(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,     \
                                const fmi2Integer order[], const fmi2Real v[]),                \
      (c, vr, n, order, v))                                                                    \
    X(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,    \
                                 const fmi2Integer order[], fmi2Real v[]),                     \
      (c, vr, n, order, v))                                                                    \
    X(DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior), (c, t, h, noPrior)) \
    X(CancelStep, (fmi2Component c), (c))                                                     \
    X(GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status* v), (c, s, v))         \
    X(GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real* v), (c, s, v))       \
    X(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer* v), (c, s, v)) \
    X(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v), (c, s, v)) \
    X(GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String* v), (c, s, v))

/* Entry points of the original pythonfmu library. */
static struct {
    fmi2GetTypesPlatformTYPE* GetTypesPlatform;
    fmi2GetVersionTYPE* GetVersion;
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
#define PMARM_FIELD(name, params, args) fmi2##name##TYPE* name;
    PMARM_STATUS_FUNCTIONS(PMARM_FIELD)
#undef PMARM_FIELD
} orig;

static pthread_once_t load_once = PTHREAD_ONCE_INIT;

/* Instances whose Python side pythonfmu has released (see "Statuses" above). */
#define PMARM_MAX_BROKEN 256
static fmi2Component broken[PMARM_MAX_BROKEN];
static size_t n_broken;
static pthread_mutex_t broken_lock = PTHREAD_MUTEX_INITIALIZER;

static int is_broken(fmi2Component c)
{
    int found = 0;
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_broken && !found; ++i) found = broken[i] == c;
    pthread_mutex_unlock(&broken_lock);
    return found;
}

static void mark_broken(fmi2Component c)
{
    pthread_mutex_lock(&broken_lock);
    if (n_broken < PMARM_MAX_BROKEN) broken[n_broken++] = c;
    pthread_mutex_unlock(&broken_lock);
}

/* Forget c (after its free): the allocator may hand its address out again. */
static void forget_broken(fmi2Component c)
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
/* The refusal of the call being forwarded on this thread (see "Refused calls"). */
static __thread int call_failed;
static __thread char call_failure[1024];

FMI2_Export void pmarm_shim_call_failed(const char* message)
{
    call_failed = 1;
    snprintf(call_failure, sizeof call_failure, "%s", message ? message : "");
}

/* Each live instance's logger, for the messages the shim logs itself. */
#define PMARM_MAX_LOGGERS 1024
static struct logger_record {
    fmi2Component c;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[128];
} loggers[PMARM_MAX_LOGGERS];
static size_t n_loggers;

static void remember_logger(fmi2Component c, fmi2String name, const fmi2CallbackFunctions* f)
{
    if (!c || !f || !f->logger) return;
    pthread_mutex_lock(&broken_lock);
    if (n_loggers < PMARM_MAX_LOGGERS) {
        struct logger_record* r = &loggers[n_loggers++];
        r->c = c;
        r->logger = f->logger;
        r->env = f->componentEnvironment;
        snprintf(r->name, sizeof r->name, "%s", name ? name : "");
    }
    pthread_mutex_unlock(&broken_lock);
}

static void forget_logger(fmi2Component c)
{
    pthread_mutex_lock(&broken_lock);
    for (size_t i = 0; i < n_loggers; ++i) {
        if (loggers[i].c == c) {
            loggers[i] = loggers[--n_loggers];
            break;
        }
    }
    pthread_mutex_unlock(&broken_lock);
}

/* fmi2Error for a refused call, its message (if any) logged for instance c. */
static fmi2Status refused(fmi2Component c, fmi2Status s)
{
    call_failed = 0;
    if (call_failure[0]) {
        struct logger_record r = {0};
        pthread_mutex_lock(&broken_lock);
        for (size_t i = 0; i < n_loggers; ++i)
            if (loggers[i].c == c) r = loggers[i];
        pthread_mutex_unlock(&broken_lock);
        /* the message is the format (its '%' doubled by the caller): hosts such as fmpy
         * show the format without applying the arguments */
        if (r.logger) r.logger(r.env, r.name, fmi2Error, "logStatusError", call_failure);
        call_failure[0] = '\0';
    }
    return s < fmi2Error ? fmi2Error : s;
}

static int loaded;            /* 1 once the original library is usable */
static int embedded;          /* 1 if this shim set up the embedded interpreter */
static void* original;        /* dlopen handle of the original library (kept) */
static char load_error[2048]; /* reason when loaded == 0 */

/* Directory containing this shim (with trailing '/'), found via dladdr. */
static int shim_dir(char* buf, size_t size)
{
    Dl_info info;
    if (!dladdr(load_error, &info) || !info.dli_fname) return -1; /* any object of ours */
    const char* slash = strrchr(info.dli_fname, '/');
    size_t len = slash ? (size_t)(slash - info.dli_fname + 1) : 0;
    if (len + 1 > size) return -1;
    memcpy(buf, info.dli_fname, len);
    buf[len] = '\0';
    return 0;
}

/* Append `dir` to the colon-separated environment variable `name`. */
static void append_path_env(const char* name, const char* dir)
{
    const char* old = getenv(name);
    if (!old || !*old) {
        setenv(name, dir, 1);
        return;
    }
    size_t n = strlen(old) + strlen(dir) + 2;
    char* value = malloc(n);
    if (!value) return;
    snprintf(value, n, "%s:%s", old, dir);
    setenv(name, value, 1);
    free(value);
}

/* Make libpython's symbols global and prepare the interpreter's home. */
static int load_python(void)
{
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 0; /* Python host: nothing to do */

    const char* lib = getenv(PMARM_OVERRIDE_VAR);
    const char* origin = "recorded at build time";
    if (lib && *lib) {
        origin = "from $" PMARM_OVERRIDE_VAR;
    } else {
        lib = PMARM_LIBPYTHON;
    }
    void* handle = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!handle) {
        const char* why = dlerror();
        snprintf(load_error, sizeof load_error,
                 "pmarm shim: cannot load the Python library '%s' (%s): %s. "
                 "Set %s to the path of a shared libpython3 to override.",
                 lib, origin, why ? why : "unknown error", PMARM_OVERRIDE_VAR);
        return -1;
    }

    int (*is_initialized)(void) = NULL;
    *(void**)&is_initialized = dlsym(handle, "Py_IsInitialized"); /* POSIX cast idiom */
    if (!is_initialized) {
        snprintf(load_error, sizeof load_error,
                 "pmarm shim: '%s' (%s) is not a Python library (no Py_IsInitialized). "
                 "Set %s to the path of a shared libpython3 to override.",
                 lib, origin, PMARM_OVERRIDE_VAR);
        return -1;
    }
    if (!is_initialized()) {
        /* pythonfmu calls Py_Initialize itself; it reads these variables. */
        if (*PMARM_PYTHONHOME && !getenv("PYTHONHOME")) setenv("PYTHONHOME", PMARM_PYTHONHOME, 1);
        if (*PMARM_SITE_PACKAGES) append_path_env("PYTHONPATH", PMARM_SITE_PACKAGES);
        embedded = 1;
    }
    return 0; /* the handle is kept for the life of the process */
}

/*
 * Work around a pythonfmu shutdown bug (a use-after-free at process exit).
 * pythonfmu keeps its interpreter state in a static shared_ptr whose C++
 * destructor runs from exit(), and resets the same shared_ptr again from an
 * __attribute__((destructor)) that runs later, in _dl_fini: the freed control
 * block is released twice and the heap is corrupted (seen as "free():
 * corrupted unsorted chunks" at exit once numpy is loaded).  The library is
 * never really dlclosed (its GNU-unique symbols make it NODELETE), so the
 * order cannot be fixed by dlclose.  This exit handler, registered after the
 * original is loaded and so run before its static destructors, calls the
 * original's own finalizePythonInterpreter() (which just drops the global
 * reference; live instances keep the interpreter until they are freed), so
 * the later destructors only see an empty shared_ptr.  The shim is linked
 * with -z nodelete so that this handler stays valid until exit.
 */
static void release_python_state(void)
{
    void (*finalize)(void) = NULL;
    *(void**)&finalize = dlsym(original, "finalizePythonInterpreter");
    if (finalize) finalize();
}

/* Runs once: load Python, then the original library and its entry points. */
static void load_all(void)
{
    char path[4096];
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

#define PMARM_RESOLVE(name)                                                    \
    if (!(*(void**)&orig.name = dlsym(handle, "fmi2" #name))) {                \
        snprintf(load_error, sizeof load_error,                                \
                 "pmarm shim: '%s' does not export fmi2" #name, path);         \
        dlclose(handle);                                                       \
        return;                                                                \
    }
#define PMARM_RESOLVE_X(name, params, args) PMARM_RESOLVE(name)
    PMARM_RESOLVE(GetTypesPlatform)
    PMARM_RESOLVE(GetVersion)
    PMARM_RESOLVE(Instantiate)
    PMARM_RESOLVE(FreeInstance)
    PMARM_STATUS_FUNCTIONS(PMARM_RESOLVE_X)
#undef PMARM_RESOLVE_X
#undef PMARM_RESOLVE
    original = handle;
    atexit(release_python_state);
    loaded = 1;
}

/* ---- exported FMI 2.0 co-simulation API ------------------------------- */

/* Answered locally before any instance exists (no need to load Python). */
FMI2_Export const char* fmi2GetTypesPlatform(void)
{
    return loaded ? orig.GetTypesPlatform() : fmi2TypesPlatform;
}

FMI2_Export const char* fmi2GetVersion(void)
{
    return loaded ? orig.GetVersion() : fmi2Version;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions* functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    pthread_once(&load_once, load_all);
    if (!loaded) {
        if (functions && functions->logger) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", "%s", load_error);
        } else {
            fprintf(stderr, "%s\n", load_error);
        }
        return NULL;
    }
    fmi2Component c = orig.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                       functions, visible, loggingOn);
    remember_logger(c, instanceName, functions);
    if (!c && embedded && functions && functions->logger) {
        /* pythonfmu 0.7 reports no reason (e.g. an ImportError) here. */
        const char* home = getenv("PYTHONHOME");
        const char* path = getenv("PYTHONPATH");
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "pmarm shim: pythonfmu could not instantiate the model; often a module "
                          "it imports is missing for the embedded Python (PYTHONHOME=%s, "
                          "PYTHONPATH=%s; .pth files there are not read)",
                          home ? home : "", path ? path : "");
    }
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c)
{
    if (!loaded || !c) return;
    forget_logger(c);
    if (is_broken(c)) {
        forget_broken(c); /* its Python objects are gone: freeing would release them again */
        return;
    }
    orig.FreeInstance(c);
}

/* An instance exists only if loading succeeded, hence the fmi2Error fallback;
 * pythonfmu's per-instance fmi2Fatal becomes fmi2Error (see "Statuses"). */
static fmi2Status instance_status(fmi2Component c, fmi2Status s)
{
    if (s != fmi2Fatal) return s;
    mark_broken(c);
    return fmi2Error;
}

#define PMARM_FORWARD(name, params, args)                                   \
    FMI2_Export fmi2Status fmi2##name params                                \
    {                                                                       \
        if (!loaded || is_broken(c)) return fmi2Error;                      \
        call_failed = 0;                                                    \
        call_failure[0] = '\0';                                             \
        fmi2Status status_ = instance_status(c, orig.name args);            \
        return call_failed ? refused(c, status_) : status_;                 \
    }
PMARM_STATUS_FUNCTIONS(PMARM_FORWARD)
#undef PMARM_FORWARD
