"""The native FMUs on Windows: the win64 DLLs that build_fmu.py cross-compiles with mingw-w64,
run by the win64 build of the C host (harness/hosts/fmi2_host.c) under wine (headless), equal the linux64 run.

Needs Debian's gcc-mingw-w64-x86-64 and wine64 (``.ci/run`` installs them); without
them every test here skips and says why.
"""

import io
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from multiscale_fmu.harness.hosts.chost import SOURCE as HOST_SOURCE

MINGW = "x86_64-w64-mingw32-gcc"
OBJDUMP = "x86_64-w64-mingw32-objdump"
WINE64 = "/usr/lib/wine/wine64"                # Debian's wine64: not on PATH
WINESERVER = "/usr/lib/wine/wineserver"
HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).parent / "c-code"
IDS = ("MultiscaleControllerNative", "MaglevPlantNative")

pytestmark = [pytest.mark.fmu, pytest.mark.toolchain,
              pytest.mark.skipif(shutil.which(MINGW) is None or not os.path.exists(WINE64),
                                 reason="needs gcc-mingw-w64-x86-64 and wine64 (apt-get install "
                                        "gcc-mingw-w64-x86-64 wine64)")]


def winpath(p):
    """A Linux path as wine sees it on drive Z:."""
    return "Z:" + str(Path(p).resolve()).replace("/", "\\")


@pytest.fixture(scope="module")
def wine(tmp_path_factory):
    """A private, initialized wine prefix with a persistent wineserver; its environment.

    The server runs with its output on /dev/null: started by the first run
    instead, it would inherit (and hold open) that run's stderr pipe.
    """
    root = tmp_path_factory.mktemp("wine")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(root / "home"), "WINEPREFIX": str(root / "prefix"),
           "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "winemenubuilder.exe=d;mscoree=d;mshtml=d"}
    (root / "home").mkdir()
    (root / "prefix").mkdir()
    quiet = dict(env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                 stderr=subprocess.DEVNULL)
    subprocess.run([WINESERVER, "-p"], check=True, **quiet)
    try:
        subprocess.run([WINE64, "wineboot", "-i"], check=True, timeout=300, **quiet)
        yield env
    finally:
        subprocess.run([WINESERVER, "-k"], **quiet)
        subprocess.run([WINESERVER, "-w"], **quiet)
        shutil.rmtree(root / "prefix", ignore_errors=True)      # about 700 MB


@pytest.fixture(scope="module")
def hosts(fmu_dir, tmp_path_factory):
    """Both FMUs extracted, and the host built for linux64 (gcc) and win64 (mingw-w64)."""
    root = tmp_path_factory.mktemp("win64")
    for ident in IDS:
        with zipfile.ZipFile(fmu_dir / f"{ident}.fmu") as z:
            z.extractall(root / ident)
    flags = ["-O2", "-Wall", "-Werror", f"-I{HEADERS}", str(HOST_SOURCE)]
    subprocess.run([MINGW, *flags, "-D__USE_MINGW_ANSI_STDIO=1", "-static-libgcc", "-s",
                    "-o", str(root / "fmi2_host.exe")], check=True)
    subprocess.run(["gcc", *flags, "-o", str(root / "fmi2_host"), "-ldl"], check=True)
    return root


def untimed(stderr):
    """The host's messages without its timing line ("host: N steps in S s")."""
    return "\n".join(line for line in stderr.splitlines() if not line.startswith("host: "))


def host_args(root, topath, r, n=1500):
    args, vrs = [], {}
    for ident in IDS:
        md = read_model_description(str(root / ident / "modelDescription.xml"))
        vrs[ident] = {v.name: v.valueReference for v in md.modelVariables}
        args += [topath(root / ident), ident, md.guid]
    c, p = vrs[IDS[0]], vrs[IDS[1]]
    args += [str(c[v]) for v in ("r", "y_pos", "y_vel", "u", "xi")]
    args += [str(p[v]) for v in ("u", "y_pos", "y_vel", "x_pos", "x_vel")]
    return args + [str(n), "0.0002", repr(r)]


def test_the_native_fmus_carry_win64_dlls_that_import_only_system_dlls(fmu_dir, hosts):
    for ident in IDS:
        with zipfile.ZipFile(fmu_dir / f"{ident}.fmu") as z:
            assert f"binaries/win64/{ident}.dll" in z.namelist()
    for dll in [hosts / "fmi2_host.exe"] + [hosts / i / "binaries" / "win64" / f"{i}.dll" for i in IDS]:
        out = subprocess.run([OBJDUMP, "-p", str(dll)], check=True, capture_output=True,
                             text=True).stdout
        names = {line.split(":")[1].strip().lower() for line in out.splitlines() if "DLL Name:" in line}
        assert names <= {"kernel32.dll", "msvcrt.dll"}, (dll.name, names)
        if dll.suffix == ".dll":             # exactly the fmi2 functions are exported
            table = out.split("[Ordinal/Name Pointer] Table")[1].split("\n\n")[0]
            exported = [line.split()[-1] for line in table.splitlines() if line.strip()]
            assert len(exported) == 34 and all(name.startswith("fmi2") for name in exported)


@pytest.mark.parametrize("r", [1e-3, -2e-3, 100e-9, float("nan")])
def test_the_win64_host_under_wine_equals_the_linux_run(hosts, wine, r):
    lin = subprocess.run([str(hosts / "fmi2_host")] + host_args(hosts, str, r),
                         capture_output=True, text=True, timeout=120, env={"PATH": "/usr/bin:/bin"})
    win = subprocess.run([WINE64, winpath(hosts / "fmi2_host.exe")] + host_args(hosts, winpath, r),
                         capture_output=True, text=True, timeout=120, env=wine)
    if r != r:                                       # a NaN setpoint: refused the same way
        assert lin.returncode == win.returncode == 1
        assert "inputs must be finite" in lin.stderr and untimed(win.stderr) == untimed(lin.stderr)
        return
    assert lin.returncode == 0, lin.stderr[-2000:]
    assert win.returncode == 0, win.stderr[-2000:]
    a = np.loadtxt(io.StringIO(lin.stdout), delimiter=",", skiprows=1)
    b = np.loadtxt(io.StringIO(win.stdout), delimiter=",", skiprows=1)
    assert a.shape == b.shape == (1501, 5)         # the row after initialization, then one per step
    for col in range(5):
        scale = max(np.max(np.abs(a[:, col])), 1e-300)
        assert np.max(np.abs(a[:, col] - b[:, col])) <= 1e-12 * scale, col


def test_a_bad_parameter_is_refused_under_wine_as_on_linux(hosts, wine):
    """The design runs in C on Windows too: the same refusal, the same message."""
    # the host sets only r; a zero step size is refused by fmi2DoStep in both
    args = lambda topath: host_args(hosts, topath, 1e-3, n=3)[:-2] + ["0", "1e-3"]  # noqa: E731
    lin = subprocess.run([str(hosts / "fmi2_host")] + args(str), capture_output=True, text=True,
                         timeout=120, env={"PATH": "/usr/bin:/bin"})
    win = subprocess.run([WINE64, winpath(hosts / "fmi2_host.exe")] + args(winpath),
                         capture_output=True, text=True, timeout=120, env=wine)
    assert lin.returncode == win.returncode == 1
    assert "communicationStepSize" in lin.stderr and untimed(win.stderr) == untimed(lin.stderr)
