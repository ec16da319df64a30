"""Every byte of a serialized FMU state is covered (issue 16): a state with any one byte
changed is refused by fmi2DeSerializeFMUstate, in both flavours, controller and plant.

The oracle is a property of the check, not a sample of tampering: FNV-1a's step per byte
(xor, then a multiplication by an odd number modulo 2^64) is a bijection of the hash, so two
strings of one length that differ in one byte have different checksums; the Python flavour's
checksum covers every byte but its own field (the header's magic, format, GUID with its
padding, machine state and t_next, then the payload), the native flavour's the State and its
header is compared field by field (magic, format, the whole GUID field, size). The test flips
every byte of each blob (xor 0xff, and xor 0x01: a single bit), and the untampered blob is
still taken afterwards.
"""

import pytest

from multiscale_fmu.harness.runtime.fmu import Fmu, FmuError

pytestmark = pytest.mark.fmu
H = 2e-4
#: The refusals a tampered state may get, by the field it hits.
REFUSALS = ("the state is damaged (truncated or altered: its checksum does not match)",
            "not a serialized state of this FMU",
            "a state of another FMU",
            "the state is not valid")


def _blob(f, kind):
    if kind == "controller":
        f.initialize(0.0, {"mode": 2})
        f.set("r", 1e-3)
    else:
        f.initialize(0.0, {"delay": 2})
        f.set("u", 0.5)
    for k in range(7):
        f.do_step(k * H, H)
    state = f.get_state()
    try:
        return f.serialize_state(state)
    finally:
        f.free_state(state)


@pytest.mark.parametrize("name, kind", [("MultiscaleController", "controller"),
                                        ("MultiscaleControllerNative", "controller"),
                                        ("MaglevPlant", "plant"), ("MaglevPlantNative", "plant")])
def test_every_single_byte_change_of_a_serialized_state_is_refused(fmu_dir, name, kind):
    f = Fmu(fmu_dir / f"{name}.fmu", "s")
    try:
        blob = _blob(f, kind)
        accepted, reasons = [], set()
        for mask in (0xFF, 0x01):
            for k in range(len(blob)):
                bad = bytearray(blob)
                bad[k] ^= mask
                try:
                    state = f.deserialize_state(bytes(bad))
                except FmuError as exc:
                    hit = [r for r in REFUSALS if r in exc.reason]
                    assert hit, (k, exc.reason)
                    reasons.add(hit[0])
                    continue
                accepted.append((k, mask))
                f.free_state(state)
        assert not accepted, f"{len(accepted)} of {2 * len(blob)} tampered states taken: {accepted[:10]}"
        assert REFUSALS[0] in reasons                  # the checksum refused the payload's bytes
        state = f.deserialize_state(blob)              # the state itself is still taken
        f.set_state(state)
        f.free_state(state)
    finally:
        f.close()
