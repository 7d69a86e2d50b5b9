"""Joint rates as a robot controller reports them from its position encoders.

A controller without a tachometer differentiates its encoder readings: the rate reported with
reading ``q_k`` is the backward difference ``(q_k − q_{k−1}) / (τ_k − τ_{k−1})`` of the last two
readings. It is the mean rate over that interval, so it refers to its middle (half a sample
period, 2 ms at 250 Hz, before the reading's stamp), and each reading's rounding to a count
(``core.encoder``) puts an error of at most one count per interval in it: ``|δω| ≤ LSB / T``
(6 µrad / 4 ms = 1.5 mrad/s for 20-bit encoders at 250 Hz). A reading that does not follow the
previous one by a sample period (the first, or after a gap) has no rate.
"""

from __future__ import annotations

import numpy as np

# A reading more than this many sample periods after the previous one follows a gap.
MAX_INTERVAL_PERIODS = 1.5


class DifferencedJointRate:
    """Backward-difference joint rates of consecutive encoder readings (module docstring).

    Parameters
    ----------
    period_s : float
        The encoders' sample period [s].
    """

    def __init__(self, period_s: float) -> None:
        if not period_s > 0.0:
            raise ValueError(f'period_s must be > 0, got {period_s!r}')
        self.period_s = float(period_s)
        self._previous: tuple[float, np.ndarray] | None = None

    def update(self, tau_s: float, q_rad: np.ndarray) -> np.ndarray | None:
        """The rate [rad/s] to report with the reading ``q_rad`` taken at ``tau_s`` [s], or
        ``None`` when it does not follow the previous reading by one sample period."""
        q = np.array(q_rad, dtype=float)
        previous, self._previous = self._previous, (float(tau_s), q)
        if previous is None:
            return None
        interval_s = float(tau_s) - previous[0]
        if not 0.0 < interval_s <= MAX_INTERVAL_PERIODS * self.period_s:
            return None
        return (q - previous[1]) / interval_s
