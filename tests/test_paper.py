"""The paper's claims, reproduced from the running FMUs (python -m harness paper)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import oracle
from harness.analysis import loops, margins, read_design

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def paper(fmu_dir, tmp_path_factory):
    """Run the whole command once, as a user would, and load its summary."""
    out = tmp_path_factory.mktemp("paper")
    proc = subprocess.run([sys.executable, "-m", "harness", "--fmus", str(fmu_dir), "paper",
                           "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads((out / "summary.json").read_text())


def test_every_figure_has_its_png_and_csv_and_the_report_embeds_them(paper):
    out, _ = paper
    for name in ("fig2", "fig3", "fig4", "fig5", "fig6", "load", "noise", "alternatives_step",
                 "alternatives_load", "alternatives_load_after_step", "robustness"):
        assert (out / f"{name}.png").stat().st_size > 20000, name
        assert (out / f"{name}.csv").stat().st_size > 1000, name
        assert f"]({name}.png)" in (out / "report.md").read_text()


def test_summary_has_the_documented_keys(paper):
    _, s = paper
    for label in ("lq_1e8", "lq_1e12", "lq_1e14", "multiscale"):
        assert set(s["fig2"][label]) >= {"overshoot_pct", "rise_time_s", "settling_time_s",
                                         "steady_state_error_m", "u_peak"}
        assert set(s["load"].get(label, s["load"]["multiscale"])) >= {
            "peak_deviation_m", "iae_m_s", "recovery_time_s"}
    assert set(s["margins"]) >= {"gain_margin_db", "phase_margin_deg", "encirclements"}
    assert set(s["sensitivity"]) >= {"Td_pos_peak_db", "Td_pos_peak_hz", "Tn_pos_max_db_above_1khz",
                                     "Tn_vel_max_db_above_1khz"}
    assert "max_normalized_difference" in s["fig3"] and "convergence_time_s" in s["fig4"]


def test_the_analysed_gains_are_the_oracles(fmu_dir):
    """read_design reads the FMU's own gains; they are python-control's LQ gains."""
    d = read_design(fmu_dir / "MultiscaleController.fmu")
    KC, KI, _, _ = oracle.gains(1e12)
    assert np.allclose(d.K, np.hstack([KC, KI]), rtol=1e-9, atol=0)


def test_margins_match_the_paper(paper):
    """Paper: one counter-clockwise encirclement, GM at least 11.2 dB, PM at least 63 deg."""
    _, s = paper
    m = s["margins"]
    assert m["encirclements"] == 1 and m["closed_loop_stable"]
    assert m["gain_margin_db"] == pytest.approx(11.2, abs=0.05)       # ours 11.20 dB
    assert m["phase_margin_deg"] == pytest.approx(63.10, abs=0.05)    # paper >= 63
    sampled, delayed = s["fig5"]["sampled"], s["fig5"]["delayed"]
    assert sampled["encirclements_ccw"] == delayed["encirclements_ccw"] == 1
    assert sampled["gain_margin_lower_db"] == pytest.approx(11.06, abs=0.05)
    assert sampled["phase_margin_deg"] == pytest.approx(61.35, abs=0.05)
    assert delayed["phase_margin_deg"] == pytest.approx(57.6, abs=0.1)
    assert delayed["gain_margin_upper_db"] == pytest.approx(23.37, abs=0.05)


def test_margins_from_a_hand_built_loop(fmu_dir):
    """The continuous loop K (sI - A~)^-1 B~ from the oracle's matrices gives the same margins."""
    import control as ct
    KC, KI, _, _ = oracle.gains(1e12)
    At = np.block([[oracle.A, np.zeros((2, 1))], [oracle.CP, np.zeros((1, 1))]])
    Bt = np.vstack([oracle.B, np.zeros((1, 1))])
    gm, pm, *_ = ct.stability_margins(ct.ss(At, Bt, np.hstack([KC, KI]), 0))
    ours = margins(loops(read_design(fmu_dir / "MultiscaleController.fmu"))["continuous"])
    assert ours["gain_margin_lower_db"] == pytest.approx(-20 * np.log10(gm), rel=1e-9)
    assert ours["phase_margin_deg"] == pytest.approx(pm, rel=1e-9)


def test_sensitivity_peaks_match_the_paper(paper):
    _, s = paper
    sens = s["sensitivity"]
    assert -82.0 < sens["Td_pos_peak_db"] < -79.0              # paper: about -80 dB; ours -81.0
    assert 17.0 < sens["Td_pos_peak_hz"] < 21.0                # paper: about 20 Hz; ours 19.0
    assert sens["Tn_vel_max_db_above_1khz"] < -25.0            # paper: below -25 dB; ours -25.5
    # paper: below -60 dB above 1 kHz; ours is -57.9 dB at 1 kHz, below -60 dB from 1.13 kHz
    assert sens["Tn_pos_max_db_above_1khz"] == pytest.approx(-57.86, abs=0.1)
    assert 1100 < sens["Tn_pos_below_minus60db_from_hz"] < 1200


def test_fig2_ordering(paper):
    """1e8 slowest to settle, 1e14 largest overshoot, multiscale small overshoot and fastest."""
    f = paper[1]["fig2"]
    settle = {k: v["settling_time_s"] if v["settling_time_s"] is not None else np.inf
              for k, v in f.items()}
    over = {k: v["overshoot_pct"] for k, v in f.items()}
    assert max(settle, key=settle.get) == "lq_1e8"
    assert max(over, key=over.get) == "lq_1e14"
    assert over["multiscale"] < 3.0 and over["lq_1e12"] > 30.0
    assert settle["multiscale"] < min(settle["lq_1e8"], settle["lq_1e14"], settle["lq_1e12"])
    assert abs(f["multiscale"]["steady_state_error_m"]) < 1e-12


def test_fig3_normalized_responses_agree(paper):
    f = paper[1]["fig3"]
    assert f["max_normalized_difference"] < 1e-9
    assert max(f["noisy_rms_normalized_difference"].values()) < 0.02


def test_fig4_model_converges_to_the_plant(paper):
    f = paper[1]["fig4"]
    assert 0.0 < f["convergence_time_s"] < 0.1
    for case in ("nominal", "+20%", "-20%"):
        m = f["metrics"][case]
        assert m["settling_time_s"] is not None and m["settling_time_s"] < 0.05
        assert m["overshoot_pct"] < 10.0


def test_load_trade_off(paper):
    """The tracking-tuned gains (1e8) recover slowly; multiscale keeps 1e12's rejection."""
    f = paper[1]["load"]
    assert f["lq_1e8"]["iae_m_s"] > 50 * f["multiscale"]["iae_m_s"]
    assert f["lq_1e8"]["peak_deviation_m"] > 5 * f["multiscale"]["peak_deviation_m"]
    assert f["multiscale"]["iae_m_s"] == pytest.approx(f["lq_1e12"]["iae_m_s"], rel=1e-6)
    assert f["multiscale"]["recovery_time_s"] < 0.1


def test_noise_is_attenuated(paper):
    f = paper[1]["noise"]
    assert 15e-9 < f["noise_pp_m"] < 22e-9                     # about 18 nm p-p
    assert f["jitter_rms_m"] < 0.3 * f["noise_rms_m"]
    assert -20.0 < f["attenuation_db"] < -10.0


def test_sec3_remedies(paper):
    st, ld = paper[1]["alternatives"]["step"], paper[1]["alternatives"]["load"]
    assert st["reset"]["overshoot_pct"] < 3.0
    assert st["switching"]["overshoot_pct"] < 10.0
    assert st["lq_1e12"]["overshoot_pct"] > 30.0
    for mode in ("switching", "reset"):
        assert ld[mode]["iae_m_s"] == pytest.approx(ld["lq_1e12"]["iae_m_s"], rel=1e-3)
    # a load during the transient: mode 2 is still on its weak tracking gains
    after = paper[1]["alternatives"]["load_after_step"]
    assert after["multiscale"]["iae_m_s"] == pytest.approx(after["lq_1e12"]["iae_m_s"], rel=1e-6)
    assert after["switching"]["peak_deviation_m"] > 2 * after["multiscale"]["peak_deviation_m"]


def test_robustness_to_a_10_percent_model_error(paper):
    r = paper[1]["robustness"]
    for mode, cases in r.items():
        assert len(cases) == 8
        for case, e in cases.items():
            assert e["settled"], (mode, case)
            if "sampled_loop_stable" in e:
                assert e["sampled_loop_stable"], (mode, case)
    assert max(e["overshoot_pct"] for e in r["multiscale"].values()) < 10.0
