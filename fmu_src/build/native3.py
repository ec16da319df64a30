"""The native flavour as FMI 3.0 co-simulation FMUs: the same model sources as :mod:`.native`
with the FMI 3.0 binding (``native/fmi3/fmi3_native.c``) instead of the FMI 2.0 one.

``sources/`` holds the same C files and generated ``model.h`` / ``constants.h`` as the FMI 2.0
FMU (only the binding differs) and FMI 3.0's ``buildDescription.xml``; the binaries are
``binaries/x86_64-linux/<id>.so`` and, when mingw-w64 is installed,
``binaries/x86_64-windows/<id>.dll``, and when aarch64-linux-gnu-gcc is, ``binaries/aarch64-linux/<id>.so``
(:mod:`.cross`; FMI 3.0's platform tuples).
"""

import shutil
import uuid
from pathlib import Path

from . import cross
from .archive import Archive
from .model_description3 import build_description, model_description3
from .native import MINGW, NATIVE, _compile, constants_header, model_header

__all__ = ["build_native3", "native3_sources", "SOURCES3", "PLATFORMS3"]

#: The FMI 3.0 binding (fmi2_checksum.h, FMI-neutral, is shared with the FMI 2.0 one).
BINDING3 = {"fmi3_native.c": "fmi3", "fmi3_states.h": "fmi3", "fmi3_helpers.h": "fmi3",
            "fmi3_generic.h": "fmi3", "fmi3_clock.h": "fmi3", "fmi2_checksum.h": "fmi2"}
COMMON3 = ("fmi3_native.c", "variables.c", "rules.c", "linalg.c", "design.c")
SOURCES3 = {"controller": COMMON3 + ("controller.c",), "plant": COMMON3 + ("plant.c",)}
HEADERS3 = {kind: ("native.h", "internal.h", "fmi3_states.h", "fmi3_helpers.h", "fmi3_generic.h", "fmi3_clock.h",
                   "fmi2_checksum.h", "linalg.h",
                   "design.h", f"{kind}_state.h") for kind in ("controller", "plant")}
#: FMI 3.0 platform tuples of the binaries.
PLATFORMS3 = {"linux64": "x86_64-linux", "win64": "x86_64-windows", "aarch64": "aarch64-linux"}


def native3_sources(iface, guid, folder):
    """Write ``sources/`` of an FMI 3.0 native FMU into ``folder``; return the .c file names."""
    folder.mkdir(parents=True, exist_ok=True)
    for f in SOURCES3[iface.kind] + HEADERS3[iface.kind]:
        where = NATIVE / BINDING3[f] if f in BINDING3 else NATIVE
        shutil.copy2(where / f, folder / f)
    (folder / "model.h").write_text(model_header(iface, guid))
    (folder / "constants.h").write_text(constants_header())
    (folder / "buildDescription.xml").write_bytes(
        build_description(f"{iface.model_identifier}Native", SOURCES3[iface.kind]))
    return SOURCES3[iface.kind]


def build_native3(iface, out_dir, workdir, win64=None, aarch64=None):
    """``<id>Native.fmu``, FMI 3.0: the interface's FMU in C; win64 too if ``win64`` (default: if
    mingw-w64 is installed), aarch64-linux too if ``aarch64`` (default: if its cross compiler is)."""
    from .. import __version__

    if win64 is None:
        win64 = shutil.which(MINGW) is not None
    if aarch64 is None:
        aarch64 = cross.available("aarch64-linux")
    ident = f"{iface.model_identifier}Native"
    guid = "{" + str(uuid.uuid4()) + "}"
    md = model_description3(iface, guid, __version__)
    src = Path(workdir) / f"{ident}.fmi3" / "sources"
    sources = native3_sources(iface, guid, src)
    binaries = {"linux64": _compile("gcc", src, sources, Path(workdir) / f"{ident}.fmi3.so",
                                    ["-fPIC", "-lm"])}
    if win64:
        binaries["win64"] = _compile(MINGW, src, sources, Path(workdir) / f"{ident}.fmi3.dll",
                                     ["-D__USE_MINGW_ANSI_STDIO=1", "-static-libgcc", "-s"])
    if aarch64:
        binaries["aarch64"] = cross.compile_for("aarch64-linux", src, sources,
                                                Path(workdir) / f"{ident}.fmi3.aarch64.so")
    ext = {"linux64": ".so", "win64": ".dll", "aarch64": ".so"}
    fmu = Path(out_dir) / f"{ident}.fmu"
    with Archive(fmu) as z:
        z.add("modelDescription.xml", md)
        for platform, binary in binaries.items():
            z.add_file(f"binaries/{PLATFORMS3[platform]}/{ident}{ext[platform]}", binary)
        for f in sorted(src.iterdir()):
            z.add_file(f"sources/{f.name}", f)
    return fmu
