"""Shared fixtures: the control core on sys.path, the FMUs built once per session."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "fmu_src"))
sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Build, validate and smoke-run all four FMUs into a fresh folder (build_fmu.build)."""
    import build_fmu

    out = tmp_path_factory.mktemp("fmus")
    build_fmu.build(out, native=True)
    return out
