"""The FMI 2.0 co-simulation contract of the four FMUs, judged by tests/fmi_fuzz.py.

A quick seeded subset of the fuzz test (40 sequences of up to ~40 calls per FMU) and
targeted probes. Every call runs in a child process (several sequences per process;
a crash or hang is attributed to the call in progress and the rest goes on in a fresh
process). A failure prints the counts, the first mismatches in full and the command
that replays a sequence: ``python tests/fmi_fuzz.py --fmus DIR --seed S --only NAME:I --show``.
"""

from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest

import fmi_fuzz as F

pytestmark = pytest.mark.fmu

NAMES = ("MultiscaleController", "MaglevPlant", "MultiscaleControllerNative", "MaglevPlantNative")
SEED, SEQUENCES, MAX_CALLS = 20240611, 40, 40
JOBS = 2                                  # the project's machines have two cores
PARTNER = {"MultiscaleController": "MaglevPlant", "MaglevPlant": "MultiscaleController",
           "MultiscaleControllerNative": "MaglevPlantNative",
           "MaglevPlantNative": "MultiscaleControllerNative"}


@pytest.fixture(scope="module")
def fuzz_env(fmu_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("fmi_fuzz")
    infos = F.prepare([fmu_dir / f"{name}.fmu" for name in NAMES], work)
    return {f.name: f for f in infos}, work


@pytest.fixture(scope="module")
def fuzz_reports(fuzz_env):
    infos, work = fuzz_env
    reports = F.fuzz([infos[n] for n in NAMES], SEQUENCES, SEED, timeout=20.0, batch=10, jobs=JOBS,
                     max_calls=MAX_CALLS, workdir=work)
    return {r.fmu: r for r in reports}


def _explain(rep, fmu, fmu_dir):
    return "\n" + F.format_report(rep, fmu, show=8, fmus_dir=fmu_dir)


@pytest.mark.parametrize("name", NAMES)
def test_seeded_fuzz_subset_obeys_the_contract(fuzz_reports, fuzz_env, fmu_dir, name):
    """0 crashes, hangs, illegal calls accepted, legal calls refused, non-finite values with
    fmi2OK, wrong statuses, wrong values and missing log messages."""
    rep = fuzz_reports[name]
    assert rep.sequences == SEQUENCES
    assert not rep.failed, _explain(rep, fuzz_env[0][name], fmu_dir)
    assert rep.checked == rep.calls          # without a mismatch the judge never loses track


def test_sequences_are_reproducible_and_reach_every_function_and_state(fuzz_env):
    infos, _ = fuzz_env
    cov = Counter()
    for fmu in infos.values():
        for j in range(SEQUENCES):
            seq = F.generate(fmu, SEED, j, MAX_CALLS)
            assert seq.calls == F.generate(fmu, SEED, j, MAX_CALLS).calls
            assert len(seq.calls) <= MAX_CALLS + 12
            cov.update(seq.expected_coverage)
    functions = {f for f, _ in cov}
    assert functions >= set(F.ALL_FUNCTIONS) - {"GetVersion", "GetTypesPlatform"}, \
        set(F.ALL_FUNCTIONS) - functions
    states = {s for _, s in cov}
    assert states >= {F.S_START, F.S_INST, F.S_INIT, F.S_STEP, F.S_TERM, F.S_ERR, "NULL"}, states
    for state in (F.S_INST, F.S_INIT, F.S_STEP, F.S_TERM, F.S_ERR):   # illegal calls in each state
        illegal = {f for (f, s) in cov if s == state and f in F.ALLOWED and state not in F.ALLOWED[f]}
        assert len(illegal) >= 3, (state, illegal)


# ---- targeted probes: each (probe, FMU) one child process --------------------------------

PROBES = {
    "dostep_arguments": lambda fmu, hexes: F.probe_dostep_arguments(fmu),
    "protocol": lambda fmu, hexes: F.probe_protocol(fmu),
    "set_output_and_calculated_parameter": lambda fmu, hexes: F.probe_set_computed(fmu),
    "instantiate_arguments": lambda fmu, hexes: F.probe_instantiate(fmu),
    "deserialize_garbage": lambda fmu, hexes: F.probe_deserialize(fmu, hexes.get(PARTNER[fmu.name])),
    "large_inputs": lambda fmu, hexes: F.probe_large_inputs(fmu),
    "plant_overflow": lambda fmu, hexes: F.probe_plant_overflow(fmu),
    "null_component": lambda fmu, hexes: F.probe_null_component(fmu),
}
CASES = [(p, n) for p in PROBES for n in NAMES if p != "plant_overflow" or "Plant" in n]


@pytest.fixture(scope="module")
def probe_reports(fuzz_env):
    infos, work = fuzz_env
    with ThreadPoolExecutor(JOBS) as pool:
        hexes = dict(zip(NAMES, pool.map(lambda n: F.foreign_state_hex(infos[n], workdir=work), NAMES)))
        jobs = {(p, n): pool.submit(lambda p=p, n=n: F.run_probe(
            infos[n], PROBES[p](infos[n], hexes), timeout=20.0, workdir=work)) for p, n in CASES}
        return {key: job.result() for key, job in jobs.items()}, hexes


@pytest.mark.parametrize("probe,name", CASES)
def test_probe(probe_reports, fuzz_env, fmu_dir, probe, name):
    reports, hexes = probe_reports
    if probe == "deserialize_garbage":
        assert hexes[PARTNER[name]], "could not get a serialized state of the partner FMU"
    rep = reports[(probe, name)]
    assert rep.sequences > 0 and rep.calls > 0
    assert not rep.failed, _explain(rep, fuzz_env[0][name], fmu_dir)
