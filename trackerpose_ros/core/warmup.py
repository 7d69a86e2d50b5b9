"""Thermal drift of the tracker head while it warms up after power-on.

A tracker's head heats up from its electronics, laser and motors after power-on, and its
readings drift until it is in thermal equilibrium: tests of a Leica AT960-MR found warm-up errors
of up to a few tenths of a millimetre and a warm-up time of about two hours, in line with earlier
studies (Pollack Periodica 15(3), 2020, p. 60), and the manufacturers' manuals recommend a warm-up
of 1–2 h before precise work. FARO's stability check re-measures targets until the readings
settle (US 8,511,891 B2, "Automated and accelerated warm-up and stability check for laser
trackers").

Model: each drift (the distance meter's zero and the zeros of the azimuth and elevation angles)
approaches its final value exponentially with one thermal time constant ``τ``,

    drift(t) = final · (1 − exp(−t / τ)),       t = time since power-on (τ_s of the rig),

so ``drift(τ) = (1 − 1/e) · final`` and ``drift(∞) = final``. The drift is counted from the
readings at power-on: a tracker compensated warm reads ``final`` less everywhere, a constant
that a station set-up absorbs. The state ``WARMING_UP`` (``status.warm_up_s``,
``core.tracker_status``) is the recommended warm-up period; it does not change the drift.

Defaults are no drift (off). The figures of the ``warmup`` experiment are an example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class WarmupParams:
    """Warm-up drift of the head (YAML prefix ``warmup.`` of ``tracker_head``)."""

    # Assumed: 30 min, so that the drift is within 2 % (4 τ) of its final value after the
    # two hours of warm-up found for the AT960-MR (Pollack Periodica 15(3), 2020).
    time_constant_s: float = param(1800.0, 'thermal time constant of the warm-up drift', 's',
                                   low=1.0, high=1e6)
    # 0: no drift. A few tenths of a millimetre in all (Pollack Periodica 15(3), 2020) is e.g.
    # 30 µm of distance and 15–20 µrad of angle (75–100 µm at 5 m).
    distance_drift_m: float = param(0.0, 'final drift of the distance zero', 'm',
                                    low=-1e-3, high=1e-3)
    azimuth_drift_rad: float = param(0.0, 'final drift of the azimuth zero', 'rad',
                                     low=-1e-3, high=1e-3)
    elevation_drift_rad: float = param(0.0, 'final drift of the elevation zero', 'rad',
                                       low=-1e-3, high=1e-3)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def drifting(self) -> bool:
        """Any drift is configured."""
        return bool(self.distance_drift_m or self.azimuth_drift_rad or self.elevation_drift_rad)


def drift_fraction(time_since_power_on_s: float, time_constant_s: float) -> float:
    """``1 − exp(−t/τ)``: the part of the final drift reached after ``t`` (0 before power-on)."""
    return -math.expm1(-max(time_since_power_on_s, 0.0) / time_constant_s)


def warmup_drift(params: WarmupParams, time_since_power_on_s: float
                 ) -> tuple[float, np.ndarray]:
    """``(distance_m, angles_rad)``: the drift of the distance and of the (azimuth, elevation)
    readings ``time_since_power_on_s`` after power-on."""
    fraction = drift_fraction(time_since_power_on_s, params.time_constant_s)
    return (fraction * params.distance_drift_m,
            fraction * np.array([params.azimuth_drift_rad, params.elevation_drift_rad]))
