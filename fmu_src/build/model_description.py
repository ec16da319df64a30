"""The modelDescription.xml of an FMU, written from its variable table: one writer, both flavours.

:func:`model_description` makes the whole FMI 2.0 co-simulation description from an
:class:`~multiscale_fmu.interface.spec.Interface`: the variables in value-reference order
(their causality, variability, initial, type, start, unit and description), the
UnitDefinitions of the units they use, the log categories, the DefaultExperiment (5 kHz), and
the ModelStructure:

* Outputs with ``dependencies=""``: in co-simulation the outputs change only in fmi2DoStep,
  no output depends directly on an input;
* InitialUnknowns with their real dependencies, the parameters (and for a plant the noise
  inputs) each one is computed from when initialization ends. No controller output depends
  on an input then, so an importer that sorts the initialization (OMSimulator) sees no
  algebraic loop between controller and plant.

The flavours differ only in the capabilities: the Python flavour needs an execution tool (a
Python with numpy and scipy); the native one lists its ``sources/``. pythonfmu is not needed
to write either (its own description of the Python FMU is replaced by this one).
"""

import math
import time
import xml.etree.ElementTree as ET

from .errors import BuildError

__all__ = ["model_description", "LOG_CATEGORIES", "DEFAULT_EXPERIMENT"]

#: The log categories both flavours log under.
LOG_CATEGORIES = (("logStatusWarning", "Log messages with fmi2Warning status."),
                  ("logStatusDiscard", "Log messages with fmi2Discard status."),
                  ("logStatusError", "Log messages with fmi2Error status."),
                  ("logStatusFatal", "Log messages with fmi2Fatal status."),
                  ("logAll", "Log all messages."))
#: startTime, stopTime of the DefaultExperiment; its stepSize is the controller's Ts.
DEFAULT_EXPERIMENT = (0.0, 0.1)
#: Keys of the design problem the controller's calculated parameters depend on.
_DESIGN_KEYS = {"A", "B", "Cp", "Q", "R", "Ts", "design"}


def _initial_dependencies(iface, var):
    """Value references a variable depends on when initialization ends."""
    key, *idx = var.targets[0]
    if var.causality == "calculatedParameter":
        wanted = lambda t: t[0] in _DESIGN_KEYS  # noqa: E731
    else:
        sources = {"x": ("x0",), "y": ("x0", "n"), "xm": ("xm0",)}.get(key, ())
        wanted = lambda t: t[0] in sources and list(t[1:]) == idx  # noqa: E731
    return sorted(vr for vr, other in enumerate(iface.variables)
                  if any(wanted(t) for t in other.targets))


def _number(value, type_, name=""):
    """A start value as xs:double / xs:int / xs:boolean text. A Real start is finite: xs:double's
    INF is refused or mangled by importers (a limit that is off starts at 0; docs/design.md,
    "No limit")."""
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Integer":
        return str(int(value))
    value = float(value)
    if not math.isfinite(value):
        raise BuildError(f"{name}: a Real start value must be finite, got {value!r}")
    return repr(value)


def model_description(iface, flavour, guid, version, sources=()):
    """modelDescription.xml (bytes) of ``iface``'s FMU in ``flavour`` ("python" or "native"):
    model identifier ``<identifier>`` or ``<identifier>Native``; ``sources``: the native
    flavour's C files (its SourceFiles)."""
    if flavour not in ("python", "native"):
        raise ValueError(f"flavour must be python or native, got {flavour!r}")
    native = flavour == "native"
    ident = iface.model_identifier + ("Native" if native else "")
    description = iface.description + (" (native C, designs when initialization ends)" if native else "")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": ident, "guid": guid, "description": description,
        "author": "multiscale-fmu project", "version": version,
        "generationTool": f"multiscale-fmu {version}",
        "generationDateAndTime": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": ident, "needsExecutionTool": "false" if native else "true",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    if sources:
        files = ET.SubElement(cs, "SourceFiles")
        for f in sources:
            ET.SubElement(files, "File", name=f)

    used = sorted({v.unit for v in iface.variables if v.type == "Real" and v.unit})
    units = ET.SubElement(root, "UnitDefinitions")
    for name in used:
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in iface.units[name].items()})
    categories = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", name=name, description=text)
    start, stop = DEFAULT_EXPERIMENT
    ET.SubElement(root, "DefaultExperiment", startTime=repr(start), stopTime=repr(stop),
                  stepSize=repr(float(iface.spec.Ts)))

    variables = ET.SubElement(root, "ModelVariables")
    for vr, var in enumerate(iface.variables):
        attrs = {"name": var.name, "valueReference": str(vr), "description": var.description,
                 "causality": var.causality, "variability": var.variability}
        if var.causality == "parameter":
            attrs["initial"] = "exact"
        elif var.causality in ("output", "calculatedParameter"):
            attrs["initial"] = "calculated"
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        typed = {}
        if var.causality in ("parameter", "input") and var.start is not None:
            typed["start"] = _number(var.start, var.type, var.name)
        if var.type == "Real" and var.unit:
            typed["unit"] = var.unit
        ET.SubElement(sv, var.type, typed)

    structure = ET.SubElement(root, "ModelStructure")
    outputs = [vr for vr, v in enumerate(iface.variables) if v.causality == "output"]
    initial = [vr for vr, v in enumerate(iface.variables)
               if v.causality in ("output", "calculatedParameter")]
    if outputs:
        node = ET.SubElement(structure, "Outputs")
        for vr in outputs:
            ET.SubElement(node, "Unknown", index=str(vr + 1), dependencies="")
    if initial:
        node = ET.SubElement(structure, "InitialUnknowns")
        for vr in initial:
            deps = _initial_dependencies(iface, iface.variables[vr])
            ET.SubElement(node, "Unknown", index=str(vr + 1),
                          dependencies=" ".join(str(d + 1) for d in deps))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
