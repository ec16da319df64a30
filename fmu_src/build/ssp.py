"""An SSP 1.0 archive of the closed loop: both FMUs in resources/, one SystemStructure.ssd."""

import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .archive import Archive
from .errors import BuildError

__all__ = ["write_ssp"]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"


def write_ssp(path, name, fmus, connections, parameters, step_size=2e-4, stop_time=0.3):
    """Write the archive; return its path.

    Parameters
    ----------
    fmus : dict
        Instance name -> .fmu file.
    connections : list of (src, src_var, dst, dst_var)
    parameters : dict
        Instance -> {variable: (type, value)}: the experiment's parameter bindings.

    The outputs and the connected inputs of each FMU are its connectors, with
    units (the other inputs keep their start values; fmpy.ssp fails on an
    unconnected input connector with an UnboundLocalError); the step size is
    an OpenModelica annotation (OMSimulator; it reads only the first
    annotation of a system, so this one comes first) and an OSP one
    (libcosim), the stop time the DefaultExperiment (with OMSimulator's result-file annotation:
    without it OMSimulator warns of deprecated content).
    """
    for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV), ("osp", OSP), ("oms", OMS)):
        ET.register_namespace(prefix, uri)
    q = lambda ns, tag: f"{{{ns}}}{tag}"  # noqa: E731
    root = ET.Element(q(SSD, "SystemStructureDescription"), version="1.0", name=name)
    system = ET.SubElement(root, q(SSD, "System"), name=name)
    elements = ET.SubElement(system, q(SSD, "Elements"))
    connected = {(b, bv) for _, _, b, bv in connections}
    for inst, fmu in fmus.items():
        comp = ET.SubElement(elements, q(SSD, "Component"), name=inst,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{Path(fmu).name}")
        conns = ET.SubElement(comp, q(SSD, "Connectors"))
        with zipfile.ZipFile(fmu) as z:
            md = ET.fromstring(z.read("modelDescription.xml"))
        for sv in md.find("ModelVariables"):
            kind = sv.get("causality")
            if kind == "output" or (kind == "input" and (inst, sv.get("name")) in connected):
                con = ET.SubElement(conns, q(SSD, "Connector"), name=sv.get("name"), kind=kind)
                typed = next(iter(sv))                  # Real, Integer or Boolean
                unit = typed.get("unit")
                ET.SubElement(con, q(SSC, typed.tag), **({"unit": unit} if unit else {}))
        values = parameters.get(inst)
        if values:
            binding = ET.SubElement(ET.SubElement(comp, q(SSD, "ParameterBindings")),
                                    q(SSD, "ParameterBinding"))
            pset = ET.SubElement(ET.SubElement(binding, q(SSD, "ParameterValues")),
                                 q(SSV, "ParameterSet"), version="1.0", name="experiment")
            params = ET.SubElement(pset, q(SSV, "Parameters"))
            for var, (kind, value) in values.items():
                if kind == "Real" and not math.isfinite(value):
                    # xs:double's INF is refused or mangled by importers (docs/design.md,
                    # "No limit"); a limit that is off is 0
                    raise BuildError(f"{inst}.{var}: an SSP parameter value must be finite, got {value!r}")
                par = ET.SubElement(params, q(SSV, "Parameter"), name=var)
                ET.SubElement(par, q(SSV, kind), value=repr(value))
    links = ET.SubElement(system, q(SSD, "Connections"))
    for a, av, b, bv in connections:
        ET.SubElement(links, q(SSD, "Connection"), startElement=a, startConnector=av,
                      endElement=b, endConnector=bv)
    annotations = ET.SubElement(system, q(SSD, "Annotations"))
    oms = ET.SubElement(ET.SubElement(ET.SubElement(annotations, q(SSC, "Annotation"), type="org.openmodelica"),
                                      q(OMS, "Annotations")), q(OMS, "SimulationInformation"))
    ET.SubElement(oms, q(OMS, "FixedStepMaster"), description="oms-ma", stepSize=repr(step_size),
                  absoluteTolerance="0.0001", relativeTolerance="0.0001")
    ann = ET.SubElement(annotations, q(SSC, "Annotation"), type="com.opensimulationplatform")
    algo = ET.SubElement(ann, q(OSP, "Algorithm"))
    ET.SubElement(algo, q(OSP, "FixedStepAlgorithm"), baseStepSize=repr(step_size))
    experiment = ET.SubElement(root, q(SSD, "DefaultExperiment"), startTime="0",
                               stopTime=repr(stop_time))
    # OMSimulator warns "Wrong/deprecated content detected" on a DefaultExperiment without its
    # vendor annotation (Model.cpp takes a missing ssc:Annotation for the old ssd:Annotation);
    # this is the one it writes itself: the result file, every step logged, its buffer size
    sim = ET.SubElement(ET.SubElement(ET.SubElement(ET.SubElement(
        experiment, q(SSD, "Annotations")), q(SSC, "Annotation"), type="org.openmodelica"),
        q(OMS, "Annotations")), q(OMS, "SimulationInformation"))
    sim.set("resultFile", f"{name}_res.mat")
    sim.set("loggingInterval", "0")
    sim.set("bufferSize", "10")
    ET.indent(root)
    with Archive(path) as z:
        z.add("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for fmu in fmus.values():
            z.add_file(f"resources/{Path(fmu).name}", fmu)
    return Path(path)
