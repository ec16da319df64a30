/*
 * A small FMI 2.0 co-simulation importer: the closed loop of a controller FMU
 * and a plant FMU, Gauss-Seidel, at a fixed communication step.
 *
 *   fmi2_host CTRL_DIR CTRL_ID CTRL_GUID PLANT_DIR PLANT_ID PLANT_GUID \
 *             VR_R VR_CY VR_CV VR_U VR_XI  VR_PU VR_PY VR_PV VR_X VR_V  N H R [EVERY [STEPS]]
 *
 * CTRL_DIR and PLANT_DIR are extracted FMUs; the value references are the
 * controller's r, y_pos, y_vel, u, xi and the plant's u, y_pos, y_vel, x_pos,
 * x_vel (the caller reads them from the modelDescription). It loads each
 * binary with dlopen, runs instantiate, setup, initialization (r set as a
 * start value), N steps of size H with t_k = k H from the step counter, then
 * terminate and free, checks every status, prints one CSV row after
 * initialization (t = 0) and one per step (time, x_pos, x_vel, u, xi, after the
 * step) and exits 0 only if every call, teardown included, returned fmi2OK.
 *
 * EVERY (default 1): print the first row, every EVERY-th row and the last (0: the
 * last only, for timing). STEPS: "fixed" (default: every step is H) or "diff" (the step is
 * t(k+1) - t(k) with t(k) = k H, as fmusim and Ecos pass it: it differs from H
 * in the last bits from step to step). On stderr: "host: N steps in S s" (the
 * stepping loop's wall time, monotonic clock).
 *
 * Build: gcc -O2 -I<fmpy>/c-code fmi2_host.c -o fmi2_host -ldl
 * Win64: x86_64-w64-mingw32-gcc -O2 -D__USE_MINGW_ANSI_STDIO=1 -I<fmpy>/c-code fmi2_host.c
 *        -o fmi2_host.exe   (loads binaries/win64/<id>.dll with LoadLibraryEx)
 */
#ifdef _WIN32
#include <fcntl.h>
#include <io.h>
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#define PLATFORM "win64"
#define SEP "\\"
#define EXT ".dll"
static const char *lib_error(void)
{
    static char text[512];
    DWORD e = GetLastError();
    int n = snprintf(text, sizeof text, "error %lu", (unsigned long)e);
    if (FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, e, 0,
                       text + n + 2, (DWORD)(sizeof text - n - 2), NULL)) {
        text[n] = ':';
        text[n + 1] = ' ';
        n = (int)strlen(text);
        while (n > 0 && (text[n - 1] == '\n' || text[n - 1] == '\r' || text[n - 1] == ' '))
            text[--n] = '\0';
    }
    return text;
}
static void *lib_open(const char *path)
{
    /* altered search path: DLLs the FMU needs are looked up next to it first */
    return (void *)LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
}
static void *lib_symbol(void *lib, const char *name)
{
    return (void *)GetProcAddress((HMODULE)lib, name);
}
static int lib_close(void *lib) { return FreeLibrary((HMODULE)lib) ? 0 : -1; }
#else
#define PLATFORM "linux64"
#define SEP "/"
#define EXT ".so"
#define lib_error dlerror
#define lib_open(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define lib_symbol dlsym
#define lib_close dlclose
#endif

typedef struct {
    void *lib;
    fmi2Component c;
    const char *name;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
} Fmu;

static int failures = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (%d): ", name ? name : "?", category ? category : "", (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static int check(const Fmu *f, const char *call, fmi2Status status)
{
    if (status != fmi2OK) {
        fprintf(stderr, "%s: %s returned status %d\n", f->name, call, (int)status);
        failures++;
        return 0;
    }
    return 1;
}

static void *symbol(Fmu *f, const char *name)
{
    void *p = lib_symbol(f->lib, name);
    if (!p) {
        fprintf(stderr, "%s: no %s: %s\n", f->name, name, lib_error());
        exit(1);
    }
    return p;
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void load(Fmu *f, const char *dir, const char *id, const char *guid, const char *name)
{
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s" SEP "binaries" SEP PLATFORM SEP "%s" EXT, dir, id);
#ifdef _WIN32
    {
        char *p;
        for (p = path; *p; ++p)
            if (*p == '/') *p = '\\';
    }
#endif
    f->name = name;
    f->lib = lib_open(path);
    if (!f->lib) {
        fprintf(stderr, "%s: cannot load %s: %s\n", name, path, lib_error());
        exit(1);
    }
    f->instantiate = (fmi2InstantiateTYPE *)symbol(f, "fmi2Instantiate");
    f->free_instance = (fmi2FreeInstanceTYPE *)symbol(f, "fmi2FreeInstance");
    f->setup = (fmi2SetupExperimentTYPE *)symbol(f, "fmi2SetupExperiment");
    f->enter_init = (fmi2EnterInitializationModeTYPE *)symbol(f, "fmi2EnterInitializationMode");
    f->exit_init = (fmi2ExitInitializationModeTYPE *)symbol(f, "fmi2ExitInitializationMode");
    f->terminate = (fmi2TerminateTYPE *)symbol(f, "fmi2Terminate");
    f->set_real = (fmi2SetRealTYPE *)symbol(f, "fmi2SetReal");
    f->get_real = (fmi2GetRealTYPE *)symbol(f, "fmi2GetReal");
    f->do_step = (fmi2DoStepTYPE *)symbol(f, "fmi2DoStep");
#ifdef _WIN32
    {   /* C:\x\y -> file:///C:/x/y/resources */
        char *p;
        snprintf(uri, sizeof uri, "file:///%s/resources", dir);
        for (p = uri; *p; ++p)
            if (*p == '\\') *p = '/';
    }
#else
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
#endif
    f->c = f->instantiate(name, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2False);
    if (!f->c) {
        fprintf(stderr, "%s: fmi2Instantiate failed\n", name);
        exit(1);
    }
}

static double seconds(void)
{
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

static void teardown(Fmu *f, int initialized)
{
    if (initialized) check(f, "fmi2Terminate", f->terminate(f->c));
    f->free_instance(f->c);
    if (lib_close(f->lib) != 0) {
        fprintf(stderr, "%s: unloading failed: %s\n", f->name, lib_error());
        failures++;
    }
}

int main(int argc, char **argv)
{
    Fmu ctrl, plant;
    fmi2ValueReference vr_r, vr_cy[2], vr_cout[2], vr_pu, vr_py[2], vr_pout[2];
    fmi2Real y[2], r, h, cout[2], pout[2], in[3];
    fmi2ValueReference vr_cin[3];
    long n, k, every;
    int ok = 1, diff;
    double started;

#ifdef _WIN32
    _setmode(_fileno(stdout), _O_BINARY);   /* "\n", not "\r\n", as on Linux */
    _setmode(_fileno(stderr), _O_BINARY);
#endif
    if (argc < 20 || argc > 22 || (argc == 22 && strcmp(argv[21], "fixed") != 0 &&
                                   strcmp(argv[21], "diff") != 0)) {
        fprintf(stderr, "usage: %s CTRL_DIR CTRL_ID CTRL_GUID PLANT_DIR PLANT_ID PLANT_GUID "
                "VR_R VR_CY VR_CV VR_U VR_XI VR_PU VR_PY VR_PV VR_X VR_V N H R "
                "[EVERY [fixed|diff]]\n", argv[0]);
        return 2;
    }
    every = argc > 20 ? atol(argv[20]) : 1;
    diff = argc > 21 && strcmp(argv[21], "diff") == 0;
    vr_r = (fmi2ValueReference)atol(argv[7]);
    vr_cy[0] = (fmi2ValueReference)atol(argv[8]);
    vr_cy[1] = (fmi2ValueReference)atol(argv[9]);
    vr_cout[0] = (fmi2ValueReference)atol(argv[10]);    /* u */
    vr_cout[1] = (fmi2ValueReference)atol(argv[11]);    /* xi */
    vr_pu = (fmi2ValueReference)atol(argv[12]);
    vr_py[0] = (fmi2ValueReference)atol(argv[13]);
    vr_py[1] = (fmi2ValueReference)atol(argv[14]);
    vr_pout[0] = (fmi2ValueReference)atol(argv[15]);    /* x_pos */
    vr_pout[1] = (fmi2ValueReference)atol(argv[16]);    /* x_vel */
    n = atol(argv[17]);
    h = strtod(argv[18], NULL);   /* not atof: msvcrt's atof knows no "nan"/"inf"; */
    r = strtod(argv[19], NULL);   /* mingw maps strtod to its C99 __strtod */
    vr_cin[0] = vr_r;
    vr_cin[1] = vr_cy[0];
    vr_cin[2] = vr_cy[1];

    load(&ctrl, argv[1], argv[2], argv[3], "controller");
    load(&plant, argv[4], argv[5], argv[6], "plant");
    ok &= check(&ctrl, "fmi2SetupExperiment", ctrl.setup(ctrl.c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    ok &= check(&plant, "fmi2SetupExperiment", plant.setup(plant.c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    ok &= check(&ctrl, "fmi2EnterInitializationMode", ctrl.enter_init(ctrl.c));
    ok &= check(&plant, "fmi2EnterInitializationMode", plant.enter_init(plant.c));
    ok &= check(&ctrl, "fmi2SetReal(r)", ctrl.set_real(ctrl.c, &vr_r, 1, &r));
    ok &= check(&ctrl, "fmi2ExitInitializationMode", ctrl.exit_init(ctrl.c));
    ok &= check(&plant, "fmi2ExitInitializationMode", plant.exit_init(plant.c));

    printf("time,x_pos,x_vel,u,xi\n");
    if (ok && every > 0) {             /* the row of t = 0: the outputs after initialization */
        ok &= check(&plant, "fmi2GetReal(x)", plant.get_real(plant.c, vr_pout, 2, pout));
        ok &= check(&ctrl, "fmi2GetReal(u, xi)", ctrl.get_real(ctrl.c, vr_cout, 2, cout));
        printf("%.17g,%.17g,%.17g,%.17g,%.17g\n", 0.0, pout[0], pout[1], cout[0], cout[1]);
    }
    started = seconds();
    for (k = 0; ok && k < n; ++k) {
        fmi2Real t = (fmi2Real)k * h, step = diff ? (fmi2Real)(k + 1) * h - t : h;
        ok &= check(&plant, "fmi2GetReal(y)", plant.get_real(plant.c, vr_py, 2, y));
        in[0] = r;
        in[1] = y[0];
        in[2] = y[1];
        ok &= check(&ctrl, "fmi2SetReal(r, y)", ctrl.set_real(ctrl.c, vr_cin, 3, in));
        ok &= check(&ctrl, "fmi2DoStep", ctrl.do_step(ctrl.c, t, step, fmi2True));
        ok &= check(&ctrl, "fmi2GetReal(u, xi)", ctrl.get_real(ctrl.c, vr_cout, 2, cout));
        ok &= check(&plant, "fmi2SetReal(u)", plant.set_real(plant.c, &vr_pu, 1, &cout[0]));
        ok &= check(&plant, "fmi2DoStep", plant.do_step(plant.c, t, step, fmi2True));
        ok &= check(&plant, "fmi2GetReal(x)", plant.get_real(plant.c, vr_pout, 2, pout));
        if ((every > 0 && (k + 1) % every == 0) || k == n - 1)
            printf("%.17g,%.17g,%.17g,%.17g,%.17g\n", (fmi2Real)(k + 1) * h, pout[0], pout[1],
                   cout[0], cout[1]);
    }
    fprintf(stderr, "host: %ld steps in %.9f s\n", k, seconds() - started);
    teardown(&ctrl, 1);
    teardown(&plant, 1);
    if (fflush(stdout) != 0) failures++;
    return failures == 0 ? 0 : 1;
}
