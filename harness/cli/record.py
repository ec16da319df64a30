"""``--record FILE``: a measuring command writes what it measured into a Markdown page.

The pages under ``docs/`` (results, speed, robustness) are written this way, so no number in
them can drift from the code: each page names the command that wrote it, when and on what
machine, and holds the command's own output (and, for ``paper``, its report's tables). Rerun
the command to refresh the page.
"""

import io
import os
import platform
import shlex
import sys
import time
from contextlib import redirect_stdout
from importlib import metadata
from pathlib import Path

__all__ = ["add_record_option", "recording", "write_page", "machine", "TITLES"]

#: The title of each command's page.
TITLES = {"paper": "Results: the paper's experiments and those beyond it",
          "bench": "Speed: the cost of a closed-loop step in every host",
          "sweep": "Robustness: a sweep of the closed loop",
          "demo": "The default co-simulation", "claims": "The paper's claims on a pair"}


def add_record_option(parser):
    parser.add_argument("--record", type=Path, metavar="FILE",
                        help="also write what this command measured into a Markdown page "
                             "(the command line, the machine, its output)")


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, text):
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self):
        for s in self.streams:
            s.flush()


def machine():
    """The machine in one line: system, cores, load average, the numeric packages' versions."""
    try:
        load = f", load average {os.getloadavg()[0]:.2f} when it started"
    except OSError:
        load = ""
    versions = ", ".join(f"{name} {metadata.version(name)}" for name in ("numpy", "scipy", "fmpy")
                         if _installed(name))
    return (f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores{load}; "
            f"Python {platform.python_version()}, {versions}")


def _installed(name):
    try:
        metadata.version(name)
        return True
    except metadata.PackageNotFoundError:
        return False


class recording:
    """Capture the command's output (it still prints) and, if it succeeds, write the page."""

    def __init__(self, args, argv):
        self.args, self.argv = args, list(argv if argv is not None else sys.argv[1:])
        self.buffer = io.StringIO()
        self.machine = machine()
        self.started = time.strftime("%Y-%m-%d %H:%M %Z")
        self._redirect = redirect_stdout(_Tee(sys.stdout, self.buffer))

    def __enter__(self):
        self._redirect.__enter__()
        return self

    def __exit__(self, kind, exc, tb):
        self._redirect.__exit__(kind, exc, tb)
        return False

    def write(self, extra=""):
        """Write the page (``extra``: Markdown after the output, e.g. the report's tables)."""
        command = " ".join(["multiscale-fmu"] + [shlex.quote(a) for a in self.argv])
        output = self.buffer.getvalue() if getattr(self.args, "record_output", True) else ""
        write_page(self.args.record, TITLES.get(self.args.command, self.args.command), command,
                   output, extra, self.machine, self.started)


def write_page(path, title, command, output, extra="", where=None, started=None):
    """A page of measurements: ``title``, the ``command`` that wrote it, when and on what machine,
    its ``output`` (a text block) and ``extra`` Markdown; written whole (a temporary file
    renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", "",
             f"Written by `{command}` on {started or time.strftime('%Y-%m-%d %H:%M %Z')}, on "
             f"{where or machine()}. Every number below is that run's; rerun the command to "
             "refresh this page.", ""]
    if output.strip():
        lines += ["```text", output.rstrip(), "```", ""]
    if extra:
        lines += [extra.rstrip(), ""]
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines))
    os.replace(tmp, path)
    print(f"recorded {path}")
