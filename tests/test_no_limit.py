"""No limit is 0 (issue 16, item 7): every start value an importer reads is finite.

A limit that is off (the controller's ``u_max``, ``du_max``, ``travel``; the plant's ``u_max``
and ``travel``, per entry in a spec pair) starts at 0, not at xs:double's INF, which importers
refuse or mangle (OMSimulator: "getReal returned +/-inf" for each). INF is still accepted and
means the same. Here, for every FMU the project builds (the paper's pair and the three shipped
specs, both flavours):

* every Real start value in every modelDescription, and every value of every SSP, is finite;
* for each limit, 0 and INF give the same closed-loop run, bit for bit, in both flavours;
* a negative limit, -INF and NaN are refused at fmi2ExitInitializationMode, naming the variable.
"""

import math
import struct
import xml.etree.ElementTree as ET
import zipfile

import pytest

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError, model_description
from multiscale_fmu.interface import CONTROLLER, PLANT, Interface, load_spec
from multiscale_fmu.interface.rules import INFINITE_OK
from multiscale_fmu.interface.spec import SPEC_DIR, loop_connections

pytestmark = pytest.mark.fmu
SPECS = {"MaglevX": "maglev_x", "SixAxis": "six_axis", "FlexibleAxis": "flexible_axis"}
PAPER = ("MultiscaleController", "MaglevPlant")
H, STEPS = 2e-4, 150
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"


def _finite_text(text):
    """A start attribute's text as an importer reads it: an xs:double, finite."""
    value = float(text)                   # "INF", "NaN", "-INF" parse too: checked next
    return math.isfinite(value) and text.strip().upper() not in ("INF", "-INF", "NAN")


def _md_starts(xml):
    """(name, type, start text) of every start attribute of a modelDescription."""
    root = ET.fromstring(xml)
    for sv in root.find("ModelVariables"):
        typed = next(iter(sv))
        if "start" in typed.attrib:
            yield sv.get("name"), typed.tag, typed.get("start")


def _pairs(fmu_dir, spec_dir):
    """(folder, controller stem, plant stem, the interfaces) of every pair the project builds."""
    yield fmu_dir, *PAPER, (CONTROLLER, PLANT)
    for name, file in SPECS.items():
        spec = load_spec(SPEC_DIR / f"{file}.json")
        yield spec_dir, f"{name}Controller", f"{name}Plant", (Interface.controller(spec),
                                                              Interface.plant(spec))


def test_every_real_start_value_and_ssp_value_is_finite(fmu_dir, spec_dir):
    checked, limits, bad = 0, 0, []
    fmus = sorted(fmu_dir.glob("*.fmu")) + sorted(spec_dir.glob("*.fmu"))
    assert len(fmus) == 4 + 4 * len(SPECS)
    for path in fmus:
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml")
        for name, tag, text in _md_starts(xml):
            if tag == "Real":
                checked += 1
                if not _finite_text(text):
                    bad.append(f"{path.name}: {name} start={text!r}")
    ssps = sorted(fmu_dir.glob("*.ssp")) + sorted(spec_dir.glob("*.ssp"))
    assert len(ssps) == 2 + 2 * len(SPECS)
    for path in ssps:
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("SystemStructure.ssd"))
            # the DefaultExperiment has OMSimulator's vendor annotation (without it, OMSimulator
            # warns "Wrong/deprecated content detected" on loading)
            ssd, ssc = "{http://ssp-standard.org/SSP1/SystemStructureDescription}", \
                "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
            ann = root.find(f"{ssd}DefaultExperiment/{ssd}Annotations/{ssc}Annotation")
            assert ann is not None and ann.get("type") == "org.openmodelica", path.name
            for real in root.iter(f"{SSV}Real"):
                checked += 1
                if not _finite_text(real.get("value")):
                    bad.append(f"{path.name}: a parameter value {real.get('value')!r}")
            for member in z.namelist():
                if member.startswith("resources/") and member.endswith(".fmu"):
                    with z.open(member) as f, zipfile.ZipFile(f) as inner:
                        for name, tag, text in _md_starts(inner.read("modelDescription.xml")):
                            checked += tag == "Real"
                            if tag == "Real" and not _finite_text(text):
                                bad.append(f"{path.name}/{member}: {name} start={text!r}")
    # and the limits that are off start at 0 (a spec's limit given a value starts at it)
    for folder, c, p, ifaces in _pairs(fmu_dir, spec_dir):
        for stem, iface in zip((c, p), ifaces):
            starts = {v.name: v.start for v in model_description(folder / f"{stem}.fmu").modelVariables}
            for v in iface.variables:
                if v.causality == "parameter" and v.targets[0][0] in INFINITE_OK:
                    limits += 1
                    assert float(starts[v.name]) == v.start and (v.start == 0.0 or v.start > 0), v.name
    assert not bad, "\n".join(bad)
    assert checked > 1000 and limits >= 5 + 21


def _limits(ifaces):
    """(instance, variable) of every limit parameter of a pair."""
    for inst, iface in zip(("controller", "plant"), ifaces):
        for v in iface.variables:
            if v.causality == "parameter" and v.targets[0][0] in INFINITE_OK:
                yield inst, v.name


def _loop(folder, stems, ifaces, params):
    """A Gauss-Seidel closed loop of STEPS steps from rest to the pair's setpoint (the paper's
    1 mm; a spec's experiment setpoint): every output of both FMUs at every step, as the bytes
    of their doubles (bit for bit, NaN and -0.0 included)."""
    c_if, p_if = ifaces
    links = loop_connections(c_if.variables, p_if.variables)
    fmus = {inst: Fmu(folder / f"{stem}Native.fmu" if params["native"] else folder / f"{stem}.fmu",
                      inst) for inst, stem in zip(("controller", "plant"), stems)}
    setpoint = [1e-3] if c_if.spec is CONTROLLER.spec else list(c_if.spec.setpoint)
    r_names = [c_if.variables[vr].name for vr in c_if.vrs("r")]
    outs = {inst: [v.name for v in iface.variables if v.causality == "output" and v.type == "Real"]
            for inst, iface in zip(("controller", "plant"), ifaces)}
    rows = []
    try:
        for inst, f in fmus.items():
            f.initialize(0.0, dict(params.get(inst, {}), **({n: s for n, s in zip(r_names, setpoint)}
                                                            if inst == "controller" else {})))
        for k in range(STEPS):
            for inst in ("controller", "plant"):
                for src, sv, dst, dv in links:
                    if dst == inst:
                        fmus[dst].set(dv, fmus[src].get([sv])[0])
                fmus[inst].do_step(k * H, H)
            for inst in ("controller", "plant"):
                rows.append(b"".join(struct.pack("<d", float(x)) for x in fmus[inst].get(outs[inst])))
    finally:
        for f in fmus.values():
            f.close()
    return rows


@pytest.mark.parametrize("native", [False, True], ids=["python", "native"])
@pytest.mark.parametrize("pair", ["paper", *SPECS])
def test_zero_and_inf_give_the_same_run_bit_for_bit(fmu_dir, spec_dir, pair, native):
    """Each limit alone at INF, and at 0, gives the run of the other, to the bit; all of them
    at INF at once too. A run that ignored a 0 as "no limit" (clipping to +-0, a stop at 0, a
    governor held at 0) would differ from the first step on."""
    folder, c, p, ifaces = next(x for x in _pairs(fmu_dir, spec_dir)
                                if x[1] == (PAPER[0] if pair == "paper" else f"{pair}Controller"))
    limits = list(_limits(ifaces))
    assert len(limits) >= 5

    def run(values):
        params = {"native": native}
        for (inst, name), value in values.items():
            params.setdefault(inst, {})[name] = value
        return _loop(folder, (c, p), ifaces, params)

    differ = []
    zero = run({lim: 0.0 for lim in limits})
    assert run({lim: math.inf for lim in limits}) == zero, "all limits at INF differ from all at 0"
    for lim in limits:
        a, b = run({lim: 0.0}), run({lim: math.inf})
        if a != b:
            differ.append(f"{lim[0]}.{lim[1]}")
    assert not differ, f"0 and INF differ for {differ}"


@pytest.mark.parametrize("native", [False, True], ids=["python", "native"])
@pytest.mark.parametrize("pair", ["paper", "SixAxis"])
def test_a_negative_or_nan_limit_is_refused_naming_it(fmu_dir, spec_dir, pair, native):
    folder, c, p, ifaces = next(x for x in _pairs(fmu_dir, spec_dir)
                                if x[1] == (PAPER[0] if pair == "paper" else f"{pair}Controller"))
    suffix = "Native" if native else ""
    for inst, name in _limits(ifaces):
        path = folder / f"{c if inst == 'controller' else p}{suffix}.fmu"
        for value, says in ((-1.0, "got -1"), (-math.inf, "must be a number >= 0 (0 or INF: no limit), got -inf"),
                            (math.nan, "must be a number >= 0 (0 or INF: no limit), got nan"),
                            (-5e-324, "got -4.9406564584124654e-324")):
            f = Fmu(path, "inst")
            try:
                with pytest.raises(FmuError) as exc:
                    f.initialize(0.0, {name: value})
            finally:
                f.close()
            reason = exc.value.reason
            assert reason.startswith(f"inst: invalid parameter: {name}: "), (name, value, reason)
            assert says in reason and "0 or INF" in reason, (name, value, reason)
        for value in (0.0, math.inf):                  # and both of no limit are taken
            f = Fmu(path, "inst")
            try:
                f.initialize(0.0, {name: value})
            finally:
                f.close()
