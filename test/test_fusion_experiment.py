"""Experiment ``fusion`` in quick mode: its files, and its numbers against closed forms and the
acceptance of issue 4."""

import json
import math

import numpy as np
import pytest

from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.experiments.registry import experiments, run_experiment


@pytest.fixture(scope='module')
def record(tmp_path_factory):
    out = tmp_path_factory.mktemp('fusion')
    return out, run_experiment('fusion', out, seed=3, quick=True)


def tracker_sigma_3d_m(distance_m: float, elevation_rad: float) -> float:
    """σ of the 3-D point error from range and angle noise (Hughes et al. 2011 values)."""
    p = EkfParams()
    return math.sqrt(p.tracker_sigma_range_m ** 2
                     + (distance_m * math.cos(elevation_rad) * p.tracker_sigma_azimuth_rad) ** 2
                     + (distance_m * p.tracker_sigma_elevation_rad) ** 2)


def test_fusion_is_registered_and_writes_its_figure_and_numbers(record):
    out, rec = record
    assert 'fusion' in experiments()
    assert (out / 'fusion.png').stat().st_size > 50_000
    saved = json.loads((out / 'fusion.json').read_text())
    assert saved['numbers']['acceptance'] == rec['numbers']['acceptance']
    items = {c['item'] for c in rec['comparisons']}
    assert {'Fig. 1', 'Fig. 2', 'Fig. 3', 'Fig. 4', 'Fig. 5', 'Fig. 7',
            'not in the paper (fusion targets)'} <= items


def test_raw_tracker_errors_match_the_noise_model(record):
    n = record[1]['numbers']
    # The default trajectory keeps the SMR 3.75–3.95 m away, about 10° below the head.
    sigma = tracker_sigma_3d_m(3.85, math.radians(-10.0))
    assert n['tracker_points']['rmse_um'] == pytest.approx(sigma * 1e6, rel=0.1)
    # Differences of independent points at 1 kHz: √2 σ / 1 ms.
    assert n['tracker_points']['differentiated_velocity_rmse_mmps'] == pytest.approx(
        math.sqrt(2.0) * sigma / 1e-3 * 1e3, rel=0.1)
    # Nominal kinematics: the injected DH errors move the SMR by 0.27–0.35 mm (RobotParams).
    assert 250.0 < n['encoders_nominal_kinematics']['rmse_um'] < 360.0


def test_issue_4_acceptance_offline(record):
    n = record[1]['numbers']
    assert all(n['acceptance'].values()), n['acceptance']
    cases = n['cases']
    assert cases['default']['rmse_um'] < n['tracker_points']['rmse_um'] / 2.0
    assert n['delay_ratios']['no wait'] > 1.5  # predicted without the last 100 ms of IMU
    assert cases['delays, no wait']['replayed'] > 1000
    assert cases['delays, waiting']['rewinds'] == 0
    assert n['occlusion']['max_during_um'] > n['occlusion']['max_locked_before_um']


def test_process_noise_sets_the_innovation_consistency(record):
    cases = record[1]['numbers']['cases']
    nis = [cases[name]['tracker_nis_mean'] for name in ('Q x0.1', 'Q x1', 'Q x10')]
    assert 2.5 < nis[1] < 3.5  # 3-D innovations of a consistent filter: E[NIS] = 3
    assert nis[0] > nis[1] > nis[2]  # less process noise: overconfident predictions
    # Noise ×10 on tracker and IMU (the filter told so): the error grows about as the noise.
    ratio = cases['high noise']['rmse_um'] / cases['default']['rmse_um']
    assert 5.0 < ratio < 12.0
    assert np.isfinite(cases['high noise']['max_um'])
