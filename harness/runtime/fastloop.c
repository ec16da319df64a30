/*
 * The harness's stepping loop in C: harness/master.py's Algorithm.steps, call for
 * call, without the Python interpreter between the FMI calls. Compiled on first
 * use (harness/fastloop.py); the Python loop is used where no compiler is found.
 *
 * For each communication step k and each FMU in Gauss-Seidel order: the source
 * samples and the connected outputs are put into the FMU's input row, then
 * fmi2SetReal, fmi2DoStep(t0 + k h, h), fmi2GetReal into the next output row (and,
 * for an FMU with Boolean outputs, fmi2GetBoolean into the next Boolean row).
 * The rows are those of ring buffers of `rows` rows (row = k mod rows).
 *
 * An FMI 3.0 port (fmi = 3) gets the same calls with FMI 3.0's prototypes: fmi3SetFloat64
 * and fmi3GetFloat64 with nValues = n (scalar variables), fmi3DoStep with its four results
 * (terminateSimulation or an early return fails the step with fmi3Error), fmi3GetBoolean
 * into C bools, widened into the int row.
 */
#define _GNU_SOURCE
#include <stdbool.h>
#include <stddef.h>

typedef int (*SetReal)(void *c, const unsigned *vr, size_t n, const double *v);
typedef int (*DoStep)(void *c, double t, double h, int no_set_prior);
typedef int (*GetReal)(void *c, const unsigned *vr, size_t n, double *v);
typedef int (*GetBoolean)(void *c, const unsigned *vr, size_t n, int *v);
typedef int (*SetFloat64)(void *c, const unsigned *vr, size_t n, const double *v, size_t nv);
typedef int (*GetFloat64)(void *c, const unsigned *vr, size_t n, double *v, size_t nv);
typedef int (*DoStep3)(void *c, double t, double h, bool no_set_prior, bool *event,
                       bool *terminate, bool *early, double *last);
typedef int (*GetBoolean3)(void *c, const unsigned *vr, size_t n, bool *v, size_t nv);

#define MAX_BOOL 64

typedef struct {
    void *component;
    SetReal set_real;
    DoStep do_step;
    GetReal get_real;
    const unsigned *in_vrs;
    const unsigned *out_vrs;
    double *in_rows;                 /* rows x n_in */
    double *out_rows;                /* rows x n_out */
    int n_in, n_out;
    int n_links;
    const int *link_col;             /* input column fed by a connection */
    const int *link_port;            /* the source FMU (index into the ports) */
    const int *link_scol;            /* its output column */
    const int *link_same;            /* 1: this step's output (Gauss-Seidel, earlier FMU) */
    int n_sources;
    const int *source_col;           /* input column fed by a source */
    const double *const *source;     /* its samples of this chunk: step k at k - k_base */
    GetBoolean get_boolean;
    const unsigned *bout_vrs;
    int *bout_rows;                  /* rows x n_bout (fmi2Boolean) */
    int n_bout;
    int fmi;                         /* 2 or 3: the prototypes of the calls above */
} Port;

static int set_real(const Port *p, const double *in)
{
    if (p->fmi == 3)
        return ((SetFloat64)p->set_real)(p->component, p->in_vrs, (size_t)p->n_in, in, (size_t)p->n_in);
    return p->set_real(p->component, p->in_vrs, (size_t)p->n_in, in);
}

static int do_step(const Port *p, double t, double h)
{
    bool event = false, terminate = false, early = false;
    double last = t;
    int s;
    if (p->fmi != 3) return p->do_step(p->component, t, h, 1);
    s = ((DoStep3)p->do_step)(p->component, t, h, true, &event, &terminate, &early, &last);
    return (s <= 1 && (terminate || early)) ? 3 : s;
}

static int get_real(const Port *p, double *out)
{
    if (p->fmi == 3)
        return ((GetFloat64)p->get_real)(p->component, p->out_vrs, (size_t)p->n_out, out, (size_t)p->n_out);
    return p->get_real(p->component, p->out_vrs, (size_t)p->n_out, out);
}

static int get_boolean(const Port *p, int *out)
{
    bool values[MAX_BOOL];
    int j, s;
    if (p->fmi != 3) return p->get_boolean(p->component, p->bout_vrs, (size_t)p->n_bout, out);
    if (p->n_bout > MAX_BOOL) return 3;
    s = ((GetBoolean3)p->get_boolean)(p->component, p->bout_vrs, (size_t)p->n_bout, values,
                                       (size_t)p->n_bout);
    if (s <= 1)
        for (j = 0; j < p->n_bout; ++j) out[j] = values[j] ? 1 : 0;
    return s;
}

/* One FMU's share of step k: its inputs (sources, connections), fmi2SetReal, fmi2DoStep,
 * fmi2GetReal (and fmi2GetBoolean). `held`: a Gauss-Seidel connection from an earlier FMU takes
 * that FMU's previous outputs, not this step's (the realtime loop's late command). Returns 0,
 * or the failed call's index 0..3 + 1 with *status. */
static int port_step(Port *ports, int i, long long k, long long row, long long next,
                     long long k_base, double t, double h, int held, int *status)
{
    Port *p = &ports[i];
    double *in = p->in_rows + row * p->n_in;
    int j, s;
    for (j = 0; j < p->n_sources; ++j) in[p->source_col[j]] = p->source[j][k - k_base];
    for (j = 0; j < p->n_links; ++j) {
        const Port *src = &ports[p->link_port[j]];
        in[p->link_col[j]] = src->out_rows[(p->link_same[j] && !held ? next : row) * src->n_out
                                           + p->link_scol[j]];
    }
    s = set_real(p, in);
    if (s > 1) { *status = s; return 1; }
    s = do_step(p, t, h);
    if (s > 1) { *status = s; return 2; }
    s = get_real(p, p->out_rows + next * p->n_out);
    if (s > 1) { *status = s; return 3; }
    if (p->n_bout) {
        s = get_boolean(p, p->bout_rows + next * p->n_bout);
        if (s > 1) { *status = s; return 4; }
    }
    return 0;
}

/* Steps k_from .. k_to - 1. Returns -1, or the step k of a failed call with *which =
 * 4 * port + (0 fmi2SetReal, 1 fmi2DoStep, 2 fmi2GetReal, 3 fmi2GetBoolean) and *status
 * its status. */
long long fastloop_steps(Port *ports, int n_ports, long long k_from, long long k_to, long long rows,
                         long long k_base, double t0, double h, int *which, int *status)
{
    long long k;
    int i, f;
    for (k = k_from; k < k_to; ++k) {
        double t = t0 + (double)k * h;
        long long row = k % rows, next = (k + 1) % rows;
        for (i = 0; i < n_ports; ++i) {
            f = port_step(ports, i, k, row, next, k_base, t, h, 0, status);
            if (f) { *which = 4 * i + f - 1; return k; }
        }
    }
    return -1;
}


/* ---- the realtime loop (multiscale-fmu realtime) -----------------------------------------
 *
 * The same steps, each started at its wall-clock deadline D_k = T0 + k period (CLOCK_MONOTONIC,
 * absolute: clock_nanosleep with TIMER_ABSTIME, then an optional busy-wait of the last busy_ns),
 * so the time base never drifts. Per cycle it records the wake-up latency (wake - D_k), the
 * controller's time (its set, doStep, get: port 0) and the cycle's end relative to D_k.
 *
 * A command not ready by the next deadline D_(k+1) is an overrun: the plant then gets, for
 * that period, the last command delivered on time (held, as a DAC holds it), the controller's
 * late command is recorded as its output but not applied; the controller still steps every
 * period (its time t_k = t0 + k h), and a cycle that starts after its deadline starts at once.
 * Without overruns the calls and their values are those of fastloop_steps: the offline run's.
 *
 * plant_process: the plant (port 1) runs in a child process (fork) that exchanges u and y with
 * the controller's process through shared memory (the exchange rows, mmap MAP_SHARED) and two
 * process-shared semaphores, standing in for the stage's I/O: the controller's process is
 * what would run on the HIL target. The child ignores SIGINT/SIGTERM and ends when the parent
 * says so; the parent sees a dead or failed child within 1 s.
 *
 * Stops early (returns with *stopped = 1) when `stop` becomes non-zero: the caller's signal
 * handlers, run by PyErr_CheckSignals each cycle, set it. */
#ifdef __linux__
#include <dlfcn.h>
#include <errno.h>
#include <link.h>
#include <stdio.h>
#include <pthread.h>
#include <sched.h>
#include <semaphore.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

typedef struct {
    long long period_ns;             /* the wall-clock period */
    long long busy_ns;               /* busy-wait this long before each deadline (0: sleep only) */
    long long lead_ns;               /* T0 = now + lead_ns */
    int plant_process;               /* 1: the plant (port 1) in a child process */
    int fifo_priority;               /* SCHED_FIFO at this priority (0: do not ask) */
    int cpu;                         /* pin the loop (and the child to another CPU) (-1: do not) */
    int lock_memory;                 /* mlockall */
    int plant_cpu;                   /* the plant's process on this CPU (-1: another than cpu) */
    volatile int *stop;              /* set by the caller's signal handlers */
} RtConfig;

typedef struct {
    int fifo_granted, fifo_errno;
    int lock_granted, lock_errno;
    int pin_granted, pin_errno;
    long long cycles, overruns;
    int stopped;
    int child_failed;                /* 1: the plant's call failed (which, status); 2: its
                                        process ended or fell silent */
} RtReport;

typedef struct {
    sem_t u_ready, y_ready;
    volatile int quit, failed_k_set, which, status;
    volatile long long failed_k;
} Shared;

static long long now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void sleep_until(long long t_ns, long long busy_ns)
{
    struct timespec ts;
    long long wake = t_ns - busy_ns;
    ts.tv_sec = (time_t)(wake / 1000000000LL);
    ts.tv_nsec = (long)(wake % 1000000000LL);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {}
    if (busy_ns > 0)
        while (now_ns() < t_ns) {}
}

typedef int (*CheckSignals)(void);

/* The plant's step done (1), or its process gone or silent for 2 s (0). */
static int wait_y(Shared *sh, pid_t child)
{
    struct timespec ts;
    int tries;
    for (tries = 0; tries < 2; ++tries) {
        clock_gettime(CLOCK_REALTIME, &ts);
        ts.tv_sec += 1;
        if (sem_timedwait(&sh->y_ready, &ts) == 0) return 1;
        if (waitpid(child, NULL, WNOHANG) != 0) return 0;
    }
    return 0;
}

/* OpenBLAS's thread count in every copy of it the process has loaded (numpy's, scipy's: loaded
 * RTLD_LOCAL, found by name); returns the first copy's count before. In the realtime loop BLAS
 * runs on the calling thread: a forked child has none of the parent's BLAS workers, starts its
 * own on its first call, and a SCHED_FIFO thread spinning for a worker of its own priority on
 * its own CPU waits for ever (seen: the plant's first ZOH, scipy's expm, in the child). */
static const char *const BLAS_SET[] = {"openblas_set_num_threads", "openblas_set_num_threads64_",
                                       "scipy_openblas_set_num_threads", "scipy_openblas_set_num_threads64_"};
static const char *const BLAS_GET[] = {"openblas_get_num_threads", "openblas_get_num_threads64_",
                                       "scipy_openblas_get_num_threads", "scipy_openblas_get_num_threads64_"};
typedef struct { int n, before; } BlasThreads;

static int set_blas(struct dl_phdr_info *info, size_t size, void *data)
{
    BlasThreads *bt = (BlasThreads *)data;
    void *lib;
    size_t j;
    (void)size;
    if (!info->dlpi_name || !strstr(info->dlpi_name, "openblas")) return 0;
    lib = dlopen(info->dlpi_name, RTLD_LAZY | RTLD_NOLOAD);
    if (!lib) return 0;
    for (j = 0; j < sizeof BLAS_SET / sizeof *BLAS_SET; ++j) {
        void (*set)(int) = (void (*)(int))dlsym(lib, BLAS_SET[j]);
        int (*get)(void) = (int (*)(void))dlsym(lib, BLAS_GET[j]);
        if (!set) continue;
        if (get && bt->before < 0) bt->before = get();
        set(bt->n);
    }
    dlclose(lib);
    return 0;
}

static int blas_threads(int n)
{
    BlasThreads bt = {n, -1};
    dl_iterate_phdr(set_blas, &bt);
    return bt.before;
}

/* After fork every private page is shared copy-on-write: the first write to each, in either
 * process, faults and copies it, thousands of them in the first cycles of a Python process (a
 * 200-ms stall, seen). The parent breaks the sharing up front, before the first deadline: its
 * private writable mappings populated writable (MADV_POPULATE_WRITE, Linux 5.14; no data is
 * touched); the child's pages are then its own. Returns the bytes populated. */
#ifndef MADV_POPULATE_WRITE
#define MADV_POPULATE_WRITE 23
#endif
static long long populate_private(void)
{
    FILE *maps = fopen("/proc/self/maps", "r");
    char line[512], perms[8];
    unsigned long start, end;
    long long done = 0;
    if (!maps) return 0;
    while (fgets(line, sizeof line, maps)) {
        if (sscanf(line, "%lx-%lx %7s", &start, &end, perms) != 3) continue;
        if (perms[0] != 'r' || perms[1] != 'w' || perms[3] != 'p') continue;
        if (strstr(line, "[vsyscall]") || strstr(line, "[vvar]")) continue;
        if (madvise((void *)start, end - start, MADV_POPULATE_WRITE) == 0) done += (long long)(end - start);
    }
    fclose(maps);
    return done;
}

/* Shared copies of the exchange rows of ports 0 and 1 (the caller's are copied in and out). */
static void *share(void *data, size_t size)
{
    void *m = mmap(NULL, size ? size : 1, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (m == MAP_FAILED) return NULL;
    if (size && data) memcpy(m, data, size);
    return m;
}

/* The child: the plant's steps as the controller's commands arrive. */
static void child_loop(Port *ports, long long k_from, long long k_to, long long rows, long long k_base,
                       double t0, double h, const unsigned char *held, Shared *sh)
{
    long long k;
    int f, status = 0;
    struct timespec ts;
    signal(SIGINT, SIG_IGN);
    signal(SIGTERM, SIG_IGN);
    populate_private();                       /* no page faults in the loop (BLAS: one thread,
                                                 set by the parent before the fork) */
    sem_post(&sh->y_ready);                   /* ready: the parent starts the clock */
    for (k = k_from; k < k_to; ++k) {
        for (;;) {                              /* the command, or the parent's end */
            clock_gettime(CLOCK_REALTIME, &ts);
            ts.tv_sec += 1;
            if (sem_timedwait(&sh->u_ready, &ts) == 0) break;
            if (sh->quit || getppid() == 1) _exit(0);
        }
        if (sh->quit) _exit(0);
        f = port_step(ports, 1, k, k % rows, (k + 1) % rows, k_base, t0 + (double)k * h, h,
                      held[k - k_from], &status);
        if (f) {
            sh->which = 4 + f - 1;
            sh->status = status;
            sh->failed_k = k;
            sh->failed_k_set = 1;
            sem_post(&sh->y_ready);
            _exit(0);
        }
        sem_post(&sh->y_ready);
    }
    _exit(0);
}

/* Steps k_from .. k_to - 1 in real time (fastloop_steps' arguments, then the config, the
 * per-cycle records of k_to - k_from cycles: latency, controller time and end relative to the
 * deadline in ns, held (1: an overrun, the plant got the held command), and the report).
 * Returns as fastloop_steps; a stop leaves the steps done recorded (report->cycles). */
long long fastloop_realtime(Port *ports, int n_ports, long long k_from, long long k_to, long long rows,
                            long long k_base, double t0, double h, int *which, int *status,
                            const RtConfig *cfg, long long *latency_ns, long long *compute_ns,
                            long long *end_ns, unsigned char *held, RtReport *rep)
{
    CheckSignals check = (CheckSignals)dlsym(RTLD_DEFAULT, "PyErr_CheckSignals");
    struct sched_param prio, old_prio;
    int old_policy = sched_getscheduler(0);
    cpu_set_t old_cpus, cpus;
    Port local[2];
    Shared *sh = NULL;
    size_t sizes[2][3] = {{0}};
    void *shared_rows[2][3] = {{0}}, *orig_rows[2][3] = {{0}};
    pid_t child = -1;
    unsigned char *caller_held = held;
    long long k, T0, result = -1, posted = 0, received = 0;
    int i, f, n_cycles = (int)(k_to - k_from), separate = cfg->plant_process && n_ports == 2;

    int blas_before = blas_threads(1);
    memset(rep, 0, sizeof *rep);
    sched_getparam(0, &old_prio);
    sched_getaffinity(0, sizeof old_cpus, &old_cpus);
    if (cfg->lock_memory) {
        rep->lock_granted = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
        rep->lock_errno = rep->lock_granted ? 0 : errno;
    }
    if (cfg->cpu >= 0) {
        CPU_ZERO(&cpus);
        CPU_SET(cfg->cpu, &cpus);
        rep->pin_granted = sched_setaffinity(0, sizeof cpus, &cpus) == 0;
        rep->pin_errno = rep->pin_granted ? 0 : errno;
    }
    if (cfg->fifo_priority > 0) {
        prio.sched_priority = cfg->fifo_priority;
        rep->fifo_granted = sched_setscheduler(0, SCHED_FIFO, &prio) == 0;
        rep->fifo_errno = rep->fifo_granted ? 0 : errno;
    }
    memset(held, 0, (size_t)n_cycles);
    if (separate) {
        /* the exchange rows both processes see */
        for (i = 0; i < 2; ++i) {
            local[i] = ports[i];
            orig_rows[i][0] = ports[i].in_rows;
            orig_rows[i][1] = ports[i].out_rows;
            orig_rows[i][2] = ports[i].bout_rows;
            sizes[i][0] = (size_t)(rows * ports[i].n_in) * sizeof(double);
            sizes[i][1] = (size_t)(rows * ports[i].n_out) * sizeof(double);
            sizes[i][2] = (size_t)(rows * ports[i].n_bout) * sizeof(int);
            shared_rows[i][0] = share(ports[i].in_rows, sizes[i][0]);
            shared_rows[i][1] = share(ports[i].out_rows, sizes[i][1]);
            shared_rows[i][2] = share(ports[i].bout_rows, sizes[i][2]);
            local[i].in_rows = (double *)shared_rows[i][0];
            local[i].out_rows = (double *)shared_rows[i][1];
            local[i].bout_rows = (int *)shared_rows[i][2];
        }
        sh = (Shared *)share(NULL, sizeof(Shared));
        held = (unsigned char *)share(held, (size_t)n_cycles);
        if (!sh || !held || !local[0].in_rows || !local[1].out_rows) { *which = 0; *status = 3; return k_from; }
        memset(sh, 0, sizeof *sh);
        sem_init(&sh->u_ready, 1, 0);
        sem_init(&sh->y_ready, 1, 0);
        child = fork();
        if (child == 0) {
            if (cfg->cpu >= 0 || cfg->plant_cpu >= 0) {   /* plant_cpu, or another CPU */
                int other = cfg->plant_cpu, c;
                for (c = 0; c < CPU_SETSIZE && other < 0; ++c)
                    if (c != cfg->cpu && CPU_ISSET(c, &old_cpus)) other = c;
                if (other >= 0) {
                    CPU_ZERO(&cpus);
                    CPU_SET(other, &cpus);
                    sched_setaffinity(0, sizeof cpus, &cpus);
                }
            }
            child_loop(local, k_from, k_to, rows, k_base, t0, h, held, sh);
        }
        if (child < 0) { *which = 4; *status = 3; rep->child_failed = 2; return k_from; }
        populate_private();
        if (!wait_y(sh, child)) {               /* the child's ready */
            rep->child_failed = 2;
            *which = 5;
            *status = 4;
            result = k_from;
        }
        ports = local;
    }
    T0 = now_ns() + cfg->lead_ns;
    for (k = k_from; k < k_to && result < 0; ++k) {
        long long c = k - k_from, deadline = T0 + c * cfg->period_ns, wake, wake_y, done;
        double t = t0 + (double)k * h;
        long long row = k % rows, next = (k + 1) % rows;
        if (check && check() < 0) { rep->stopped = 1; break; }   /* a handler raised */
        if (*cfg->stop) { rep->stopped = 1; break; }
        sleep_until(deadline, cfg->busy_ns);
        wake = now_ns();
        latency_ns[c] = wake - deadline;
        if (separate && posted > received) {     /* y of this step: the plant's previous step */
            int got = wait_y(sh, child);
            if (got) received++;
            if (!got || sh->failed_k_set) {
                rep->child_failed = sh->failed_k_set ? 1 : 2;
                *which = sh->failed_k_set ? sh->which : 5;
                *status = sh->failed_k_set ? sh->status : 4;
                result = sh->failed_k_set ? sh->failed_k : k;
                break;
            }
        }
        wake_y = now_ns();
        f = n_ports > 0 ? port_step(ports, 0, k, row, next, k_base, t, h, 0, status) : 0;
        done = now_ns();
        compute_ns[c] = done - wake_y;
        if (f) { *which = f - 1; result = k; break; }
        if (done > deadline + cfg->period_ns) {  /* late: the plant keeps the last command */
            held[c] = 1;
            rep->overruns++;
        }
        if (separate) {
            sem_post(&sh->u_ready);
            posted++;
        } else
            for (i = 1; i < n_ports; ++i) {
                f = port_step(ports, i, k, row, next, k_base, t, h, held[c], status);
                if (f) { *which = 4 * i + f - 1; result = k; break; }
            }
        end_ns[c] = now_ns() - deadline;
        rep->cycles++;
        if (result >= 0) break;
    }
    if (separate) {
        while (result < 0 && posted > received) {   /* the plant's last steps */
            if (!wait_y(sh, child) || sh->failed_k_set) {
                rep->child_failed = sh->failed_k_set ? 1 : 2;
                *which = sh->failed_k_set ? sh->which : 5;
                *status = sh->failed_k_set ? sh->status : 4;
                result = sh->failed_k_set ? sh->failed_k : k_from + received;
                break;
            }
            received++;
        }
        sh->quit = 1;
        sem_post(&sh->u_ready);
        waitpid(child, NULL, 0);
        for (i = 0; i < 2; ++i) {               /* the rows back into the caller's buffers */
            memcpy(orig_rows[i][0], shared_rows[i][0], sizes[i][0]);
            memcpy(orig_rows[i][1], shared_rows[i][1], sizes[i][1]);
            if (sizes[i][2]) memcpy(orig_rows[i][2], shared_rows[i][2], sizes[i][2]);
            munmap(shared_rows[i][0], sizes[i][0] ? sizes[i][0] : 1);
            munmap(shared_rows[i][1], sizes[i][1] ? sizes[i][1] : 1);
            munmap(shared_rows[i][2], sizes[i][2] ? sizes[i][2] : 1);
        }
        memcpy(caller_held, held, (size_t)n_cycles);
        munmap(held, (size_t)n_cycles ? (size_t)n_cycles : 1);
        sem_destroy(&sh->u_ready);
        sem_destroy(&sh->y_ready);
        munmap(sh, sizeof(Shared));
    }
    if (cfg->fifo_priority > 0 && rep->fifo_granted) sched_setscheduler(0, old_policy, &old_prio);
    if (cfg->cpu >= 0 && rep->pin_granted) sched_setaffinity(0, sizeof old_cpus, &old_cpus);
    if (cfg->lock_memory && rep->lock_granted) munlockall();
    if (blas_before > 0) blas_threads(blas_before);
    return result;
}
#endif
