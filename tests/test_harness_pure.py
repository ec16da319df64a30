"""Signals and metrics on plain arrays (no FMU)."""

import numpy as np
import pytest

from multiscale_fmu.harness.runtime import metrics, signals


def test_step_sequence_from_the_integer_counter():
    r = signals.steps(11, 0.1, [(0.3, 1.0), (0.7, -2.0)])
    assert r.tolist() == [0, 0, 0, 1, 1, 1, 1, -2, -2, -2, -2]


def test_white_noise_is_seeded_per_channel():
    a = signals.white_noise(50000, 2.5e-9, seed=3, channel=0)
    assert np.array_equal(a, signals.white_noise(50000, 2.5e-9, seed=3, channel=0))
    b = signals.white_noise(50000, 2.5e-9, seed=3, channel=1)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.02
    assert np.std(a) == pytest.approx(2.5e-9, rel=0.02)


def test_a_channels_noise_is_child_channel_of_the_seeds_sequence():
    """The samples of every run so far: channel c of seed s is the c-th child that
    SeedSequence(s).spawn gives (made directly, without its siblings), bit for bit."""
    for seed, channel in ((0, 0), (3, 1), (123456789, 3), (2 ** 63 + 5, 5)):
        child = np.random.SeedSequence(seed).spawn(channel + 1)[channel]
        expected = 2.5e-9 * np.random.default_rng(child).standard_normal(1000)
        got = signals.white_noise(1000, 2.5e-9, seed=seed, channel=channel)
        assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))


def test_band_limited_noise_has_its_sigma_and_bandwidth():
    h = 2e-4
    x = signals.band_limited_noise(200000, h, 0.1, 20.0, seed=1)
    assert np.std(x) == pytest.approx(0.1, rel=0.05)
    spec = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), h)
    assert spec[f > 200].mean() < 1e-3 * spec[f < 10].mean()


def test_second_order_step_metrics_match_the_formulas():
    """x'' + 2 z w x' + w^2 x = w^2: overshoot exp(-pi z / sqrt(1 - z^2))."""
    z, w = 0.3, 2 * np.pi * 10
    t = np.arange(0, 2.0, 1e-5)
    wd = w * np.sqrt(1 - z * z)
    y = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    m = metrics.step_metrics(t, y, np.ones_like(t), y0=0.0, target=1.0)
    assert m["overshoot_pct"] == pytest.approx(100 * np.exp(-np.pi * z / np.sqrt(1 - z * z)), rel=1e-4)
    # settling: the envelope exp(-z w t) sqrt(1/(1-z^2)) bounds it from above
    envelope = -np.log(0.02 * np.sqrt(1 - z * z)) / (z * w)
    assert 0.8 * envelope < m["settling_time_s"] <= envelope
    assert abs(m["steady_state_error_m"]) < 1e-6
    assert 0 < m["rise_time_s"] < np.pi / wd


def test_load_metrics_of_a_decaying_bump():
    t = np.arange(0, 1.0, 1e-4)
    y = 1.0 + 0.01 * np.exp(-(t - 0.2) / 0.05) * (t >= 0.2)
    m = metrics.load_metrics(t, y, 1.0, 0.2)
    assert m["peak_deviation_m"] == pytest.approx(0.01, rel=1e-9)
    assert m["iae_m_s"] == pytest.approx(0.01 * 0.05, rel=1e-2)
    assert m["recovery_time_s"] == pytest.approx(-0.05 * np.log(0.05), abs=2e-4)
