"""Joint encoders: absolute encoders of ``2^bits`` counts per joint revolution.

The reading is the true joint angle rounded to the nearest count, so the error is uniform within
±½ LSB (RMS ``LSB/√12``) for a moving joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class EncoderParams:
    """The joint encoders (node parameters of ``encoder_publisher``)."""

    # CONTRACT.md: /joint_states at 250 Hz.
    rate_hz: float = param(250.0, 'encoder sampling rate', 'Hz', low=1.0, high=10000.0)
    # Servo manuals (DESIGN.md §2): 17- to 23-bit absolute encoders per revolution.
    resolution_bits: int = param(20, 'encoder resolution, log2 of the counts per joint revolution',
                                 'bit', low=8, high=32)

    def __post_init__(self) -> None:
        validate(self)


def lsb_rad(resolution_bits: int) -> float:
    """One encoder count [rad]: ``2π / 2^bits``."""
    return 2.0 * math.pi / 2 ** resolution_bits


def quantise_angle(q_rad: np.ndarray, resolution_bits: int) -> np.ndarray:
    """Joint angles [rad] rounded to the nearest encoder count (on the joint side)."""
    lsb = lsb_rad(resolution_bits)
    return np.round(np.asarray(q_rad, dtype=float) / lsb) * lsb
