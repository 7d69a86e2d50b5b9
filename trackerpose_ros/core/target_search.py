"""Target search after a loss of lock: an Archimedean spiral scan around the predicted direction.

When the predicted direction misses the SMR by more than the PSD's capture range, laser trackers
scan a pattern around the last known or predicted direction until the return is seen again (a
spiral search, or a camera-guided one). The scan here is the Archimedean spiral

    r(θ) = b θ,     b = pitch / (2π)

in the beam's transverse angular offsets ``(h, v)`` [rad] (``h`` = Δaz · cos el, ``v`` = Δel,
the PSD's ``x`` and ``y`` directions), travelled at a constant angular speed ``V`` along the
path: the path length from the centre to ``θ`` is

    s(θ) = (b / 2) (θ √(1 + θ²) + asinh θ),

so ``θ(t)`` solves ``s(θ) = V t`` and ``θ̇ = V / (b √(1 + θ²))``. The tangential part is the
``r θ̇ = V`` of the usual constant-speed spiral far from the centre; near the centre the radial
part ``ṙ = b θ̇`` keeps the speed at ``V`` and the rate ``θ̇`` finite (``V / b`` at the centre),
so no extra minimum rate is needed. A pass ends where ``r`` exceeds ``radius + pitch / 2`` (then
every direction within ``radius`` is within ``pitch / 2`` of the path) and the next pass starts
again at the centre.
"""

from __future__ import annotations

import math

import numpy as np

_NEWTON_ITERATIONS = 60
_NEWTON_TOLERANCE = 1e-13


def spiral_arc_length(theta: float | np.ndarray, pitch_rad: float) -> float | np.ndarray:
    """Path length [rad] of the spiral from the centre to the polar angle ``theta`` [rad]."""
    b = pitch_rad / (2.0 * math.pi)
    theta = np.asarray(theta, dtype=float)
    return 0.5 * b * (theta * np.sqrt(1.0 + theta * theta) + np.arcsinh(theta))


def spiral_angle(path_rad: float | np.ndarray, pitch_rad: float) -> float | np.ndarray:
    """The polar angle θ [rad] at which the spiral's path length is ``path_rad`` [rad].

    Newton's method on the convex, increasing ``s(θ)`` from ``√(2 s / b)``, which lies above the
    root (``s(θ) ≥ b θ² / 2``), so the iterates decrease monotonically onto it.
    """
    b = pitch_rad / (2.0 * math.pi)
    s = np.asarray(path_rad, dtype=float)
    theta = np.sqrt(2.0 * s / b)
    for _ in range(_NEWTON_ITERATIONS):
        step = (spiral_arc_length(theta, pitch_rad) - s) / (b * np.sqrt(1.0 + theta * theta))
        theta = theta - step
        if np.all(np.abs(step) <= _NEWTON_TOLERANCE * (1.0 + theta)):
            break
    return theta


def search_period_s(radius_rad: float, pitch_rad: float, speed_radps: float) -> float:
    """Duration [s] of one pass: from the centre until ``r`` exceeds ``radius + pitch / 2``."""
    end_theta = (radius_rad + 0.5 * pitch_rad) * 2.0 * math.pi / pitch_rad
    return float(spiral_arc_length(end_theta, pitch_rad)) / speed_radps


def spiral_scan(elapsed_s: float | np.ndarray, radius_rad: float, pitch_rad: float,
                speed_radps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                             int | np.ndarray]:
    """The scan's offset from its centre, its rate and acceleration after ``elapsed_s``.

    Parameters
    ----------
    elapsed_s : float or ndarray (n,)
        Time since the search started [s], ``>= 0``.
    radius_rad : float
        Angular radius the scan covers [rad].
    pitch_rad : float
        Radial spacing of consecutive turns [rad].
    speed_radps : float
        Angular speed along the path [rad/s].

    Returns
    -------
    offset_rad : ndarray (2,) or (n, 2)
        Transverse offset ``(h, v)`` from the centre [rad].
    rate_radps : ndarray (2,) or (n, 2)
        Its time derivative [rad/s]; its norm is ``speed_radps``.
    acceleration_radps2 : ndarray (2,) or (n, 2)
        Its second time derivative [rad/s²].
    passes : int or ndarray (n,)
        Completed passes (restarts from the centre) before ``elapsed_s``.
    """
    if not (radius_rad > 0.0 and pitch_rad > 0.0 and speed_radps > 0.0):
        raise ValueError('radius_rad [rad], pitch_rad [rad] and speed_radps [rad/s] must be '
                         f'positive, got {radius_rad!r}, {pitch_rad!r}, {speed_radps!r}')
    elapsed = np.asarray(elapsed_s, dtype=float)
    if np.any(elapsed < 0.0) or not np.all(np.isfinite(elapsed)):
        raise ValueError(f'elapsed_s [s] must be finite and >= 0, got {elapsed_s!r}')
    period_s = search_period_s(radius_rad, pitch_rad, speed_radps)
    passes = np.floor(elapsed / period_s)
    b = pitch_rad / (2.0 * math.pi)
    theta = spiral_angle(speed_radps * (elapsed - passes * period_s), pitch_rad)
    c, s = np.cos(theta), np.sin(theta)
    theta_dot = speed_radps / (b * np.sqrt(1.0 + theta * theta))
    theta_ddot = -theta * theta_dot * theta_dot / (1.0 + theta * theta)
    # p = b θ (c, s); ṗ = b θ̇ (c − θ s, s + θ c); p̈ = b θ̈ (c − θ s, s + θ c)
    #                                             + b θ̇² (−2 s − θ c, 2 c − θ s).
    tangent = np.stack([c - theta * s, s + theta * c], axis=-1)
    normal = np.stack([-2.0 * s - theta * c, 2.0 * c - theta * s], axis=-1)
    offset = b * theta[..., None] * np.stack([c, s], axis=-1)  # type: ignore[index]
    rate = b * theta_dot[..., None] * tangent
    acceleration = b * (theta_ddot[..., None] * tangent + (theta_dot * theta_dot)[..., None]
                        * normal)
    count = passes.astype(int) if passes.ndim else int(passes)
    return offset, rate, acceleration, count
