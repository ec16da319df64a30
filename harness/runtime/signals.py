"""Input signals as data: seeded arrays indexed by the step counter k.

Every function returns the samples at ``t_k = t0 + k h`` for ``k = 0..n-1``.
Randomness comes from :class:`numpy.random.SeedSequence`, one child per
channel, so the same seed gives the same noise whatever else is drawn.
"""

import numpy as np

__all__ = ["band_samples", "times", "steps", "white_noise", "band_limited_noise", "Source", "Piecewise",
           "WhiteSource", "BandSource", "SumSource"]


def times(n, h, t0=0.0):
    """``t0 + k h`` for ``k = 0..n-1``, from the integer counter."""
    return t0 + np.arange(n) * h


def steps(n, h, changes, initial=0.0, t0=0.0):
    """Piecewise-constant signal: ``initial``, then ``value`` from each ``(time, value)`` on.

    A change at ``time`` applies from the first sample with ``t_k >= time``
    (with a tolerance of 1e-9 h for the rounding of ``t_k``).
    """
    t = times(n, h, t0)
    out = np.full(n, float(initial))
    for at, value in sorted(changes):
        out[t >= at - 1e-9 * h] = float(value)
    return out


def _rng(seed, channel):
    """The generator of a channel: child ``channel`` of ``SeedSequence(seed)``, made directly
    (``SeedSequence(seed).spawn(channel + 1)[channel]`` is this one: the same entropy and
    spawn key, so the same samples), without its siblings."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(channel,)))


def white_noise(n, sigma, seed, channel=0):
    """Zero-mean white Gaussian samples of standard deviation ``sigma``."""
    if sigma < 0:
        raise ValueError(f"noise standard deviation must be >= 0, got {sigma!r}")
    return sigma * _rng(seed, channel).standard_normal(n)


def band_limited_noise(n, h, sigma, cutoff_hz, seed, channel=0, order=2):
    """Gaussian noise through a Butterworth low-pass, scaled to the stationary ``sigma``.

    The filter starts from its stationary state (no start-up transient); the
    scale uses the filter's impulse-response energy.
    """
    return BandSource(h, sigma, cutoff_hz, seed, channel, order).take(n)


class Source:
    """An input signal drawn in order, chunk by chunk (:meth:`take`), for runs too long to hold
    it whole: the samples are those of the array functions above, value for value."""

    def take(self, m):
        """The next ``m`` samples."""
        raise NotImplementedError


class Piecewise(Source):
    """:func:`steps` chunk by chunk; with ``add`` the changes add up (load steps: each adds its
    magnitude from its time on)."""

    def __init__(self, h, changes, initial=0.0, t0=0.0, add=False):
        self.h, self.t0, self.initial, self.add = h, t0, float(initial), add
        self.changes = sorted(changes) if not add else list(changes)
        self.k = 0

    def take(self, m):
        t = self.t0 + np.arange(self.k, self.k + m) * self.h
        self.k += m
        if self.add:
            out = np.zeros(m)
            for at, value in self.changes:
                out[t >= at - 1e-9 * self.h] += float(value)
            return out
        out = np.full(m, self.initial)
        for at, value in self.changes:
            out[t >= at - 1e-9 * self.h] = float(value)
        return out


class WhiteSource(Source):
    """``white_noise`` chunk by chunk (the same generator, drawn in order)."""

    def __init__(self, sigma, seed, channel=0):
        if sigma < 0:
            raise ValueError(f"noise standard deviation must be >= 0, got {sigma!r}")
        self.sigma, self.rng = sigma, _rng(seed, channel)

    def take(self, m):
        return self.sigma * self.rng.standard_normal(m)


def band_samples(h, cutoff_hz):
    """The samples of the impulse response a band-limited source of this cutoff works with (its
    scale, and about half as many for its warm-up): 20 / (2 h cutoff) + 1001. The memory it
    needs is some 8 bytes times three of these (:func:`~multiscale_fmu.harness.cli.checks`)."""
    return 20 * int(0.5 / h / cutoff_hz) + 1001


class BandSource(Source):
    """``band_limited_noise`` chunk by chunk: the filter's state carried from chunk to chunk."""

    def __init__(self, h, sigma, cutoff_hz, seed, channel=0, order=2):
        if sigma < 0:
            raise ValueError(f"noise standard deviation must be >= 0, got {sigma!r}")
        nyquist = 0.5 / h
        if not 0 < cutoff_hz < nyquist:
            raise ValueError(f"cutoff must lie in (0, {nyquist:g}) Hz, got {cutoff_hz!r}")
        from scipy import signal as sps    # here: scipy.signal costs 50 MB and 1 s to import

        self.sos = sps.butter(order, cutoff_hz / nyquist, output="sos")
        impulse = sps.sosfilt(self.sos, np.r_[1.0, np.zeros(band_samples(h, cutoff_hz) - 1)])
        self.scale = sigma / np.sqrt(np.sum(impulse ** 2))
        self.rng = _rng(seed, channel)
        self.zi = np.zeros((self.sos.shape[0], 2))
        warm = 10 * int(nyquist / cutoff_hz) + 100
        _, self.zi = sps.sosfilt(self.sos, self.rng.standard_normal(warm), zi=self.zi)

    def take(self, m):
        from scipy import signal as sps

        y, self.zi = sps.sosfilt(self.sos, self.rng.standard_normal(m), zi=self.zi)
        return self.scale * y


class SumSource(Source):
    def __init__(self, *parts):
        self.parts = parts

    def take(self, m):
        return sum(p.take(m) for p in self.parts)
