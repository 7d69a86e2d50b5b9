"""The ``errors`` experiment in quick mode: its files, the acceptance figures, the comparisons."""

import json

import numpy as np
import pytest

from trackerpose_ros.core.refractive_index import (
    HENE_VACUUM_WAVELENGTH_M,
    NOMINAL_REFRACTIVE_INDEX,
    ciddor_index,
)
from trackerpose_ros.experiments.registry import experiments, run_experiment


@pytest.fixture(scope='module')
def record(tmp_path_factory):
    out = tmp_path_factory.mktemp('errors')
    return out, run_experiment('errors', out, seed=42, quick=True)


def test_it_is_registered_and_writes_its_figure_and_numbers(record):
    out, rec = record
    assert 'errors' in experiments()
    assert rec['figures'] == ['errors.png']
    assert (out / 'errors.png').stat().st_size > 50_000
    assert json.loads((out / 'errors.json').read_text())['numbers'] == rec['numbers']


def test_layered_compensation_reduces_the_position_error_tenfold(record):
    layered = record[1]['numbers']['layered']
    assert layered['reduction'] >= 10.0
    rms = layered['rms_um']
    # Every layer matters: leaving any of these out is worse than all of them.
    for name in ('coordinates', 'sphere', 'vibration'):
        assert rms[f'all but {name}'] > rms['all layers']
    # The index alone cannot fix the geometry.
    assert rms['index only'] > 10.0 * rms['all layers']


def test_each_calibration_recovers_its_injected_parameters(record):
    calibration = record[1]['numbers']['calibration']
    assert set(calibration) == {'vibration_frequencies_hz', 'sphere_offset_m',
                                'elevation_bias_rad', 'rotation_vector_rad', 'translation_m',
                                'illumination_bias_m'}
    for name, row in calibration.items():
        deviation = np.abs(np.subtract(row['recovered'], row['injected']))
        assert np.all(deviation <= 3.0 * np.asarray(row['sigma'])), name


def test_air_light_and_humidity_have_the_physical_signs_and_sizes(record):
    n = record[1]['numbers']
    # 20 → 80 % RH lowers the index: the raw distance goes from long to short (≈ ±2.5 µm).
    assert n['humidity_10m']['raw_at_20_percent_um'] > 1.0
    assert n['humidity_10m']['raw_at_80_percent_um'] < -1.0
    # Read at 20 % and 80 % (the ramp's straight line): Ciddor's L (n/n0 − 1) at 10 m, to the
    # line's noise (1.2 µm IFM noise over the quick run's 1000 points) and Ciddor's curvature.
    for humidity, key in ((0.2, 'raw_at_20_percent_um'), (0.8, 'raw_at_80_percent_um')):
        expected_um = 10.0 * (ciddor_index(HENE_VACUUM_WAVELENGTH_M, 20.0, 101325.0, humidity,
                                           450.0) / NOMINAL_REFRACTIVE_INDEX - 1.0) * 1e6
        assert n['humidity_10m'][key] == pytest.approx(expected_um, abs=0.25), key
    # ±5 K and ±20 hPa at 10 m: tens of µm raw, the compensated residual a few µm at most even
    # in this time-compressed quick run (the full run states the realistic-rate figure).
    assert n['drift_10m']['raw_peak_um'] > 50.0
    assert n['drift_10m']['ideal_systematic_um'] < 0.1 * n['drift_10m']['raw_peak_um']
    light = n['illumination']
    assert light['no filter']['step_um'] > 10.0 * light['filter']['expected_um'][0]
    assert light['no filter']['step_compensated_um'] < 0.2 * light['no filter']['step_um']


def test_the_paper_comparisons_cover_its_error_figures(record):
    items = {row['item'] for row in record[1]['comparisons']}
    assert {'Fig. 6', 'Fig. 8', 'Fig. 9', 'Fig. 10', 'Fig. 11', 'Fig. 12', 'Fig. 19',
            'Fig. 21'} <= items
    assert all(row['verdict'] for row in record[1]['comparisons'])

