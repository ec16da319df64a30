"""The realism parameters at their defaults leave the loop bit for bit as the version before
them: runs recorded with the FMUs of commit b893b74 (before actuator limits, stops, sensing
and the force law existed; ``tests/data/defaults_v0.npz``, every 4th row of 0.2 s) against
the same runs now (equal bit for bit where the file was made; asserted to 1e-12 of each
column's peak).

The file was made in a checkout of that commit with its FMUs built, by running for each
flavour and mode ``Scenario(mode, amplitude=1e-3, duration=0.2, noise_pos=2.5e-9, seed=3,
loads=[(0.1, 0.2)], flavour)`` and keeping the columns below; it cannot be regenerated from
this version, which is the point of it.
"""

from pathlib import Path

import numpy as np
import pytest

from multiscale_fmu.harness.runtime.scenario import Scenario, simulate

pytestmark = pytest.mark.fmu

GOLDEN = Path(__file__).parent / "data" / "defaults_v0.npz"
COLS = ("plant.x_pos", "plant.x_vel", "plant.y_pos", "controller.u", "controller.xi",
        "controller.xm_pos")


@pytest.mark.parametrize("flavour", ["python", "native"])
@pytest.mark.parametrize("mode", ["conventional", "multiscale", "switching", "reset"])
def test_defaults_are_the_previous_version_bit_for_bit(fmu_dir, flavour, mode):
    golden = np.load(GOLDEN)
    res = simulate(Scenario(mode=mode, amplitude=1e-3, duration=0.2, noise_pos=2.5e-9, seed=3,
                            loads=[(0.1, 0.2)], flavour=flavour), fmu_dir)
    for c in COLS:
        old = golden[f"{flavour}/{mode}/{c}"]
        assert len(old) == 251
        new = np.asarray(res[c])[::4]
        # bit for bit on the machine that made the file; 1e-12 leaves room for another
        # machine's BLAS and libm in the design (Riccati) and the discretization (expm)
        assert np.max(np.abs(new - old)) <= 1e-12 * np.max(np.abs(old)), c
