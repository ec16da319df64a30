"""Any LTI plant from a spec file: checked loading, both flavours built with structured names,
the paper's claims on the shipped six-axis and flexible-mode specs, flavours equal."""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import control as ct
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from conftest import ROOT, SPECS
from multiscale_fmu.harness.studies.pair_claims import pair_claims
from multiscale_fmu.harness.runtime.fmu import Fmu
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate
from multiscale_fmu.interface import Interface, SpecError, load_spec

PAIRS = ("MaglevX", "SixAxis", "FlexibleAxis")


def spec(**changes):
    raw = json.loads((SPECS / "maglev_x.json").read_text())
    raw.update(changes)
    return {k: v for k, v in raw.items() if v is not None}


@pytest.mark.parametrize("changes, match", [
    (dict(name="3axis"), "name: must be an identifier"),
    (dict(A=[[1.0, 2.0, 3.0]]), "A: must be square"),
    (dict(B=[[1.0]]), "B: must have 2 rows"),
    (dict(Cp=[[1.0, 0.0], [0.0, 1.0]]), "Cp: 2 tracked outputs need 1 to 1"),
    (dict(Q=[1.0, 2.0]), r"Q: expected shape \(3, 3\) or a diagonal of 3"),
    (dict(R=[[float("nan")]]), "R: contains a non-finite number"),
    (dict(Ts=0), "Ts: must be > 0"),
    (dict(Ts="fast"), "Ts: must be a finite number"),
    (dict(state_units=["m", "furlong"]), "state_units: unknown unit 'furlong'"),
    (dict(colour="red"), "unknown key"),
    (dict(A=None), "missing key 'A'"),
])
def test_a_bad_spec_is_refused_naming_the_key(changes, match):
    with pytest.raises(SpecError, match=match):
        load_spec(spec(**changes))


@pytest.mark.parametrize("command", [["build_fmu.py"], ["-m", "multiscale_fmu", "build"]])
def test_build_refuses_a_bad_spec_file_in_one_line_naming_the_option(tmp_path, command):
    """build_fmu.py and multiscale-fmu build are one command: exit 2, one line naming --spec."""
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(spec(B=[[1.0]])))
    if command[0] == "build_fmu.py":
        command = [str(ROOT / "build_fmu.py")]
    proc = subprocess.run([sys.executable, *command, "--spec", str(bad), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "B: must have 2 rows" in proc.stderr
    assert ": argument --spec: " in proc.stderr
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_the_interface_follows_the_structured_naming_convention():
    s = load_spec(SPECS / "six_axis.json")
    c, p = Interface.controller(s), Interface.plant(s)
    names = [v.name for v in c.variables]
    n, r, q = 12, 6, 6
    assert len(names) == len(set(names))
    assert names[:q] == [f"r[{i}]" for i in range(1, q + 1)]
    assert len(c.variables) == (q + n + r + n + q + 2 + n * n + n * r + q * n + 2 * (n + q) ** 2
                                + r * r + 1 + n + 3 + r * n + r * q + n * q + r * q + r + 1 + q + r)
    assert names[-r - 1 - q - r:] == ([f"u_max[{k}]" for k in range(1, r + 1)] + ["anti_windup"]
                                      + [f"travel[{i}]" for i in range(1, q + 1)]
                                      + [f"du_max[{k}]" for k in range(1, r + 1)])
    pnames = [v.name for v in p.variables]
    assert pnames[:r] == [f"u[{k}]" for k in range(1, r + 1)]
    # the first version's plant variables, then u_max, travel, P, res, delay, force_model, gap,
    # F_bias, G and the Boolean output at_stop
    assert len(pnames) == (r + r + n + n + n + n * n + n * r + n + r + q + q * n + n + 1 + 1 + r
                           + r + r * n + 1)
    assert pnames[-1] == "at_stop" and p.variables[-1].type == "Boolean"
    units = {v.name: v.unit for v in c.variables}
    assert units["A[2,1]"] == "1/s2" and units["y[8]"] == "rad/s" and units["u[1]"] == "N"
    assert units["u_max[1]"] == "N" and {v.name: v.unit for v in p.variables}["travel[4]"] == "rad"
    assert all(v.unit for v in c.variables if v.type == "Real" and v.name != "reset_band")


@pytest.mark.parametrize("pair", PAIRS)
@pytest.mark.parametrize("part", ["Controller", "Plant", "ControllerNative", "PlantNative"])
def test_spec_fmus_pass_validation_with_structured_names(spec_dir, pair, part):
    fmu = spec_dir / f"{pair}{part}.fmu"
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert root.get("variableNamingConvention") == "structured"
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert all(sv.get("description") for sv in svs)
    assert svs[0].get("name") in ("r[1]", "u[1]")


def test_the_structured_maglev_pair_equals_the_scalar_one(fmu_dir, spec_dir):
    kw = dict(duration=0.3, loads=[(0.15, 0.2)], noise_pos=2.5e-9, seed=3)
    for mode in ("multiscale", "conventional", "switching", "reset"):
        scalar = simulate(Scenario(mode=mode, **kw), fmu_dir)
        spec_run = simulate(Scenario(mode=mode, pair="MaglevX", **kw), spec_dir)
        for a, b in (("plant.x_pos", "plant.x[1]"), ("plant.x_vel", "plant.x[2]"),
                     ("controller.u", "controller.u[1]"), ("controller.xi", "controller.xi[1]")):
            assert np.array_equal(scalar[a], spec_run[b]), (mode, a)


@pytest.mark.parametrize("pair", ["SixAxis", "FlexibleAxis"])
@pytest.mark.parametrize("flavour", ["python", "native"])
def test_the_paper_claims_hold_on_the_shipped_specs(spec_dir, tmp_path, pair, flavour):
    out = pair_claims(spec_dir, tmp_path, pair=pair, flavour=flavour)
    c = out["claims"]
    assert c["eq18_integral_ratio"] < 1e-9                 # eq. 18: the integral stays at zero
    ov = c["overshoot_pct"]
    assert ov["conventional"] > 20.0 and ov["multiscale"] < 0.1 * ov["conventional"]
    assert c["load_response_difference"] < 1e-9           # the same load rejection
    assert (tmp_path / "claims.png").stat().st_size > 10000
    assert (tmp_path / "claims.csv").is_file()


@pytest.mark.parametrize("pair", ["SixAxis", "FlexibleAxis"])
@pytest.mark.parametrize("mode", ["multiscale", "conventional", "switching", "reset"])
def test_both_flavours_equal_on_the_spec_pairs(spec_dir, pair, mode):
    kw = dict(mode=mode, pair=pair, duration=0.25, loads=[(0.1, 0.2)], setpoints=[(0.15, 0.5e-3)],
              noise={1: 1e-9, 3: 1e-9})
    flavours_agree(spec_dir, kw)


def flavours_agree(spec_dir, kw, tol=1e-9):
    """Both flavours' run of ``Scenario(**kw)``, equal to ``tol`` of each vector's peak (x[4]
    of the six-axis stage stays ~1e-7: the scale is the largest signal of the same vector);
    returns the Python flavour's run."""
    py = simulate(Scenario(flavour="python", **kw), spec_dir)
    nat = simulate(Scenario(flavour="native", **kw), spec_dir)
    group = lambda col: col.split("[")[0]  # noqa: E731
    peak = {}
    for col in py.columns:
        peak[group(col)] = max(peak.get(group(col), 0.0), np.max(np.abs(py[col])))
    for col in py.columns:
        assert np.max(np.abs(nat[col] - py[col])) <= tol * max(peak[group(col)], 1e-9), (kw["mode"], col)
    return py


def test_the_six_axis_native_gains_equal_python_control(spec_dir):
    s = load_spec(SPECS / "six_axis.json")
    n, r, p = s.n, s.r, s.p
    At = np.block([[s.A, np.zeros((n, p))], [s.Cp, np.zeros((p, p))]])
    K, _, _ = ct.lqr(At, np.vstack([s.B, np.zeros((p, r))]), s.Q, s.R)
    f = Fmu(spec_dir / "SixAxisControllerNative.fmu", "c")
    f.initialize(0.0)
    K_C = np.array(f.get([f"K_C[{k},{j}]" for k in range(1, r + 1) for j in range(1, n + 1)])).reshape(r, n)
    K_I = np.array(f.get([f"K_I[{k},{i}]" for k in range(1, r + 1) for i in range(1, p + 1)])).reshape(r, p)
    f.close()
    assert np.linalg.norm(np.hstack([K_C, K_I]) - K) <= 1e-9 * np.linalg.norm(K)


def test_step_on_a_pair_drives_the_chosen_load_input_and_uses_the_declared_units(spec_dir, tmp_path, capsys):
    """--load-channel K puts the load on d[K]; the run's units are the modelDescription's (a
    rotation in rad, forces in N) and the metrics equal a Scenario run with load_channel = K."""
    from multiscale_fmu.harness.cli import main
    from multiscale_fmu.harness.runtime.scenario import window_metrics

    argv = ["--fmus", str(spec_dir), "--pair", "SixAxis", "--flavour", "native", "step", "--mode",
            "multiscale", "--amplitude", "1e-3", "--duration", "0.2", "--channel", "4",
            "--load-channel", "2", "--load", "0.1@0.1", "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    lines = (tmp_path / "o" / "result.csv").read_text().splitlines()
    head, rows = lines[0].split(","), np.loadtxt(lines[1:], delimiter=",")
    assert "plant.d[1]" not in head and np.max(rows[:, head.index("plant.d[2]")]) == 0.1
    sc = Scenario(mode="multiscale", amplitude=1e-3, duration=0.2, channel=4, load_channel=2,
                  loads=[(0.1, 0.1)], pair="SixAxis", flavour="native")
    result = simulate(sc, spec_dir)
    assert result.units == {"y": "rad", "u": "N", "d": "N"}
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["load1_peak_deviation_m"] == window_metrics(sc, result)["load1_peak_deviation_m"] > 0
    assert main(argv[:-2] + ["--load-channel", "7", "--out", str(tmp_path / "p")]) == 2
    assert "--load-channel: must lie in 1..6" in capsys.readouterr().err


@pytest.mark.parametrize("plant", [{}, {"force_model": 1, "delay": 1}])
def test_the_six_axis_pair_under_saturation_and_the_nonlinear_force(spec_dir, plant):
    """Each of the six actuators limited to 3 N (a 2-mm x step asks more), hard stops at
    +-2.5 mm on x, y, z: both flavours equal (to 1e-9 of each vector's peak), every command
    within its limit; linear plant: multiscale's governor keeps all six integrals at zero
    and the stage off the stops, conventional PI runs into the x stop."""
    lim = {f"u_max[{k}]": 3.0 for k in range(1, 7)}
    runs = {}
    for mode in ("multiscale", "conventional"):
        kw = dict(mode=mode, pair="SixAxis", amplitude=2e-3, duration=0.25, loads=[(0.15, 0.2)],
                  controller=dict(lim), plant=dict(lim, **plant))
        py = flavours_agree(spec_dir, kw)
        u = np.column_stack([py[c] for c in py.columns if c.startswith("controller.u[")])
        assert np.max(np.abs(u)) == 3.0                    # it saturates, and not beyond
        runs[mode] = py
    before = runs["multiscale"]["time"] < 0.15
    xi = np.column_stack([runs["multiscale"][f"controller.xi[{i}]"] for i in range(1, 7)])
    if not plant:
        assert np.max(np.abs(xi[before])) < 1e-15
        assert np.max(runs["multiscale"]["plant.x[1]"]) < 2.5e-3 * 0.9
    assert np.max(runs["conventional"]["plant.x[1]"]) >= 2.5e-3 * (1 - 1e-12)


def test_a_shipped_spec_is_found_by_name_and_listed_by_the_help(tmp_path, capsys):
    """build --spec NAME takes a spec shipped with the package (the path inside an installed
    wheel is nobody's to know); --help lists the names."""
    from multiscale_fmu.harness.cli import main

    assert main(["--flavour", "native", "build", "--spec", "flexible_axis", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.fmu")) == ["FlexibleAxisControllerNative.fmu",
                                                              "FlexibleAxisPlantNative.fmu"]
    assert (tmp_path / "FlexibleAxisController.variables.md").is_file()   # native builds too
    with pytest.raises(SystemExit):
        main(["build", "--help"])
    assert "flexible_axis, maglev_x, six_axis" in " ".join(capsys.readouterr().out.split())
