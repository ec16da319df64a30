"""The native FMI 3.0 FMUs in a plain C importer (harness/hosts/fmi3_host.c) on three
platforms: x86_64-linux natively, x86_64-windows under wine (the FMUs' x86_64-windows DLLs)
and aarch64-linux under qemu-aarch64 (their aarch64-linux libraries). The same closed loop
(a 1-mm setpoint step, a load step, seeded measurement noise) as the harness runs through
fmpy gives the same rows: bit for bit on x86_64-linux (asserted), to 1e-12 of each column's
scale on the others (asserted; measured: bit for bit too, as every binary is compiled with
-ffp-contract=off: with aarch64 gcc's default contraction the columns differ in their last
bits).

The controller's input Clock ``sample`` is ticked in each of FMI 3.0's three ways (the
harness's drives): ``cs`` plain co-simulation, ``event`` co-simulation with Event Mode,
``scheduled`` Scheduled Execution; each host run equals the harness's run with the same drive.
A tick the host omits (its plan's ``skip``) is refused by the FMU: one line naming the call.

Needs gcc; the win64 run Debian's gcc-mingw-w64-x86-64 and wine64, the aarch64 run
gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user (``.ci/run`` installs them);
without them those tests skip and say why.
"""

import dataclasses
import shutil
import zipfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from multiscale_fmu.build import build, cross
from multiscale_fmu.harness.hosts.fmi3_host import HostError, missing, run_host, wine_prefix
from multiscale_fmu.harness.runtime import signals as sig
from multiscale_fmu.harness.runtime.scenario import MODES, Scenario, simulate

PLATFORMS = ("x86_64-linux", "x86_64-windows", "aarch64-linux")
DRIVES = ("cs", "event", "scheduled")
IDS = {"controller": "MultiscaleControllerNative", "plant": "MaglevPlantNative"}
#: The closed loop: 1 mm at t = 0, a 0.5 N load step at 0.15 s, noise on both measurements.
SCENARIO = Scenario(flavour="native", amplitude=1e-3, duration=0.3, loads=[(0.15, 0.5)],
                    noise_pos=2e-8, noise_vel=1e-5, seed=11)

pytestmark = [pytest.mark.fmu, pytest.mark.toolchain,
              pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")]


def needs(platform):
    why = missing(platform)
    if why:
        pytest.skip(f"the {platform} host {why}")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The native pair as FMI 3.0 FMUs with every binary the installed compilers make."""
    out = tmp_path_factory.mktemp("fmi3_pair")
    build(out, python=False, fmi_version="3.0")
    return {role: out / f"{ident}.fmu" for role, ident in IDS.items()}


@pytest.fixture(scope="module")
def loop(pair):
    """The harness's runs of SCENARIO ({drive: result}), and the host's inputs and start
    values for it."""
    sc = SCENARIO
    results = {drive: simulate(dataclasses.replace(sc, drive=drive), pair["controller"].parent)
               for drive in DRIVES}
    result = results["cs"]
    n = sc.n_steps
    # the inputs the harness set before each step (its record's row k), and its start values:
    # the controller's mode and q_int, the plant's noise n(t_0) (the inputs: n(t_(k+1)))
    inputs = {tuple(c.split(".")): result[c] for c in ("controller.r", "plant.d", "plant.n_pos",
                                                        "plant.n_vel")}
    noise = {name: sig.WhiteSource(sigma, sc.seed, channel=j).take(n + 1)
             for j, (name, sigma) in enumerate((("n_pos", sc.noise_pos), ("n_vel", sc.noise_vel)))}
    for name, samples in noise.items():
        assert np.array_equal(inputs[("plant", name)], samples[1:])
    start = {("controller", "mode"): MODES[sc.mode], ("controller", "q_int"): sc.q_int,
             ("plant", "n_pos"): noise["n_pos"][0], ("plant", "n_vel"): noise["n_vel"][0]}
    assert np.max(inputs[("plant", "d")]) == 0.5 and np.min(inputs[("plant", "d")]) == 0.0
    return results, inputs, start, n


@pytest.fixture(scope="module")
def wine(tmp_path_factory):
    needs("x86_64-windows")
    with wine_prefix(tmp_path_factory.mktemp("wine3")) as env:
        yield env


def run_on(platform, pair, request, *args, **kwargs):
    needs(platform)
    env = request.getfixturevalue("wine") if platform == "x86_64-windows" else None
    return run_host(pair["controller"], pair["plant"], *args, platform=platform, env=env, **kwargs)


def test_the_fmi3_fmus_carry_a_binary_per_platform_and_validate(pair):
    for role, fmu in pair.items():
        ident = IDS[role]
        assert validate_fmu(str(fmu)) == []
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            assert f"binaries/x86_64-linux/{ident}.so" in names
            if cross.available("aarch64-linux"):
                elf = z.read(f"binaries/aarch64-linux/{ident}.so")
                # ELF, 64-bit, little endian; e_machine 183: EM_AARCH64
                assert elf[:6] == b"\x7fELF\x02\x01" and int.from_bytes(elf[18:20], "little") == 183
            else:
                assert not any(n.startswith("binaries/aarch64-linux/") for n in names)


@pytest.mark.parametrize("platform", PLATFORMS)
@pytest.mark.parametrize("drive", DRIVES)
def test_the_host_runs_the_closed_loop_as_the_harness_does(pair, loop, platform, drive, request):
    results, inputs, start, n = loop
    result = results[drive]
    run = run_on(platform, pair, request, inputs, n, SCENARIO.h, start, drive=drive)
    assert run.proc.stderr.splitlines()[-1].startswith(f"host: {n} steps in ")
    assert len(run["time"]) == n + 1              # after initialization, then after each step
    compared = 0
    for column, values in run.columns.items():
        if column not in result.columns:
            continue
        ours, theirs = values[:n], result[column]     # the harness's rows 0..n-1
        scale = max(np.max(np.abs(theirs)), 1e-300)
        assert np.max(np.abs(ours - theirs)) <= 1e-12 * scale, column
        if platform == "x86_64-linux":
            assert np.array_equal(ours, theirs), column
        compared += 1
    assert compared == 10                  # time, u, xm_pos, xm_vel, xi, y_*, x_*, at_stop
    # the load step moved the stage, and the noise reached the measurement
    x = run["plant.x_pos"]
    assert abs(x[int(0.15 / SCENARIO.h) - 1] - 1e-3) < 2e-5
    assert np.any(run["plant.y_pos"] != x)


@pytest.mark.parametrize("platform", PLATFORMS)
def test_a_refused_parameter_is_one_line_with_the_call_and_the_reason(pair, loop, platform,
                                                                      request):
    _, inputs, start, _ = loop
    with pytest.raises(HostError) as caught:
        run_on(platform, pair, request, inputs, 10, SCENARIO.h, {**start, ("controller", "q_int"): -1.0})
    assert caught.value.proc.returncode == 1
    assert caught.value.proc.stderr == (
        "host: controller: fmi3ExitInitializationMode failed with status 3 at t = 0 (step 0): "
        "controller: invalid parameter: q_int: an LQ state weight must be >= 0 (and at most "
        "1e+30), got -1\n")


@pytest.mark.parametrize("platform", PLATFORMS)
def test_a_failed_step_names_the_step_and_the_reason(pair, loop, platform, request):
    _, inputs, start, _ = loop
    bad = dict(inputs)
    bad[("controller", "r")] = np.where(np.arange(20) == 5, np.nan, 1e-3)
    with pytest.raises(HostError) as caught:
        run_on(platform, pair, request, bad, 20, SCENARIO.h, start)
    assert caught.value.proc.returncode == 1
    assert caught.value.line == ("host: controller: fmi3DoStep failed with status 3 at t = 0.001 "
                                 "(step 5): controller: fmi3DoStep: inputs must be finite, "
                                 "got r = nan")
    assert len(caught.value.proc.stderr.splitlines()) == 1


MISSED = {
    # the doStep from t_5 passes the tick at t_5, which was not activated
    "event": "host: controller: fmi3DoStep failed with status 3 at t = 0.001 (step 5): controller: "
             "fmi3DoStep: the step from 0.001 by 0.00020000000000000001 passes the tick of sample at "
             "0.001, which was not activated (eventModeUsed = true: the importer activates the "
             "input Clock sample with fmi3SetClock in Event Mode at each tick t0 + k Ts)",
    # the next activation, at t_6, is refused: the tick at t_5 is missing
    "scheduled": "host: controller: fmi3ActivateModelPartition failed with status 3 at t = "
                 "0.0012000000000000001 (step 6): controller: fmi3ActivateModelPartition: the tick "
                 "of sample at 0.001 was not activated (activationTime = 0.0012000000000000001): the "
                 "importer activates every tick t0 + k Ts, t0 = 0, Ts = 0.00020000000000000001",
}


@pytest.mark.parametrize("platform", PLATFORMS)
@pytest.mark.parametrize("drive", sorted(MISSED))
def test_a_missed_tick_is_one_line_with_the_call_and_the_reason(pair, loop, platform, drive,
                                                                request):
    _, inputs, start, _ = loop
    with pytest.raises(HostError) as caught:
        run_on(platform, pair, request, inputs, 20, SCENARIO.h, start, drive=drive, skip=5)
    assert caught.value.proc.returncode == 1
    assert caught.value.proc.stderr == MISSED[drive] + "\n"


@pytest.mark.parametrize("drive", ("event", "scheduled"))
def test_a_step_other_than_the_clock_interval_is_refused_before_the_run(pair, loop, drive, request):
    _, inputs, start, _ = loop
    with pytest.raises(HostError) as caught:
        run_on("x86_64-linux", pair, request, inputs, 10, 2 * SCENARIO.h, start, drive=drive)
    assert caught.value.proc.returncode == 2
    assert caught.value.proc.stderr == (
        "host: controller: the Clock's interval is 0.00020000000000000001 (qualifier 2), the step "
        "0.00040000000000000002: this host ticks it at every communication point\n")
