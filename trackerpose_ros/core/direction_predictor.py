"""The target-direction predictor of the tracking loop: a constant-acceleration Kalman filter per
head axis, for the feedforward, dead reckoning through dropouts and prediction over a command
latency (``core.mirror_control``)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg import solve_discrete_are

from trackerpose_ros.core.tracker_head import wrap_angle_scalar


def predictor_gain(dt_s: float, noise_rad: float, jerk_radps3: float) -> np.ndarray:
    """Steady-state Kalman gain (3,) of the constant-acceleration model ``[θ, ω, α]``."""
    f = np.array([[1.0, dt_s, 0.5 * dt_s ** 2], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    g = np.array([[dt_s ** 3 / 6.0], [0.5 * dt_s ** 2], [dt_s]]) * jerk_radps3
    h = np.array([[1.0, 0.0, 0.0]])
    p = solve_discrete_are(f.T, h.T, g @ g.T, np.array([[noise_rad ** 2]]))
    return (p @ h.T / (h @ p @ h.T + noise_rad ** 2))[:, 0]


class DirectionPredictor:
    """Target direction, rate and acceleration of both axes from the measured directions.

    A steady-state constant-acceleration Kalman filter per axis (state ``[θ, ω, α]``, white
    jerk), gains designed at ``dt_s``; :meth:`predict` extrapolates the last estimate. The
    per-trigger arithmetic runs on Python floats (six numbers).
    """

    def __init__(self, dt_s: float, noise_rad: float, jerk_radps3: float) -> None:
        self.gain = predictor_gain(dt_s, noise_rad, jerk_radps3)
        self._gain = tuple(self.gain.tolist())
        self._axes: list[tuple[float, float, float]] | None = None   # (θ, ω, α) per axis
        self.stamp_s = math.nan
        # (ω, α) per axis the next update starts with after a restart.
        self._start_motion = ((0.0, 0.0), (0.0, 0.0))

    @property
    def started(self) -> bool:
        """Whether a direction has been fused yet."""
        return self._axes is not None

    @property
    def state(self) -> np.ndarray | None:
        """The state (3, 2): rows θ, ω, α; columns az, el (None before the first update)."""
        return None if self._axes is None else np.array(self._axes).T

    def restart(self, rates_radps: tuple[float, float] = (0.0, 0.0),
                accelerations_radps2: tuple[float, float] = (0.0, 0.0)) -> None:
        """Forget the estimate: the next :meth:`update` starts at its direction with these rates
        and accelerations (az, el) (by default at rest)."""
        self._axes = None
        self.stamp_s = math.nan
        (w_az, w_el), (a_az, a_el) = rates_radps, accelerations_radps2
        self._start_motion = ((float(w_az), float(a_az)), (float(w_el), float(a_el)))

    def update(self, stamp_s: float, direction_rad: Sequence[float]) -> None:
        """Fuse the measured direction (az, el) [rad] at ``stamp_s``."""
        measured = [float(direction_rad[0]), float(direction_rad[1])]
        if self._axes is None:
            self._axes = [(z, *motion) for z, motion in zip(measured, self._start_motion,
                                                            strict=True)]
        else:
            g0, g1, g2 = self._gain
            axes = []
            for (theta, omega, alpha), z in zip(self.extrapolate_axes(stamp_s), measured,
                                                strict=True):
                innovation = wrap_angle_scalar(z - theta)
                axes.append((theta + g0 * innovation, omega + g1 * innovation,
                             alpha + g2 * innovation))
            self._axes = axes
        self.stamp_s = stamp_s

    def extrapolate_axes(self, stamp_s: float) -> list[tuple[float, float, float]]:
        """``(θ, ω, α)`` of each axis propagated to ``stamp_s``."""
        t = stamp_s - self.stamp_s
        return [(theta + omega * t + 0.5 * alpha * t ** 2, omega + alpha * t, alpha)
                for theta, omega, alpha in self._axes]  # type: ignore[union-attr]  # started

    def extrapolate(self, stamp_s: float) -> np.ndarray:
        """The state (3, 2) propagated to ``stamp_s``."""
        return np.array(self.extrapolate_axes(stamp_s)).T

    def predict(self, stamp_s: float, limit_s: float) -> np.ndarray:
        """Direction (az, el) [rad] at ``stamp_s``, extrapolated at most ``limit_s``."""
        return self.extrapolate(min(stamp_s, self.stamp_s + limit_s))[0]
