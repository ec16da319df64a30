"""Build, complete and validate the FMUs.

    python build_fmu.py [--out DIR]

For each slave in ``fmu_src/`` this

1. builds the FMU with pythonfmu, with the control core ``fmu_src/maglev_core``
   and ``slave_base.py`` inside it as project files;
2. replaces pythonfmu's binary with the shim ``fmu_src/shim/fmi2_shim.c``
   (compiled here with gcc; it forwards to pythonfmu's library, shipped beside
   it, and fixes its error statuses and logging);
3. completes the modelDescription that pythonfmu leaves incomplete: unit
   definitions and units, Outputs without direct feedthrough, InitialUnknowns;
4. validates the FMU with ``fmpy.validation.validate_fmu`` and smoke-runs it
   in a fresh process that cannot import the source tree;
5. writes ``MultiscaleLoop.ssp``, an SSP 1.0 archive of the closed loop with
   the paper's default experiment.

Any problem ends the build with a non-zero exit and one line per problem.
"""

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE / "fmu_src"
SLAVES = ("MultiscaleController", "MaglevPlant")
PROJECT_FILES = (SRC / "maglev_core", SRC / "slave_base.py")
PLATFORM = "linux64"
INNER_LIBRARY = "libpythonfmu-export.so"

# FMI 2.0 schema order of the children of fmiModelDescription
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
          "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
          "ModelStructure")


class BuildError(RuntimeError):
    """A step of the build failed; the message says which and why."""


def compile_shim(workdir):
    """Compile the shim with gcc against fmpy's FMI 2.0 headers; return the .so path."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    out = Path(workdir) / "shim.so"
    cmd = ["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", f"-I{headers}",
           str(SRC / "shim" / "fmi2_shim.c"), "-o", str(out), "-ldl"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError("gcc not found: the FMU binary shim needs a C compiler") from None
    if proc.returncode != 0:
        raise BuildError(f"compiling the shim failed:\n{proc.stderr}")
    return out


def complete_model_description(xml_bytes, variables, units):
    """Return the modelDescription with units, ModelStructure and order fixed.

    ``variables`` is the slave's table (name -> Var); ``units`` the unit
    definitions (name -> SI exponents).
    """
    root = ET.fromstring(xml_bytes)

    # Units: a UnitDefinitions element and the unit attribute of every Real
    used = set()
    svs = root.find("ModelVariables").findall("ScalarVariable")
    for sv in svs:
        var = variables[sv.get("name")]
        real = sv.find("Real")
        if real is not None and var.unit:
            real.set("unit", var.unit)
            used.add(var.unit)
    unit_defs = ET.Element("UnitDefinitions")
    for name in sorted(used):
        unit = ET.SubElement(unit_defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in units[name].items()})
    root.append(unit_defs)

    # ModelStructure: outputs change only in fmi2DoStep (no direct feedthrough);
    # InitialUnknowns: outputs and calculated parameters, computed at initialization
    old = root.find("ModelStructure")
    root.remove(old)
    structure = ET.SubElement(root, "ModelStructure")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    outputs = [sv.get("name") for sv in svs if sv.get("causality") == "output"]
    initial = [sv.get("name") for sv in svs
               if sv.get("causality") in ("output", "calculatedParameter")]
    if outputs:
        node = ET.SubElement(structure, "Outputs")
        for name in outputs:
            ET.SubElement(node, "Unknown", index=str(index[name]), dependencies="")
    if initial:
        node = ET.SubElement(structure, "InitialUnknowns")
        for name in initial:
            ET.SubElement(node, "Unknown", index=str(index[name]))

    root[:] = sorted(root, key=lambda el: _ORDER.index(el.tag))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def python_env():
    """resources/python_env.txt: the libpython and site-packages of the building Python.

    The shim uses them only in a process without Python (a C host): a pythonfmu
    FMU runs with the interpreter and packages of the machine it meets.
    """
    import sysconfig

    lib = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("INSTSONAME") or "")
    paths = [p for p in sys.path if p.endswith("site-packages")]
    return f"libpython={lib}\nhome={sys.base_prefix}\npath={':'.join(paths)}\n"


def repack(raw_fmu, out_fmu, model_identifier, shim, md_bytes):
    """Write ``out_fmu``: pythonfmu's archive with our binaries and modelDescription."""
    inner = None
    with zipfile.ZipFile(raw_fmu) as zin, zipfile.ZipFile(out_fmu, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            name = item.filename
            if name == "modelDescription.xml":
                continue
            if name.startswith("binaries/"):
                if name == f"binaries/{PLATFORM}/{model_identifier}.so":
                    inner = zin.read(item)
                continue   # other platforms: no shim built for them
            zout.writestr(item, zin.read(item))
        if inner is None:
            raise BuildError(f"{model_identifier}: pythonfmu wrote no {PLATFORM} binary")
        zout.writestr(f"binaries/{PLATFORM}/{INNER_LIBRARY}", inner)
        zout.write(shim, f"binaries/{PLATFORM}/{model_identifier}.so")
        zout.writestr("modelDescription.xml", md_bytes)
        zout.writestr("resources/python_env.txt", python_env())


SMOKE = textwrap.dedent("""
    import json, math, sys
    from fmpy import simulate_fmu
    try:
        import maglev_core
        sys.exit("the source tree is importable: the smoke run would prove nothing")
    except ImportError:
        pass
    path, start = sys.argv[1], json.loads(sys.argv[2])
    res = simulate_fmu(path, stop_time=0.01, step_size=2e-4, output_interval=2e-4,
                       start_values=start)
    for name in res.dtype.names:
        if not all(math.isfinite(v) for v in res[name]):
            sys.exit(f"{path}: output {name} is not finite")
    print(len(res), "rows")
""")


def smoke_run(fmu, start_values):
    """Run the FMU for 50 steps with fmpy in a fresh process outside the source tree."""
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run([sys.executable, "-I", "-c", SMOKE, str(fmu), json.dumps(start_values)],
                              cwd=tmp, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        raise BuildError(f"smoke run of {fmu.name} failed: {tail[0]}")


SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"

#: The paper's default experiment: a 1-mm setpoint, multiscale, q_int = 1e12, 0.3 s at 5 kHz.
SSP_PARAMETERS = {"controller": {"r": ("Real", 1e-3), "mode": ("Integer", 1),
                                 "q_int": ("Real", 1e12)},
                  "plant": {}}
SSP_CONNECTIONS = (("plant", "y_pos", "controller", "y_pos"),
                   ("plant", "y_vel", "controller", "y_vel"),
                   ("controller", "u", "plant", "u"))


def write_ssp(path, fmus, step_size=2e-4, stop_time=0.3):
    """Write an SSP 1.0 archive of the closed loop: the FMUs in resources/, one SystemStructure.ssd.

    ``fmus`` maps instance names to .fmu files. The outputs and the connected
    inputs of each FMU are declared as connectors with their units (the other
    inputs keep their start values or bound values); parameter values bind the
    paper's default experiment; the step size is given as an OSP annotation
    (libcosim) and the stop time as the DefaultExperiment.
    """
    for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP)):
        ET.register_namespace(prefix, uri)
    q = lambda ns, tag: f"{{{ns}}}{tag}"  # noqa: E731
    root = ET.Element(q(SSD, "SystemStructureDescription"), version="1.0", name="MultiscaleLoop")
    system = ET.SubElement(root, q(SSD, "System"), name="MultiscaleLoop")
    elements = ET.SubElement(system, q(SSD, "Elements"))
    for inst, fmu in fmus.items():
        comp = ET.SubElement(elements, q(SSD, "Component"), name=inst,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{Path(fmu).name}")
        conns = ET.SubElement(comp, q(SSD, "Connectors"))
        with zipfile.ZipFile(fmu) as z:
            md = ET.fromstring(z.read("modelDescription.xml"))
        connected = {(b, bv) for _, _, b, bv in SSP_CONNECTIONS}
        for sv in md.find("ModelVariables"):
            # outputs, and the inputs that are connected: fmpy.ssp fails on an
            # unconnected input connector (UnboundLocalError in get_connections)
            kind = sv.get("causality")
            if kind == "output" or (kind == "input" and (inst, sv.get("name")) in connected):
                con = ET.SubElement(conns, q(SSD, "Connector"), name=sv.get("name"),
                                    kind=sv.get("causality"))
                unit = sv.find("Real").get("unit")
                ET.SubElement(con, q(SSC, "Real"), **({"unit": unit} if unit else {}))
        values = SSP_PARAMETERS.get(inst)
        if values:
            binding = ET.SubElement(ET.SubElement(comp, q(SSD, "ParameterBindings")),
                                    q(SSD, "ParameterBinding"))
            pset = ET.SubElement(ET.SubElement(binding, q(SSD, "ParameterValues")),
                                 q(SSV, "ParameterSet"), version="1.0", name="paper")
            params = ET.SubElement(pset, q(SSV, "Parameters"))
            for name, (kind, value) in values.items():
                par = ET.SubElement(params, q(SSV, "Parameter"), name=name)
                ET.SubElement(par, q(SSV, kind), value=repr(value))
    connections = ET.SubElement(system, q(SSD, "Connections"))
    for a, av, b, bv in SSP_CONNECTIONS:
        ET.SubElement(connections, q(SSD, "Connection"), startElement=a, startConnector=av,
                      endElement=b, endConnector=bv)
    ann = ET.SubElement(ET.SubElement(system, q(SSD, "Annotations")), q(SSC, "Annotation"),
                        type="com.opensimulationplatform")
    algo = ET.SubElement(ann, q(OSP, "Algorithm"))
    ET.SubElement(algo, q(OSP, "FixedStepAlgorithm"), baseStepSize=repr(step_size))
    ET.SubElement(root, q(SSD, "DefaultExperiment"), startTime="0", stopTime=repr(stop_time))
    ET.indent(root)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for fmu in fmus.values():
            z.write(fmu, f"resources/{Path(fmu).name}")
    return Path(path)


NATIVE = SRC / "native"
NATIVE_SOURCES = {"MultiscaleController": ("fmi2_native.c", "zoh.c", "controller.c"),
                  "MaglevPlant": ("fmi2_native.c", "zoh.c", "plant.c")}
NATIVE_HEADERS = {"MultiscaleController": ("native.h", "controller_state.h"),
                  "MaglevPlant": ("native.h", "plant_state.h")}
#: Design inputs of the controller: the native FMU refuses other values at run time.
DESIGN_INPUTS = ("q_pos", "q_vel", "q_int", "r_u", "q_int_track",
                 "a11", "a12", "a21", "a22", "b1", "b2")


def _c(x):
    return repr(float(x)) if math.isfinite(x) else "NAN"


def design_header(name, md_root, guid):
    """design.h of a native FMU: variable tables from the modelDescription, the design."""
    from maglev_core import CONTROLLER_DEFAULTS, lqr_pi
    from maglev_core.parameters import C_INT, model_matrices

    svs = md_root.find("ModelVariables").findall("ScalarVariable")
    lines = [f"/* Generated by build_fmu.py for {name}Native: do not edit. */",
             "#ifndef DESIGN_H", "#define DESIGN_H", "#include <math.h>",
             f'#include "{NATIVE_HEADERS[name][1]}"', f'#define MODEL_GUID "{guid}"']
    slots, rows = {"R": 0, "I": 0}, []
    for vr, sv in enumerate(svs):
        if int(sv.get("valueReference")) != vr:
            raise BuildError(f"{name}: value references are not 0..n-1 in order")
        kind = "R" if sv.find("Real") is not None else "I"
        typed = sv.find("Real") if kind == "R" else sv.find("Integer")
        start = float(typed.get("start")) if typed.get("start") is not None else (
            float("nan") if sv.get("causality") == "calculatedParameter" else 0.0)
        lines.append(f"#define {kind}_{sv.get('name')} {slots[kind]}")
        rows.append(f'    {{"{sv.get("name")}", \'{kind}\', {slots[kind]}, '
                    f'{int(sv.get("causality") == "parameter")}, {_c(start)}}},')
        slots[kind] += 1
    lines += [f"#define N_VARS {len(svs)}", f"#define N_REAL {slots['R']}", f"#define N_INT {slots['I']}",
              "static const struct { const char *name; char type; int slot; int parameter; "
              "double start; } VARS[N_VARS] = {", *rows, "};"]
    if name == "MultiscaleController":
        p = dict(CONTROLLER_DEFAULTS)
        A, B = model_matrices(p)
        main = lqr_pi(A, B, C_INT, [p["q_pos"], p["q_vel"], p["q_int"]], [[p["r_u"]]])
        track = lqr_pi(A, B, C_INT, [p["q_pos"], p["q_vel"], p["q_int_track"]], [[p["r_u"]]])
        F = (main.N_u + main.K_C @ main.N_x)[0, 0]
        F_T = (track.N_u + track.K_C @ track.N_x)[0, 0]
        lines += [f"#define DESIGN_A {{{{{_c(A[0, 0])}, {_c(A[0, 1])}}}, {{{_c(A[1, 0])}, {_c(A[1, 1])}}}}}",
                  f"#define DESIGN_B {{{_c(B[0, 0])}, {_c(B[1, 0])}}}",
                  f"#define DESIGN_K_C {{{_c(main.K_C[0, 0])}, {_c(main.K_C[0, 1])}}}",
                  f"#define DESIGN_K_I {_c(main.K_I[0, 0])}",
                  f"#define DESIGN_F {_c(F)}",
                  f"#define DESIGN_N_U {_c(main.N_u[0, 0])}",
                  f"#define DESIGN_KT_C {{{_c(track.K_C[0, 0])}, {_c(track.K_C[0, 1])}}}",
                  f"#define DESIGN_KT_I {_c(track.K_I[0, 0])}",
                  f"#define DESIGN_FT {_c(F_T)}",
                  "#define DESIGN_INPUTS { \\",
                  *[f'    {{"{n}", R_{n}, {_c(p[n])}}}, \\' for n in DESIGN_INPUTS], "}"]
    lines += ["#endif", ""]
    return "\n".join(lines)


def native_model_description(md_bytes, name, guid):
    """The Python FMU's modelDescription, as a source FMU that needs no external tool."""
    root = ET.fromstring(md_bytes)
    root.set("modelName", f"{name}Native")
    root.set("guid", guid)
    root.set("generationTool", "multiscale-fmu build_fmu.py --native")
    root.set("description", root.get("description") + " (native C, designed at build time)")
    cs = root.find("CoSimulation")
    for key, value in (("modelIdentifier", f"{name}Native"), ("needsExecutionTool", "false"),
                       ("canHandleVariableCommunicationStepSize", "true"),
                       ("canBeInstantiatedOnlyOncePerProcess", "false"),
                       ("canGetAndSetFMUstate", "true"), ("canSerializeFMUstate", "true")):
        cs.set(key, value)
    files = ET.SubElement(cs, "SourceFiles")
    for f in NATIVE_SOURCES[name]:
        ET.SubElement(files, "File", name=f)
    ET.indent(root)
    return root, ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_native(name, python_fmu, out_dir, workdir):
    """``<name>Native.fmu`` from the Python FMU's interface and the build-time design."""
    import uuid

    import fmpy

    guid = "{" + str(uuid.uuid4()) + "}"
    with zipfile.ZipFile(python_fmu) as z:
        root, md = native_model_description(z.read("modelDescription.xml"), name, guid)
    src = Path(workdir) / f"{name}Native" / "sources"
    src.mkdir(parents=True)
    for f in NATIVE_SOURCES[name] + NATIVE_HEADERS[name]:
        shutil.copy2(NATIVE / f, src / f)
    (src / "design.h").write_text(design_header(name, root, guid))
    binary = Path(workdir) / f"{name}Native.so"
    cmd = ["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-Wno-format-truncation",
           f"-I{Path(fmpy.__file__).parent / 'c-code'}", f"-I{src}",
           *[str(src / f) for f in NATIVE_SOURCES[name]], "-o", str(binary), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling {name}Native failed:\n{proc.stderr}")
    fmu = Path(out_dir) / f"{name}Native.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        z.write(binary, f"binaries/{PLATFORM}/{name}Native.so")
        for f in sorted(src.iterdir()):
            z.write(f, f"sources/{f.name}")
    return fmu


def build(out_dir, native=False):
    """Build, complete, validate and smoke-run both FMUs into ``out_dir``."""
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    sys.path.insert(0, str(SRC))
    from slave_base import UNIT_DEFINITIONS

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = []
    with tempfile.TemporaryDirectory(prefix="build_fmu_") as tmp:
        shim = compile_shim(tmp)
        for name in SLAVES:
            raw = FmuBuilder.build_FMU(SRC / f"{name}.py", dest=Path(tmp) / "raw",
                                       project_files=PROJECT_FILES,
                                       canHandleVariableCommunicationStepSize=True,
                                       canGetAndSetFMUstate=True, canSerializeFMUstate=True)
            module = __import__(name)
            table = {v.name: v for v in getattr(module, name).VARIABLES}
            with zipfile.ZipFile(raw) as z:
                md = complete_model_description(z.read("modelDescription.xml"), table,
                                                UNIT_DEFINITIONS)
            fmu = out_dir / f"{name}.fmu"
            repack(raw, fmu, name, shim, md)
            problems = validate_fmu(str(fmu))
            if problems:
                raise BuildError(f"{fmu.name} fails fmpy.validation: " + "; ".join(problems))
            built.append(fmu)
        if native:
            for name in SLAVES:
                fmu = build_native(name, out_dir / f"{name}.fmu", out_dir, tmp)
                problems = validate_fmu(str(fmu))
                if problems:
                    raise BuildError(f"{fmu.name} fails fmpy.validation: " + "; ".join(problems))
                built.append(fmu)
    smoke_run(out_dir / "MultiscaleController.fmu", {"r": 1e-3})
    smoke_run(out_dir / "MaglevPlant.fmu", {"u": 1.0})
    if native:
        smoke_run(out_dir / "MultiscaleControllerNative.fmu", {"r": 1e-3})
        smoke_run(out_dir / "MaglevPlantNative.fmu", {"u": 1.0})
    for suffix in ("", "Native") if native else ("",):
        built.append(write_ssp(out_dir / f"MultiscaleLoop{suffix}.ssp",
                               {"controller": out_dir / f"MultiscaleController{suffix}.fmu",
                                "plant": out_dir / f"MaglevPlant{suffix}.fmu"}))
    return built


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(HERE / "artifacts"),
                        help="output folder (default: artifacts/)")
    parser.add_argument("--native", action="store_true",
                        help="also build MultiscaleControllerNative.fmu and MaglevPlantNative.fmu "
                             "(C, designed at build time, no Python needed)")
    args = parser.parse_args(argv)
    try:
        for fmu in build(args.out, native=args.native):
            print(f"built {fmu}")
    except BuildError as exc:
        print(f"build_fmu: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
