"""Zip archives (.fmu, .ssp) whose members have normal permissions and file-type bits.

``zipfile`` copies a file's mode from the disk (temporary files are 0600) and
``writestr`` writes none; some importers extract with those bits. Every member
here is a regular file, 0644, or 0755 for a shared library.
"""

import time
import zipfile

__all__ = ["Archive"]

REGULAR, EXECUTABLE = 0o100644, 0o100755


class Archive:
    """A new zip archive at ``path``; use as a context manager."""

    def __init__(self, path):
        self._zip = zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED)
        self._stamp = time.localtime(time.time())[:6]

    def add(self, name, data, executable=None):
        """Add ``data`` (bytes or str) as member ``name``; libraries (.so, .dll, .dylib) are 0755."""
        if executable is None:
            executable = name.endswith((".so", ".dll", ".dylib"))
        info = zipfile.ZipInfo(name, date_time=self._stamp)
        info.compress_type = zipfile.ZIP_DEFLATED
        info.create_system = 3                      # Unix: external_attr holds the mode
        info.external_attr = (EXECUTABLE if executable else REGULAR) << 16
        self._zip.writestr(info, data.encode() if isinstance(data, str) else data)

    def add_file(self, name, path):
        with open(path, "rb") as f:
            self.add(name, f.read())

    def close(self):
        self._zip.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
