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


SPECS = ROOT / "fmu_src" / "maglev_core" / "specs"


@pytest.fixture(scope="session")
def spec_dir(tmp_path_factory):
    """The shipped specs' FMUs, both flavours: MaglevX, SixAxis, FlexibleAxis (build_fmu --spec)."""
    import build_fmu

    out = tmp_path_factory.mktemp("spec_fmus")
    for name in ("maglev_x", "six_axis", "flexible_axis"):
        build_fmu.build(out, spec=SPECS / f"{name}.json")
    return out
