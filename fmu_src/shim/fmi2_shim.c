/*
 * FMI 2.0 co-simulation shim in front of pythonfmu's export library.
 *
 * This file becomes binaries/linux64/<modelIdentifier>.so of each Python FMU;
 * pythonfmu's own library travels next to it as libpythonfmu-export.so and is
 * loaded on the first fmi2Instantiate. Every fmi2 function is forwarded, with
 * three corrections of pythonfmu 0.7's behaviour that an importer relies on:
 *
 *  1. Status. A slave cannot make pythonfmu return fmi2Error: a Python
 *     exception becomes fmi2Fatal. Our slaves log the reason with status
 *     fmi2Error and return normally; the shim returns the worst status logged
 *     during the call if that is worse than what pythonfmu returned.
 *  2. Logging. pythonfmu calls the logger only when loggingOn is true; the
 *     shim always enables it inside and forwards warnings, errors and fatal
 *     messages always, the rest only when the importer asked for logging.
 *  3. Format strings. pythonfmu passes a message as the printf format; the
 *     shim passes it to the importer as the argument of "%s".
 *  4. Resource location. pythonfmu decodes only "%20" of the file URI, so a
 *     folder with any other escaped character is not found and pythonfmu
 *     dereferences a null class (SIGSEGV); the shim decodes the URI fully.
 *     A folder whose path contains '%' itself corrupts pythonfmu's heap (it
 *     ends up in a format string): the shim refuses it with a message.
 *  5. Exit. At process exit pythonfmu's library destructor resets a static
 *     shared_ptr that the C++ runtime has already destroyed (a double free,
 *     seen as "corrupted double-linked list" in about one run of three; dlclose
 *     does not help, the C++ library cannot be unloaded). Resetting it early is
 *     safe: the shim calls pythonfmu's finalizePythonInterpreter when its last
 *     instance is freed in a Python process (where that only ends a thread
 *     that has nothing to do), and from an atexit handler, which runs before
 *     the C++ static destructors, in any process. In a process without Python
 *     (where finalizing ends the interpreter that every pythonfmu FMU of the
 *     process shares) only at exit: the shim pins itself (RTLD_NODELETE).
 *
 *  6. A host without Python. pythonfmu's library needs the Python C API from
 *     the process. If the process has none, the shim loads the libpython that
 *     built the FMU (resources/python_env.txt, or $FMU_PYTHON_LIBRARY) with
 *     RTLD_GLOBAL first, and points the interpreter pythonfmu then starts at
 *     that Python's home and site-packages (PYTHONHOME, PYTHONPATH, unless
 *     already set), so a C host needs no environment on a machine that has
 *     that Python.
 *
 * Build: gcc -shared -fPIC -O2 -I<fmpy>/c-code fmi2_shim.c -ldl
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define INNER_LIBRARY "libpythonfmu-export.so"

/* ---- the inner library ------------------------------------------------- */

#define FMI2_INNER_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetDebugLogging) \
    X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) \
    X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) \
    X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) \
    X(fmi2GetDirectionalDerivative) \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) \
    X(fmi2DoStep) X(fmi2CancelStep) \
    X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) \
    X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

static struct {
#define X(name) name##TYPE *name;
    FMI2_INNER_FUNCTIONS(X)
#undef X
    void *handle;
    void (*finalize)(void);           /* pythonfmu's finalizePythonInterpreter */
    int python_host;                  /* Python was running when it was loaded */
    int live;                         /* instances alive */
} inner;

static pthread_mutex_t inner_lock = PTHREAD_MUTEX_INITIALIZER;

static void finalize_inner(void)
{
    if (inner.handle && inner.finalize) inner.finalize();
}

/* Drop one instance's hold on the inner library; reset its state after the last. */
static void release_inner(void)
{
    pthread_mutex_lock(&inner_lock);
    if (inner.live > 0) inner.live--;
    if (inner.live == 0 && inner.python_host) finalize_inner();
    pthread_mutex_unlock(&inner_lock);
}

/* Value of `key=...` in resources/python_env.txt, or NULL (caller frees). */
static char *python_env(const char *resources, const char *key)
{
    char path[4096], line[8192];
    size_t n = strlen(key);
    char *value = NULL;
    FILE *f;

    snprintf(path, sizeof path, "%s/python_env.txt", resources);
    f = fopen(path, "r");
    if (!f) return NULL;
    while (!value && fgets(line, sizeof line, f)) {
        if (strncmp(line, key, n) == 0 && line[n] == '=') {
            line[strcspn(line, "\r\n")] = '\0';
            value = strdup(line + n + 1);
        }
    }
    fclose(f);
    return value;
}

/* Make the Python C API available when the process has none (a C host). */
static int ensure_python(const char *resources, char *why, size_t len)
{
    const char *lib;
    char *recorded = NULL, *path;

    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 1;
    lib = getenv("FMU_PYTHON_LIBRARY");
    if (!lib || !*lib) lib = recorded = python_env(resources, "libpython");
    if (!lib) {
        snprintf(why, len, "shim: no Python in this process and no libpython recorded in "
                 "%s/python_env.txt: set FMU_PYTHON_LIBRARY", resources);
        return 0;
    }
    if (!dlopen(lib, RTLD_NOW | RTLD_GLOBAL)) {
        snprintf(why, len, "shim: no Python in this process and %s cannot be loaded: %s "
                 "(set FMU_PYTHON_LIBRARY to the libpython of a Python with numpy and scipy)",
                 lib, dlerror());
        free(recorded);
        return 0;
    }
    free(recorded);
    path = python_env(resources, "home");
    if (path && !getenv("PYTHONHOME")) setenv("PYTHONHOME", path, 0);
    free(path);
    path = python_env(resources, "path");
    if (path && !getenv("PYTHONPATH")) setenv("PYTHONPATH", path, 0);
    free(path);
    return 1;
}

/* Load the library beside this one; on failure write the reason to `why`. */
static int load_inner(const char *resources, char *why, size_t len)
{
    Dl_info info;
    char path[4096];
    const char *slash;

    if (inner.handle) return 1;
    if (!ensure_python(resources, why, len)) return 0;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(why, len, "shim: cannot locate its own binary (dladdr failed)");
        return 0;
    }
    slash = strrchr(info.dli_fname, '/');
    snprintf(path, sizeof path, "%.*s/%s", slash ? (int)(slash - info.dli_fname) : 1,
             slash ? info.dli_fname : ".", INNER_LIBRARY);
    inner.handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner.handle) {
        snprintf(why, len, "shim: cannot load %s: %s (a pythonfmu FMU needs a Python "
                 "process or libpython loaded with RTLD_GLOBAL)", path, dlerror());
        return 0;
    }
#define X(name) \
    inner.name = (name##TYPE *)dlsym(inner.handle, #name); \
    if (!inner.name) { snprintf(why, len, "shim: %s lacks %s", path, #name); \
                       dlclose(inner.handle); inner.handle = NULL; return 0; }
    FMI2_INNER_FUNCTIONS(X)
#undef X
    inner.finalize = (void (*)(void))dlsym(inner.handle, "finalizePythonInterpreter");
    {
        int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
        inner.python_host = is_initialized && is_initialized();
    }
    /* Stay loaded until the process exits, so that the handler below runs then
     * (and not when a host unloads this FMU while another one still uses the
     * interpreter pythonfmu started), before the C++ destructors registered
     * when pythonfmu's library was loaded. */
    dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    atexit(finalize_inner);
    return 1;
}

/* ---- one instance ------------------------------------------------------ */

typedef struct {
    fmi2Component c;                  /* pythonfmu's instance */
    fmi2CallbackFunctions host;       /* the importer's callbacks */
    fmi2CallbackFunctions mine;       /* what pythonfmu gets: our logger */
    fmi2Boolean loggingOn;
    fmi2Status worst;                 /* worst status logged during the current call */
    char *name;                       /* the importer's instance name */
} Shim;

static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    if (status > s->worst) s->worst = status;
    if (s->host.logger && (s->loggingOn || status >= fmi2Warning))
        s->host.logger(s->host.componentEnvironment, s->name ? s->name : name, status,
                       category ? category : "logAll", "%s", message ? message : "");
}

static fmi2Status settle(Shim *s, fmi2Status returned)
{
    fmi2Status status = returned;
    /* a logged error turns OK, warning or discard into that error */
    if (s->worst >= fmi2Error && s->worst > status) status = s->worst;
    return status;
}

/* Percent-decode a file URI: pythonfmu decodes only "%20", so a resource
 * folder with any other escaped character (fmpy's as_uri escapes '%', '#',
 * non-ASCII bytes...) is not found and pythonfmu dereferences a null class. */
static char *decode_uri(const char *uri)
{
    size_t n = strlen(uri), i, j;
    char *out = (char *)malloc(n + 1);
    if (!out) return NULL;
    for (i = 0, j = 0; i < n; ++i) {
        unsigned int byte;
        if (uri[i] == '%' && isxdigit((unsigned char)uri[i + 1]) &&
            isxdigit((unsigned char)uri[i + 2]) && sscanf(uri + i + 1, "%2x", &byte) == 1) {
            out[j++] = (char)byte;
            i += 2;
        } else {
            out[j++] = uri[i];
        }
    }
    out[j] = '\0';
    return out;
}

#define S(c) ((Shim *)(c))
#define FORWARD(c, call) do { S(c)->worst = fmi2OK; return settle(S(c), inner.call); } while (0)

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[4600];
    char *resources;
    Shim *s;

    if (!functions || !functions->logger) return NULL;
    resources = decode_uri(fmuResourceLocation ? fmuResourceLocation : "");
    if (!resources) return NULL;
    pthread_mutex_lock(&inner_lock);
    if (!load_inner(resources + (strncmp(resources, "file://", 7) == 0 ? 7 : 0),
                    why, sizeof why)) {
        pthread_mutex_unlock(&inner_lock);
        functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                          "logStatusFatal", "%s", why);
        free(resources);
        return NULL;
    }
    inner.live++;                     /* keeps the library while instantiating */
    pthread_mutex_unlock(&inner_lock);
    s = (Shim *)calloc(1, sizeof *s);
    if (!s) {
        release_inner();
        free(resources);
        return NULL;
    }
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->loggingOn = loggingOn;
    s->name = strdup(instanceName ? instanceName : "");
    if (s->name && strchr(resources, '%')) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                          "logStatusError", "%s: resource folder %s contains a '%%', which "
                          "pythonfmu cannot handle: extract the FMU to another folder",
                          instanceName, resources);
    } else if (s->name) {
        s->c = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, resources,
                                     &s->mine, visible, fmi2True);
    }
    free(resources);
    if (!s->c) {
        free(s->name);
        free(s);
        release_inner();
        return NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    inner.fmi2FreeInstance(S(c)->c);
    free(S(c)->name);
    free(c);
    release_inner();
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[])
{
    /* pythonfmu filters by category; keep it logging everything and filter here */
    (void)n; (void)categories;
    S(c)->loggingOn = loggingOn;
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{ FORWARD(c, fmi2SetupExperiment(S(c)->c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)); }
fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{ FORWARD(c, fmi2EnterInitializationMode(S(c)->c)); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{ FORWARD(c, fmi2ExitInitializationMode(S(c)->c)); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD(c, fmi2Terminate(S(c)->c)); }
fmi2Status fmi2Reset(fmi2Component c) { FORWARD(c, fmi2Reset(S(c)->c)); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ FORWARD(c, fmi2GetReal(S(c)->c, vr, n, v)); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ FORWARD(c, fmi2GetInteger(S(c)->c, vr, n, v)); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ FORWARD(c, fmi2GetBoolean(S(c)->c, vr, n, v)); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ FORWARD(c, fmi2GetString(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ FORWARD(c, fmi2SetReal(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ FORWARD(c, fmi2SetInteger(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ FORWARD(c, fmi2SetBoolean(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ FORWARD(c, fmi2SetString(S(c)->c, vr, n, v)); }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{ FORWARD(c, fmi2GetFMUstate(S(c)->c, state)); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{ FORWARD(c, fmi2SetFMUstate(S(c)->c, state)); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{ FORWARD(c, fmi2FreeFMUstate(S(c)->c, state)); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{ FORWARD(c, fmi2SerializedFMUstateSize(S(c)->c, state, size)); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{ FORWARD(c, fmi2SerializeFMUstate(S(c)->c, state, bytes, size)); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{ FORWARD(c, fmi2DeSerializeFMUstate(S(c)->c, bytes, size, state)); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[])
{ FORWARD(c, fmi2GetDirectionalDerivative(S(c)->c, vu, nu, vk, nk, dvk, dvu)); }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ FORWARD(c, fmi2SetRealInputDerivatives(S(c)->c, vr, n, order, v)); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ FORWARD(c, fmi2GetRealOutputDerivatives(S(c)->c, vr, n, order, v)); }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{ FORWARD(c, fmi2DoStep(S(c)->c, t, h, noSetPrior)); }
fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD(c, fmi2CancelStep(S(c)->c)); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ FORWARD(c, fmi2GetStatus(S(c)->c, k, v)); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ FORWARD(c, fmi2GetRealStatus(S(c)->c, k, v)); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ FORWARD(c, fmi2GetIntegerStatus(S(c)->c, k, v)); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ FORWARD(c, fmi2GetBooleanStatus(S(c)->c, k, v)); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ FORWARD(c, fmi2GetStringStatus(S(c)->c, k, v)); }
