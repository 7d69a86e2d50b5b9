"""Reflector catalogue: data-sheet figures, per-reflector sphere deviation, ADM offset and
acceptance angle, read the same way by every node and the offline runner."""

import math

import numpy as np
import pytest

from trackerpose_ros.config import apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.devices import TrackerDevice
from trackerpose_ros.core.error_models import (
    ErrorParams,
    apparent_target_m,
    sample_sphere_deviation_m,
    sphere_deviation_sigma_m,
)
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.reflectors import (
    REFLECTOR_NAMES,
    REFLECTORS,
    Reflector,
    optical_offset_m,
    reflector,
)
from trackerpose_ros.core.scenario import Scenario, ScenarioParams
from trackerpose_ros.core.tracker_head import TrackerHeadParams, TrackerModeParams
from trackerpose_ros.core.visibility import VisibilityParams, check_visibility, with_reflector
from trackerpose_ros.schema import node_parameters
from trackerpose_ros.sim.rig import rig_params

DRAWS = 4000


def test_catalogue_holds_the_data_sheet_figures():
    rrr = reflector('rrr_1.5in')
    assert rrr.diameter_m == pytest.approx(38.1e-3, abs=1e-12)
    assert rrr.centering_tolerance_m == pytest.approx(12.7e-6, abs=1e-12)  # ±0.0005 in
    assert rrr.acceptance_half_angle_rad == pytest.approx(math.radians(30.0))
    assert reflector('rrr_0.875in').diameter_m == pytest.approx(22.225e-3, abs=1e-12)
    assert reflector('rrr_0.5in').diameter_m == pytest.approx(12.7e-3, abs=1e-12)
    assert reflector('brr_1.5in').centering_tolerance_m == pytest.approx(25.4e-6, abs=1e-12)
    for entry in REFLECTORS.values():
        # Air-path reflectors: the vertex is at the sphere centre; the probe offset is the radius.
        assert entry.adm_offset_m == 0.0
        assert entry.surface_offset_m == pytest.approx(entry.diameter_m / 2, rel=1e-15)
    ideal = reflector('ideal')
    assert (ideal.centering_tolerance_m, ideal.acceptance_half_angle_rad) == (0.0, math.pi)


def test_unknown_reflectors_are_rejected_with_the_known_names():
    with pytest.raises(ValueError, match="unknown reflector 'cat_eye'; known: ideal, rrr_1.5in"):
        reflector('cat_eye')
    with pytest.raises(ValueError, match=r"reflector = 'cat_eye' is not one of ideal, rrr_1\.5in"):
        from_mapping(ErrorParams, {'reflector': 'cat_eye'})
    assert set(REFLECTOR_NAMES) == set(REFLECTORS)


def draws(errors):
    return np.array([sample_sphere_deviation_m(errors, block_rng(s, 'target_sphere'))
                     for s in range(DRAWS)])


@pytest.mark.parametrize('name', ['rrr_1.5in', 'brr_1.5in'])
def test_sphere_deviation_lies_within_the_centering_tolerance_of_the_reflector(name):
    """The tolerance is a data-sheet bound: uniform within it (GUM 4.3.7), σ = a/√3. Drawn as
    the tolerance's 1σ normal, 32 % of precision-grade spheres broke their ±12.7 µm."""
    tolerance = REFLECTORS[name].centering_tolerance_m
    values = draws(ErrorParams(reflector=name))
    assert np.all(np.abs(values) <= tolerance)
    # Uniform on [−a, a]: mean 0, σ a/√3, and a tenth of the draws in each tenth of the range.
    sigma = tolerance / math.sqrt(3.0)
    assert sphere_deviation_sigma_m(ErrorParams(reflector=name)) == pytest.approx(sigma)
    assert abs(values.mean()) < 4 * sigma / np.sqrt(DRAWS)
    assert abs(values.std() - sigma) < 4 * sigma / np.sqrt(DRAWS)
    counts, _ = np.histogram(values, bins=10, range=(-tolerance, tolerance))
    assert np.all(np.abs(counts - DRAWS / 10) < 5 * np.sqrt(DRAWS / 10))


def test_an_explicit_sigma_overrides_the_reflector_and_the_default_is_error_free():
    explicit = ErrorParams(reflector='brr_1.5in', sphere_deviation_sigma_m=5e-6,
                           sphere_deviation_mean_m=30e-6)
    assert sphere_deviation_sigma_m(explicit) == 5e-6
    values = draws(explicit)
    assert abs(values.mean() - 30e-6) < 4 * 5e-6 / np.sqrt(DRAWS)
    assert abs(values.std() - 5e-6) < 4 * 5e-6 / np.sqrt(2 * DRAWS)
    # Zero σ: exactly the mean, whatever the reflector.
    exact = ErrorParams(reflector='rrr_1.5in', sphere_deviation_sigma_m=0.0,
                        sphere_deviation_mean_m=7e-6)
    assert sample_sphere_deviation_m(exact, np.random.default_rng(3)) == 7e-6
    # The defaults (reflector 'ideal', σ from it) inject nothing.
    assert ErrorParams().reflector == 'ideal'
    assert np.all(draws(ErrorParams())[:50] == 0.0)


def test_the_draw_keeps_the_generator_stream_of_the_seed():
    # One draw per trial: the same seed gives the same fraction of the tolerance for any
    # reflector, and the same z for any explicit σ.
    a = sample_sphere_deviation_m(ErrorParams(reflector='rrr_1.5in'), block_rng(5, 'target_sphere'))
    b = sample_sphere_deviation_m(ErrorParams(reflector='brr_1.5in'), block_rng(5, 'target_sphere'))
    assert a / 12.7e-6 == pytest.approx(b / 25.4e-6, rel=1e-12)
    c = sample_sphere_deviation_m(ErrorParams(sphere_deviation_sigma_m=10e-6),
                                  block_rng(5, 'target_sphere'))
    d = sample_sphere_deviation_m(ErrorParams(sphere_deviation_sigma_m=5e-6),
                                  block_rng(5, 'target_sphere'))
    assert c / 10e-6 == pytest.approx(d / 5e-6, rel=1e-12)


@pytest.mark.parametrize('adm_offset_m', [0.0, 2.5e-3, -0.4e-3])
def test_adm_offset_adds_exactly_to_the_distance(adm_offset_m):
    glass = Reflector('glass', 38.1e-3, adm_offset_m, 0.0, math.radians(50.0), 'test entry')
    p = np.array([3.6, 0.4, -0.9])
    centering_m = 11e-6
    target = apparent_target_m(p, optical_offset_m(glass, centering_m))
    np.testing.assert_allclose(np.linalg.norm(target),
                               np.linalg.norm(p) + adm_offset_m + centering_m, rtol=0, atol=1e-15)
    # Along the line of sight only: the direction is unchanged.
    np.testing.assert_allclose(target / np.linalg.norm(target), p / np.linalg.norm(p), atol=1e-15)


def test_the_reflector_narrows_the_acceptance_angle_and_ideal_leaves_it():
    params = VisibilityParams()
    assert with_reflector(params, math.pi) is params
    narrow = with_reflector(params, math.radians(20.0))
    assert narrow.acceptance_angle_rad == pytest.approx(math.radians(20.0))
    p = np.array([4.0, 0.0, 0.0])
    a = math.radians(25.0)
    axis = np.array([-math.cos(a), math.sin(a), 0.0])
    assert check_visibility(params, p, np.zeros(3), np.zeros(3), axis).facing
    assert not check_visibility(narrow, p, np.zeros(3), np.zeros(3), axis).facing
    # A wider reflector does not widen the configured limit.
    assert with_reflector(params, math.radians(50.0)) is params


def test_the_tracker_device_takes_the_acceptance_from_the_scenario_reflector():
    scenario = Scenario(ScenarioParams(errors=ErrorParams(reflector='rrr_0.5in')))
    device = TrackerDevice(scenario, TrackerHeadParams(), TrackerModeParams(),
                           np.random.default_rng(0),
                           visibility=VisibilityParams(acceptance_angle_rad=math.radians(40.0)))
    assert device.reflector is REFLECTORS['rrr_0.5in']
    assert device.visibility_params.acceptance_angle_rad == pytest.approx(math.radians(30.0))


def test_runner_and_nodes_read_the_same_reflector_from_the_shared_section():
    config = apply_set(load_rig_config(default_config_path()), ['all.errors.reflector=rrr_1.5in'])
    assert rig_params(config).scenario.errors.reflector == 'rrr_1.5in'
    for node in ('tracker_head', 'psd_adc_emulator', 'robot_motion'):
        assert node_parameters(config, node)[ErrorParams].reflector == 'rrr_1.5in'
