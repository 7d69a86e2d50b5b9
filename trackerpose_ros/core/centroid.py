"""FPGA centroid of a pin-cushion 2-D PSD: one ADC block in, spot position and total signal out.

Exactly the conversion of CONTRACT.md. With the corrected channel means (mean code minus
``channel_offsets``, times ``channel_gains``) ``X1, X2, Y1, Y2`` and ``S = X1 + X2 + Y1 + Y2``:

    x = (L_eff / 2) · ((X2 + Y1) − (X1 + Y2)) / S
    y = (L_eff / 2) · ((X2 + Y2) − (X1 + Y1)) / S
    x' = a_x · x + b_x,   y' = a_y · y + b_y
    z  = S / (4 · 4095)

and ``x' = y' = NaN`` when ``z`` is below ``lock_threshold`` (or ``S ≤ 0``). The field names of
:class:`CentroidParams` are the ROS parameter names of the ``fpga_centroid`` node.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate

ADC_MAX_CODE = 4095
CHANNELS = ('X1', 'X2', 'Y1', 'Y2')
_FULL_SCALE_SUM = 4.0 * ADC_MAX_CODE


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class CentroidParams:
    """Centroid and calibration of the ``fpga_centroid`` node (CONTRACT.md names)."""

    # CONTRACT.md: L_eff defaults to 0.020 m (the PSD's 20 mm active length, paper Table 1).
    effective_length: float = param(0.020, 'effective PSD length L_eff of the centroid formula',
                                    'm', low=1e-4, high=1.0)
    channel_offsets: tuple = param((0.0, 0.0, 0.0, 0.0),
                                   'offset subtracted from each channel mean X1, X2, Y1, Y2',
                                   'codes', low=-4095.0, high=4095.0, length=4)
    channel_gains: tuple = param((1.0, 1.0, 1.0, 1.0),
                                 'gain applied to each offset-corrected channel X1, X2, Y1, Y2',
                                 '', low=0.0, high=100.0, length=4)
    affine_a_x: float = param(1.0, 'affine calibration slope a_x of x', '', low=-100.0,
                              high=100.0)
    affine_b_x: float = param(0.0, 'affine calibration intercept b_x of x', 'm', low=-1.0,
                              high=1.0)
    affine_a_y: float = param(1.0, 'affine calibration slope a_y of y', '', low=-100.0,
                              high=100.0)
    affine_b_y: float = param(0.0, 'affine calibration intercept b_y of y', 'm', low=-1.0,
                              high=1.0)
    # Default rig (psd.PsdParams): a locked return gives z ≈ 0.18 with the filter (0.20
    # without); an occluded block gives z ≈ 0.0016 (offsets) plus ≈ 0.0039 per klx of unfiltered
    # ambient light (≈ 0.0001 per klx filtered). 0.05 rejects unfiltered ambient light up to
    # ≈ 12 klx and keeps lock down to ≈ 27 % of the nominal return power.
    lock_threshold: float = param(0.05, 'normalised total signal z below which lock is lost',
                                  '', low=0.0, high=1.0)

    def __post_init__(self) -> None:
        validate(self)


def centroid(block_codes: np.ndarray, params: CentroidParams) -> tuple[float, float, float]:
    """Spot position ``(x_m, y_m)`` and normalised total signal ``z`` of one ADC block.

    Parameters
    ----------
    block_codes : ndarray (4, n)
        Raw codes, rows X1, X2, Y1, Y2 (checked by :func:`check_block`).
    params : CentroidParams
        Length, channel correction, affine calibration and lock threshold.

    Returns
    -------
    x_m, y_m : float
        Calibrated spot position [m]; NaN when unlocked.
    z : float
        ``S / (4 · 4095)``.
    """
    block = np.asarray(block_codes)
    # Integer sums are exact; over n they equal ``mean(axis=1)`` (float64 accumulation).
    means = (np.add.reduce(block, axis=1, dtype=np.float64) / block.shape[1]).tolist()
    return centroid_of_means(means, params)


def centroid_of_rows(rows: Sequence[Sequence[int]], params: CentroidParams
                     ) -> tuple[float, float, float]:
    """:func:`centroid` of a block given as four rows of int codes (``PsdAdc.block_rows``):
    ``sum / n`` of exact integer sums is the float numpy's float64 sum over ``n`` gives."""
    return centroid_of_means([sum(row) / len(row) for row in rows], params)


def centroid_of_means(means: Sequence[float], params: CentroidParams
                      ) -> tuple[float, float, float]:
    """:func:`centroid` from the four channel means [codes] of a block."""
    x1, x2, y1, y2 = ((m - o) * g for m, o, g in
                      zip(means, params.channel_offsets, params.channel_gains, strict=True))
    s = x1 + x2 + y1 + y2
    z = s / _FULL_SCALE_SUM
    if z < params.lock_threshold or s <= 0.0:
        return math.nan, math.nan, z
    half = 0.5 * params.effective_length
    x = half * ((x2 + y1) - (x1 + y2)) / s
    y = half * ((x2 + y2) - (x1 + y1)) / s
    return (params.affine_a_x * x + params.affine_b_x,
            params.affine_a_y * y + params.affine_b_y, z)


def check_block(block_codes: np.ndarray) -> np.ndarray:
    """Return the block as an ndarray, or raise ``ValueError`` saying what is wrong with it."""
    block = np.asarray(block_codes)
    if block.ndim != 2 or block.shape[0] != len(CHANNELS):
        raise ValueError(f'ADC block must have shape (4, n) with rows {", ".join(CHANNELS)}, '
                         f'got shape {block.shape}')
    if block.shape[1] == 0:
        raise ValueError('ADC block is empty: it needs at least one sample per channel')
    if block.dtype == np.uint16:  # the contract's encoding: only the top can be out of range
        if block.max() > ADC_MAX_CODE:
            raise ValueError(f'ADC codes must lie in 0..{ADC_MAX_CODE}, got '
                             f'{block.min()}..{block.max()}')
        return block
    if not np.issubdtype(block.dtype, np.integer):
        raise ValueError(f'ADC block must hold integer codes (uint16), got dtype {block.dtype}')
    if block.min() < 0 or block.max() > ADC_MAX_CODE:
        raise ValueError(f'ADC codes must lie in 0..{ADC_MAX_CODE}, got '
                         f'{block.min()}..{block.max()}')
    return block


class FpgaCentroid:
    """The FPGA's centroid stage: checks each block and converts it.

    Parameters
    ----------
    params : CentroidParams
        Replaceable while running (``self.params = ...``).
    """

    def __init__(self, params: CentroidParams) -> None:
        self.params = params

    def process(self, block_codes: np.ndarray) -> tuple[float, float, float]:
        """``(x_m, y_m, z)`` of one block (see :func:`centroid`)."""
        return centroid(check_block(block_codes), self.params)

    def process_rows(self, rows: Sequence[Sequence[int]]) -> tuple[float, float, float]:
        """:meth:`process` of a block from ``PsdAdc.block_rows`` (in range by construction, so
        only its shape is checked): the offline runner's path."""
        if len(rows) != len(CHANNELS) or not rows[0] or \
                any(len(row) != len(rows[0]) for row in rows):
            raise ValueError(f'ADC block must be {len(CHANNELS)} equal, non-empty rows')
        return centroid_of_rows(rows, self.params)
