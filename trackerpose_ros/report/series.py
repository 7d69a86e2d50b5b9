"""Stamped series and their comparison: stamp matching, position errors, rates (numpy only).

A :class:`Series` holds one quantity of a recorded run: integer-nanosecond ``header.stamp`` values
and the samples taken at them. Estimates are compared with ground truth at equal stamps (every
sensor sample of trigger k carries ``t_k`` exactly, CONTRACT.md "Time"); a tolerance allows
comparing a stream stamped at publication (``hardware_sync:=false``) with its nearest truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Series:
    """Samples ``values`` (n × m) at stamps ``stamps_ns`` (n, ascending, unique).

    Build it with :meth:`from_samples`, which sorts by stamp and keeps the last of equal stamps.
    """

    stamps_ns: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...]
    unit: str
    duplicates: int = 0

    @classmethod
    def from_samples(cls, stamps_ns, values, labels: tuple[str, ...], unit: str) -> Series:
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        rows = np.asarray(values, dtype=float).reshape(len(stamps), len(labels))
        # Reversed stable sort: for equal stamps the last received comes first and is kept.
        order = np.argsort(stamps[::-1], kind='stable')
        reversed_rows = rows[::-1][order]
        unique, first = np.unique(stamps[::-1][order], return_index=True)
        return cls(unique, reversed_rows[first], tuple(labels), unit,
                   duplicates=len(stamps) - len(unique))

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def t_s(self) -> np.ndarray:
        """Stamps in rig seconds."""
        return self.stamps_ns / NS_PER_S

    def column(self, label: str) -> np.ndarray:
        return self.values[:, self.labels.index(label)]


def match_stamps(a_ns: np.ndarray, b_ns: np.ndarray,
                 tolerance_ns: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(ia, ib)`` of samples of ``a`` and ``b`` taken at the same instant.

    Parameters
    ----------
    a_ns, b_ns : int arrays
        Ascending unique stamps [ns].
    tolerance_ns : int
        0: equal stamps only. Otherwise each stamp of ``a`` is paired with the nearest stamp of
        ``b`` (the earlier one on a tie) when they differ by at most ``tolerance_ns``; a stamp of
        ``b`` may then serve several of ``a``.
    """
    a = np.asarray(a_ns, dtype=np.int64)
    b = np.asarray(b_ns, dtype=np.int64)
    if tolerance_ns < 0:
        raise ValueError(f'tolerance_ns = {tolerance_ns}: must be >= 0')
    if tolerance_ns == 0 or len(b) == 0:
        _, ia, ib = np.intersect1d(a, b, assume_unique=True, return_indices=True)
        return ia, ib
    right = np.clip(np.searchsorted(b, a), 0, len(b) - 1)
    left = np.clip(right - 1, 0, len(b) - 1)
    nearest = np.where(np.abs(a - b[left]) <= np.abs(b[right] - a), left, right)
    keep = np.abs(b[nearest] - a) <= tolerance_ns
    return np.flatnonzero(keep), nearest[keep]


@dataclass(frozen=True)
class ErrorStats:
    """Position error of an estimate against truth over matched, finite samples [m]."""

    count: int
    rmse_m: float
    mean_m: float
    max_m: float
    rmse_axes_m: tuple[float, float, float]
    bias_m: tuple[float, float, float]


@dataclass(frozen=True)
class Comparison:
    """Errors ``estimate − truth`` at the matched stamps, and their statistics."""

    stamps_ns: np.ndarray
    error_m: np.ndarray
    stats: ErrorStats | None
    unmatched: int
    non_finite: int

    @property
    def t_s(self) -> np.ndarray:
        return self.stamps_ns / NS_PER_S

    @property
    def norm_m(self) -> np.ndarray:
        return np.linalg.norm(self.error_m, axis=1)


def error_stats(error_m: np.ndarray) -> ErrorStats | None:
    """Statistics of error vectors (n × 3) [m]; ``None`` when there are none.

    ``rmse_m`` and ``max_m`` are of the 3-D error norm, ``rmse_axes_m`` per axis,
    ``bias_m`` the mean error per axis.
    """
    error = np.asarray(error_m, dtype=float).reshape(-1, 3)
    if len(error) == 0:
        return None
    norm = np.linalg.norm(error, axis=1)
    return ErrorStats(len(error), float(np.sqrt(np.mean(norm ** 2))), float(norm.mean()),
                      float(norm.max()), tuple(np.sqrt(np.mean(error ** 2, axis=0)).tolist()),
                      tuple(error.mean(axis=0).tolist()))


def compare(estimate: Series, truth: Series, tolerance_ns: int = 0) -> Comparison:
    """``estimate − truth`` at matched stamps (see :func:`match_stamps`), NaN samples left out.

    ``unmatched`` counts estimate samples without a truth sample, ``non_finite`` matched pairs
    with a NaN or infinite value (an estimate without lock, a placeholder).
    """
    ia, ib = match_stamps(estimate.stamps_ns, truth.stamps_ns, tolerance_ns)
    error = estimate.values[ia, :3] - truth.values[ib, :3]
    finite = np.all(np.isfinite(error), axis=1)
    return Comparison(estimate.stamps_ns[ia][finite], error[finite], error_stats(error[finite]),
                      unmatched=len(estimate) - len(ia), non_finite=int((~finite).sum()))


def rate_hz(count: int, first_ns: int | None, last_ns: int | None) -> float:
    """Mean rate of ``count`` samples from ``first_ns`` to ``last_ns``: ``(count − 1) / span``;
    NaN for fewer than two samples or no span."""
    if first_ns is None or last_ns is None or count < 2 or last_ns <= first_ns:
        return float('nan')
    return (count - 1) * NS_PER_S / (last_ns - first_ns)


def lock_fraction(x: np.ndarray) -> float:
    """Share of centroid samples with a finite position (NaN: the signal was below lock)."""
    x = np.asarray(x, dtype=float)
    return float(np.isfinite(x).mean()) if len(x) else float('nan')


# The 95 % quantile of χ² with 3 degrees of freedom (NIST/SEMATECH e-Handbook of Statistical
# Methods, table 1.3.6.7.4): a consistent 3-D error falls within it 95 % of the time.
CHI2_3_DOF_95 = 7.814727903251178
# Labels of the position covariance columns a covariance-carrying series has after x, y, z.
COVARIANCE_LABELS = ('cxx', 'cxy', 'cxz', 'cyy', 'cyz', 'czz')


@dataclass(frozen=True)
class Consistency:
    """How well an estimate's stated position covariance covers its error against truth.

    NEES (normalised estimation error squared) ``eᵀ Σ⁻¹ e`` per matched sample: a consistent
    3-D estimate has mean 3 and 95 % of its samples within :data:`CHI2_3_DOF_95`. The worst
    window is the ``window_s`` with the largest mean (a beam break shows there).
    """

    count: int
    mean_nees: float
    within_95: float
    max_nees: float
    worst_window_nees: float
    worst_window_start_s: float


def nees(estimate: Series, truth: Series, tolerance_ns: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Stamps [ns] and NEES of the estimate's samples with a truth sample, a finite position
    and a finite positive definite covariance (columns :data:`COVARIANCE_LABELS`)."""
    ia, ib = match_stamps(estimate.stamps_ns, truth.stamps_ns, tolerance_ns)
    error = estimate.values[ia, :3] - truth.values[ib, :3]
    xx, xy, xz, yy, yz, zz = (estimate.column(label)[ia] for label in COVARIANCE_LABELS)
    covariance = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1),
                           np.stack([xz, yz, zz], -1)], -2)
    usable = np.all(np.isfinite(error), axis=1) \
        & np.all(np.isfinite(covariance), axis=(1, 2))
    usable[usable] &= np.all(np.linalg.eigvalsh(covariance[usable]) > 0.0, axis=1)
    e = error[usable]
    values = np.einsum('ni,ni->n', e, np.linalg.solve(covariance[usable], e[..., None])[..., 0])
    return estimate.stamps_ns[ia][usable], values


def consistency(estimate: Series, truth: Series, window_s: float = 1.0,
                tolerance_ns: int = 0) -> Consistency | None:
    """:class:`Consistency` of ``estimate`` against ``truth``; ``None`` without a usable
    sample. Windows of ``window_s`` from the first usable stamp; only windows with at least a
    tenth of the samples a full window could have count as worst."""
    stamps, values = nees(estimate, truth, tolerance_ns)
    if len(values) == 0:
        return None
    window = ((stamps - stamps[0]) // round(window_s * NS_PER_S)).astype(int)
    counts = np.bincount(window)
    means = np.bincount(window, weights=values) / np.maximum(counts, 1)
    span_s = max((stamps[-1] - stamps[0]) / NS_PER_S, window_s)
    full = len(values) * window_s / span_s
    means[counts < max(1.0, 0.1 * full)] = -np.inf
    worst = int(np.argmax(means))
    return Consistency(len(values), float(values.mean()),
                       float(np.mean(values <= CHI2_3_DOF_95)), float(values.max()),
                       float(means[worst]), (stamps[0] + worst * round(window_s * NS_PER_S))
                       / NS_PER_S)
