"""Completing pythonfmu's modelDescription.xml, and the native flavour's variant of it.

pythonfmu 0.7 writes no units, no InitialUnknowns and Outputs with implied
dependencies on every input. :func:`complete` adds, from the FMU's
:class:`~multiscale_fmu.interface.spec.Interface`:

* UnitDefinitions and the ``unit`` of every Real;
* ModelStructure/Outputs with ``dependencies=""``: in co-simulation the
  outputs change only in fmi2DoStep, no output depends directly on an input;
* ModelStructure/InitialUnknowns with their real dependencies, the parameters
  (and for a plant the noise inputs) each one is computed from when
  initialization ends. No controller output depends on an input then, so an
  importer that sorts the initialization (OMSimulator) sees no algebraic loop
  between controller and plant.
"""

import xml.etree.ElementTree as ET

__all__ = ["complete", "native_variant", "ORDER"]

#: FMI 2.0 schema order of the children of fmiModelDescription.
ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
         "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
         "ModelStructure")

#: Python's spellings of the special doubles -> xs:double's (a limit's start value is INF).
_XS_DOUBLE = {"inf": "INF", "-inf": "-INF", "nan": "NaN"}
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


def complete(xml_bytes, iface):
    """The modelDescription with units, ModelStructure and element order fixed (bytes)."""
    root = ET.fromstring(xml_bytes)
    variables = {v.name: v for v in iface.variables}

    # Units: a UnitDefinitions element and the unit attribute of every Real
    used = set()
    svs = root.find("ModelVariables").findall("ScalarVariable")
    for sv in svs:
        var = variables[sv.get("name")]
        real = sv.find("Real")
        if real is not None and var.unit:
            real.set("unit", var.unit)
            used.add(var.unit)
        if real is not None and real.get("start") in _XS_DOUBLE:      # Python's 'inf': xs:double's INF
            real.set("start", _XS_DOUBLE[real.get("start")])
    unit_defs = ET.Element("UnitDefinitions")
    for name in sorted(used):
        unit = ET.SubElement(unit_defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in iface.units[name].items()})
    root.append(unit_defs)

    # ModelStructure
    root.remove(root.find("ModelStructure"))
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

    root[:] = sorted(root, key=lambda el: ORDER.index(el.tag))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def native_variant(md_bytes, model_identifier, guid, sources):
    """The Python FMU's modelDescription as the native flavour's: same variables, a source FMU."""
    root = ET.fromstring(md_bytes)
    root.set("modelName", model_identifier)
    root.set("guid", guid)
    root.set("generationTool", "multiscale-fmu build_fmu.py --native")
    root.set("description", root.get("description") + " (native C, designs when initialization ends)")
    cs = root.find("CoSimulation")
    for key, value in (("modelIdentifier", model_identifier), ("needsExecutionTool", "false"),
                       ("canHandleVariableCommunicationStepSize", "true"),
                       ("canBeInstantiatedOnlyOncePerProcess", "false"),
                       ("canGetAndSetFMUstate", "true"), ("canSerializeFMUstate", "true")):
        cs.set(key, value)
    files = ET.SubElement(cs, "SourceFiles")
    for f in sources:
        ET.SubElement(files, "File", name=f)
    ET.indent(root)
    return root, ET.tostring(root, encoding="UTF-8", xml_declaration=True)
