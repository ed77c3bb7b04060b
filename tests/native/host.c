/*
 * host.c - minimal FMI 2.0 co-simulation host with no Python in the process.
 *
 * Usage: host FMU_DIR MODEL_ID GUID N_STEPS STEP_SIZE [VR=VALUE ...] [VR ...]
 *   FMU_DIR   unpacked FMU (contains binaries/linux64/MODEL_ID.so, resources/)
 *   VR=VALUE  set real VR to VALUE before initialization (parameter or input)
 *   VR        real value reference to print
 * Prints CSV "time,VR1,VR2,..." after initialization and after each step;
 * log messages of the FMU go to stderr as "[LOG] status category: message".
 * Returns 1 on any fmi2 status other than fmi2OK, 2 on usage/loading errors.
 *
 * Build: cc -Wall -Wextra -I fmus/native/fmi2 host.c -o host -ldl
 */
#define _GNU_SOURCE /* realpath, PATH_MAX */
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define MAX_VARS 64

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[LOG] %d %s %s: ", (int)status, category ? category : "",
            instance ? instance : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

/* Look up fmi2<name> or exit. */
static void* sym(void* lib, const char* name)
{
    void* f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host: missing symbol %s\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call)                                                       \
    do {                                                                  \
        fmi2Status s_ = (call);                                           \
        if (s_ != fmi2OK) {                                               \
            fprintf(stderr, "host: %s returned status %d\n", #call, s_);  \
            return 1;                                                     \
        }                                                                 \
    } while (0)

int main(int argc, char** argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: %s FMU_DIR MODEL_ID GUID N_STEPS STEP_SIZE [VR=VALUE ...] [VR ...]\n",
                argv[0]);
        return 2;
    }
    char dir[PATH_MAX], path[PATH_MAX + 256], uri[PATH_MAX + 32];
    if (!realpath(argv[1], dir)) {
        perror(argv[1]);
        return 2;
    }
    const char* model = argv[2];
    const char* guid = argv[3];
    long steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL);

    fmi2ValueReference set_vr[MAX_VARS], get_vr[MAX_VARS];
    fmi2Real set_val[MAX_VARS], get_val[MAX_VARS];
    size_t nset = 0, nget = 0;
    for (int i = 6; i < argc && nset < MAX_VARS && nget < MAX_VARS; i++) {
        char* eq = strchr(argv[i], '=');
        if (eq) {
            set_vr[nset] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
            set_val[nset++] = strtod(eq + 1, NULL);
        } else {
            get_vr[nget++] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        }
    }

    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: dlopen failed: %s\n", dlerror());
        return 2;
    }
    fmi2InstantiateTYPE* instantiate;
    fmi2FreeInstanceTYPE* freeInstance;
    fmi2SetupExperimentTYPE* setup;
    fmi2EnterInitializationModeTYPE* enterInit;
    fmi2ExitInitializationModeTYPE* exitInit;
    fmi2SetRealTYPE* setReal;
    fmi2GetRealTYPE* getReal;
    fmi2DoStepTYPE* doStep;
    fmi2TerminateTYPE* terminate;
    fmi2GetVersionTYPE* getVersion;
#define LOAD(var, name) (*(void**)&(var) = sym(lib, name)) /* POSIX dlsym cast idiom */
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(freeInstance, "fmi2FreeInstance");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enterInit, "fmi2EnterInitializationMode");
    LOAD(exitInit, "fmi2ExitInitializationMode");
    LOAD(setReal, "fmi2SetReal");
    LOAD(getReal, "fmi2GetReal");
    LOAD(doStep, "fmi2DoStep");
    LOAD(terminate, "fmi2Terminate");
    LOAD(getVersion, "fmi2GetVersion");
    fprintf(stderr, "host: fmi2GetVersion() = %s\n", getVersion());

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    fmi2Component c = instantiate("instance", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
        return 1;
    }

    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    if (nset) CHECK(setReal(c, set_vr, nset, set_val));
    CHECK(enterInit(c));
    CHECK(exitInit(c));

    printf("time");
    for (size_t i = 0; i < nget; i++) printf(",%u", get_vr[i]);
    printf("\n");
    for (long k = 0; k <= steps; k++) {
        double t = k * h;
        if (k > 0) CHECK(doStep(c, t - h, h, fmi2True));
        CHECK(getReal(c, get_vr, nget, get_val));
        printf("%.17g", t);
        for (size_t i = 0; i < nget; i++) printf(",%.17g", get_val[i]);
        printf("\n");
    }
    fflush(stdout);

    CHECK(terminate(c));
    freeInstance(c);
    return 0;
}
