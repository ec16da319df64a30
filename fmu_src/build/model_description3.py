"""The FMI 3.0 modelDescription.xml (and sources/buildDescription.xml) of a native FMU, from its
variable table: the FMI 3.0 twin of :mod:`.model_description`.

:func:`model_description3` writes, from the same
:class:`~multiscale_fmu.interface.spec.Interface` as the FMI 2.0 writer, a co-simulation
description with the same variables, value references, units, descriptions, start values and
causality/variability/initial, the same log categories and DefaultExperiment, and the same
dependencies; what FMI 3.0 changes:

* ``instantiationToken`` instead of ``guid``; ``<CoSimulation>`` with FMI 3.0's capability
  flags (``hasEventMode="true"``: Event Mode is trivial, see ``native/fmi3/fmi3_native.c``);
* typed elements ``<Float64>``, ``<Int32>``, ``<Boolean>`` for Real, Integer, Boolean, with
  the attributes on the element itself;
* FMI 3.0 wants exactly one ``independent`` variable: ``time`` (Float64, unit s), with the
  value reference after the table's, so every other value reference is the FMI 2.0 one;
* ``<ModelStructure>``: ``<Output>`` and ``<InitialUnknown>`` entries naming value references
  (not 1-based indices), ``dependencies=""`` on the outputs as in FMI 2.0;
* the source files are listed in ``sources/buildDescription.xml`` (:func:`build_description`),
  not in the model description.

The controller's sampling is an input Clock ``sample`` (value reference after ``time``'s):

* ``intervalVariability="fixed"`` without ``intervalDecimal``: its interval is the controller's
  parameter ``Ts``, a *fixed* parameter any value of which may be set before initialization
  ends, so the interval is not a constant of the modelDescription (``constant`` would fix it to
  the default 2e-4) and cannot be changed later (not ``tunable``). FMI 3.0.2 (2.2.8.2, fixed
  periodic Clock): "If intervalDecimal is not specified, then the importer must use
  fmi3GetInterval and fmi3GetShift to retrieve the Clock interval and shift in
  InitializationMode because they depend on fixed parameters" (the attribute table's
  "intervalDecimal ... is required if ... fixed" contradicts it: fmi-standard issue 2068;
  intervalDecimal would also make the importer the one who sets the interval);
* shift 0 (the first tick at the start time), ``supportsFraction="true"`` (Ts as the exact
  fraction of its continued-fraction expansion), ``priority="0"`` (mandatory in Scheduled
  Execution), not ``canBeDeactivated``;
* ``u``, ``x_m`` and ``xi`` are clocked by it (``clocks``; discrete already); they are not
  InitialUnknowns (clocked variables are optional there, and fmpy's validation expects them not
  to be), and their dependencies are the Clock and the inputs (when ``sample`` is active in Event
  Mode, u is computed from the inputs just set);
* ``<ScheduledExecution>`` besides ``<CoSimulation>`` (the same binary): the importer activates
  the model partition of ``sample`` with fmi3ActivateModelPartition.

The plant has no Clock and is co-simulation only.

Structured names of the spec pairs (``y[1]``, ``A[1,2]``) stay scalar variables of those names,
not FMI 3.0 arrays (``<Dimension>``): an array declares one unit for all its elements, and these
vectors and matrices mix quantities (docs/design.md, "FMI 3.0").
"""

import time
import xml.etree.ElementTree as ET

from .errors import BuildError
from .model_description import DEFAULT_EXPERIMENT, LOG_CATEGORIES, _initial_dependencies, _number

__all__ = ["model_description3", "build_description", "TYPES", "TIME_NAME", "CLOCK_NAME",
           "clocked_vrs"]

#: FMI 2.0 type -> FMI 3.0 element.
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
#: The independent variable FMI 3.0 requires.
TIME_NAME = "time"
#: The controller's input Clock (value reference: the table's length + 1, after time).
CLOCK_NAME = "sample"
#: Why the Clock is what it is (its description in modelDescription.xml).
CLOCK_DESCRIPTION = (
    "the controller's sampling instants t0 + k Ts (t0: the start time, shift 0), activated by the "
    "importer (fmi3SetClock in Event Mode, fmi3ActivateModelPartition in Scheduled Execution); "
    "fixed periodic, without intervalDecimal, because its interval is the fixed parameter Ts: "
    "inquire it with fmi3GetIntervalDecimal in Initialization Mode (FMI 3.0.2, 2.2.8.2); without "
    "Event Mode (eventModeUsed = false) the FMU samples inside fmi3DoStep itself")
#: The controller's clocked variables, by key: the command and the law's state.
CLOCKED_KEYS = ("u", "xm", "xi")


def clocked_vrs(iface):
    """The value references clocked by the controller's Clock (none for the plant)."""
    if iface.kind != "controller":
        return []
    return sorted(vr for key in CLOCKED_KEYS for vr in iface.vrs(key) if vr is not None)


def model_description3(iface, guid, version, flavour="native"):
    """modelDescription.xml (bytes), FMI 3.0, of ``iface``'s FMU in ``flavour``: the native
    ``<identifier>Native`` or the Python ``<identifier>`` (``guid``: its instantiationToken, also
    in the binary's generated header). The flavours differ only in ``needsExecutionTool`` (the
    Python flavour needs a Python with numpy and scipy) and the description."""
    if flavour not in ("python", "native"):
        raise ValueError(f"flavour must be python or native, got {flavour!r}")
    native = flavour == "native"
    ident = iface.model_identifier + ("Native" if native else "")
    for reserved in (TIME_NAME, CLOCK_NAME):
        if any(v.name == reserved for v in iface.variables):
            raise BuildError(f"{ident}: a variable is named {reserved!r}, the name of the FMI 3.0 "
                             f"FMU's {'independent variable' if reserved == TIME_NAME else 'Clock'}")
    clocked = clocked_vrs(iface)
    clock_vr = len(iface.variables) + 1
    description = iface.description + (" (native C, designs when initialization ends)" if native
                                       else " (Python, pythonfmu behind an FMI 3.0 binding of its own)")
    if clocked:
        description += (
            "; its sampling is the input Clock sample, fixed periodic with the interval Ts (a fixed "
            "parameter, hence not constant and without intervalDecimal: fmi3GetIntervalDecimal in "
            "Initialization Mode), u and the law's state clocked by it")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": ident, "instantiationToken": guid,
        "description": description,
        "author": "multiscale-fmu project", "version": version,
        "generationTool": f"multiscale-fmu {version}",
        "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "variableNamingConvention": "structured"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": ident, "needsExecutionTool": "false" if native else "true",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "true",
        "providesEvaluateDiscreteStates": "false"})
    if clocked:
        ET.SubElement(root, "ScheduledExecution", {
            "modelIdentifier": ident, "needsExecutionTool": "false" if native else "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
            "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
            "providesPerElementDependencies": "false"})

    used = sorted({v.unit for v in iface.variables if v.type == "Real" and v.unit} | {"s"})
    units = ET.SubElement(root, "UnitDefinitions")
    for name in used:
        unit = ET.SubElement(units, "Unit", name=name)
        exponents = iface.units.get(name, {"s": 1} if name == "s" else None)
        if exponents is None:
            raise BuildError(f"{ident}: unit {name!r} has no definition")
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
    categories = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=name,
                      description=text.replace("fmi2", "fmi3"))
    start, stop = DEFAULT_EXPERIMENT
    ET.SubElement(root, "DefaultExperiment", startTime=repr(start), stopTime=repr(stop),
                  stepSize=repr(float(iface.spec.Ts)))

    variables = ET.SubElement(root, "ModelVariables")
    time_vr = len(iface.variables)
    ET.SubElement(variables, "Float64", {
        "name": TIME_NAME, "valueReference": str(time_vr),
        "description": "simulation time (the independent variable)",
        "causality": "independent", "variability": "continuous", "unit": "s"})
    if clocked:
        ET.SubElement(variables, "Clock", {
            "name": CLOCK_NAME, "valueReference": str(clock_vr), "description": CLOCK_DESCRIPTION,
            "causality": "input", "variability": "discrete", "intervalVariability": "fixed",
            "priority": "0", "supportsFraction": "true"})
    for vr, var in enumerate(iface.variables):
        attrs = {"name": var.name, "valueReference": str(vr), "description": var.description,
                 "causality": var.causality, "variability": var.variability}
        if var.causality == "parameter":
            attrs["initial"] = "exact"
        elif var.causality in ("output", "calculatedParameter"):
            attrs["initial"] = "calculated"
        if var.causality in ("parameter", "input") and var.start is not None:
            attrs["start"] = _number(var.start, var.type, var.name)
        if var.type == "Real" and var.unit:
            attrs["unit"] = var.unit
        if vr in clocked:
            attrs["clocks"] = str(clock_vr)
        ET.SubElement(variables, TYPES[var.type], attrs)

    inputs = [vr for vr, var in enumerate(iface.variables) if var.causality == "input"]
    structure = ET.SubElement(root, "ModelStructure")
    for vr, var in enumerate(iface.variables):
        if var.causality == "output":
            deps = inputs + [clock_vr] if vr in clocked else []
            ET.SubElement(structure, "Output", valueReference=str(vr),
                          dependencies=" ".join(str(d) for d in deps))
    for vr, var in enumerate(iface.variables):
        if vr in clocked:
            continue
        if var.causality in ("output", "calculatedParameter"):
            deps = _initial_dependencies(iface, var)
            ET.SubElement(structure, "InitialUnknown", valueReference=str(vr),
                          dependencies=" ".join(str(d) for d in deps))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_description(model_identifier, sources):
    """sources/buildDescription.xml (bytes), FMI 3.0: the C files to compile for
    ``model_identifier`` (headers beside them; the FMI 3.0 headers from the importer)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    for f in sources:
        ET.SubElement(files, "SourceFile", name=f)
    ET.SubElement(config, "Library", name="m", external="true", description="the C math library (libm)")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
