"""Shared fixtures: the FMUs built once per session."""

from pathlib import Path

import pytest

from multiscale_fmu.build import build
from multiscale_fmu.interface.spec import SPEC_DIR as SPECS


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Build, validate and smoke-run all four FMUs into a fresh folder."""
    out = tmp_path_factory.mktemp("fmus")
    build(out, native=True)
    return out


@pytest.fixture(scope="session")
def spec_dir(tmp_path_factory):
    """The shipped specs' FMUs, both flavours: MaglevX, SixAxis, FlexibleAxis (build --spec)."""
    out = tmp_path_factory.mktemp("spec_fmus")
    for name in ("maglev_x", "six_axis", "flexible_axis"):
        build(out, spec=SPECS / f"{name}.json")
    return out


ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def fmi3_dir(tmp_path_factory):
    """The paper's FMUs, both flavours, as FMI 3.0 co-simulation FMUs (build --fmi 3 --native),
    linux only."""
    out = tmp_path_factory.mktemp("fmi3_fmus")
    build(out, native=True, fmi_version="3.0", win64=False)
    return out
