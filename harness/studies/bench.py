"""Benchmark: the co-simulation of the two FMUs against a pure-Python loop.

``multiscale-fmu bench`` runs the default closed loop (1-mm step,
multiscale, Gauss-Seidel, h = 200 us) for 1 s of simulated time, several
times, and prints the first (cold) and the best wall time of a whole run
(the harness extracts an FMU once per process, as importers do), microseconds per communication step,
the real-time factor (simulated time / wall time), the peak of Python
allocations during the run (tracemalloc) and the process's peak resident
memory, each next to a baseline: a plain-float Python loop of the same
sampled-data equations, run in the same process, with the gains read back
from the controller FMU's calculated parameters and the ZOH matrices from
scipy. The baseline's final state is compared with the FMUs' as a sanity
check. Figures are ratios against the baseline, so they travel between
machines better than absolute times.
"""

import resource
import shutil
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from ..runtime.fmu import Fmu
from ..runtime.fmu import model_description
from ..runtime.scenario import FLAVOURS, H, Scenario, fmu_paths, simulate

__all__ = ["bench", "baseline_loop"]


def _zoh(A, B, h):
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, B
    E = expm(M * h)
    return E[:2, :2].tolist(), E[:2, 2].tolist()


def baseline_loop(gains, A, B, r, n_steps, h=H):
    """Multiscale law and plant, Gauss-Seidel, as a plain-float loop; returns x(t_N)."""
    k_pos, k_vel, k_int, n_u = gains
    (a11, a12), (a21, a22) = _zoh(A, B, h)[0]
    b1, b2 = _zoh(A, B, h)[1]
    # feedforward: u_R = N_u r, and the first row of A x_R + B u_R = 0 gives v_R
    u_r = n_u * r
    v_r = -(A[0][0] * r + B[0] * u_r) / A[0][1]
    xp, vp, xm, vm, xi = 0.0, 0.0, 0.0, 0.0, 0.0
    for _ in range(n_steps):
        u = u_r + k_pos * (r - xp) + k_vel * (v_r - vp) - k_int * xi
        um = u_r + k_pos * (r - xm) + k_vel * (v_r - vm)
        xi += h * (xp - xm)
        xm, vm = a11 * xm + a12 * vm + b1 * um, a21 * xm + a22 * vm + b2 * um
        xp, vp = a11 * xp + a12 * vp + b1 * u, a21 * xp + a22 * vp + b2 * u
    return xp, vp


def baseline_rows_loop(rows, plant_rows, w_of_x, n_s, n_u, n_steps):
    """The sampled law ``[u; s+] = M [s; w]`` and the plant ``x+ = [Ad | Bd] [x; u]`` of any
    spec pair as a plain-float loop (Gauss-Seidel, h = Ts); returns x(t_N)."""
    from operator import mul

    s = [0.0] * n_s
    x = [0.0] * len(plant_rows)
    for _ in range(n_steps):
        out = [sum(map(mul, row, s + w_of_x(x))) for row in rows]
        u, s = out[:n_u], out[n_u:]
        z = x + u
        x = [sum(map(mul, row, z)) for row in plant_rows]
    return x


def _spec_baseline(paths, amplitude, h):
    """(loop, tracked row) of a spec pair's plain-float baseline, from the controller's gains."""
    from ...control.design import PIDesign
    from ...control.law import law_matrices
    from ...control.plant import zoh

    probe = Fmu(paths["controller"], "probe")
    try:
        probe.initialize(0.0)
        names = {v.name for v in probe.md.modelVariables}
        dims = lambda base: max(int(n[len(base) + 1:].split(",")[0].rstrip("]"))  # noqa: E731
                                for n in names if n.startswith(base + "["))
        n, r, p = dims("y"), dims("u"), dims("r")
        get = lambda key, a, b: np.array(probe.get([f"{key}[{i + 1},{j + 1}]" for i in range(a)  # noqa: E731
                                                    for j in range(b)])).reshape(a, b)
        A, B, Cp = get("A", n, n), get("B", n, r), get("Cp", p, n)
        design = PIDesign(K_C=get("K_C", r, n), K_I=get("K_I", r, p), P=None, N_x=get("N_x", n, p),
                          N_u=get("N_u", r, p), poles=None)
        Ts = probe.get(["Ts"])[0]
    finally:
        probe.close()
    As, Bs, Cu, Du = law_matrices(A, B, Cp, design, Ts, 1)
    rows = np.block([[Cu, Du], [As, Bs]]).tolist()
    Ad, Bd = zoh(A, B, h)
    plant_rows = np.hstack([Ad, Bd]).tolist()
    setpoint = [amplitude] + [0.0] * (p - 1)
    return (lambda steps: baseline_rows_loop(rows, plant_rows, lambda x: setpoint + x, n + p, r, steps),
            Cp[0])


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _peak_alloc(fn):
    """Peak of Python allocations during ``fn()`` (a separate, untimed run)."""
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def _scalar_design(controller):
    """The baseline's inputs, read back from the paper's controller FMU: its gains
    (K_pos, K_vel, K_int, N_u) and its model A (2 x 2), B (2)."""
    probe = Fmu(controller, "probe")
    try:
        probe.initialize(0.0)
        gains = probe.get(["K_pos", "K_vel", "K_int", "N_u"])
        m = probe.get(["a11", "a12", "a21", "a22", "b1", "b2"])
    finally:
        probe.close()
    return gains, [[m[0], m[1]], [m[2], m[3]]], [m[4], m[5]]


def bench(fmu_dir, duration=1.0, repeat=3, flavour="python", pair=None):
    """Run the benchmark and print its figures; returns them as a dict."""
    sc = Scenario(mode="multiscale", amplitude=1e-3, duration=duration, flavour=flavour, pair=pair)
    n = sc.n_steps
    paths = fmu_paths(fmu_dir, flavour, pair)
    if pair is None:
        gains, A, B = _scalar_design(paths["controller"])
        baseline_n = lambda steps: baseline_loop(gains, A, B, sc.amplitude, steps)  # noqa: E731
        tracked = np.array([1.0, 0.0])
    else:
        baseline_n, tracked = _spec_baseline(paths, sc.amplitude, sc.h)

    def cosim():
        return simulate(sc, fmu_dir)

    def baseline():
        return baseline_n(n)

    fmu_runs, base_runs = [], []
    for _ in range(repeat):            # side by side: a slow spell of the machine slows both
        fmu_runs.append(_timed(cosim))
        base_runs.append(_timed(baseline))
    cold_wall = fmu_runs[0][1]
    fmu_wall = min(w for _, w in fmu_runs)
    step_wall = min(r.step_wall_s for r, _ in fmu_runs)
    base_wall = min(w for _, w in base_runs)
    fmu_peak, base_peak = _peak_alloc(cosim), _peak_alloc(baseline)
    # the table ends at t_(n-1), reached by the baseline in n - 1 steps
    x_end = fmu_runs[-1][0]["loop.y"][-1]
    x_base = float(np.dot(tracked, baseline_n(n - 1)))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    f = {
        "steps": n,
        "fmu_cold_wall_s": cold_wall,
        "fmu_wall_s": fmu_wall,
        "fmu_realtime_factor": duration / fmu_wall,
        "fmu_step_us": step_wall / n * 1e6,
        "fmu_step_realtime_factor": duration / step_wall,
        "baseline_wall_s": base_wall,
        "baseline_step_us": base_wall / n * 1e6,
        "time_ratio_fmu_over_baseline": fmu_wall / base_wall,
        "step_time_ratio_fmu_over_baseline": step_wall / base_wall,
        "fmu_python_peak_kib": fmu_peak / 1024.0,
        "baseline_python_peak_kib": base_peak / 1024.0,
        "memory_ratio_fmu_over_baseline": fmu_peak / max(base_peak, 1),
        "process_peak_rss_mib": rss,
        "final_position_difference_m": abs(x_end - x_base),
    }
    print(f"benchmark ({flavour} FMUs{', pair ' + pair if pair else ''}): {duration:g} s of closed loop at {1 / H:g} Hz = {n} "
          f"communication steps, best of {repeat}, one core")
    print(f"  FMUs, first run (extract, import, instantiate, design, step, free)"
          f"  {cold_wall * 1e3:8.1f} ms   real-time factor {duration / cold_wall:6.1f}")
    print(f"  FMUs, whole run (instantiate, design, step, free; extracted once)"
          f"  {fmu_wall * 1e3:8.1f} ms   real-time factor {f['fmu_realtime_factor']:6.1f}")
    print(f"  FMUs, stepping loop only   {f['fmu_step_us']:7.2f} us/step"
          f"   {step_wall * 1e3:8.1f} ms   real-time factor {f['fmu_step_realtime_factor']:6.1f}")
    print(f"  pure-Python baseline       {f['baseline_step_us']:7.2f} us/step"
          f"   {base_wall * 1e3:8.1f} ms   real-time factor {duration / base_wall:6.1f}")
    print(f"  time ratio FMUs / baseline: whole run {f['time_ratio_fmu_over_baseline']:.1f}, "
          f"stepping {f['step_time_ratio_fmu_over_baseline']:.1f}")
    print(f"  peak Python allocations: FMUs {f['fmu_python_peak_kib']:.1f} KiB, baseline "
          f"{f['baseline_python_peak_kib']:.1f} KiB, ratio {f['memory_ratio_fmu_over_baseline']:.0f}")
    print(f"  process peak RSS {rss:.1f} MiB")
    print(f"  final tracked output, FMUs vs baseline: |difference| {f['final_position_difference_m']:.3g}")
    return f


def bench_sweep(fmu_dir, runs=None, flavour="native", duration=0.3, seconds=4.0):
    """A sweep's cost per run on this machine, fresh against reused instances, measured in one
    process: one run alone (instantiated for itself, and in a worker's
    :class:`~.runtime.session.Session`, reset and reused), its stepping; runs/s on Dask with 1
    and 2 workers (sessions) and with 2 workers of fresh runs (``sweep --fresh``), and the
    workers' memory before and after. ``runs``: default, as many as take about ``seconds`` on
    one worker (at least 96). Prints the figures; returns them."""
    import os

    import psutil
    from dask.distributed import Client

    from ..runtime.session import Session
    from .sweep import batches, grid_runs, local_cluster, run_batch, run_one

    def specs_of(count):
        return grid_runs(dict(amplitude=1e-3, duration=duration, flavour=flavour), ["multiscale"],
                         {"plant.a21": [f"x{1 + 1e-5 * i}" for i in range(count)]},
                         {"plant.a21": 5477.53})

    probe = specs_of(9)
    fresh, kept = [], []
    sc = Scenario(mode="multiscale", duration=duration, flavour=flavour)
    with Session() as session:
        run_one(probe[0], fmu_dir)                     # warm: extraction, imports
        run_one(probe[0], fmu_dir, session)
        for spec in probe[1:]:                         # interleaved: a slow spell slows both
            fresh.append(run_one(spec, fmu_dir)["wall_s"])
            kept.append(run_one(spec, fmu_dir, session)["wall_s"])
        # the signals drawn and the steps (the C loop's description of the ports is kept)
        stepping = min(simulate(sc, fmu_dir, session=session).step_wall_s for _ in range(5))
    fresh, kept = min(fresh), min(kept)
    runs = runs or int(min(5000, max(96, seconds / kept)))
    specs = specs_of(runs)
    figures = {"runs": runs, "flavour": flavour, "duration_s": duration, "fresh_run_wall_s": fresh,
               "run_wall_s": kept, "stepping_s": stepping, "overhead_s": kept - stepping,
               "fresh_overhead_s": fresh - stepping}
    rss = lambda: psutil.Process(os.getpid()).memory_info().rss  # noqa: E731
    for workers, fresh_runs in ((1, False), (2, False), (2, True)):
        name = f"{workers}" + ("_fresh" if fresh_runs else "")
        with local_cluster(workers) as cluster, Client(cluster) as client:
            client.gather(client.map(run_batch, [specs[:2]] * workers, fmu_dir=str(fmu_dir),
                                     fresh=fresh_runs, pure=False))
            before = sum(client.run(rss).values())
            t0 = time.perf_counter()
            client.gather(client.map(run_batch, batches(specs, workers), fmu_dir=str(fmu_dir),
                                     fresh=fresh_runs, pure=False))
            wall = time.perf_counter() - t0
            after = sum(client.run(rss).values())
        figures[f"runs_per_s_{name}"] = runs / wall
        figures[f"worker_rss_mib_before_{name}"] = before / 2 ** 20
        figures[f"worker_rss_mib_after_{name}"] = after / 2 ** 20
    figures["speedup"] = figures["runs_per_s_2"] / figures["runs_per_s_1"]
    figures["reuse_speedup"] = figures["runs_per_s_2"] / figures["runs_per_s_2_fresh"]
    print(f"sweep benchmark ({flavour} FMUs): {runs} runs of {duration:g} s, multiscale, on Dask")
    print(f"  one run alone: fresh instances {fresh * 1e3:.2f} ms, reused (reset) {kept * 1e3:.2f} ms "
          f"({fresh / kept:.2f}x); stepping {stepping * 1e3:.2f} ms, the rest (instantiate or "
          f"reset, initialize, signals, record, metrics) {(fresh - stepping) * 1e3:.2f} ms fresh, "
          f"{(kept - stepping) * 1e3:.2f} ms reused")
    for name, label in (("1", "1 worker "), ("2", "2 workers"), ("2_fresh", "2 workers, --fresh")):
        print(f"  {label}: {figures[f'runs_per_s_{name}']:6.1f} runs/s, workers' memory "
              f"{figures[f'worker_rss_mib_before_{name}']:.0f} MiB before, "
              f"{figures[f'worker_rss_mib_after_{name}']:.0f} MiB after")
    print(f"  speed-up 2 workers / 1: {figures['speedup']:.2f}x (machine: {os.cpu_count()} cores); "
          f"reused / fresh instances, 2 workers: {figures['reuse_speedup']:.2f}x")
    return figures


def _best(fn, repeat):
    return min(_timed(fn)[1] for _ in range(repeat))


def _fmi3_rows(fmu_dir, flavour, duration, repeat, n):
    """The FMI 3.0 pair's rows: the harness with the controller's clock ticked by Event Mode
    and by Scheduled Execution (the Python loop), and the FMI 3.0 C host in each way."""
    from ..hosts import fmi3_host

    paths = fmu_paths(fmu_dir, flavour)
    md = model_description(paths["controller"])
    if not any(v.type == "Clock" and v.causality == "input" for v in md.modelVariables):
        return []
    rows, record = [], None
    for drive in ("event", "scheduled"):
        run = Scenario(mode="multiscale", amplitude=1e-3, duration=duration, flavour=flavour,
                       drive=drive)
        record = simulate(run, fmu_dir)
        whole, step = [], []
        for _ in range(repeat):
            result, wall = _timed(lambda: simulate(run, fmu_dir))
            whole.append(wall)
            step.append(result.step_wall_s)
        rows.append((f"{flavour} FMUs (FMI 3.0, {drive}), fmpy harness", min(step) / n, min(whole),
                     flavour))
    if fmi3_host.missing("x86_64-linux"):
        return rows
    inputs = {("controller", "r"): record["controller.r"]}
    inputs.update({("plant", name): np.zeros(n) for name in ("d", "n_pos", "n_vel")})
    start = {("controller", "mode"): 1, ("controller", "q_int"): 1e12}
    for drive in ("cs", "event", "scheduled"):
        best = None
        for _ in range(repeat):
            host = fmi3_host.run_host(paths["controller"], paths["plant"], inputs, n - 1, h=H,
                                      start=start, drive=drive)
            if best is None or host.stepping_s < best[0]:
                best = (host.stepping_s, host.proc.wall_s)
        rows.append((f"{flavour} FMUs (FMI 3.0, {drive}), C host", best[0] / n, best[1], flavour))
    return rows


def _ecos_rows(fmu_dir, flavours, duration, repeat, n, amplitude, notes):
    """Ecos's rows: its API (parallel stepping, in this process) and its CLI on the pair's SSP
    archive, parallel and --noParallel, over 10 times the duration (its progress report has ms
    steps); none, with a note saying why, where Ecos is missing."""
    from ..hosts import ecos

    why = ecos.missing()
    if why:
        notes.append(f"no Ecos rows: {why}")
        return []
    rows = []
    for flavour in flavours:
        best = min(ecos.api_stepping(fmu_dir, flavour, n, r=amplitude)[:2] for _ in range(repeat))
        rows.append((f"{flavour} FMUs, Ecos API (parallel)", best[0] / n, best[1], flavour))
    for flavour in flavours:
        ssp = Path(fmu_dir) / f"MultiscaleLoop{FLAVOURS[flavour]}.ssp"
        if not ssp.is_file():
            notes.append(f"no Ecos CLI row of the {flavour} FMUs: no {ssp.name} (build writes it)")
            continue
        for parallel in (True, False):
            best = min(ecos.cli_stepping(ssp, 10 * duration, parallel=parallel) for _ in range(repeat))
            what = "parallel" if parallel else "--noParallel"
            rows.append((f"{flavour} FMUs, Ecos CLI ({what}), {10 * duration:g} s", best[0],
                         best[1] / 10, flavour))
    notes.append("Ecos: Jacobi, the two models of a step in two threads unless --noParallel; its "
                 "CLI's us/step from its own progress report, its whole run per 1/10 of the run")
    return rows


def _present(fmu_dir, flavour):
    try:
        fmu_paths(fmu_dir, flavour)
    except FileNotFoundError:
        return False
    return True


def bench_hosts(fmu_dir, duration=1.0, repeat=3):
    """Every figure of the loop in one run: the plain-Python baseline, both flavours in the
    fmpy harness, in the C host (fixed steps, and steps t(k+1) - t(k) that differ in their
    last bits, also over a 10 times longer run) and in libcosim, where each is available.
    Prints a table (us per step, whole run, real-time factor, ratios); returns the rows."""
    import importlib.util
    import os

    from ..hosts.chost import run_host

    sc = Scenario(mode="multiscale", amplitude=1e-3, duration=duration)
    n = sc.n_steps
    flavours = [f for f in ("python", "native") if _present(fmu_dir, f)]
    if not flavours:
        fmu_paths(fmu_dir, "python")                 # raises MissingFmuError, naming the build
    gains, A, B = _scalar_design(fmu_paths(fmu_dir, flavours[0])["controller"])
    baseline = lambda: baseline_loop(gains, A, B, sc.amplitude, n)  # noqa: E731
    # the baseline is timed before the rows and beside each harness run (one baseline run
    # before each), its best taken: a slow spell of the machine then slows both alike
    base_walls = [_best(baseline, repeat)]
    rows = []
    harness = {}
    # the C host and libcosim import FMI 2.0 FMUs: an FMI 3.0 folder gets the harness's rows
    fmi2 = [f for f in flavours
            if model_description(fmu_paths(fmu_dir, f)["controller"]).fmiVersion == "2.0"]
    for flavour in flavours:
        run = Scenario(mode="multiscale", amplitude=1e-3, duration=duration, flavour=flavour)
        simulate(run, fmu_dir)                                    # extracted, imported
        whole, step = [], []
        for _ in range(repeat):
            base_walls.append(_timed(baseline)[1])
            result, wall = _timed(lambda: simulate(run, fmu_dir))
            whole.append(wall)
            step.append(result.step_wall_s)
        harness[flavour] = min(step) / n
        rows.append((f"{flavour} FMUs, fmpy harness", min(step) / n, min(whole), flavour))
    fmi3 = [f for f in flavours if f not in fmi2]
    for flavour in fmi3:                 # FMI 3.0: the clock ticked each way, harness and C host
        rows += _fmi3_rows(fmu_dir, flavour, duration, repeat, n)
    if shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc"):
        for flavour in fmi2:
            for steps, k in (("fixed", 1), ("diff", 1), ("diff", 10)):
                best = None
                for _ in range(repeat):
                    proc, _, stepping = run_host(fmu_dir, flavour, n=k * n, every=0, steps=steps)
                    if proc.returncode != 0:
                        raise RuntimeError(f"C host: {proc.stderr.strip()[-300:]}")
                    if best is None or stepping < best[0]:
                        best = (stepping, proc.wall_s)
                what = "h fixed" if steps == "fixed" else "h = t(k+1) - t(k)"
                rows.append((f"{flavour} FMUs, C host, {what}, {k * duration:g} s", best[0] / (k * n),
                             best[1] / k, flavour))
    if importlib.util.find_spec("libcosimpy") is not None:
        from ..hosts.libcosim import NS, libcosim_execution

        for flavour in fmi2:
            best = None
            for _ in range(repeat):
                t0 = time.perf_counter()
                ex, _ = libcosim_execution(fmu_dir, flavour=flavour)
                t1 = time.perf_counter()
                ex.simulate_until(target_time=int(round(n * sc.h * NS)))
                t2 = time.perf_counter()
                if best is None or t2 - t1 < best[0]:
                    best = (t2 - t1, t2 - t0)
            rows.append((f"{flavour} FMUs, libcosim (Jacobi)", best[0] / n, best[1], flavour))
    notes = []
    rows += _ecos_rows(fmu_dir, fmi2, duration, repeat, n, sc.amplitude, notes)
    base = min(base_walls)
    rows.insert(0, ("plain Python loop (baseline)", base / n, base, None))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"benchmark: {duration:g} s of closed loop at {1 / H:g} Hz = {n} communication steps, "
          f"best of {repeat}; machine: {os.cpu_count()} cores, load average {load:.2f} at the end")
    head = (f"  {'':48s}{'us/step':>9s}{'whole run':>12s}{'RTF':>8s}{'x baseline':>12s}"
            f"{'x harness':>11s}")
    print(head)
    for label, per_step, whole, flavour in rows:
        ratio_h = (f"{per_step / harness[flavour]:11.2f}" if flavour in harness
                   and "harness" not in label else f"{'':11s}")
        print(f"  {label:48s}{per_step * 1e6:9.2f}{whole * 1e3:10.1f}ms{duration / whole:8.1f}"
              f"{per_step / (base / n):12.1f}{ratio_h}")
    if len(fmi2) < len(flavours):
        print(f"  (FMI 3.0 FMUs ({', '.join(sorted(set(flavours) - set(fmi2)))}): the FMI 2.0 C host and "
              "libcosim have no rows; the FMI 3.0 C host writes every step's outputs to its CSV, "
              "which its us/step includes; event and scheduled step in the harness's Python loop)")
    print("  (us/step: the stepping loop only; whole run: load or instantiate, initialize, step, "
          "free; C host: the whole process; x harness: us/step over the same flavour's in the "
          "fmpy harness)")
    for note in notes:
        print(f"  ({note})")
    return [dict(label=label, step_us=per_step * 1e6, whole_s=whole) for label, per_step, whole, _ in rows]
