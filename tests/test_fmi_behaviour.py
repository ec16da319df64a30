"""FMI behaviour an importer relies on: FMU state, serialization, reset, variable step size."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.fmu import Fmu
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu
H = 2e-4

DRIVER = textwrap.dedent('''
    def drive(c, p, k_from, k_to, h=2e-4):
        """Gauss-Seidel steps by name, with a setpoint change at k = 100."""
        out = []
        for k in range(k_from, k_to):
            t = k * h
            y = p.get(["y_pos", "y_vel"])
            c.set("r", 1e-3 if k < 100 else 0.4e-3)
            c.set("y_pos", y[0])
            c.set("y_vel", y[1])
            c.do_step(t, h)
            p.set("u", c.get(["u"])[0])
            p.do_step(t, h)
            out.append(c.get(["u", "xm_pos", "xm_vel", "xi"]) + p.get(["x_pos", "x_vel"]))
        return out
''')
exec(DRIVER)                  # defines drive(), also sent to the fresh processes below
drive = globals()["drive"]

FLAVOURS = {"python": "", "native": "Native"}


def pair(fmu_dir, mode, flavour="python"):
    c = Fmu(fmu_dir / f"MultiscaleController{FLAVOURS[flavour]}.fmu", f"c{mode}", {"mode": mode})
    p = Fmu(fmu_dir / f"MaglevPlant{FLAVOURS[flavour]}.fmu", f"p{mode}")
    c.initialize(0.0)
    p.initialize(0.0)
    return c, p


@pytest.mark.parametrize("flavour", ["python", "native"])
@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_restored_state_replays_bit_identically(fmu_dir, mode, flavour):
    """Save at t1 (mid-transient, mode 2 on its tracking gains, mode 3 frozen), restore, replay."""
    c, p = pair(fmu_dir, mode, flavour)
    try:
        drive(c, p, 0, 120)
        sc, sp = c.get_state(), p.get_state()
        first = drive(c, p, 120, 400)
        c.set_state(sc)
        p.set_state(sp)
        again = drive(c, p, 120, 400)
        assert again == first                      # bit-identical, every output, every step
        c.free_state(sc)
        p.free_state(sp)
    finally:
        c.close()
        p.close()


SERIALIZED = textwrap.dedent('''
    import json, sys
    from multiscale_fmu.harness.runtime.fmu import Fmu
    DRIVER
    fmus, mode, task, path, suffix = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
    c = Fmu(f"{fmus}/MultiscaleController{suffix}.fmu", "c", {"mode": mode})
    p = Fmu(f"{fmus}/MaglevPlant{suffix}.fmu", "p")
    c.initialize(0.0)
    p.initialize(0.0)
    if task == "save":
        drive(c, p, 0, 120)
        blobs = [f.serialize_state(f.get_state()).hex() for f in (c, p)]
        rest = drive(c, p, 120, 300)
        json.dump({"blobs": blobs, "rest": rest}, open(path, "w"))
    else:
        saved = json.load(open(path))
        for f, blob in zip((c, p), saved["blobs"]):
            f.set_state(f.deserialize_state(bytes.fromhex(blob)))
        print(json.dumps(drive(c, p, 120, 300)))
    c.close()
    p.close()
''').replace("DRIVER", DRIVER)


@pytest.mark.parametrize("flavour", ["python", "native"])
@pytest.mark.parametrize("mode", [1, 2])
def test_serialized_state_restores_in_a_fresh_process(fmu_dir, tmp_path, mode, flavour):
    saved = tmp_path / "state.json"
    for task in ("save", "load"):
        proc = subprocess.run([sys.executable, "-c", SERIALIZED, str(fmu_dir), str(mode), task,
                               str(saved), FLAVOURS[flavour]], capture_output=True, text=True,
                              cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-1500:]
    assert json.loads(proc.stdout) == json.loads(saved.read_text())["rest"]


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_a_foreign_state_is_refused_with_fmi2error(fmu_dir, flavour):
    from multiscale_fmu.harness.runtime.fmu import FmuError
    c, p = pair(fmu_dir, 1, flavour)
    try:
        blob = p.serialize_state(p.get_state())          # a plant's state into a controller
        with pytest.raises(FmuError, match="not a (valid |serialized )?state of this FMU|a state of another FMU") as info:
            c.set_state(c.deserialize_state(blob))
        assert info.value.status == 3
    finally:
        c.close()
        p.close()


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_reset_returns_to_the_freshly_instantiated_state(fmu_dir, flavour):
    c, p = pair(fmu_dir, 1, flavour)
    try:
        fresh = drive(c, p, 0, 200)
        for f in (c, p):
            f.reset()
            f.reinitialize(0.0)
        assert drive(c, p, 0, 200) == fresh
    finally:
        c.close()
        p.close()


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_controller_samples_only_at_its_instants_in_the_fmu(fmu_dir, flavour):
    """Gauss-Seidel at h = Ts/4 gives the samples of h = Ts (plant exact, controller at Ts)."""
    coarse = simulate(Scenario(mode="conventional", duration=0.1, flavour=flavour), fmu_dir)
    fine = simulate(Scenario(mode="conventional", duration=0.1, h=H / 4, flavour=flavour), fmu_dir)
    for key in ("plant.x_pos", "plant.x_vel", "controller.xi", "controller.u"):
        a, b = fine[key][::4], coarse[key]
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), key
    # the command is held between samples
    u = fine["controller.u"][1:]
    assert np.all(u[0::4] == u[1::4]) and np.all(u[1::4] == u[2::4])


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_a_fixed_parameter_cannot_change_after_initialization(fmu_dir, flavour):
    """Refused with fmi2Error; the instance is then in the error state (FMI 2.0): it still
    answers getters, refuses fmi2DoStep naming the state, and a saved state or fmi2Reset
    brings it back."""
    from multiscale_fmu.harness.runtime.fmu import FmuError
    c, p = pair(fmu_dir, 1, flavour)
    try:
        saved = p.get_state()
        with pytest.raises(FmuError, match="a21 is a fixed parameter") as info:
            p.set("a21", 1.0)
        assert info.value.status == 3
        with pytest.raises(FmuError, match="fixed parameter"):
            c.set("mode", 0)
        assert p.get(["a21"])[0] == 5477.53 and c.get(["mode"])[0] == 1
        with pytest.raises(FmuError, match="fmi2DoStep: not allowed in state error .*fixed parameter"):
            p.do_step(0.0, H)
        p.set_state(saved)                       # back in stepComplete
        p.free_state(saved)
        c.reset()                                # back in instantiated
        c.reinitialize(0.0, {"r": 1e-3})
        drive(c, p, 0, 10)                       # the instances carry on
    finally:
        c.close()
        p.close()


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_a_wrong_value_reference_is_an_error_not_a_crash(fmu_dir, flavour):
    from fmpy.fmi1 import FMICallException
    c, p = pair(fmu_dir, 1, flavour)
    try:
        mode_vr = c.vr("mode")                     # an Integer asked for as a Real
        with pytest.raises(FMICallException) as info:
            c._slave.getReal([mode_vr])
        assert info.value.status == 3
        with pytest.raises(FMICallException) as info:
            c._slave.getInteger([c.vr("u")])
        assert info.value.status == 3
        assert any("not the value reference of an Integer" in m for _, _, m in c.messages)
        c.reset()
        c.reinitialize(0.0, {"r": 1e-3})
        drive(c, p, 0, 5)
    finally:
        c.close()
        p.close()


def test_fmus_of_different_builds_do_not_share_a_process(fmu_dir, tmp_path):
    """One interpreter holds one copy of a module: in the harness's process (multiscale_fmu of
    the checkout loaded), an FMU whose copy of multiscale_fmu differs from it (a stale build,
    another release) is refused at fmi2Instantiate (NULL, with the file and the way out in
    the message) instead of running code it does not carry; a copy of the same build
    extracted elsewhere runs."""
    import shutil
    import zipfile

    same, other = tmp_path / "same.fmu", tmp_path / "other.fmu"
    shutil.copy(fmu_dir / "MaglevPlant.fmu", same)
    with zipfile.ZipFile(fmu_dir / "MaglevPlant.fmu") as src, zipfile.ZipFile(other, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "resources/multiscale_fmu/control/plant.py":
                data += b"\\n# another build\\n"
            dst.writestr(item, data)
    script = textwrap.dedent(f"""
        from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError
        first = Fmu({str(fmu_dir / "MaglevPlant.fmu")!r}, "first"); first.initialize(0.0)
        twin = Fmu({str(same)!r}, "twin"); twin.initialize(0.0); twin.do_step(0.0, 2e-4)
        try:
            Fmu({str(other)!r}, "other").initialize(0.0)
            print("ACCEPTED")
        except FmuError as exc:
            print("REFUSED", exc)
        first.do_step(0.0, 2e-4)
        print("FIRST STILL RUNS")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "REFUSED" in out and "ACCEPTED" not in out, out
    assert "this FMU's multiscale_fmu/control/plant.py differs from it" in out, out
    # one line, pythonfmu's "Fatal py exception encountered: [where]" wrapping left out by the shim
    refused = next(line for line in out.splitlines() if line.startswith("REFUSED"))
    assert "fmi2Instantiate returned NULL: ImportError: this process already runs" in refused, out
    assert "run this one in a process of its own" in out and "FIRST STILL RUNS" in out, out
