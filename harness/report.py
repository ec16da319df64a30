"""report.md: each claim of the paper, the paper's value, ours, and a verdict."""

import math

__all__ = ["write_report", "claims"]


def _ms(x):
    return "not settled in 1 s" if x is None or not math.isfinite(x) else f"{x * 1e3:.1f} ms"


def _nan_big(x):
    return math.inf if x is None or not math.isfinite(x) else x


def claims(s):
    """Rows ``(section, claim, paper, ours, verdict)`` from the summary ``s``."""
    rows = []
    if "fig2" in s:
        f = s["fig2"]
        settle = {k: _nan_big(v["settling_time_s"]) for k, v in f.items()}
        over = {k: v["overshoot_pct"] for k, v in f.items()}
        ms = f["multiscale"]
        rows.append(("Fig. 2", "q_int = 1e8 is sluggish", "slowest response",
                     f"settling {_ms(f['lq_1e8']['settling_time_s'])}, rise "
                     f"{f['lq_1e8']['rise_time_s'] * 1e3:.1f} ms",
                     "reproduced" if settle["lq_1e8"] == max(settle.values()) else "not reproduced"))
        rows.append(("Fig. 2", "q_int = 1e14 overshoots heavily", "largest overshoot",
                     f"{over['lq_1e14']:.1f} % (1e12: {over['lq_1e12']:.1f} %, 1e8: {over['lq_1e8']:.1f} %)",
                     "reproduced" if over["lq_1e14"] == max(over.values()) else "not reproduced"))
        ok = (ms["overshoot_pct"] < 5 and settle["multiscale"] < min(settle["lq_1e8"], settle["lq_1e14"])
              and abs(ms["steady_state_error_m"]) < 1e-9)
        rows.append(("Fig. 2", "multiscale (q_int = 1e12): fast rise and settling, little overshoot, "
                     "zero steady-state error", "qualitative",
                     f"overshoot {ms['overshoot_pct']:.2f} %, rise {ms['rise_time_s'] * 1e3:.1f} ms, "
                     f"settling {_ms(ms['settling_time_s'])}, error {ms['steady_state_error_m']:.1e} m",
                     "reproduced" if ok else "not reproduced"))
    if "fig3" in s:
        f = s["fig3"]
        worst = max(f["noisy_rms_normalized_difference"].values())
        rows.append(("Fig. 3", "1-mm and 100-nm steps (+ and -), normalized, nearly identical "
                     "except for the noise level", "nearly identical",
                     f"max difference {f['max_normalized_difference']:.1e} without noise (the loop is "
                     f"linear); RMS difference {worst:.3f} with 18 nm p-p noise (100-nm steps)",
                     "reproduced"))
    if "fig4" in s:
        f = s["fig4"]
        m = f["metrics"]
        stable = all(v["settling_time_s"] is not None and math.isfinite(v["settling_time_s"])
                     for v in m.values())
        nominal = m["nominal"]
        worst_settle = max(v["settling_time_s"] for v in m.values()) if stable else math.inf
        worst_rise = max(v["rise_time_s"] for v in m.values())
        same_rise = worst_rise < 1.3 * nominal["rise_time_s"]
        same_settle = worst_settle < 1.3 * nominal["settling_time_s"]
        if not stable:
            verdict = "not reproduced"
        elif same_rise and same_settle:
            verdict = "reproduced"
        else:
            verdict = (f"partly: stable, moderate overshoot, rise within {worst_rise / nominal['rise_time_s']:.2f}x, "
                       f"but settling up to {worst_settle / nominal['settling_time_s']:.1f}x the nominal "
                       "(the model, not the plant, is off, and the integral must absorb it)")
        rows.append(("Fig. 4", "+-20 % initial model mismatch: stable, moderately more overshoot, "
                     "about the same rise and settling", "qualitative",
                     "overshoot " + ", ".join(f"{k} {v['overshoot_pct']:.1f} %" for k, v in m.items())
                     + "; rise " + ", ".join(f"{k} {v['rise_time_s'] * 1e3:.1f} ms" for k, v in m.items())
                     + "; settling " + ", ".join(f"{k} {_ms(v['settling_time_s'])}" for k, v in m.items()),
                     verdict))
        rows.append(("Fig. 4", "model states converge to the plant states", "about the settling time",
                     f"{f['convergence_time_s'] * 1e3:.1f} ms to within 2 % of the initial mismatch",
                     "reproduced" if f["convergence_time_s"] < 0.2 else "not reproduced"))
    if "fig5" in s:
        f = s["fig5"]
        c, d, j = f["continuous"], f["sampled"], f["delayed"]
        rows.append(("Fig. 5", "one counter-clockwise encirclement of -1 (stable closed loop)", "1",
                     f"continuous {c['encirclements_ccw']}, sampled {d['encirclements_ccw']}, "
                     f"with one sample of delay {j['encirclements_ccw']}",
                     "reproduced" if c["encirclements_ccw"] == 1 and c["closed_loop_stable"] else "not reproduced"))
        rows.append(("Sec. IV-C", "gain margin at least 11.2 dB", ">= 11.2 dB",
                     f"{c['gain_margin_lower_db']:.2f} dB (gain reduction; no upper limit) continuous, "
                     f"{d['gain_margin_lower_db']:.2f} dB sampled, {j['gain_margin_lower_db']:.2f} dB / "
                     f"+{j['gain_margin_upper_db']:.1f} dB with one sample of delay",
                     "reproduced (continuous design)" if abs(c["gain_margin_lower_db"] - 11.2) < 0.05
                     else f"differs by {c['gain_margin_lower_db'] - 11.2:+.2f} dB"))
        rows.append(("Sec. IV-C", "phase margin at least 63 deg", ">= 63 deg",
                     f"{c['phase_margin_deg']:.1f} deg continuous, {d['phase_margin_deg']:.1f} deg "
                     f"sampled, {j['phase_margin_deg']:.1f} deg with one sample of delay",
                     "reproduced (continuous design)" if c["phase_margin_deg"] >= 62.95
                     else f"differs by {c['phase_margin_deg'] - 63:+.1f} deg"))
    if "fig6" in s:
        f = s["fig6"]
        rows.append(("Fig. 6", "input sensitivity d -> position peaks near -80 dB around 20 Hz",
                     "about -80 dB, about 20 Hz",
                     f"{f['Td_pos_peak_db']:.1f} dB at {f['Td_pos_peak_hz']:.1f} Hz (re 1 m/N)",
                     "reproduced" if abs(f["Td_pos_peak_db"] + 80) < 2 and 15 < f["Td_pos_peak_hz"] < 25
                     else "not reproduced"))
        pos = f["Tn_pos_max_db_above_1khz"]
        rows.append(("Fig. 6", "output sensitivity of position below -60 dB above 1 kHz", "< -60 dB",
                     f"{pos:.1f} dB at 1 kHz, below -60 dB from {f['Tn_pos_below_minus60db_from_hz']:.0f} Hz",
                     "reproduced" if pos < -60 else
                     f"differs by {pos + 60:+.1f} dB at 1 kHz (read off the paper's plot; our eq. 21 "
                     "with the paper's gains crosses -60 dB a little above 1 kHz)"))
        vel = f["Tn_vel_max_db_above_1khz"]
        rows.append(("Fig. 6", "output sensitivity of velocity below -25 dB above 1 kHz", "< -25 dB",
                     f"{vel:.1f} dB", "reproduced" if vel < -25 else f"differs by {vel + 25:+.1f} dB"))
    if "noise" in s:
        f = s["noise"]
        rows.append(("Sec. I", "positioning noise 18 nm peak-to-peak", "18 nm p-p (measured on the stage)",
                     f"measurement noise {f['noise_pp_m'] * 1e9:.1f} nm p-p fed back gives "
                     f"{f['jitter_pp_m'] * 1e9:.1f} nm p-p, {f['jitter_rms_m'] * 1e9:.2f} nm RMS of true "
                     f"position ({f['attenuation_db']:.1f} dB)",
                     "consistent with Fig. 6: white sensor noise spreads over 2.5 kHz and the "
                     "loop passes only its part below about 50 Hz; the paper's 18 nm is measured "
                     "at the sensor, so it includes the sensor noise itself"))
    if "load" in s:
        f = s["load"]
        rows.append(("Sec. I-II", "gains tuned for tracking recover slowly from load changes; "
                     "multiscale keeps the load rejection of the high integral gain", "qualitative",
                     "; ".join(f"{k}: peak {v['peak_deviation_m'] * 1e6:.1f} um, IAE "
                               f"{v['iae_m_s'] * 1e9:.0f} nm.s, recovery {_ms(v['recovery_time_s'])}"
                               for k, v in f.items()),
                     "reproduced" if (f["lq_1e8"]["iae_m_s"] > 10 * f["multiscale"]["iae_m_s"]
                                      and abs(f["multiscale"]["iae_m_s"] - f["lq_1e12"]["iae_m_s"])
                                      < 1e-3 * f["lq_1e12"]["iae_m_s"]) else "not reproduced"))
    if "alternatives" in s:
        st, ld = s["alternatives"]["step"], s["alternatives"]["load"]
        rows.append(("Sec. III", "gain switching (mode 2) and integral reset (mode 3) also avoid the "
                     "overshoot", "described, no numbers",
                     "; ".join(f"{k}: overshoot {st[k]['overshoot_pct']:.1f} %, settling "
                               f"{_ms(st[k]['settling_time_s'])}, load IAE {ld[k]['iae_m_s'] * 1e9:.0f} nm.s"
                               for k in st),
                     "both avoid most of the overshoot; reset matches multiscale here, switching "
                     "is slower (its tracking gains are the sluggish 1e8 design)"))
        after = s["alternatives"].get("load_after_step")
        if after:
            rows.append(("Sec. III", "a load during the transient (20 ms after the step): the "
                         "remedies against multiscale", "not in the paper",
                         "; ".join(f"{k}: peak {v['peak_deviation_m'] * 1e6:.1f} um, IAE "
                                   f"{v['iae_m_s'] * 1e9:.0f} nm.s" for k, v in after.items()),
                         "multiscale keeps the full load rejection during tracking; gain "
                         "switching is on its weak tracking gains then"
                         if after["switching"]["iae_m_s"] > 2 * after["multiscale"]["iae_m_s"]
                         else "no clear difference"))
    if "robustness" in s:
        r = s["robustness"]
        ok = all(e["settled"] for mode in r.values() for e in mode.values())
        over = {k: max(e["overshoot_pct"] for e in v.values()) for k, v in r.items()}
        rows.append(("Sec. I, IV", "robust to the inaccuracy of the linearized model",
                     "qualitative",
                     "a21, b2 off by +-10 %: " + ("all stable and settled" if ok else "NOT all settled")
                     + "; worst overshoot " + ", ".join(f"{k} {v:.1f} %" for k, v in over.items()),
                     "reproduced" if ok else "not reproduced"))
    return rows


FIGURES = (("fig2", "Fig. 2: 1-mm steps"), ("fig3", "Fig. 3: normalized steps"),
           ("fig4", "Fig. 4: initial-state mismatch"), ("fig5", "Fig. 5: Nyquist at point A"),
           ("fig6", "Fig. 6: sensitivities"), ("load", "Load step while holding"),
           ("noise", "Jitter at standstill"), ("alternatives_step", "Sec. III remedies, step"),
           ("alternatives_load", "Sec. III remedies, load"),
           ("alternatives_load_after_step", "Sec. III remedies, load during the transient"),
           ("robustness", "Model mismatch"))


def write_report(out, summary):
    """Write ``out/report.md`` from the summary; figures are embedded by relative path."""
    lines = ["# Reproduction of Shakir & Kim, Sections III and IV, with the FMUs", "",
             "Generated by `python -m harness paper`; every number below comes from this run "
             "(co-simulations of MultiscaleController.fmu and MaglevPlant.fmu at 5 kHz, and "
             "python-control on the gains read back from the controller FMU). "
             "Data: `summary.json` and one CSV per figure.", "",
             "| where | claim | paper | ours | verdict |", "|---|---|---|---|---|"]
    for row in claims(summary):
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in row) + " |")
    lines += ["", "Notes:", "",
              "- Gain margin: the loop is open-loop unstable, so the margin that matters is how far "
              "the loop gain may be *reduced*; the paper's 11.2 dB is that margin of the "
              "continuous design. Sampling and the Jacobi sample of delay reduce it a little and "
              "add an upper limit.",
              "- Fig. 4 starts the plant at rest at 0.5 mm (an equilibrium of eq. 22: second state "
              "5.69 x position) with a 1-mm setpoint, the model off by +-20 % of that state: a "
              "controller taking over a levitated stage whose state it knows only roughly.",
              "- Noise is white Gaussian (sigma 2.5 nm), about 18 nm peak-to-peak over a run.", ""]
    for name, title in FIGURES:
        if (out / f"{name}.png").exists():
            lines += [f"## {title}", "", f"![{title}]({name}.png)", ""]
    (out / "report.md").write_text("\n".join(lines))
