"""The harness runs FMI 3.0 co-simulation FMUs as it runs FMI 2.0 ones, the version read from
the modelDescription: step (in the compiled loop and in the Python loop), check, claims,
sweep and bench on the FMI 3.0 native pair give what they give on the FMI 2.0 native pair,
bit for bit where the same model code runs."""

import json

import numpy as np
import pytest

from multiscale_fmu.harness.cli import main
from multiscale_fmu.harness.runtime import master
from multiscale_fmu.harness.runtime.fmu import Fmu, model_description
from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu

SCENARIO = dict(mode="multiscale", amplitude=1e-3, duration=0.1, noise_pos=2.5e-9, seed=3,
                loads=[(0.05, 0.2)], flavour="native")


def test_the_version_comes_from_the_model_description(fmi3_dir, fmu_dir):
    three = Fmu(fmi3_dir / "MaglevPlantNative.fmu", "plant")
    two = Fmu(fmu_dir / "MaglevPlantNative.fmu", "plant")
    assert type(three).__name__ == "Fmu3" and type(two).__name__ == "Fmu2"
    md = model_description(fmi3_dir / "MultiscaleControllerNative.fmu")
    assert md.fmiVersion.startswith("3.") and {"Real", "Integer"} <= {v.type for v in md.modelVariables}


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("mode", ["multiscale", "conventional", "switching", "reset"])
def test_a_run_of_the_fmi3_pair_equals_the_fmi2_pair_bit_for_bit(fmi3_dir, fmu_dir, monkeypatch,
                                                                   compiled, mode):
    if not compiled:
        monkeypatch.setattr(master, "loop", lambda: None)      # the Python loop
    sc = Scenario(**dict(SCENARIO, mode=mode))
    three, two = simulate(sc, fmi3_dir), simulate(sc, fmu_dir)
    assert three.columns == two.columns
    for name in two.columns:
        assert np.array_equal(three[name], two[name]), name
    assert three.parameters == two.parameters


def test_a_refused_parameter_reads_as_in_fmi2(fmi3_dir, fmu_dir, tmp_path, capsys):
    argv = ["--flavour", "native", "step", "--mode", "multiscale", "--amplitude", "1e-3", "--duration",
            "0.05", "--param", "controller.q_int=-1"]
    assert main(["--fmus", str(fmi3_dir), *argv, "--out", str(tmp_path / "a")]) == 1
    three = capsys.readouterr().err.strip().splitlines()[-1]    # (the lower-bound matplotlib
    # warns about pyparsing on its first import, before it)
    assert main(["--fmus", str(fmu_dir), *argv, "--out", str(tmp_path / "b")]) == 1
    two = capsys.readouterr().err.strip().splitlines()[-1]
    # FMI 3.0 logs only with loggingOn: the harness turns it on (status categories only)
    assert three.endswith("controller: fmi3ExitInitializationMode returned fmi3Error: controller: "
                          "invalid parameter: q_int: an LQ state weight must be >= 0 (and at most "
                          "1e+30), got -1")
    assert three.replace("fmi3", "fmi2") == two


def test_check_claims_and_a_sweep_run_on_fmi3(fmi3_dir, fmu_dir, tmp_path, capsys):
    for folder, name in ((fmi3_dir, "three"), (fmu_dir, "two")):
        assert main(["--fmus", str(folder), "--flavour", "native", "check", "--duration", "0.1",
                     "--require", "overshoot_pct<=3", "--save-reference", str(tmp_path / f"ref{name}")]) == 0
        assert main(["--fmus", str(folder), "--flavour", "native", "claims", "--out",
                     str(tmp_path / f"claims{name}")]) == 0
        assert main(["--fmus", str(folder), "--flavour", "native", "sweep", "--mode", "multiscale",
                     "--duration", "0.05", "--vary", "plant.b2=x0.9,x1.1", "--workers", "1", "--out",
                     str(tmp_path / f"sweep{name}")]) == 0
    capsys.readouterr()
    # the FMI 3.0 run meets the FMI 2.0 run's golden results exactly
    assert main(["--fmus", str(fmi3_dir), "--flavour", "native", "check", "--duration", "0.1",
                 "--reference", str(tmp_path / "reftwo"), "--rtol", "0", "--atol", "0"]) == 0
    claims = [json.loads((tmp_path / f"claims{n}" / "claims.json").read_text()) for n in ("three", "two")]
    assert claims[0] == claims[1]
    rows = [(tmp_path / f"sweep{n}" / "runs.csv").read_text().splitlines() for n in ("three", "two")]
    strip = [[",".join(c for i, c in enumerate(r.split(",")) if i != len(r.split(",")) - 1) for r in rs]
             for rs in rows]                                  # wall_s, the last column, differs
    assert sorted(strip[0]) == sorted(strip[1])


def test_bench_on_an_fmi3_folder_gives_the_harness_rows(fmi3_dir, capsys):
    from multiscale_fmu.harness.studies.bench import bench_hosts

    from multiscale_fmu.harness.hosts.fmi3_host import missing

    rows = bench_hosts(fmi3_dir, duration=0.02, repeat=1)
    labels = [r["label"] for r in rows]
    # the plain co-simulation rows of both flavours, then each flavour's other ways and C host
    expected = ["plain Python loop (baseline)", "python FMUs, fmpy harness", "native FMUs, fmpy harness"]
    for flavour in ("python", "native"):
        expected += [f"{flavour} FMUs (FMI 3.0, {d}), fmpy harness" for d in ("event", "scheduled")]
        if not missing("x86_64-linux"):
            expected += [f"{flavour} FMUs (FMI 3.0, {d}), C host" for d in ("cs", "event", "scheduled")]
    assert labels == expected and all(r["step_us"] > 0 for r in rows)
    assert "the FMI 2.0 C host and libcosim have no rows" in capsys.readouterr().out


@pytest.mark.parametrize("drive", ["event", "scheduled"])
@pytest.mark.parametrize("mode", ["multiscale", "reset"])
def test_the_clock_ticked_by_event_mode_or_scheduled_execution_gives_the_fmi2_run(
        fmi3_dir, fmu_dir, drive, mode):
    sc = dict(SCENARIO, mode=mode)
    three = simulate(Scenario(**sc, drive=drive), fmi3_dir)
    two = simulate(Scenario(**sc), fmu_dir)
    for name in two.columns:
        assert np.array_equal(three[name], two[name]), (drive, name)


def test_a_drive_needs_an_fmi3_controller_with_a_clock(fmi3_dir, fmu_dir, tmp_path, capsys):
    argv = ["--flavour", "native", "--drive", "event", "step", "--mode", "multiscale", "--amplitude",
            "1e-3", "--duration", "0.05", "--out", str(tmp_path / "o")]
    assert main(["--fmus", str(fmu_dir), *argv]) == 2
    assert "argument --drive: event ticks the controller's input clock" in capsys.readouterr().err
    assert main(["--fmus", str(fmi3_dir), *argv]) == 0
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert manifest["runs"][0]["scenario"]["drive"] == "event"


@pytest.mark.parametrize("flavour, drive", [("native", "scheduled"), ("python", "event")])
def test_paper_reproduces_its_table_from_the_fmi3_fmus(fmi3_dir, fmu_dir, tmp_path, capsys, flavour,
                                                       drive):
    """paper (two of its experiments, to keep it short) on the FMI 3.0 pair, its clock ticked by
    Scheduled Execution or Event Mode, writes the summary it writes from the FMI 2.0 pair."""
    only = ["--only", "fig2", "load"]
    assert main(["--fmus", str(fmi3_dir), "--flavour", flavour, "--drive", drive, "paper",
                 *only, "--out", str(tmp_path / "three")]) == 0
    assert main(["--fmus", str(fmu_dir), "--flavour", flavour, "paper", *only, "--out",
                 str(tmp_path / "two")]) == 0
    capsys.readouterr()
    assert (tmp_path / "three" / "summary.json").read_text() == (tmp_path / "two" / "summary.json").read_text()
    manifest = json.loads((tmp_path / "three" / "manifest.json").read_text())
    assert {r["scenario"]["drive"] for r in manifest["runs"]} == {drive}


def test_the_api_builds_and_runs_fmi3(tmp_path):
    import multiscale_fmu as mf

    built = mf.build_fmus(tmp_path / "fmus", fmi_version="3.0", win64=False)   # the Python flavour
    assert {p.name for p in built if p.suffix == ".fmu"} == {"MultiscaleController.fmu",
                                                            "MaglevPlant.fmu"}
    run = mf.run(duration=0.05, fmus=tmp_path / "fmus", drive="event")
    assert run.status == "ok" and run.scenario.drive == "event"
    built = mf.build_fmus(tmp_path / "native", fmi_version="3.0", python=False, win64=False)
    assert {p.name for p in built if p.suffix == ".fmu"} == {"MultiscaleControllerNative.fmu",
                                                            "MaglevPlantNative.fmu"}
    native = mf.run(duration=0.05, fmus=tmp_path / "native", flavour="native", drive="scheduled")
    # the two flavours: the same law in C and in numpy, equal to rounding (1e-12 of the scale)
    y, y_native = run["loop.y"], native["loop.y"]
    assert native.status == "ok" and np.max(np.abs(y_native - y)) <= 1e-12 * np.max(np.abs(y))
    with pytest.raises(ValueError, match="fmi_version: expected 2.0 or 3.0"):
        mf.build_fmus(tmp_path / "x", fmi_version="4")
