"""The Python flavour: pythonfmu's FMU with our binary shim and a completed modelDescription.

1. pythonfmu builds the FMU from a slave script, with the control core
   ``maglev_core`` and ``slave_base.py`` inside it as project files;
2. its binary is replaced by the shim ``shim/fmi2_shim.c`` (compiled here with
   gcc; it forwards to pythonfmu's library, shipped beside it, and fixes its
   error statuses, logging and resource handling);
3. the modelDescription is completed (:mod:`.model_description`).
"""

import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .archive import Archive
from .errors import BuildError
from .model_description import complete
from .paths import PLATFORM, SRC, fmi_headers

__all__ = ["compile_shim", "build_python_fmu", "python_env", "INNER_LIBRARY"]

INNER_LIBRARY = "libpythonfmu-export.so"
PROJECT_FILES = (SRC / "maglev_core", SRC / "slave_base.py")


def compile_shim(workdir):
    """Compile the shim with gcc against fmpy's FMI 2.0 headers; return the .so path."""
    out = Path(workdir) / "shim.so"
    cmd = ["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-Wno-format-truncation",
           f"-I{fmi_headers()}",
           f"-I{SRC / 'native'}",
           str(SRC / "shim" / "fmi2_shim.c"), "-o", str(out), "-ldl", "-lpthread"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError("gcc not found: the FMU binary shim needs a C compiler") from None
    if proc.returncode != 0:
        raise BuildError(f"compiling the shim failed:\n{proc.stderr}")
    return out


def python_env(guid):
    """resources/python_env.txt: the FMU's GUID, and the libpython and site-packages of the
    building Python.

    The shim checks fmi2Instantiate's GUID against this one, and uses the
    others only in a process without Python (a C host): a pythonfmu FMU runs
    with the interpreter and packages of the machine it meets.
    """
    lib = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("INSTSONAME") or "")
    paths = [p for p in sys.path if p.endswith("site-packages")]
    return f"guid={guid}\nlibpython={lib}\nhome={sys.base_prefix}\npath={':'.join(paths)}\n"


def _repack(raw_fmu, out_fmu, model_identifier, shim, md_bytes):
    """Write ``out_fmu``: pythonfmu's archive with our binaries and modelDescription."""
    inner = None
    with zipfile.ZipFile(raw_fmu) as zin, Archive(out_fmu) as zout:
        for item in zin.infolist():
            name = item.filename
            if name == "modelDescription.xml" or name.endswith("/"):
                continue
            if name.startswith("binaries/"):
                if name == f"binaries/{PLATFORM}/{model_identifier}.so":
                    inner = zin.read(item)
                continue   # other platforms: no shim built for them
            zout.add(name, zin.read(item))
        if inner is None:
            raise BuildError(f"{model_identifier}: pythonfmu wrote no {PLATFORM} binary")
        zout.add(f"binaries/{PLATFORM}/{INNER_LIBRARY}", inner)
        zout.add_file(f"binaries/{PLATFORM}/{model_identifier}.so", shim)
        zout.add("modelDescription.xml", md_bytes)
        guid = ET.fromstring(md_bytes).get("guid")
        zout.add("resources/python_env.txt", python_env(guid))


def build_python_fmu(script, iface, out_dir, workdir, shim):
    """``<out_dir>/<model identifier>.fmu`` from a slave script whose class serves ``iface``."""
    from pythonfmu import FmuBuilder

    raw = FmuBuilder.build_FMU(script, dest=Path(workdir) / "raw", project_files=PROJECT_FILES,
                               canHandleVariableCommunicationStepSize=True,
                               canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    with zipfile.ZipFile(raw) as z:
        md = complete(z.read("modelDescription.xml"), iface)
    fmu = Path(out_dir) / f"{iface.model_identifier}.fmu"
    _repack(raw, fmu, iface.model_identifier, shim, md)
    return fmu
