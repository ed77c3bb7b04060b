/*
 * host.c - minimal FMI 2.0 co-simulation host with no Python in the process.
 *
 * Usage: host FMU_DIR MODEL_ID GUID N_STEPS STEP_SIZE [ARG ...], each ARG one of
 *   VR=VALUE    set real VR to VALUE before initialization (parameter or input)
 *   i:VR=VALUE  the same for an Integer, b:VR=0|1 for a Boolean, s:VR=TEXT for a String
 *   @FILE       recorded real inputs: a first line "VR1,VR2,..." and then one line of
 *               values per communication point t_k (k = 0..N_STEPS-1 at least); row 0 is
 *               set in initialization mode, row k right before doStep(t_k, h)
 *   VR          real value reference to print
 *   FMU_DIR     unpacked FMU (contains binaries/linux64/MODEL_ID.so, resources/)
 * Prints CSV "time,VR1,VR2,..." after initialization and after each step (%.17g, which
 * round-trips a double); log messages of the FMU go to stderr as
 * "[LOG] status category: message". Returns 1 on any fmi2 status other than fmi2OK,
 * 2 on usage/loading errors.
 *
 * Build: cc -Wall -Wextra -I fmus/native/fmi2 host.c -o host -ldl
 * (pmarm crosscheck compiles it on the fly: harness/crosscheck/native.py)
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
#define MAX_LINE 65536

/* The recorded inputs of @FILE: n VRs, rows x n values. */
typedef struct {
    fmi2ValueReference vr[MAX_VARS];
    size_t n, rows;
    fmi2Real* values;
} Inputs;

static int read_inputs(const char* file, Inputs* in)
{
    FILE* f = fopen(file, "r");
    static char line[MAX_LINE];
    size_t cap = 0;
    if (!f) {
        perror(file);
        return 0;
    }
    in->n = in->rows = 0;
    in->values = NULL;
    if (fgets(line, sizeof line, f)) {
        for (char* p = strtok(line, ",\n"); p && in->n < MAX_VARS; p = strtok(NULL, ",\n"))
            in->vr[in->n++] = (fmi2ValueReference)strtoul(p, NULL, 10);
    }
    while (in->n && fgets(line, sizeof line, f)) {
        if (in->rows + 1 > cap) {
            cap = cap ? 2 * cap : 1024;
            fmi2Real* grown = realloc(in->values, cap * in->n * sizeof(fmi2Real));
            if (!grown) {
                fclose(f);
                return 0;
            }
            in->values = grown;
        }
        char* p = line;
        for (size_t j = 0; j < in->n; j++) {
            in->values[in->rows * in->n + j] = strtod(p, &p);
            if (*p == ',') p++;
        }
        in->rows++;
    }
    fclose(f);
    return 1;
}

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

    fmi2ValueReference set_vr[MAX_VARS], get_vr[MAX_VARS], int_vr[MAX_VARS], bool_vr[MAX_VARS], str_vr[MAX_VARS];
    fmi2Real set_val[MAX_VARS], get_val[MAX_VARS];
    fmi2Integer int_val[MAX_VARS];
    fmi2Boolean bool_val[MAX_VARS];
    fmi2String str_val[MAX_VARS];
    size_t nset = 0, nget = 0, nint = 0, nbool = 0, nstr = 0;
    Inputs in = {{0}, 0, 0, NULL};
    for (int i = 6; i < argc && nset < MAX_VARS && nget < MAX_VARS && nint < MAX_VARS && nbool < MAX_VARS &&
                    nstr < MAX_VARS; i++) {
        char* arg = argv[i];
        char kind = (arg[0] && arg[1] == ':') ? arg[0] : 'r';
        char* eq = strchr(arg, '=');
        if (kind != 'r') arg += 2;
        if (arg[0] == '@') {
            if (!read_inputs(arg + 1, &in)) return 2;
        } else if (!eq) {
            get_vr[nget++] = (fmi2ValueReference)strtoul(arg, NULL, 10);
        } else if (kind == 'i') {
            int_vr[nint] = (fmi2ValueReference)strtoul(arg, NULL, 10);
            int_val[nint++] = (fmi2Integer)strtol(eq + 1, NULL, 10);
        } else if (kind == 'b') {
            bool_vr[nbool] = (fmi2ValueReference)strtoul(arg, NULL, 10);
            bool_val[nbool++] = strtol(eq + 1, NULL, 10) ? fmi2True : fmi2False;
        } else if (kind == 's') {
            str_vr[nstr] = (fmi2ValueReference)strtoul(arg, NULL, 10);
            str_val[nstr++] = eq + 1;
        } else {
            set_vr[nset] = (fmi2ValueReference)strtoul(arg, NULL, 10);
            set_val[nset++] = strtod(eq + 1, NULL);
        }
    }
    if (in.n && in.rows < (size_t)steps + (steps > 0 ? 0 : 1)) {
        fprintf(stderr, "host: %zu rows of inputs for %ld steps\n", in.rows, steps);
        return 2;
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
    fmi2SetIntegerTYPE* setInteger;
    fmi2SetBooleanTYPE* setBoolean;
    fmi2SetStringTYPE* setString;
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
    LOAD(setInteger, "fmi2SetInteger");
    LOAD(setBoolean, "fmi2SetBoolean");
    LOAD(setString, "fmi2SetString");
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
    if (nint) CHECK(setInteger(c, int_vr, nint, int_val));
    if (nbool) CHECK(setBoolean(c, bool_vr, nbool, bool_val));
    if (nstr) CHECK(setString(c, str_vr, nstr, str_val));
    CHECK(enterInit(c));
    if (in.n) CHECK(setReal(c, in.vr, in.n, in.values));
    CHECK(exitInit(c));

    printf("time");
    for (size_t i = 0; i < nget; i++) printf(",%u", get_vr[i]);
    printf("\n");
    for (long k = 0; k <= steps; k++) {
        double t = k * h;
        if (k > 0 && in.n) CHECK(setReal(c, in.vr, in.n, in.values + (size_t)(k - 1) * in.n));
        if (k > 0) CHECK(doStep(c, t - h, h, fmi2True));
        CHECK(getReal(c, get_vr, nget, get_val));
        printf("%.17g", t);
        for (size_t i = 0; i < nget; i++) printf(",%.17g", get_val[i]);
        printf("\n");
    }
    fflush(stdout);

    CHECK(terminate(c));
    freeInstance(c);
    free(in.values);
    return 0;
}
