"""The reproduction of the paper's Sections III and IV, one module per experiment.

Each module defines one :class:`~..experiment.Experiment` (``EXPERIMENT``): its scenarios and
figures (the run function), its claims with the paper's values and how our value and the
verdict follow from its summary. :data:`EXPERIMENTS` is their order in the report.
"""

from ..common import NOISE_SIGMA, REST_RATIO
from . import alternatives, fig2, fig3, fig4, fig5, fig6, load, monte_carlo, noise, robustness

__all__ = ["EXPERIMENTS", "NOTES"]

EXPERIMENTS = tuple(m.EXPERIMENT for m in (fig2, fig3, fig4, fig5, fig6, load, noise, alternatives,
                                           robustness, monte_carlo))

#: The report's notes under the reproduction's table.
NOTES = (
    "Gain margin: the loop is open-loop unstable, so the margin that matters is how far "
    "the loop gain may be *reduced*; the paper's 11.2 dB is that margin of the "
    "continuous design. Sampling and the Jacobi sample of delay reduce it a little and "
    "add an upper limit.",
    "Fig. 4 starts the plant at rest at 0.5 mm (an equilibrium of eq. 22: second state "
    f"{REST_RATIO:g} x position) with a 1-mm setpoint, the model off by +-20 % of that state: a "
    "controller taking over a levitated stage whose state it knows only roughly.",
    f"Noise is white Gaussian (sigma {NOISE_SIGMA * 1e9:g} nm), about 18 nm peak-to-peak over a run.",
)
