"""The paper's claims, reproduced from the running FMUs (python -m harness paper)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import oracle
from multiscale_fmu.harness.studies.analysis import loops, margins, nyquist_contour, read_design
from multiscale_fmu.harness.studies.experiment import Claim, Experiment
from multiscale_fmu.harness.studies.common import RUNS
from multiscale_fmu.harness.studies.runner import EXPERIMENTS, run_paper
from multiscale_fmu.harness.studies.plots import eng, time_scale
from multiscale_fmu.harness.studies.report import claim_rows
from multiscale_fmu.harness.runtime.scenario import MODES

pytestmark = pytest.mark.fmu


MC_PLANTS = 12


@pytest.fixture(scope="module")
def paper(fmu_dir, tmp_path_factory):
    """Run the whole command once, as a user would, and load its summary."""
    out = tmp_path_factory.mktemp("paper")
    proc = subprocess.run([sys.executable, "-m", "multiscale_fmu", "--fmus", str(fmu_dir), "paper",
                           "--monte-carlo", str(MC_PLANTS), "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads((out / "summary.json").read_text())


FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "load", "noise", "alternatives_step",
           "alternatives_load", "alternatives_load_after_step", "robustness", "monte_carlo",
           "saturation", "saturation_tight", "nonlinear", "sensing")


def test_every_figure_has_its_png_and_csv_and_the_report_embeds_them(paper):
    out, _ = paper
    for name in FIGURES:
        assert (out / f"{name}.png").stat().st_size > 20000, name
        assert (out / f"{name}.csv").stat().st_size > 1000, name
        assert f"]({name}.png)" in (out / "report.md").read_text()


def test_every_experiment_is_one_object_with_its_claims_and_figures():
    """An experiment carries its run, its claims (paper's value, verdict) and its figures."""
    assert list(EXPERIMENTS) == ["fig2", "fig3", "fig4", "fig5", "fig6", "load", "noise",
                                 "alternatives", "robustness", "monte_carlo",
                                 "saturation", "nonlinear", "sensing"]
    assert [n for n, e in EXPERIMENTS.items() if e.beyond] == ["saturation", "nonlinear", "sensing"]
    figures = []
    for name, exp in EXPERIMENTS.items():
        assert isinstance(exp, Experiment) and exp.name == name and exp.title and callable(exp.run)
        assert exp.claims and exp.figures, name
        for c in exp.claims:
            assert isinstance(c, Claim) and c.where and c.claim and c.paper and callable(c.judge)
        figures += [stem for stem, heading in exp.figures if heading]
    assert tuple(figures) == FIGURES
    # one table of the compared runs: every mode a controller mode, every style distinct
    assert {r.mode for r in RUNS.values()} == set(MODES)
    assert len({(r.color, str(r.ls)) for r in RUNS.values()}) == len(RUNS)


def test_the_report_rows_are_the_experiments_claims(paper):
    out, s = paper
    rows = claim_rows(s, EXPERIMENTS)
    expected = []
    for name, exp in EXPERIMENTS.items():
        for c in exp.claims:
            judged = c.judge(s[name])
            if judged is not None:
                expected.append((c.where, c.claim, c.paper, *judged))
    assert rows == expected and len(rows) == 25
    report = (out / "report.md").read_text()
    for row in rows:
        assert "| " + " | ".join(str(c).replace("|", "/") for c in row) + " |" in report
    # the questions beyond the paper stand apart, after the reproduction's table
    head, beyond = report.split("# Beyond the paper", 1)
    assert sum(r[0] == "beyond" for r in rows) == 7
    for row in rows:
        line = "| " + " | ".join(str(c).replace("|", "/") for c in row) + " |"
        assert line in (beyond if row[0] == "beyond" else head)


def test_adding_an_experiment_is_adding_one_object(fmu_dir, tmp_path):
    """A new Experiment alone gives its run, its summary entry, its report row and its figure."""
    def run(ctx):
        res = ctx.sim(duration=0.02)
        from multiscale_fmu.harness.studies.plots import plt
        fig, ax = plt.subplots()
        ax.plot(res["time"], res["loop.y"])
        ctx.save(fig, "extra_fig", {"time_s": res["time"], "y_m": res["loop.y"]})
        return {"final_m": float(res["loop.y"][-1])}

    extra = Experiment(
        name="extra", title="a 20-ms step", run=run, figures=(("extra_fig", "Extra: a short step"),),
        claims=(Claim("Sec. X", "the output moves", "> 0", lambda f: (f"{f['final_m']:.2e} m",
                                                                       "reproduced" if f["final_m"] > 0
                                                                       else "not reproduced")),
                Claim("Sec. X", "a row left out", "-", lambda f: None)))
    s = run_paper(fmu_dir, tmp_path, only=["extra"], progress=lambda _: None,
                  experiments={**EXPERIMENTS, "extra": extra})
    assert list(s) == ["extra"] and s["extra"]["final_m"] > 0
    assert json.loads((tmp_path / "summary.json").read_text()) == s
    report = (tmp_path / "report.md").read_text()
    assert "| Sec. X | the output moves | > 0 |" in report and "a row left out" not in report
    assert "![Extra: a short step](extra_fig.png)" in report
    assert (tmp_path / "extra_fig.png").is_file() and (tmp_path / "extra_fig.csv").is_file()
    assert "fig2.png" not in report


def test_the_nyquist_contour_is_closed_and_encircles_once(fmu_dir):
    """Fig. 5's curve: negative frequencies, the half circle round the integrator, positive ones."""
    for label, L in loops(read_design(fmu_dir / "MultiscaleController.fmu")).items():
        c = nyquist_contour(L)
        assert list(np.unique(c["part"])) == [-1, 0, 1]
        z = c["L"]
        winding = np.diff(np.unwrap(np.angle(1 + z)))
        assert round(float(winding.sum()) / (2 * np.pi)) == 1, label
        assert np.allclose(z[c["part"] < 0][::-1], np.conj(z[c["part"] > 0]))
        assert np.min(z[c["part"] == 0].real) < -1e4             # the arc at infinity, on the left


def test_figure_helpers():
    assert eng(-1.7528e-8, "m") == "-17.5 nm" and eng(6.14e-11, "m") == "61.4 pm"
    assert eng(1e-3, "m") == "1 mm" and eng(0.2, "N") == "200 mN"
    assert time_scale(0.3) == (1e3, "ms") and time_scale(1.0) == (1e3, "ms")
    assert time_scale(2.0) == (1.0, "s")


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


def test_the_monte_carlo_row_equals_single_runs_of_its_plants(paper, fmu_dir):
    """The row's percentiles are those of step runs of the same seeded plants, each simulated
    here on its own (the preset's draws: a11, a21, b2 uniform within +-20 %)."""
    from multiscale_fmu.harness.runtime.scenario import Scenario, simulate, window_metrics
    from multiscale_fmu.harness.studies.sweep import robustness_runs

    _, summary = paper
    mc = summary["monte_carlo"]["modes"]
    assert {v["runs"] for v in mc.values()} == {MC_PLANTS}
    assert all(v["unstable_fraction"] == 0 and v["failed"] == 0 for v in mc.values())
    specs = [s for s in robustness_runs(n=MC_PLANTS) if s.scenario["mode"] == "multiscale"]
    overshoot = []
    for spec in specs:
        kw = dict(spec.scenario)
        assert set(kw["plant"]) == {"a11", "a21", "b2"}
        assert all(abs(kw["plant"][k] / v - 1) <= 0.2 for k, v in
                   (("a11", -5.69), ("a21", 5477.53), ("b2", 3.19)))    # eq. 22
        sc = Scenario(**kw)
        overshoot.append(window_metrics(sc, simulate(sc, fmu_dir))["overshoot_pct"])
    p50, p90, p99, top = mc["multiscale"]["overshoot_pct_p50_p90_p99_max"]
    # each percentile is a run's value (the inverted-CDF rule: a run that never settled, inf,
    # must count as longer than the others, not be interpolated with them)
    assert p50 == np.percentile(overshoot, 50, method="inverted_cdf")
    assert p99 == np.percentile(overshoot, 99, method="inverted_cdf")
    assert top == max(overshoot)
    assert p99 < mc["lq_1e12"]["overshoot_pct_p50_p90_p99_max"][0]


# -- beyond the paper ---------------------------------------------------------------------------

def test_saturation_anti_windup_and_the_governor(paper):
    from multiscale_fmu.harness.studies.beyond.saturation import TRAVEL, U_MAX

    _, s = paper
    st = s["saturation"]["steps"]
    for step, v in st.items():
        assert v["unlimited_u_peak_N"] > U_MAX                  # every step does saturate
        lq_on, lq_off = v["lq_1e12"]["anti_windup"], v["lq_1e12"]["no_anti_windup"]
        assert lq_on["xi_peak_m_s"] < 0.7 * lq_off["xi_peak_m_s"], step
        for label in v:
            if label in ("lq_1e12", "multiscale", "switching", "reset"):
                for m in v[label].values():
                    assert m["u_peak"] <= U_MAX and m["peak_m"] <= TRAVEL * (1 + 1e-12)   # the stop, to rounding
    assert st["1mm"]["lq_1e12"]["anti_windup"]["overshoot_pct"] < 0.7 * st["1mm"]["lq_1e12"]["no_anti_windup"]["overshoot_pct"]
    # 2 mm without anti-windup: the overshoot is cut by the stop, and it stays there longer
    assert st["2mm"]["lq_1e12"]["no_anti_windup"]["time_at_stop_s"] > 20 * st["2mm"]["lq_1e12"]["anti_windup"]["time_at_stop_s"]
    # a setpoint at the stop without anti-windup: the integral winds against the stop for good
    assert abs(st["travel"]["lq_1e12"]["no_anti_windup"]["u_end_N"]) == U_MAX
    assert abs(st["travel"]["lq_1e12"]["anti_windup"]["u_end_N"]) < U_MAX
    # multiscale: eq. 18 holds under saturation below the stops, no stop hit, little overshoot
    for step in ("1mm", "2mm"):
        ms = st[step]["multiscale"]["anti_windup"]
        assert ms["xi_peak_m_s"] < 1e-15 and ms["time_at_stop_s"] == 0 and ms["overshoot_pct"] < 3
        assert ms["time_saturated_s"] > 0                       # it rides the limit
        assert ms["model_peak_m"] <= ms["peak_m"] * (1 + 1e-9)  # the model is what the stage did
    # told the travel, the governor keeps the model, and so the stage, inside it
    from multiscale_fmu.harness.studies.beyond.saturation import TOLD_TRAVEL
    told = st["travel"]["multiscale_told_travel"]
    assert told["time_at_stop_s"] == 0 and told["xi_peak_m_s"] < 1e-15
    assert told["peak_m"] == pytest.approx(TOLD_TRAVEL, rel=1e-9)
    # 4 N cannot hold the stage beyond u_max b2 / a21: conventional PI overshoots there and
    # stays on the stop for good; the governed model never leaves the holdable region
    tight = s["saturation"]["tight"]
    assert tight["hold_limit_m"] == pytest.approx(4.0 * 3.19 / 5477.53, rel=1e-12)
    lq, ms = tight["runs"]["lq_1e12"], tight["runs"]["multiscale"]
    assert lq["final_m"] >= TRAVEL * (1 - 1e-12) and lq["time_at_stop_s"] > 0.4
    assert ms["peak_m"] < tight["hold_limit_m"] and abs(ms["final_m"] - 2e-3) < 1e-9


def test_nonlinear_consistency_breaks_by_the_range_first_then_by_the_force_law(paper):
    _, s = paper
    r = s["nonlinear"]
    st = r["steps"]
    for sign in "+-":
        d = {a: st[f"{sign}{a:g}"] for a in (1e-6, 1e-5, 1e-4, 5e-4, 1e-3, 2e-3)}
        # push-pull force odd in the gap: the force law's normalized error grows as the step squared
        assert d[1e-5]["force_law"] / d[1e-6]["force_law"] == pytest.approx(100, rel=0.02)
        assert d[1e-4]["force_law"] / d[1e-5]["force_law"] == pytest.approx(100, rel=0.02)
        # below the range (the unlimited law asks 14.8 N per mm, the pair gives 8.585 N) the
        # limited linear loop is linear: its normalized response is the 100-nm one
        assert d[5e-4]["range"] < 1e-12
        assert d[1e-3]["range"] > 0.01 and d[1e-3]["force_law"] < 0.01 < d[2e-3]["force_law"]
        assert d[5e-4]["consistency"] < 0.01 < d[1e-3]["consistency"]
    assert 0.5e-3 < r["break_consistency_up_m"] < 0.75e-3 and 0.5e-3 < r["break_range_up_m"] < 0.75e-3
    assert 1.5e-3 < r["break_force_law_up_m"] < 2e-3 and 1.5e-3 < r["break_force_law_down_m"] < 2e-3


def test_delay_and_quantization(paper):
    _, s = paper
    c = s["sensing"]["cases"]
    assert abs(c["ideal"]["hold_error_max_m"]) < 1e-15 and abs(c["delay 1"]["hold_error_max_m"]) < 1e-15
    for case in ("res 1 nm", "delay 1 + res 1 nm"):
        # setpoint 0.3 nm above a level: the stage hunts at the rounding threshold, level + q/2
        assert c[case]["hold_error_mean_m"] == pytest.approx(0.5e-9 - s["sensing"]["hold_offset_m"], abs=0.05e-9)
        assert c[case]["hold_error_pp_m"] > 0
    assert c["delay 1"]["load_peak_m"] > c["ideal"]["load_peak_m"]
    assert c["res 1 nm"]["load_peak_m"] == pytest.approx(c["ideal"]["load_peak_m"], rel=1e-3)
    for case in c:
        assert c[case]["jitter_rms_m"] == pytest.approx(c["ideal"]["jitter_rms_m"], rel=0.1)
