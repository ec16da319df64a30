"""The FMI 2.0 co-simulation contract of the four FMUs, judged by the fuzz test (tests/fuzz/).

A quick seeded subset of the fuzz test (40 sequences of up to ~40 calls per FMU) and
targeted probes. Every call runs in a child process (several sequences per process;
a crash or hang is attributed to the call in progress and the rest goes on in a fresh
process). A failure prints the counts, the first mismatches in full and the command
that replays a sequence: ``python tests/fmi_fuzz.py --fmus DIR --seed S --only NAME:I --show``.
"""

import shutil
import subprocess
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest

from fuzz import generator, judge, report, runner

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
    infos = runner.prepare([fmu_dir / f"{name}.fmu" for name in NAMES], work)
    return {f.name: f for f in infos}, work


@pytest.fixture(scope="module")
def fuzz_reports(fuzz_env):
    infos, work = fuzz_env
    reports = report.fuzz([infos[n] for n in NAMES], SEQUENCES, SEED, timeout=20.0, batch=10,
                          jobs=JOBS, max_calls=MAX_CALLS, workdir=work)
    return {r.fmu: r for r in reports}


def _explain(rep, fmu, fmu_dir):
    return "\n" + report.format_report(rep, fmu, show=8, fmus_dir=fmu_dir)


@pytest.mark.parametrize("name", NAMES)
def test_seeded_fuzz_subset_obeys_the_contract(fuzz_reports, fuzz_env, fmu_dir, name):
    """0 crashes, hangs, illegal calls accepted, legal calls refused, non-finite values with
    fmi2OK, wrong statuses, wrong values and missing log messages."""
    rep = fuzz_reports[name]
    assert rep.sequences == SEQUENCES
    if rep.failed:
        pytest.fail(_explain(rep, fuzz_env[0][name], fmu_dir), pytrace=False)
    assert rep.checked == rep.calls          # without a mismatch the judge never loses track


def test_sequences_are_reproducible_and_reach_every_function_and_state(fuzz_env):
    infos, _ = fuzz_env
    cov = Counter()
    for fmu in infos.values():
        for j in range(SEQUENCES):
            seq = generator.generate(fmu, SEED, j, MAX_CALLS)
            assert seq.calls == generator.generate(fmu, SEED, j, MAX_CALLS).calls
            assert len(seq.calls) <= MAX_CALLS + 12
            cov.update(seq.expected_coverage)
    functions = {f for f, _ in cov}
    assert functions >= set(judge.ALL_FUNCTIONS) - {"GetVersion", "GetTypesPlatform"}, \
        set(judge.ALL_FUNCTIONS) - functions
    states = {s for _, s in cov}
    assert states >= {judge.S_START, judge.S_INST, judge.S_INIT, judge.S_STEP, judge.S_TERM,
                      judge.S_ERR, "NULL"}, states
    for state in (judge.S_INST, judge.S_INIT, judge.S_STEP, judge.S_TERM,
                  judge.S_ERR):                                    # illegal calls in each state
        illegal = {f for (f, s) in cov
                   if s == state and f in judge.ALLOWED and state not in judge.ALLOWED[f]}
        assert len(illegal) >= 3, (state, illegal)


# ---- targeted probes: each (probe, FMU) one child process --------------------------------

PROBES = {
    "dostep_arguments": lambda fmu, hexes: generator.probe_dostep_arguments(fmu),
    "protocol": lambda fmu, hexes: generator.probe_protocol(fmu),
    "set_output_and_calculated_parameter": lambda fmu, hexes: generator.probe_set_computed(fmu),
    "instantiate_arguments": lambda fmu, hexes: generator.probe_instantiate(fmu),
    "deserialize_garbage": lambda fmu, hexes: generator.probe_deserialize(
        fmu, hexes.get(PARTNER[fmu.name])),
    "large_inputs": lambda fmu, hexes: generator.probe_large_inputs(fmu),
    "plant_overflow": lambda fmu, hexes: generator.probe_plant_overflow(fmu),
    "null_component": lambda fmu, hexes: generator.probe_null_component(fmu),
}
CASES = [(p, n) for p in PROBES for n in NAMES if p != "plant_overflow" or "Plant" in n]


@pytest.fixture(scope="module")
def probe_reports(fuzz_env):
    infos, work = fuzz_env
    with ThreadPoolExecutor(JOBS) as pool:
        hexes = dict(zip(NAMES, pool.map(lambda n: report.foreign_state_hex(infos[n], workdir=work),
                                         NAMES)))
        jobs = {(p, n): pool.submit(lambda p=p, n=n: report.run_probe(
            infos[n], PROBES[p](infos[n], hexes), timeout=20.0, workdir=work)) for p, n in CASES}
        return {key: job.result() for key, job in jobs.items()}, hexes


@pytest.mark.parametrize("probe,name", CASES)
def test_probe(probe_reports, fuzz_env, fmu_dir, probe, name):
    reports, hexes = probe_reports
    if probe == "deserialize_garbage":
        assert hexes[PARTNER[name]], "could not get a serialized state of the partner FMU"
    rep = reports[(probe, name)]
    assert rep.sequences > 0 and rep.calls > 0
    if rep.failed:
        pytest.fail(_explain(rep, fuzz_env[0][name], fmu_dir), pytrace=False)


# ---- the runner itself, on a fake binary that misbehaves on demand -------------------------

FAKE = r"""
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
typedef struct { void (*logger)(void *, const char *, int, const char *, const char *, ...); } CB;
static void die_at_exit(void) { abort(); }
void *fmi2Instantiate(const char *name, int type, const char *guid, const char *res, const CB *cb,
                      int visible, int logging)
{
    if (cb && cb->logger) cb->logger(0, name, 0, "logAll", "hello %s, 100%% %d", name, 42);
    if (name && strcmp(name, "exitcrash") == 0) atexit(die_at_exit);
    return malloc(8);
}
void fmi2FreeInstance(void *c) { free(c); }
int fmi2DoStep(void *c, double t, double h, int noSetPrior)
{
    if (h == 7.0) for (;;) pause();
    if (h == 8.0) raise(SIGSEGV);
    if (h == 9.0) _exit(5);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_runner_attributes_crashes_hangs_and_exit_crashes(tmp_path):
    root = tmp_path / "Fake"
    (root / "binaries" / "linux64").mkdir(parents=True)
    (root / "fake.c").write_text(FAKE)
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(root / "binaries/linux64/Fake.so"),
                    str(root / "fake.c")], check=True)
    fmu = runner.FmuInfo(root, "Fake", "Fake", "{guid}", "native", "generic", [], {}, {}, {}, [],
                         dir=root)
    inst = lambda name="a": {"f": "Instantiate", "name": name}  # noqa: E731
    step = lambda h: {"f": "DoStep", "t": 0.0, "h": h}           # noqa: E731
    free = {"f": "FreeInstance"}
    seqs = [[inst(), step(1.0), free], [inst(), step(8.0), free], [inst(), step(1.0), free],
            [inst(), step(7.0), free], [inst(), step(9.0)], [inst(), free], [inst("exitcrash"), free]]
    runs = runner.run_sequences(fmu, seqs, timeout=2.0, batch=10, workdir=str(tmp_path))
    faults = [(r.fault["kind"], r.fault["call"], r.fault["how"]) if r.fault else None for r in runs]
    assert faults == [None, ("crash", 1, "signal 11"), None, ("hang", 1, "no output"),
                      ("crash", 1, "exit status 5"), None, ("exit crash", 2, "signal 6")]
    assert [len(r.results) for r in runs] == [3, 1, 3, 1, 1, 2, 2]
    assert runs[0].results[0]["logs"][0]["msg"] == "hello a, 100% 42"     # varargs formatted


# ---- FMI 3.0 co-simulation (tests/fuzz/fmi3.py, runner3.py) ---------------------------------

NAMES3 = ("MultiscaleController", "MaglevPlant", "MultiscaleControllerNative", "MaglevPlantNative")
SEED3, SEQUENCES3 = 20261218, 40


@pytest.fixture(scope="module")
def fuzz3_env(fmi3_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("fmi3_fuzz")
    infos = runner.prepare([fmi3_dir / f"{name}.fmu" for name in NAMES3], work)
    assert all(f.fmi_version.startswith("3") for f in infos)
    return {f.name: f for f in infos}, work


@pytest.fixture(scope="module")
def fuzz3_reports(fuzz3_env):
    infos, work = fuzz3_env
    reports = report.fuzz([infos[n] for n in NAMES3], SEQUENCES3, SEED3, timeout=20.0, batch=10,
                          jobs=JOBS, max_calls=MAX_CALLS, workdir=work)
    return {r.fmu: r for r in reports}


@pytest.mark.parametrize("name", NAMES3)
def test_fmi3_seeded_fuzz_subset_obeys_the_contract(fuzz3_reports, fuzz3_env, fmi3_dir, name):
    """FMI 3.0: 0 crashes, hangs, illegal calls accepted, legal calls refused, non-finite values
    with fmi3OK, wrong statuses and values, missing log messages (or refusals in a wrong state
    whose log line does not name the function and the judge's state)."""
    rep = fuzz3_reports[name]
    assert rep.sequences == SEQUENCES3 and rep.calls > 20 * SEQUENCES3
    if rep.failed:
        pytest.fail(_explain(rep, fuzz3_env[0][name], fmi3_dir), pytrace=False)
    assert rep.checked == rep.calls and rep.compared > 0
    assert rep.kinds["err"] > 0 and rep.kinds["ok"] > 0
    from fuzz import fmi3
    reached = {f for f, _ in rep.coverage}
    assert reached >= set(fmi3.ALL_FUNCTIONS3), set(fmi3.ALL_FUNCTIONS3) - reached


def test_fmi3_masks_are_those_of_fmi3_states_h():
    """The judge's state machine is fmi3_states.h's masks, restricted to the states a
    co-simulation instance reaches."""
    import re
    from pathlib import Path
    from fuzz import fmi3
    text = (Path(__file__).resolve().parent.parent / "fmu_src/native/fmi3/fmi3_states.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S).replace("\\\n", " ")
    defs = dict(re.findall(r"#define (MASK_\w+|ST_\w+)\s+(.+)", text))
    bits = dict((n, 1 << int(b)) for n, b in re.findall(r"(ST_\w+) = 1 << (\d+)", text))
    ev = lambda e: eval(re.sub(r"\b(MASK_\w+|ST_\w+)\b",                   # noqa: E731
                               lambda m: f"({bits[m.group(1)]})" if m.group(1) in bits
                               else f"({ev(defs[m.group(1)])})", e))
    name = {"ST_INSTANTIATED": fmi3.INST, "ST_INIT_MODE": fmi3.INIT, "ST_EVENT_MODE": fmi3.EVENT,
            "ST_STEP_MODE": fmi3.STEP, "ST_TERMINATED": fmi3.TERM, "ST_ERROR": fmi3.ERR}
    for f, states in fmi3.MASKS.items():
        key = f"MASK_{f}" if f"MASK_{f}" in defs else (
            "MASK_GET" if f.startswith("fmi3Get") and "Float64" in f or f in ("fmi3GetInt32", "fmi3GetBoolean")
            else "MASK_SET" if f in ("fmi3SetFloat64", "fmi3SetInt32", "fmi3SetBoolean") else "MASK_FMU_STATE")
        mask = ev(defs[key])
        assert {name[s] for s in name if mask & bits[s]} == states, f


def test_fmi3_judge_catches_planted_violations(fuzz3_env):
    """The judge is not blind: real FMI 3.0 results with a planted violation each (a wrong-state
    call accepted, its log line removed, a log naming another state, a NaN output with fmi3OK,
    a crash) give the matching mismatch."""
    from fuzz import fmi3
    infos, work = fuzz3_env
    fmu = infos["MultiscaleControllerNative"]
    seqs = [fmi3.generate3(fmu, SEED3, j, MAX_CALLS) for j in range(6)]
    runs = runner.run_sequences(fmu, [s.calls for s in seqs], timeout=20.0, batch=6,
                                workdir=str(work))

    def judged(seq, run):
        rep = report.Report(fmu.name)
        fmi3.judge_run3(fmu, seq, run, rep)
        return rep

    assert not any(judged(s, r).failed for s, r in zip(seqs, runs))
    # a call refused for its state, and a getter accepted with finite Float64 values
    refused = accepted = None
    for s, r in zip(seqs, runs):
        j = fmi3.Judge3(fmu)
        for i, (c, res) in enumerate(zip(s.calls, r.results)):
            exp = j.expect(c)
            if refused is None and exp == ("err", "state") and not c.get("null") and res["logs"]:
                refused = (s, r, i)
            if (accepted is None and c["f"] == "fmi3GetFloat64" and res.get("st") == 0
                    and j.m.state in (fmi3.STEP, fmi3.EVENT) and not j.m.wild):
                accepted = (s, r, i)
            j.advance(c, exp, res)
    assert refused and accepted

    def planted(where, edit, fault=None):
        s, r, i = where
        results = [dict(x) for x in r.results]
        edit(results[i])
        return judged(s, runner.SeqRun(results[:i + 1] if fault else results, fault))

    cats = judge.CATEGORIES
    rep = planted(refused, lambda res: res.update(st=0))
    assert rep.counts[judge.ILLEGAL_ACCEPTED] == 1, rep.counts
    rep = planted(refused, lambda res: res.update(logs=[]))
    assert rep.counts[judge.MISSING_LOG] == 1, rep.counts
    rep = planted(refused, lambda res: res.update(logs=[
        {"s": 3, "msg": res["logs"][0]["msg"].replace("state ", "state Terminated or ")}]))
    assert rep.counts[judge.MISSING_LOG] == 1, rep.counts
    rep = planted(accepted, lambda res: res.update(values=[float("nan")] * len(res["values"])))
    assert rep.counts[judge.NONFINITE] + rep.counts[judge.WRONG_VALUE] >= 1, rep.counts
    rep = planted(accepted, lambda res: None, fault={"kind": "crash", "call": accepted[2] + 1,
                                                     "how": "signal 11", "stderr": ""})
    assert rep.counts[judge.CRASHES] == 1 and sum(rep.counts[c] for c in cats) == 1, rep.counts
