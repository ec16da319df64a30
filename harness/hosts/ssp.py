"""Run an SSP 1.0 system of co-simulation FMUs with the harness's master.

Reads ``SystemStructure.ssd`` from the archive: components (FMU sources),
their parameter bindings (values inline in the .ssd), the connections, the
DefaultExperiment and the step size of an OSP FixedStepAlgorithm annotation.
Nested systems, parameter mappings and external .ssv files are refused with a
message rather than ignored.
"""

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..runtime.fmu import Fmu
from ..runtime.master import Connection, run

__all__ = ["SspSystem", "read_ssp", "run_ssp"]

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}


@dataclass
class SspSystem:
    """What :func:`read_ssp` found: FMU paths (extracted), parameters, connections, experiment."""

    name: str
    components: dict                    # instance -> extracted .fmu path
    parameters: dict                    # instance -> {variable: value}
    connections: list
    start_time: float = 0.0
    stop_time: float = None
    step_size: float = None
    folder: str = field(default=None, repr=False)


def read_ssp(path):
    """Parse the archive at ``path`` (extracting its FMUs to a temporary folder)."""
    folder = tempfile.mkdtemp(prefix="ssp_")
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    root = ET.parse(Path(folder) / "SystemStructure.ssd").getroot()
    system = root.find("ssd:System", NS)
    if system is None:
        raise ValueError(f"{path}: SystemStructure.ssd has no System")
    components, parameters = {}, {}
    for el in system.find("ssd:Elements", NS):
        if el.tag != f"{{{NS['ssd']}}}Component":
            raise ValueError(f"{path}: element {el.get('name')!r} is not a Component "
                             "(nested systems are not supported)")
        name = el.get("name")
        components[name] = str(Path(folder) / el.get("source"))
        values = {}
        for binding in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if binding.get("source"):
                raise ValueError(f"{path}: {name}: external parameter file "
                                 f"{binding.get('source')!r} is not supported")
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise ValueError(f"{path}: {name}: parameter mappings are not supported")
            for par in binding.findall(".//ssv:Parameter", NS):
                typed = par[0]
                kind = typed.tag.split("}")[1]
                raw = typed.get("value")
                values[par.get("name")] = {"Real": float, "Integer": int,
                                           "Boolean": lambda v: v in ("true", "1"),
                                           "String": str}[kind](raw)
        parameters[name] = values
    connections = [Connection(c.get("startElement"), c.get("startConnector"),
                              c.get("endElement"), c.get("endConnector"))
                   for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    sys = SspSystem(name=system.get("name"), components=components, parameters=parameters,
                    connections=connections, folder=folder)
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is not None:
        sys.start_time = float(exp.get("startTime", 0.0))
        sys.stop_time = float(exp.get("stopTime")) if exp.get("stopTime") else None
    algo = system.find(".//osp:FixedStepAlgorithm", NS)
    if algo is not None:
        sys.step_size = float(algo.get("baseStepSize"))
    return sys


def run_ssp(path, order="jacobi", step_size=None, stop_time=None, progress=False):
    """Run the system with :func:`~multiscale_fmu.harness.runtime.master.run`; returns its Result.

    The step size and stop time default to the archive's; the order defaults
    to Jacobi, as in libcosim. Instances step in the order the .ssd lists them.
    """
    sys = read_ssp(path)
    h = step_size or sys.step_size
    stop = stop_time if stop_time is not None else sys.stop_time
    if not h or stop is None:
        raise ValueError(f"{path}: give a step size and a stop time (the archive has "
                         f"step {sys.step_size}, stop {sys.stop_time})")
    try:
        fmus = [Fmu(p, name, sys.parameters.get(name)) for name, p in sys.components.items()]
        n_steps = int(round((stop - sys.start_time) / h)) + 1
        return run(fmus, sys.connections, {}, h, n_steps, order=order, t0=sys.start_time,
                   progress=progress)
    finally:
        shutil.rmtree(sys.folder, ignore_errors=True)
