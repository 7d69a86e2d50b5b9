"""The controller's differenced joint rate (core.joint_rate) against the true rate of a joint
and the quantisation bound of its encoder."""

import math

import numpy as np
import pytest

from trackerpose_ros.core.encoder import lsb_rad, quantise_angle
from trackerpose_ros.core.joint_rate import DifferencedJointRate

BITS, PERIOD_S = 20, 1.0 / 250.0


def test_a_joint_at_constant_rate_reads_that_rate_within_one_count_per_period():
    """|δω| ≤ LSB/T for every reading (the difference of two roundings to ±½ count), and the
    bound is reached: the error is the encoder's, not a smaller one of some smoothing."""
    rate_radps = np.array([0.3137, -0.0917, 1.2345, 0.0061, -0.7711, 0.5])
    rate = DifferencedJointRate(PERIOD_S)
    q0 = np.array([0.1, -1.2, 2.0, 0.4, -0.3, 3.0])
    errors = []
    for k in range(5000):
        tau_s = 2.0 + k * PERIOD_S
        reported = rate.update(tau_s, quantise_angle(q0 + rate_radps * tau_s, BITS))
        if k == 0:
            assert reported is None
            continue
        errors.append(reported - rate_radps)
    errors = np.array(errors)
    bound = lsb_rad(BITS) / PERIOD_S
    assert np.abs(errors).max() <= bound * (1 + 1e-6)
    assert np.abs(errors).max() > 0.9 * bound


def test_the_rate_is_the_mean_over_the_interval_before_the_reading():
    """A joint q = A sin(ωτ): the reported rate is the chord slope over [τ − T, τ], i.e. the
    rate half a period before the reading (to O(T²)), not the rate at the reading."""
    amplitude_rad, omega = 0.5, 2.0 * math.pi * 2.0
    rate = DifferencedJointRate(PERIOD_S)
    tau_s = 0.37
    rate.update(tau_s - PERIOD_S, np.array([amplitude_rad * math.sin(omega * (tau_s - PERIOD_S))]))
    reported = rate.update(tau_s, np.array([amplitude_rad * math.sin(omega * tau_s)]))[0]
    middle = amplitude_rad * omega * math.cos(omega * (tau_s - PERIOD_S / 2))
    at_reading = amplitude_rad * omega * math.cos(omega * tau_s)
    # The chord slope of a sine: sinc(ωT/2) times the rate at the middle, exactly.
    assert reported == pytest.approx(middle * math.sin(omega * PERIOD_S / 2)
                                     / (omega * PERIOD_S / 2), rel=1e-9)
    assert abs(reported - middle) < 0.01 * abs(reported - at_reading)


def test_a_reading_after_a_gap_or_out_of_order_has_no_rate():
    rate = DifferencedJointRate(PERIOD_S)
    q = np.zeros(6)
    assert rate.update(1.0, q) is None
    assert rate.update(1.0 + PERIOD_S, q) is not None
    assert rate.update(1.0 + 3 * PERIOD_S, q) is None  # one reading missed
    assert rate.update(1.0 + 4 * PERIOD_S, q) is not None
    assert rate.update(1.0 + 2 * PERIOD_S, q) is None  # back in time
    with pytest.raises(ValueError, match='period_s'):
        DifferencedJointRate(0.0)
