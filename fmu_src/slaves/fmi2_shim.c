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

 *  7. The FMI state machine (../native/fmi2_states.h, shared with the native
 *     flavour): every call is checked against the standard's table before it
 *     reaches pythonfmu; an illegal one returns fmi2Error with a line naming
 *     the function and the state, and the instance enters the error state.
 *     fmi2Instantiate checks the fmuType and the GUID (recorded in
 *     resources/python_env.txt) and that the resource location is this FMU's
 *     resources folder (pythonfmu dereferences a null class otherwise). The
 *     FMU state carries the machine state: the shim wraps pythonfmu's state
 *     object, and its serialized form has a header of its own (magic, format,
 *     GUID, machine state, t_next), covered with the payload by one checksum.
 *  8. Speed. The slave announces its block of values (one log line the shim
 *     keeps): fmi2GetReal, fmi2GetBoolean of outputs and fmi2SetReal of inputs are then served from it
 *     with no call into Python. A host thread that is not Python's keeps one
 *     Python thread state (pin_thread) instead of one made and destroyed by
 *     pythonfmu in every call. The announcement also gives the slave object's
 *     address: the shim keeps its bound do_step (until the instance is freed
 *     or reset) and fmi2DoStep calls it itself (one vectorcall, with
 *     no format string to parse and no log buffer to scan), and goes through
 *     pythonfmu only to deliver what a step that failed has logged.
 *
 * Build: gcc -shared -fPIC -O2 -I<fmpy>/c-code -I../native/fmi2 fmi2_shim.c -ldl -lpthread
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdint.h>
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_states.h"
#include "fmi2_checksum.h"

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

/* A host thread that is not Python's (a C host, an engine's worker threads): pythonfmu
 * makes a Python thread state for it at the start of every call and destroys it at the
 * end (PyGILState_Ensure/Release), which costs more than the call itself. The shim keeps
 * one per such thread: Ensure once, then release the GIL but keep the state (SaveThread),
 * so pythonfmu's Ensure/Release pairs only take and give the GIL. */
static struct {
    void *(*this_thread_state)(void);
    int (*ensure)(void);
    void *(*save_thread)(void);
    int (*is_initialized)(void);
} py;

/* The rest of the Python C API of the direct call of the slave's do_step (PyObject * as
 * void *; PyGILState_Ensure is py.ensure). */
static struct {
    void (*release)(int);
    void *(*from_double)(double);
    void *(*vectorcall)(void *callable, void *const *args, size_t nargsf, void *kwnames);
    void (*decref)(void *);
    void (*fetch)(void **, void **, void **);
    void (*normalize)(void **, void **, void **);
    void *(*str)(void *);
    const char *(*utf8)(void *);
    void *(*getattr)(void *, const char *);
    void (*set_interrupt)(void);
    void *keyboard_interrupt;         /* PyExc_KeyboardInterrupt */
    int (*matches)(void *, void *);   /* PyErr_GivenExceptionMatches */
    int (*holds_gil)(void);           /* PyGILState_Check */
    void *true_;                      /* Py_True */
} call;

#define VECTORCALL_ARGUMENTS_OFFSET ((size_t)1 << (8 * sizeof(size_t) - 1))

/* Resolve the direct call's API once Python runs (in the caller's GIL); 0 if incomplete. */
static int direct_call_ready(void)
{
    static int state;                 /* 0 not tried, 1 ready, -1 unavailable */
    void **exc;
    if (state) return state > 0;
    state = -1;
    if (!py.ensure) return 0;
#define SYM(field, name) if (!(*(void **)&call.field = dlsym(RTLD_DEFAULT, name))) return 0
    SYM(release, "PyGILState_Release");
    SYM(from_double, "PyFloat_FromDouble"); SYM(vectorcall, "PyObject_Vectorcall");
    SYM(decref, "Py_DecRef");
    SYM(fetch, "PyErr_Fetch"); SYM(normalize, "PyErr_NormalizeException");
    SYM(str, "PyObject_Str"); SYM(utf8, "PyUnicode_AsUTF8"); SYM(set_interrupt, "PyErr_SetInterrupt");
    SYM(matches, "PyErr_GivenExceptionMatches"); SYM(true_, "_Py_TrueStruct");
    SYM(getattr, "PyObject_GetAttrString"); SYM(holds_gil, "PyGILState_Check");
#undef SYM
    exc = (void **)dlsym(RTLD_DEFAULT, "PyExc_KeyboardInterrupt");
    if (!exc) return 0;
    call.keyboard_interrupt = *exc;
    state = 1;
    return 1;
}
/* A host that steps two Python FMUs of one process in two threads at once (Ecos's parallel
 * stepping) has them take turns at the GIL: the second thread sleeps on it until the first
 * lets it go, and its wake-up costs more than the step. A thread of the shim's that does not
 * hold the GIL therefore first waits, spinning, while another is in a slave's do_step (for
 * up to SPIN_LIMIT pauses, ~0.1-1 ms: a longer step is waited for on the GIL itself), then
 * takes the GIL, which that thread has released by then. The count of threads in a do_step
 * is one int of the slaves' Python module (the announcement gives its address), shared by
 * every Python FMU of the process, whichever copy of this shim it has. It only forecasts: the
 * GIL is what excludes, and a thread that holds it (a Python host) never waits here. */
#define SPIN_LIMIT 20000

static void cpu_pause(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#elif defined(__aarch64__)
    __asm__ __volatile__("yield");
#endif
}

static int enter_python(atomic_int *busy)
{
    int g, k;
    if (busy && !call.holds_gil())
        for (k = 0; k < SPIN_LIMIT && atomic_load_explicit(busy, memory_order_acquire); ++k)
            cpu_pause();
    g = py.ensure();
    if (busy) atomic_fetch_add_explicit(busy, 1, memory_order_relaxed);
    return g;
}

static void leave_python(atomic_int *busy, int g)
{
    call.release(g);                  /* the GIL first: a thread that sees 0 finds it free */
    if (busy) atomic_fetch_sub_explicit(busy, 1, memory_order_release);
}

/* Clear the exception a failed call of the API above left (in the GIL): not the host's. */
static void drop_exception(void)
{
    void *type = NULL, *value = NULL, *trace = NULL;
    call.fetch(&type, &value, &trace);
    if (type) call.decref(type);
    if (value) call.decref(value);
    if (trace) call.decref(trace);
}

static __thread int thread_pinned;

static void pin_thread(void)
{
    if (thread_pinned || !py.ensure) return;
    if (!py.is_initialized()) return;          /* pythonfmu starts it in fmi2Instantiate */
    thread_pinned = 1;
    if (py.this_thread_state()) return;        /* a Python thread: nothing to keep */
    py.ensure();
    py.save_thread();
}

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
    py.this_thread_state = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyGILState_GetThisThreadState");
    py.ensure = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    py.save_thread = (void *(*)(void))dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    py.is_initialized = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!py.this_thread_state || !py.save_thread || !py.is_initialized) py.ensure = NULL;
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
    int machine;                      /* the FMI state (fmi2_states.h) */
    double t_next;                    /* the communication point reached */
    char failure[600];                /* the latest error message: why it is in the error state */
    double *values;                   /* the slave's block of values (its announcement), or NULL */
    size_t n_values;
    char *kinds;                      /* per value reference: i, p, o, c (Reals), b (a Boolean
                                         output, stored as 0.0 / 1.0) or n */
    void *step;                       /* the slave's bound method do_step (a PyObject * of our
                                         own), or NULL */
    atomic_int *busy;                 /* threads in a slave's do_step (the slaves' module's) */
    char guid[64];                    /* this FMU's GUID: a serialized state is tied to it */
} Shim;

#define VALUES_ANNOUNCEMENT "\x02shim-values "

/* Drop what take_values took (the caller may hold the GIL or not). */
static void forget_values(Shim *s)
{
    if (s->step && py.is_initialized && py.is_initialized()) {   /* else Python is gone */
        int g = py.ensure();
        call.decref(s->step);
        call.release(g);
    }
    s->step = NULL;
    s->busy = NULL;
    free(s->kinds);
    s->kinds = NULL;
    s->values = NULL;
    s->n_values = 0;
}

/* The slave's announcement of its block of values and of itself:
 * "\x02shim-values <address> <n> <slave> <busy> <kinds>" (slave: the object's address, id();
 * busy: the address of the count of threads in a do_step). */
static void take_values(Shim *s, const char *message)
{
    unsigned long long address = 0, slave = 0, busy = 0;
    size_t n = 0;
    int used = 0;
    const char *kinds;
    if (sscanf(message + strlen(VALUES_ANNOUNCEMENT), "%llu %zu %llu %llu %n", &address, &n,
               &slave, &busy, &used) < 4 || !address || n == 0 || n > 1000000)
        return;
    kinds = message + strlen(VALUES_ANNOUNCEMENT) + used;
    if (strlen(kinds) != n || strspn(kinds, "ipocbn") != n) return;
    forget_values(s);
    s->kinds = strdup(kinds);
    s->values = s->kinds ? (double *)(uintptr_t)address : NULL;
    s->n_values = s->kinds ? n : 0;
    if (s->kinds && slave && direct_call_ready()) {    /* in the slave's __init__: Python runs */
        int g = py.ensure();
        s->step = call.getattr((void *)(uintptr_t)slave, "do_step");
        if (!s->step) drop_exception();
        s->busy = (atomic_int *)(uintptr_t)busy;
        call.release(g);
    }
}

/* pythonfmu's FMU state with the machine state it was taken in. */
typedef struct {
    unsigned magic;
    int machine;
    double t_next;
    fmi2FMUstate inner;
} ShimState;

#define SHIM_STATE_MAGIC 0x53484d32u
#define SERIAL_MAGIC "MSPYFMU"
#define SERIAL_VERSION 2u
#define SERIAL_GUID 64
#define SERIAL_HEADER (sizeof SERIAL_MAGIC + sizeof(unsigned) + SERIAL_GUID + sizeof(int) \
                       + sizeof(double) + sizeof(unsigned long long))

/* pythonfmu reports an exception of the slave's own code (at fmi2Instantiate: the import
 * of its script, the slave's constructor) as "Fatal py exception encountered: [where]\n
 * Type("text")": pass it on as one line, "Type: text". Any other message is left as it is. */
#define PY_EXCEPTION "Fatal py exception encountered: "

static const char *python_reason(const char *message, char *buf, size_t len)
{
    const char *body, *open;
    size_t n, k;
    if (!message || strncmp(message, PY_EXCEPTION, strlen(PY_EXCEPTION)) != 0) return message;
    body = strchr(message, '\n');
    if (!body) return message;
    body++;
    n = strlen(body);
    open = strchr(body, '(');
    if (open && n >= 4 && body[n - 1] == ')' && (open[1] == '"' || open[1] == '\'') &&
        body[n - 2] == open[1] && open + 2 <= body + n - 2)
        snprintf(buf, len, "%.*s: %.*s", (int)(open - body), body,
                 (int)(body + n - 2 - (open + 2)), open + 2);
    else
        snprintf(buf, len, "%s", body);
    for (k = 0; buf[k]; ++k)
        if (buf[k] == '\n') buf[k] = ' ';
    return buf;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim *s = (Shim *)env;
    char clean[2000];
    if (status == fmi2OK && message && strncmp(message, VALUES_ANNOUNCEMENT, strlen(VALUES_ANNOUNCEMENT)) == 0) {
        take_values(s, message);      /* the shim's own: not the importer's */
        return;
    }
    message = python_reason(message, clean, sizeof clean);
    if (status > s->worst) s->worst = status;
    if (status >= fmi2Error && message) snprintf(s->failure, sizeof s->failure, "%s", message);
    if (s->host.logger && (s->loggingOn || status >= fmi2Warning))
        s->host.logger(s->host.componentEnvironment, s->name ? s->name : name, status,
                       category ? category : "logAll", "%s", message ? message : "");
}

/* Log one line of the shim's own and return fmi2Error (the instance enters the error state). */
static fmi2Status refuse(Shim *s, const char *fmt, ...)
{
    char text[1200];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    s->machine = ST_ERROR;
    snprintf(s->failure, sizeof s->failure, "%s: %s", s->name ? s->name : "", text);
    if (s->host.logger)
        s->host.logger(s->host.componentEnvironment, s->name, fmi2Error, "logStatusError",
                       "%s", s->failure);
    return fmi2Error;
}

/* The state machine: may `function` be called now? */
static int allowed(Shim *s, const char *function, int mask)
{
    char before[600];
    if (s->machine & mask) return 1;
    if (s->machine == ST_ERROR && s->failure[0]) {
        snprintf(before, sizeof before, "%s", s->failure);
        refuse(s, "%s: not allowed in state error (the instance failed before: %.400s)",
               function, before);
        snprintf(s->failure, sizeof s->failure, "%s", before);    /* the first reason stays */
    } else {
        refuse(s, "%s: not allowed in state %s", function, FMI2_STATE_NAME(s->machine));
    }
    return 0;
}

/* The status of a forwarded call; a logged error turns OK, warning or discard into it.
 * fmi2Error enters the error state, fmi2Fatal the fatal one. */
static fmi2Status settle(Shim *s, fmi2Status returned)
{
    fmi2Status status = returned;
    if (s->worst >= fmi2Error && s->worst > status) status = s->worst;
    if (status == fmi2Fatal) s->machine = ST_FATAL;
    else if (status == fmi2Error) s->machine = ST_ERROR;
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

/* The folder of a file URI (file:///x, file://localhost/x, file:/x), decoded; NULL otherwise. */
static char *resource_folder(const char *uri)
{
    char *decoded, *folder;
    const char *path;
    if (!uri) return NULL;
    if (strncmp(uri, "file://localhost/", 17) == 0) path = uri + 16;
    else if (strncmp(uri, "file:///", 8) == 0) path = uri + 7;
    else if (strncmp(uri, "file:/", 6) == 0) path = uri + 5;
    else return NULL;
    decoded = decode_uri(path);
    if (!decoded) return NULL;
    folder = strdup(decoded);
    free(decoded);
    if (folder) {                     /* no trailing slash */
        size_t n = strlen(folder);
        while (n > 1 && folder[n - 1] == '/') folder[--n] = '\0';
    }
    return folder;
}

#define S(c) ((Shim *)(c))
#define BEGIN(function)                                                   \
    if (!c) return fmi2Error;                                             \
    if (!allowed(S(c), #function, MASK_##function)) return fmi2Error;     \
    pin_thread();                                                         \
    S(c)->worst = fmi2OK
#define FORWARD(function, call) do { BEGIN(function); return settle(S(c), inner.call); } while (0)

static void log_to(const fmi2CallbackFunctions *functions, fmi2String name, const char *text)
{
    functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError", "%s", text);
}

/* Deliver what the slave logged while it was made (its announcement of its values, a
 * warning): pythonfmu hands a slave's messages over only at the end of a later call, and
 * one still queued when the instance is freed crashes pythonfmu's destructor. A get of no
 * values is a call that only does that. */
static void flush_slave_log(Shim *s)
{
    fmi2Real none[1];
    fmi2ValueReference vr[1] = {0};
    inner.fmi2GetReal(s->c, vr, 0, none);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[4600];
    char *resources, *guid;
    const char *name = instanceName ? instanceName : "";
    Shim *s;
    FILE *probe;

    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        log_to(functions, name, "fmi2Instantiate: only co-simulation (fmi2CoSimulation) is supported");
        return NULL;
    }
    resources = resource_folder(fmuResourceLocation);
    if (!resources) {
        snprintf(why, sizeof why, "fmi2Instantiate: the resource location must be the file URI "
                 "of this FMU's resources folder, got %s",
                 fmuResourceLocation ? fmuResourceLocation : "NULL");
        log_to(functions, name, why);
        return NULL;
    }
    snprintf(why, sizeof why, "%s/slavemodule.txt", resources);
    probe = fopen(why, "r");
    if (!probe) {
        snprintf(why, sizeof why, "fmi2Instantiate: %s is not this FMU's resources folder (it "
                 "has no slavemodule.txt)", resources);
        log_to(functions, name, why);
        free(resources);
        return NULL;
    }
    fclose(probe);
    guid = python_env(resources, "guid");
    if (!guid || !fmuGUID || strcmp(guid, fmuGUID) != 0) {
        snprintf(why, sizeof why, "fmi2Instantiate: the GUID %s is not this FMU's %s",
                 fmuGUID ? fmuGUID : "NULL", guid ? guid : "(none recorded)");
        log_to(functions, name, why);
        free(guid);
        free(resources);
        return NULL;
    }
    free(guid);
    if (strchr(resources, '%')) {
        snprintf(why, sizeof why, "%s: resource folder %s contains a '%%', which pythonfmu cannot "
                 "handle: extract the FMU to another folder", name, resources);
        log_to(functions, name, why);
        free(resources);
        return NULL;
    }
    pthread_mutex_lock(&inner_lock);
    if (!load_inner(resources, why, sizeof why)) {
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
    s->machine = ST_INSTANTIATED;
    snprintf(s->guid, sizeof s->guid, "%s", fmuGUID);
    s->name = strdup(name);
    if (s->name)
        s->c = inner.fmi2Instantiate(instanceName, fmuType, fmuGUID, resources, &s->mine, visible,
                                     fmi2True);
    if (s->c) flush_slave_log(s);
    free(resources);
    if (!s->c) {
        forget_values(s);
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
    forget_values(S(c));              /* first: the bound do_step holds the slave */
    inner.fmi2FreeInstance(S(c)->c);
    free(S(c)->name);
    free(c);
    release_inner();
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[])
{
    /* pythonfmu filters by category; keep it logging everything and filter here */
    BEGIN(fmi2SetDebugLogging);
    (void)n; (void)categories;
    S(c)->loggingOn = loggingOn;
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    fmi2Status status;
    BEGIN(fmi2SetupExperiment);
    if (!(startTime - startTime == 0.0))
        return refuse(S(c), "fmi2SetupExperiment: startTime must be finite, got %g", startTime);
    status = settle(S(c), inner.fmi2SetupExperiment(S(c)->c, toleranceDefined, tolerance, startTime,
                                                    stopTimeDefined, stopTime));
    if (status <= fmi2Warning) S(c)->t_next = startTime;
    return status;
}

/* Forward a call that moves the machine to `next` when it succeeds. */
#define TRANSITION(function, call, next)                                  \
    do {                                                                  \
        fmi2Status status;                                                \
        BEGIN(function);                                                  \
        status = settle(S(c), inner.call);                                \
        if (status <= fmi2Warning) S(c)->machine = (next);                \
        return status;                                                    \
    } while (0)

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{ TRANSITION(fmi2EnterInitializationMode, fmi2EnterInitializationMode(S(c)->c), ST_INIT_MODE); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{ TRANSITION(fmi2ExitInitializationMode, fmi2ExitInitializationMode(S(c)->c), ST_STEP_COMPLETE); }
fmi2Status fmi2Terminate(fmi2Component c)
{ TRANSITION(fmi2Terminate, fmi2Terminate(S(c)->c), ST_TERMINATED); }

fmi2Status fmi2Reset(fmi2Component c)
{
    fmi2Status status;
    BEGIN(fmi2Reset);
    forget_values(S(c));              /* pythonfmu makes a new slave: it announces its block anew */
    status = settle(S(c), inner.fmi2Reset(S(c)->c));
    flush_slave_log(S(c));
    if (status <= fmi2Warning) {
        S(c)->machine = ST_INSTANTIATED;
        S(c)->t_next = 0.0;
        S(c)->failure[0] = '\0';
    }
    return status;
}

#define NULL_ARRAYS(function, n, a, b)                                                        \
    if ((n) && (!(a) || !(b))) return refuse(S(c), #function ": NULL arrays for %zu values", (size_t)(n))

/* The fast path: Reals read from (and inputs written into) the slave's block, no call into
 * Python; anything else (another type, a refusal to explain) goes to the slave. */
static int all_in_block(const Shim *s, const fmi2ValueReference vr[], size_t n, int writing)
{
    size_t k;
    if (!s->values) return 0;
    for (k = 0; k < n; ++k) {
        char kind;
        if (vr[k] >= s->n_values) return 0;
        kind = s->kinds[vr[k]];
        if (kind == 'n' || kind == 'b') return 0;
        if ((kind == 'o' || kind == 'c') && s->machine == ST_INIT_MODE)
            return 0;                 /* the slave computes them from the current parameters */
        if (writing && !(kind == 'i' || (kind == 'p' && (s->machine & (ST_INSTANTIATED | ST_INIT_MODE)))))
            return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    size_t k;
    BEGIN(fmi2GetReal);
    NULL_ARRAYS(fmi2GetReal, n, vr, v);
    if (all_in_block(S(c), vr, n, 0)) {
        for (k = 0; k < n; ++k) v[k] = S(c)->values[vr[k]];
        return fmi2OK;
    }
    return settle(S(c), inner.fmi2GetReal(S(c)->c, vr, n, v));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ BEGIN(fmi2GetInteger); NULL_ARRAYS(fmi2GetInteger, n, vr, v); return settle(S(c), inner.fmi2GetInteger(S(c)->c, vr, n, v)); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    size_t k;
    BEGIN(fmi2GetBoolean);
    NULL_ARRAYS(fmi2GetBoolean, n, vr, v);
    for (k = 0; S(c)->values && k < n; ++k)      /* Boolean outputs: served from the block */
        if (vr[k] >= S(c)->n_values || S(c)->kinds[vr[k]] != 'b') break;
    if (S(c)->values && k == n) {
        for (k = 0; k < n; ++k) v[k] = S(c)->values[vr[k]] != 0.0 ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return settle(S(c), inner.fmi2GetBoolean(S(c)->c, vr, n, v));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ BEGIN(fmi2GetString); NULL_ARRAYS(fmi2GetString, n, vr, v); return settle(S(c), inner.fmi2GetString(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    size_t k;
    BEGIN(fmi2SetReal);
    NULL_ARRAYS(fmi2SetReal, n, vr, v);
    if (all_in_block(S(c), vr, n, 1)) {
        for (k = 0; k < n; ++k) S(c)->values[vr[k]] = v[k];
        return fmi2OK;
    }
    return settle(S(c), inner.fmi2SetReal(S(c)->c, vr, n, v));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ BEGIN(fmi2SetInteger); NULL_ARRAYS(fmi2SetInteger, n, vr, v); return settle(S(c), inner.fmi2SetInteger(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ BEGIN(fmi2SetBoolean); NULL_ARRAYS(fmi2SetBoolean, n, vr, v); return settle(S(c), inner.fmi2SetBoolean(S(c)->c, vr, n, v)); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    size_t k;
    BEGIN(fmi2SetString);
    NULL_ARRAYS(fmi2SetString, n, vr, v);
    for (k = 0; k < n; ++k)
        if (!v[k]) return refuse(S(c), "fmi2SetString: a NULL string");
    return settle(S(c), inner.fmi2SetString(S(c)->c, vr, n, v));
}

/* The one function of the shim that is not FMI 2.0's, for the Python flavour's FMI 3.0 binding
 * (fmi3_python.c): the getters in state instantiated, where FMI 3.0 has them and FMI 2.0 has not
 * (and in the error state, which FMI 3.0's binding may be in before initialization).
 * `type`: 'R' (fmi2Real values), 'I' (fmi2Integer) or 'B' (fmi2Boolean). The slave computes
 * outputs and calculated parameters from the current parameters, as in Initialization Mode;
 * 'r' (in any state): Reals as they are in the slave's block, nothing computed (FMI 3.0's
 * error state before initialization ends). */
__attribute__((visibility("default")))
fmi2Status msfmu_get_instantiated(fmi2Component c, char type, const fmi2ValueReference vr[], size_t n,
                                  void *v)
{
    if (!c) return fmi2Error;
    if (type != 'r' && S(c)->machine != ST_INSTANTIATED && S(c)->machine != ST_ERROR)
        return refuse(S(c), "msfmu_get_instantiated: not allowed in state %s", FMI2_STATE_NAME(S(c)->machine));
    pin_thread();
    S(c)->worst = fmi2OK;
    NULL_ARRAYS(msfmu_get_instantiated, n, vr, v);
    if (type == 'r') {
        size_t k;
        for (k = 0; S(c)->values && k < n; ++k)
            if (vr[k] >= S(c)->n_values || S(c)->kinds[vr[k]] == 'n' || S(c)->kinds[vr[k]] == 'b') break;
        if (S(c)->values && k == n) {
            for (k = 0; k < n; ++k) ((fmi2Real *)v)[k] = S(c)->values[vr[k]];
            return fmi2OK;
        }
        type = 'R';
    }
    if (type == 'R') return settle(S(c), inner.fmi2GetReal(S(c)->c, vr, n, (fmi2Real *)v));
    if (type == 'I') return settle(S(c), inner.fmi2GetInteger(S(c)->c, vr, n, (fmi2Integer *)v));
    if (type == 'B') return settle(S(c), inner.fmi2GetBoolean(S(c)->c, vr, n, (fmi2Boolean *)v));
    return refuse(S(c), "msfmu_get_instantiated: type %c is not R, I or B", type);
}

/* ---- FMU state: pythonfmu's, wrapped with the machine state ----------------------- */

static ShimState *shim_state(fmi2FMUstate state)
{
    ShimState *w = (ShimState *)state;
    return w && w->magic == SHIM_STATE_MAGIC ? w : NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ShimState *w;
    fmi2FMUstate fresh = NULL;
    fmi2Status status;
    BEGIN(fmi2GetFMUstate);
    if (!state) return refuse(S(c), "fmi2GetFMUstate: NULL state pointer");
    if (*state && !shim_state(*state)) return refuse(S(c), "fmi2GetFMUstate: not a state of this FMU");
    status = settle(S(c), inner.fmi2GetFMUstate(S(c)->c, &fresh));
    if (status > fmi2Warning) return status;
    w = *state ? shim_state(*state) : (ShimState *)calloc(1, sizeof *w);
    if (!w) return refuse(S(c), "fmi2GetFMUstate: out of memory");
    if (w->inner) inner.fmi2FreeFMUstate(S(c)->c, &w->inner);
    w->magic = SHIM_STATE_MAGIC;
    w->machine = S(c)->machine;
    w->t_next = S(c)->t_next;
    w->inner = fresh;
    *state = w;
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    ShimState *w = shim_state(state);
    fmi2Status status;
    BEGIN(fmi2SetFMUstate);
    if (!w) return refuse(S(c), "fmi2SetFMUstate: not a state of this FMU");
    status = settle(S(c), inner.fmi2SetFMUstate(S(c)->c, w->inner));
    if (status <= fmi2Warning) {
        S(c)->machine = w->machine;
        S(c)->t_next = w->t_next;
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    ShimState *w;
    fmi2Status status = fmi2OK;
    BEGIN(fmi2FreeFMUstate);
    if (!state || !*state) return fmi2OK;
    w = shim_state(*state);
    if (!w) return refuse(S(c), "fmi2FreeFMUstate: not a state of this FMU");
    if (w->inner) status = settle(S(c), inner.fmi2FreeFMUstate(S(c)->c, &w->inner));
    w->magic = 0;
    free(w);
    *state = NULL;
    return status;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    ShimState *w = shim_state(state);
    fmi2Status status;
    BEGIN(fmi2SerializedFMUstateSize);
    if (!w || !size) return refuse(S(c), "fmi2SerializedFMUstateSize: not a state of this FMU");
    status = settle(S(c), inner.fmi2SerializedFMUstateSize(S(c)->c, w->inner, size));
    if (status <= fmi2Warning) *size += SERIAL_HEADER;
    return status;
}

/* The checksum of a serialized state: every byte but the checksum's own (the header's last
 * field), so a change of any one byte, the GUID's padding and the header's t_next included,
 * is refused (fmi2_checksum.h: a single byte's change always changes the checksum). */
static unsigned long long serial_checksum(const unsigned char *bytes, size_t size)
{
    size_t head = SERIAL_HEADER - sizeof(unsigned long long);
    return checksum_more(checksum(bytes, head), bytes + SERIAL_HEADER, size - SERIAL_HEADER);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    ShimState *w = shim_state(state);
    unsigned version = SERIAL_VERSION;
    unsigned long long sum;
    size_t needed = 0;
    fmi2Status status;
    fmi2Byte *p = bytes;
    BEGIN(fmi2SerializeFMUstate);
    if (!w) return refuse(S(c), "fmi2SerializeFMUstate: not a state of this FMU");
    if (!bytes) return refuse(S(c), "fmi2SerializeFMUstate: NULL buffer");
    status = settle(S(c), inner.fmi2SerializedFMUstateSize(S(c)->c, w->inner, &needed));
    if (status > fmi2Warning) return status;
    if (size < SERIAL_HEADER + needed)
        return refuse(S(c), "fmi2SerializeFMUstate: a buffer of %zu bytes, %zu needed "
                      "(fmi2SerializedFMUstateSize)", size, SERIAL_HEADER + needed);
    status = settle(S(c), inner.fmi2SerializeFMUstate(S(c)->c, w->inner, bytes + SERIAL_HEADER, needed));
    if (status > fmi2Warning) return status;
    memcpy(p, SERIAL_MAGIC, sizeof SERIAL_MAGIC); p += sizeof SERIAL_MAGIC;
    memcpy(p, &version, sizeof version); p += sizeof version;
    memset(p, 0, SERIAL_GUID);
    memcpy(p, S(c)->guid, strlen(S(c)->guid)); p += SERIAL_GUID;
    memcpy(p, &w->machine, sizeof w->machine); p += sizeof w->machine;
    memcpy(p, &w->t_next, sizeof w->t_next); p += sizeof w->t_next;
    sum = serial_checksum((const unsigned char *)bytes, SERIAL_HEADER + needed);
    memcpy(p, &sum, sizeof sum);
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state)
{
    unsigned version;
    int machine;
    double t_next;
    unsigned long long sum;
    fmi2FMUstate fresh = NULL;
    fmi2Status status;
    ShimState *w;
    BEGIN(fmi2DeSerializeFMUstate);
    if (!bytes || !state) return refuse(S(c), "fmi2DeSerializeFMUstate: NULL bytes or state pointer");
    if (*state && !shim_state(*state)) return refuse(S(c), "fmi2DeSerializeFMUstate: not a state of this FMU");
    if (size <= SERIAL_HEADER || memcmp(bytes, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0)
        return refuse(S(c), "fmi2DeSerializeFMUstate: not a serialized state of this FMU (%zu bytes "
                      "not starting with " SERIAL_MAGIC ")", size);
    memcpy(&version, bytes + sizeof SERIAL_MAGIC, sizeof version);
    {
        char guid[SERIAL_GUID + 1];
        memcpy(guid, bytes + sizeof SERIAL_MAGIC + sizeof version, SERIAL_GUID);
        guid[SERIAL_GUID] = '\0';
        if (strcmp(guid, S(c)->guid) != 0)
            return refuse(S(c), "fmi2DeSerializeFMUstate: a state of another FMU (its GUID is not %s)",
                          S(c)->guid);
    }
    memcpy(&machine, bytes + sizeof SERIAL_MAGIC + sizeof version + SERIAL_GUID, sizeof machine);
    memcpy(&t_next, bytes + sizeof SERIAL_MAGIC + sizeof version + SERIAL_GUID + sizeof machine,
           sizeof t_next);
    memcpy(&sum, bytes + SERIAL_HEADER - sizeof sum, sizeof sum);
    if (sum != serial_checksum((const unsigned char *)bytes, size))
        return refuse(S(c), "fmi2DeSerializeFMUstate: the state is damaged (truncated or altered: "
                      "its checksum does not match)");
    if (version != SERIAL_VERSION || !FMI2_STATE_VALID(machine) || machine == ST_FATAL ||
        !(t_next - t_next == 0.0))
        return refuse(S(c), "fmi2DeSerializeFMUstate: the state is not valid (format %u, expected %u; "
                      "its FMI state or time is out of range)", version, SERIAL_VERSION);
    status = settle(S(c), inner.fmi2DeSerializeFMUstate(S(c)->c, bytes + SERIAL_HEADER,
                                                        size - SERIAL_HEADER, &fresh));
    if (status > fmi2Warning) {
        if (fresh) inner.fmi2FreeFMUstate(S(c)->c, &fresh);
        return status;
    }
    w = *state ? shim_state(*state) : (ShimState *)calloc(1, sizeof *w);
    if (!w) return refuse(S(c), "fmi2DeSerializeFMUstate: out of memory");
    if (w->inner) inner.fmi2FreeFMUstate(S(c)->c, &w->inner);
    w->magic = SHIM_STATE_MAGIC;
    w->machine = machine;
    w->t_next = t_next;
    w->inner = fresh;
    *state = w;
    return status;
}

/* ---- stepping and what pythonfmu does not provide ----------------------------------- */

/* The slave's do_step(t, h), called directly: True is fmi2OK. False (the slave logged why)
 * is what pythonfmu makes of it, fmi2Discard, with the messages delivered by a call through
 * pythonfmu and the worst one's status. An exception (only one that is not an Exception, as
 * KeyboardInterrupt: the slave catches the others) is fmi2Fatal, as in pythonfmu, but with its
 * text; a KeyboardInterrupt is raised again in the host's Python (PyErr_SetInterrupt). */
static fmi2Status direct_step(Shim *s, double t, double h)
{
    void *args[3], *result, *type = NULL, *value = NULL, *trace = NULL;
    char text[600] = "";
    int g = enter_python(s->busy), interrupted = 0;
    args[0] = NULL;                   /* the slot a bound method may use for self */
    args[1] = call.from_double(t);
    args[2] = call.from_double(h);
    result = args[1] && args[2] ? call.vectorcall(s->step, args + 1, 2 |
                                                  VECTORCALL_ARGUMENTS_OFFSET, NULL) : NULL;
    if (args[1]) call.decref(args[1]);
    if (args[2]) call.decref(args[2]);
    if (result == call.true_) {
        call.decref(result);
        leave_python(s->busy, g);
        return fmi2OK;
    }
    if (result) {
        call.decref(result);
        leave_python(s->busy, g);
        flush_slave_log(s);
        return settle(s, fmi2Discard);
    }
    call.fetch(&type, &value, &trace);
    call.normalize(&type, &value, &trace);
    if (type) {
        void *name = call.getattr(type, "__name__");
        void *str = value ? call.str(value) : NULL;
        const char *a = name ? call.utf8(name) : NULL, *b = str ? call.utf8(str) : NULL;
        snprintf(text, sizeof text, "%s: %s", a ? a : "exception", b ? b : "");
        interrupted = call.matches(type, call.keyboard_interrupt);
        if (name) call.decref(name);
        if (str) call.decref(str);
        call.decref(type);
    }
    if (value) call.decref(value);
    if (trace) call.decref(trace);
    drop_exception();                 /* one the calls above left */
    if (interrupted) call.set_interrupt();
    leave_python(s->busy, g);
    s->machine = ST_FATAL;
    snprintf(s->failure, sizeof s->failure, "%s: fmi2DoStep: the slave raised %s",
             s->name ? s->name : "", text);
    if (s->host.logger)
        s->host.logger(s->host.componentEnvironment, s->name, fmi2Fatal, "logStatusFatal",
                       "%s", s->failure);
    return fmi2Fatal;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    fmi2Status status;
    BEGIN(fmi2DoStep);
    status = S(c)->step ? direct_step(S(c), t, h)
                         : settle(S(c), inner.fmi2DoStep(S(c)->c, t, h, noSetPrior));
    if (status <= fmi2Warning) S(c)->t_next = t + h;
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(fmi2CancelStep);            /* only in stepInProgress, never entered */
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                        const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[])
{
    BEGIN(fmi2GetDirectionalDerivative);
    (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    return refuse(S(c), "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    BEGIN(fmi2SetRealInputDerivatives);
    (void)vr; (void)n; (void)order; (void)v;
    return refuse(S(c), "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    BEGIN(fmi2GetRealOutputDerivatives);
    (void)vr; (void)n; (void)order; (void)v;
    return refuse(S(c), "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ BEGIN(fmi2GetStatus); (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ BEGIN(fmi2GetIntegerStatus); (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ BEGIN(fmi2GetStringStatus); (void)k; (void)v; return fmi2Discard; }

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    BEGIN(fmi2GetRealStatus);
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    if (!v) return refuse(S(c), "fmi2GetRealStatus: NULL value pointer");
    *v = S(c)->t_next;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    BEGIN(fmi2GetBooleanStatus);
    if (k != fmi2Terminated) return fmi2Discard;
    if (!v) return refuse(S(c), "fmi2GetBooleanStatus: NULL value pointer");
    *v = fmi2False;
    return fmi2OK;
}
