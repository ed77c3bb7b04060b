/*
 * host3.c - minimal FMI 3.0 co-simulation host with no Python in the process (the
 * FMI 3.0 counterpart of harness/crosscheck/host.c, for tests/native/test_fmi3_native.py).
 *
 * Usage: host3 FMU_DIR MODEL_ID TOKEN N_STEPS STEP_SIZE START_TIME [VR=VALUE ...] [VR ...]
 *   VR=VALUE  set Float64 VR to VALUE before initialization (parameter or input)
 *   VR        Float64 value reference to print
 * Prints CSV "time,VR1,VR2,..." after initialization and after each step (%.17g); log
 * messages go to stderr as "[LOG] status category: message". Returns 1 on any status
 * other than fmi3OK, 2 on usage or loading errors.
 *
 * Build: cc -Wall -Wextra -I fmus/native/fmi3 host3.c -o host3 -ldl
 */
#define _GNU_SOURCE /* realpath, PATH_MAX */
#include <dlfcn.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define MAX_VARS 64

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[LOG] %d %s: %s\n", (int)status, category ? category : "", message ? message : "");
}

static void* sym(void* lib, const char* name)
{
    void* f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host3: missing symbol %s\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call)                                                        \
    do {                                                                   \
        fmi3Status s_ = (call);                                            \
        if (s_ != fmi3OK) {                                                \
            fprintf(stderr, "host3: %s returned status %d\n", #call, s_);  \
            return 1;                                                      \
        }                                                                  \
    } while (0)

int main(int argc, char** argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: %s FMU_DIR MODEL_ID TOKEN N_STEPS STEP_SIZE START_TIME [VR=VALUE ...] [VR ...]\n",
                argv[0]);
        return 2;
    }
    char dir[PATH_MAX], path[PATH_MAX + 256], resources[PATH_MAX + 32];
    if (!realpath(argv[1], dir)) {
        perror(argv[1]);
        return 2;
    }
    long steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL), t0 = strtod(argv[6], NULL);
    fmi3ValueReference set_vr[MAX_VARS], get_vr[MAX_VARS];
    fmi3Float64 set_val[MAX_VARS], get_val[MAX_VARS];
    size_t nset = 0, nget = 0;
    for (int i = 7; i < argc && nset < MAX_VARS && nget < MAX_VARS; i++) {
        char* eq = strchr(argv[i], '=');
        if (eq) {
            set_vr[nset] = (fmi3ValueReference)strtoul(argv[i], NULL, 10);
            set_val[nset++] = strtod(eq + 1, NULL);
        } else {
            get_vr[nget++] = (fmi3ValueReference)strtoul(argv[i], NULL, 10);
        }
    }

    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", dir, argv[2]);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host3: dlopen failed: %s\n", dlerror());
        return 2;
    }
    fmi3InstantiateCoSimulationTYPE* instantiate;
    fmi3FreeInstanceTYPE* freeInstance;
    fmi3EnterInitializationModeTYPE* enterInit;
    fmi3ExitInitializationModeTYPE* exitInit;
    fmi3SetFloat64TYPE* setFloat64;
    fmi3GetFloat64TYPE* getFloat64;
    fmi3DoStepTYPE* doStep;
    fmi3TerminateTYPE* terminate;
    fmi3GetVersionTYPE* getVersion;
#define LOAD(var, name) (*(void**)&(var) = sym(lib, name)) /* POSIX dlsym cast idiom */
    LOAD(instantiate, "fmi3InstantiateCoSimulation");
    LOAD(freeInstance, "fmi3FreeInstance");
    LOAD(enterInit, "fmi3EnterInitializationMode");
    LOAD(exitInit, "fmi3ExitInitializationMode");
    LOAD(setFloat64, "fmi3SetFloat64");
    LOAD(getFloat64, "fmi3GetFloat64");
    LOAD(doStep, "fmi3DoStep");
    LOAD(terminate, "fmi3Terminate");
    LOAD(getVersion, "fmi3GetVersion");
    fprintf(stderr, "host3: fmi3GetVersion() = %s\n", getVersion());

    snprintf(resources, sizeof resources, "%s/resources/", dir);
    fmi3Instance c = instantiate("instance", argv[3], resources, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                 NULL, logger, NULL);
    if (!c) {
        fprintf(stderr, "host3: fmi3InstantiateCoSimulation returned NULL\n");
        return 1;
    }
    if (nset) CHECK(setFloat64(c, set_vr, nset, set_val, nset));
    CHECK(enterInit(c, fmi3False, 0.0, t0, fmi3False, 0.0));
    CHECK(exitInit(c));

    printf("time");
    for (size_t i = 0; i < nget; i++) printf(",%u", get_vr[i]);
    printf("\n");
    for (long k = 0; k <= steps; k++) {
        double t = t0 + k * h;
        if (k > 0) {
            fmi3Boolean event = fmi3True, terminate_ = fmi3True, early = fmi3True;
            fmi3Float64 last = -1.0;
            CHECK(doStep(c, t - h, h, fmi3True, &event, &terminate_, &early, &last));
            if (event || terminate_ || early || last != (t - h) + h) {
                fprintf(stderr, "host3: doStep answered event %d terminate %d early %d last %.17g\n", event,
                        terminate_, early, last);
                return 1;
            }
        }
        CHECK(getFloat64(c, get_vr, nget, get_val, nget));
        printf("%.17g", t);
        for (size_t i = 0; i < nget; i++) printf(",%.17g", get_val[i]);
        printf("\n");
    }
    fflush(stdout);
    CHECK(terminate(c));
    freeInstance(c);
    return 0;
}
