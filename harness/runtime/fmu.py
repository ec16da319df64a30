"""The harness's view of an FMU, whatever its FMI version: :func:`Fmu` opens an instance.

The harness knows an FMU only through its modelDescription, by variable name, as FMPy and
libcosim do. :func:`Fmu` reads the description and returns the wrapper of the FMU's FMI
version; each wrapper (:class:`~.fmi2.Fmu2` for FMI 2.0, :class:`~.fmi3.Fmu3` for FMI 3.0
co-simulation) has the same methods, which are all the runtime uses (an FMI 3.0 description's
types are named as FMI 2.0's, ``Float64`` as ``Real``: see :mod:`.fmi3`):

* ``initialize(start_time, start_values)``, ``reinitialize``, ``reset``, ``close``;
* ``vr(name)``, ``set(name, value)``, ``get(names)``, ``md``, ``variables``, ``messages``,
  ``last_reason()``;
* ``get_state``, ``set_state``, ``free_state``, ``serialize_state``, ``deserialize_state``;
* the per-step calls on raw addresses: ``get_real_at``, ``get_boolean_at``, ``do_step``,
  ``raw_calls()`` (the Python loop) and ``raw_addresses()`` (the compiled loop), each
  returning or checking the FMI status with :class:`FmuError`.

Extraction happens once per file and process: instances of one FMU share its folder and so
its loaded binary, as in any importer that instantiates an FMU several times; the folders are
removed when the process exits.
"""

import atexit
import os
import shutil
import tempfile

from fmpy import extract, read_model_description

from .errors import STATUS, FmuError

__all__ = ["Fmu", "FmuError", "model_description", "file_key", "STATUS"]

_EXTRACTED = {}


_REAL = {}


def file_key(path):
    """The FMU file as a version: ``(real path, mtime, size)`` (a rebuilt FMU is another)."""
    st = os.stat(path)
    real = _REAL.get(path)
    if real is None:
        real = _REAL[path] = os.path.realpath(path)
    return real, st.st_mtime_ns, st.st_size


def _extracted(path):
    """``(folder, model description)`` of the FMU at ``path``, once per process and file version."""
    key = file_key(path)
    entry = _EXTRACTED.get(key)
    if entry is None:
        md = read_model_description(path)
        if md.fmiVersion.startswith("3."):
            from .fmi3 import FMI3_TYPES, fmi3_types

            types = fmi3_types(md)
            for v in md.modelVariables:     # the harness's type names are FMI 2.0's
                types[v.name] = v.type
                v.type = FMI3_TYPES.get(v.type, v.type)
        entry = (extract(path, tempfile.mkdtemp(prefix="fmu_")), md)
        _EXTRACTED[key] = entry
    return entry


def model_description(path):
    """The FMU's model description (fmpy's), read once per process and file version."""
    return _extracted(str(path))[1]


@atexit.register
def _remove_extracted():
    for folder, _ in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)


def Fmu(path, instance_name, parameters=None, logging=False, drive="cs"):  # noqa: N802 (it makes an instance)
    """An instance of the co-simulation FMU at ``path``, in the wrapper of its FMI version.

    Parameters
    ----------
    path : str or Path
        The .fmu file.
    instance_name : str
    parameters : dict, optional
        Start values by variable name (parameters and inputs), set in initialization mode
        before it ends.
    logging : bool
        Pass ``loggingOn`` to the FMU; warnings and errors are recorded either way.
    drive : str
        How an FMI 3.0 FMU with an input Clock is driven: ``cs``, ``event`` or ``scheduled``
        (:data:`.fmi3.DRIVES`); an FMI 2.0 FMU only ``cs``.
    """
    extracted = _extracted(str(path))
    version = extracted[1].fmiVersion
    if version == "2.0":
        from .fmi2 import Fmu2

        if drive != "cs":
            raise FmuError(instance_name, "fmi2Instantiate", 3, f"{os.path.basename(str(path))} is "
                           f"an FMI 2.0 FMU: it has no clock to drive by {drive} (FMI 3.0 only)")
        return Fmu2(path, instance_name, parameters, logging, extracted=extracted)
    if version.startswith("3.") and (extracted[1].coSimulation is not None or
                                     extracted[1].scheduledExecution is not None):
        from .fmi3 import Fmu3

        return Fmu3(path, instance_name, parameters, logging, extracted=extracted, drive=drive)
    raise FmuError(instance_name, "fmiInstantiate", 4, f"{os.path.basename(str(path))} is an FMI "
                   f"{version} FMU: this harness runs FMI 2.0 and 3.0 co-simulation FMUs")
