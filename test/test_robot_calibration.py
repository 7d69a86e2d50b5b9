"""Robot kinematic calibration: model, identifiability, estimation, the collect→export pipeline."""

import argparse
import dataclasses
import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from trackerpose_ros.calibration import robot as procedures
from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core import kinematics as kin
from trackerpose_ros.core import robot_calibration as rc
from trackerpose_ros.core.environment import EnvironmentParams
from trackerpose_ros.core.params import from_mapping
from trackerpose_ros.core.pose_sets import PoseSetParams, random_pose_set
from trackerpose_ros.core.refractive_index import ciddor_index
from trackerpose_ros.core.spherical import point_covariance
from trackerpose_ros.schema import check_config
from trackerpose_ros.sim.rig import rig_params

ROBOT = kin.RobotParams()
TILTED = kin.RobotParams(base_rpy_rad=(0.01, -0.02, 0.3), flange_to_smr_m=(0.02, -0.01, 0.06))
# Errors in every link, including the ones that fold into others.
RICH = kin.RobotParams(error_a_m=(0.0, 2e-4, -1.5e-4, 0.0, 5e-5, 4e-5),
                       error_d_m=(1e-4, 0.0, 3e-5, -1.2e-4, 1.5e-4, -8e-5),
                       error_alpha_rad=(1.5e-4, -1e-4, 1.2e-4, -1.5e-4, 1e-4, 1e-4))
FAST = procedures.CollectionParams(move_s=0.5, settle_s=0.005, average_s=0.05)
DEFAULT_REDUNDANT = {'theta1', 'd1', 'd2', 'd3', 'a5', 'alpha5', 'a6', 'd6', 'alpha6', 'theta6'}


def _poses(count, seed, robot=ROBOT):
    return random_pose_set(PoseSetParams(count=count), robot, np.random.default_rng(seed))


def _exact(robot, q, sigma_m=1e-6):
    points = rc.smr_points(rc.true_vector(robot), q)
    return rc.Observations(q, points, np.tile(np.eye(3) * sigma_m ** 2, (len(q), 1, 1)))


def _rot_z(angle):
    out = np.eye(4)
    out[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    return out


def _rot_x(angle):
    out = np.eye(4)
    out[1:3, 1:3] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    return out


def _shift(x=0.0, y=0.0, z=0.0):
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _folded_by_hand(robot):
    """The injected errors as offsets of the default estimated parameters, derived by hand.

    Base: ``T_base Rz(δθ1) Tz(δd1)`` (both commute with joint 1's ``Rz(q1)``). SMR:
    ``Rz(δθ6) Tz(δd6) Tx(δa6) Rx(δα6) s`` (link 6 with the SMR at the flange). Parallel axes:
    ``d4 ← δd2 + δd3 + δd4``. SMR on the joint-6 axis at ``L = d6 + s_z`` from frame 5:
    ``∂p/∂a5 = x5 = −∂p/∂θ5 / L`` and ``∂p/∂α5 = L z4 = L ∂p/∂d5`` (first order).
    """
    ea, ed = np.array(robot.error_a_m), np.array(robot.error_d_m)
    eal, eth = np.array(robot.error_alpha_rad), np.array(robot.error_theta_rad)
    base = _shift(*robot.base_position_m)
    base[:3, :3] = Rotation.from_euler('xyz', robot.base_rpy_rad).as_matrix()
    folded = base @ _rot_z(eth[0]) @ _shift(z=ed[0])
    out = dict(zip(('base_x', 'base_y', 'base_z'), folded[:3, 3] - robot.base_position_m,
                   strict=True))
    out.update(zip(('base_roll', 'base_pitch', 'base_yaw'),
                   Rotation.from_matrix(folded[:3, :3]).as_euler('xyz') - robot.base_rpy_rad,
                   strict=True))
    smr = np.array([*robot.flange_to_smr_m, 1.0])
    moved = _rot_z(eth[5]) @ _shift(z=ed[5]) @ _shift(x=ea[5]) @ _rot_x(eal[5]) @ smr
    out.update(zip(('smr_x', 'smr_y', 'smr_z'), moved[:3] - smr[:3], strict=True))
    lever = robot.dh_d_m[5] + robot.flange_to_smr_m[2]
    out['theta5'] = eth[4] - ea[4] / lever
    out['d5'] = ed[4] + lever * eal[4]
    out['d4'] = ed[1] + ed[2] + ed[3]
    for i in range(4):
        out[f'a{i + 1}'], out[f'alpha{i + 1}'] = ea[i], eal[i]
    for i in (1, 2, 3):
        out[f'theta{i + 1}'] = eth[i]
    return out


@pytest.mark.parametrize('robot', [ROBOT, TILTED])
def test_batch_chain_matches_the_kinematics_module_for_true_and_nominal_tables(robot):
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (20, 6))
    for true, vector in ((True, rc.true_vector(robot)), (False, rc.nominal_vector(robot))):
        expected = np.array([kin.smr_position_tracker(robot, qi, true) for qi in q])
        np.testing.assert_allclose(rc.smr_points(vector, q), expected, atol=1e-12)
        flanges = np.array([kin.flange_pose_tracker(robot, qi, true) for qi in q])
        np.testing.assert_allclose(rc.chain_frames(vector, q)[:, 6], flanges, atol=1e-12)


def test_parameter_jacobian_matches_central_differences():
    q = np.random.default_rng(2).uniform(-np.pi, np.pi, (10, 6))
    x = rc.true_vector(TILTED)
    _, jac = rc.parameter_jacobian(x, q)
    step = 1e-6
    numeric = np.stack([(rc.smr_points(x + step * e, q) - rc.smr_points(x - step * e, q))
                        / (2 * step) for e in np.eye(33)], axis=-1)
    np.testing.assert_allclose(jac, numeric, atol=1e-8)


def test_joint_columns_are_the_kinematics_joint_jacobian():
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (5, 6))
    _, jac = rc.parameter_jacobian(rc.nominal_vector(TILTED), q)
    expected = np.array([kin.smr_jacobian_tracker(TILTED, qi, true=False) for qi in q])
    np.testing.assert_allclose(jac[:, :, 18:24], expected, atol=1e-12)


def test_default_selection_folds_exactly_the_ur10_redundancies():
    result = rc.identify(ROBOT, _exact(ROBOT, _poses(40, 4)))
    report = result.report
    by_name = {r.name: dict(r.combination) for r in report.redundant}
    assert set(by_name) == DEFAULT_REDUNDANT
    assert set(result.names) == set(rc.PARAMETER_NAMES) - DEFAULT_REDUNDANT
    assert report.rank_all == report.rank == len(result.names) == 23
    lever = ROBOT.dh_d_m[5] + ROBOT.flange_to_smr_m[2]
    expected = {'d1': {'base_z': 1.0}, 'theta1': {'base_yaw': 1.0}, 'd2': {'d4': 1.0},
                'd3': {'d4': 1.0}, 'a6': {'smr_x': 1.0}, 'd6': {'smr_z': 1.0},
                'alpha6': {'smr_y': -ROBOT.flange_to_smr_m[2]}, 'theta6': {},
                'a5': {'theta5': -1.0 / lever}, 'alpha5': {'d5': lever}}
    for name, combination in expected.items():
        assert by_name[name].keys() == combination.keys(), name
        for other, coefficient in combination.items():
            np.testing.assert_allclose(by_name[name][other], coefficient, rtol=1e-6)


def test_an_smr_off_the_flange_axis_leaves_25_identifiable_parameters():
    result = rc.identify(TILTED, _exact(TILTED, _poses(40, 5, TILTED)))
    assert {r.name for r in result.report.redundant} == {
        'theta1', 'd1', 'd2', 'd3', 'a6', 'd6', 'alpha6', 'theta6'}
    assert len(result.names) == result.report.rank == 25


def test_noise_free_points_give_the_injected_errors_folded_by_hand():
    q = _poses(40, 6, RICH)
    result = rc.identify(RICH, _exact(RICH, q))
    expected = _folded_by_hand(RICH)
    assert set(result.names) == set(expected)
    got = {n: o for n, o in zip(result.names, result.offsets, strict=True)}
    for name, value in expected.items():
        np.testing.assert_allclose(got[name], value, atol=3e-7, err_msg=name)
    # These errors fold only to first order, so the optimum depends on the weights by nm.
    truth = rc.equivalent_truth(RICH, result.names, q) - rc.nominal_vector(RICH)
    np.testing.assert_allclose(truth, result.vector - rc.nominal_vector(RICH), atol=2e-8)


def test_a_rough_base_guess_converges_to_the_true_base():
    q = _poses(40, 7)
    guess = dataclasses.replace(ROBOT, base_position_m=(4.605, 0.397, -1.504),
                                base_rpy_rad=(0.003, -0.002, 0.004))
    result = rc.identify(guess, _exact(ROBOT, q))
    folded = _folded_by_hand(ROBOT)
    expected = np.add(ROBOT.base_position_m, [folded[n] for n in ('base_x', 'base_y', 'base_z')])
    np.testing.assert_allclose(result.vector[24:27], expected, atol=1e-8)
    np.testing.assert_allclose(result.vector[29], folded['base_yaw'], atol=1e-8)
    assert result.success


def test_standard_uncertainties_match_the_scatter_over_repeated_noise():
    q = _poses(40, 8)
    truth = rc.smr_points(rc.true_vector(ROBOT), q)
    cov = np.array([point_covariance(np.linalg.norm(p), math.atan2(p[1], p[0]),
                                     math.asin(p[2] / np.linalg.norm(p)), 2e-6, 3e-6, 4e-6)
                    for p in truth])
    chol = np.linalg.cholesky(cov)
    rng = np.random.default_rng(9)
    params = rc.IdentificationParams(joint_noise_rad=0.0, covariance_scale='a_priori')
    estimates, sigma0 = [], []
    for _ in range(40):
        noisy = truth + (chol @ rng.standard_normal((len(q), 3, 1)))[:, :, 0]
        result = rc.identify(ROBOT, rc.Observations(q, noisy, cov), params)
        estimates.append(result.offsets)
        sigma0.append(result.sigma0)
    scatter = np.std(estimates, axis=0, ddof=1)
    # 40 draws: the sample std is within ±35 % of the true one with high probability.
    np.testing.assert_allclose(scatter / result.std, 1.0, atol=0.35)
    np.testing.assert_allclose(np.mean(np.square(sigma0)), 1.0, atol=0.05)


def test_explicit_redundant_set_without_prior_is_refused():
    with pytest.raises(ValueError, match='d2'):
        rc.identify(ROBOT, _exact(ROBOT, _poses(30, 10)),
                    rc.IdentificationParams(estimate=('d2', 'd4', 'a2')))


def test_as_many_residuals_as_unknowns_is_refused_not_reported_with_zero_uncertainty():
    # 3 poses span 9 directions: the default selection keeps 9 parameters for 9 residuals, an
    # exact fit whatever the errors (σ0 = 0, every uncertainty ±0).
    with pytest.raises(ValueError, match='9 residuals .* for 9 estimated parameters: no '
                                         'redundancy.*use at least 4 points'):
        rc.identify(ROBOT, _exact(ROBOT, _poses(3, 12)))


def test_equal_priors_split_a_redundant_sum_evenly():
    q = _poses(40, 11)
    auto = rc.identify(ROBOT, _exact(ROBOT, q)).names
    params = rc.IdentificationParams(estimate=auto + ('d2',), prior_sigma_length_m=1e-3,
                                     prior_sigma_angle_rad=1e-3)
    result = rc.identify(ROBOT, _exact(ROBOT, q), params)
    got = dict(zip(result.names, result.offsets, strict=True))
    # Minimum of d2² + d4² with d2 + d4 = δd4: both δd4 / 2.
    np.testing.assert_allclose([got['d2'], got['d4']], [ROBOT.error_d_m[3] / 2] * 2, atol=1e-7)
    assert [r.name for r in result.report.redundant] == ['d2']


def test_unknown_parameter_names_are_rejected():
    with pytest.raises(ValueError, match='unknown parameter'):
        rc.IdentificationParams(fix=('d7',))


def test_error_statistics_of_known_errors():
    stats = rc.error_statistics(np.array([3.0, 4.0]))
    np.testing.assert_allclose(stats, (3.5, math.sqrt(12.5), 4.0))


@pytest.fixture(scope='module')
def rig():
    return rig_params(procedures.rig_config())


@pytest.fixture(scope='module')
def collected(rig):
    robot = rig.scenario.robot
    fit = procedures.collect_offline(rig, _poses(50, 12, robot), FAST, seed=1)
    check = procedures.collect_offline(rig, _poses(50, 13, robot), FAST, seed=2)
    return fit, check


def test_fifty_emulated_poses_calibrate_below_a_tenth_of_a_millimetre(collected):
    fit, check = collected
    robot = fit.robot
    result = rc.identify(robot, fit.observations(),
                         rc.IdentificationParams(joint_noise_rad=fit.joint_noise_rad))
    table = procedures.validation_table(robot, result.vector, check)
    assert 2e-4 < table['nominal_vs_tracker']['rms_m'] < 1e-3  # 0.2–1 mm before
    assert table['calibrated_vs_tracker']['rms_m'] < 1e-5     # ≈ 3 µm after (< 0.1 mm)
    assert table['calibrated_vs_truth']['max_m'] < 2e-5
    expected = _folded_by_hand(robot)
    for name, offset, std in zip(result.names, result.offsets, result.std, strict=True):
        assert abs(offset - expected[name]) < 3.0 * std, name
    assert 0.7 < result.sigma0 < 1.3


def test_collected_ranges_are_compensated_for_the_air(rig):
    air = EnvironmentParams(temperature_c=23.0, pressure_pa=99500.0, relative_humidity=0.3)
    warm = dataclasses.replace(rig, scenario=dataclasses.replace(rig.scenario, environment=air))
    data = procedures.collect_offline(warm, _poses(5, 14, rig.scenario.robot), FAST)
    true_distance = np.linalg.norm(data.truth_points_m, axis=1)
    index = ciddor_index(rig.head.wavelength_vac_m, 23.0, 99500.0, 0.3, 450.0)
    np.testing.assert_allclose(data.raw_spherical[:, 0] / true_distance,
                               index / data.nominal_refractive_index, atol=5e-7)
    np.testing.assert_allclose(np.linalg.norm(data.points_m, axis=1), true_distance, atol=3e-6)
    assert data.covariances_m2.shape == (5, 3, 3) and np.all(data.samples == 50)


def _cli(*argv):
    parser = argparse.ArgumentParser()
    procedures.add_arguments(parser)
    return procedures.run(parser.parse_args(list(argv)))


def test_collect_identify_validate_export_round_trip(tmp_path, capsys):
    fast = ['--move-s', '0.1', '--settle-s', '0.005', '--average-s', '0.02']
    data, check, result = tmp_path / 'data.yaml', tmp_path / 'check.yaml', tmp_path / 'r.yaml'
    assert _cli('collect', '--poses', '40', '--out', str(data), *fast) == 0
    assert _cli('collect', '--poses', '10', '--seed', '7', '--out', str(check), *fast) == 0
    assert _cli('identify', '--data', str(data), '--out', str(result)) == 0
    assert 'not estimated: d2 ≡ +1·d4' in capsys.readouterr().out
    stats = tmp_path / 'stats.json'
    assert _cli('validate', '--result', str(result), '--data', str(check),
                '--json', str(stats)) == 0
    assert yaml.safe_load(stats.read_text())['calibrated_vs_tracker']['rms_m'] < 2e-5
    out = tmp_path / 'export'
    capsys.readouterr()
    assert _cli('export', '--result', str(result), '--data', str(data), '--out-dir',
                str(out)) == 0
    printed = capsys.readouterr().out

    params = yaml.safe_load((out / 'calibrated_robot.params.yaml').read_text())
    check_config(params)
    section = params['/**']['ros__parameters']['robot']
    exported = from_mapping(kin.RobotParams, section, 'robot')
    # The rig takes it as a scenario file or as --set items.
    default = load_rig_config(default_config_path())
    for config in (apply_scenario(default, str(out / 'calibrated_robot.params.yaml')),
                   apply_set(default, (out / 'calibrated_robot.set').read_text().split())):
        assert rig_params(config).scenario.robot == exported
    loaded = procedures.read_data(data)
    calibrated = procedures.read_result(result)['calibrated_vector']
    np.testing.assert_allclose(rc.nominal_vector(exported), calibrated, atol=1e-15)
    q = procedures.read_data(check).joint_positions_rad
    moved = rc.smr_points(rc.true_vector(exported), q) - rc.smr_points(
        rc.true_vector(loaded.robot), q)
    assert np.abs(moved).max() < 1e-5  # the emulated SMR stays where it was
    # What the SMR points cannot identify (link 6, …) is folded into other parameters: the
    # true flange and IMU move, and the message says by how much (computed here from the poses).
    q_data = loaded.joint_positions_rad
    imu = kin.pose_from_xyz_rpy(ROBOT.flange_to_imu_m, ROBOT.flange_to_imu_rpy_rad)
    imu_moved_um = 1e6 * max(np.linalg.norm(
        (kin.flange_pose_tracker(exported, q) @ imu - kin.flange_pose_tracker(loaded.robot, q)
         @ imu)[:3, 3]) for q in q_data)
    stated = float(printed.split('IMU ')[1].split(' um')[0])
    assert stated == pytest.approx(imu_moved_um, abs=0.06) and stated > 1.0, printed

    messages = yaml.safe_load((out / 'calibration_data.yaml').read_text())
    assert len(messages) == len(loaded.stamps_s)
    assert messages[0]['joint_states']['name'] == list(procedures.JOINT_NAMES)
    tracker, arm = messages[0]['observations']
    assert (tracker['sensor_name'], tracker['features'][0]['header']['frame_id']) == (
        'tracker', 'tracker')
    np.testing.assert_allclose([tracker['features'][0]['point'][k] for k in 'xyz'],
                               loaded.points_m[0], rtol=0, atol=0)
    assert arm['features'][0]['header']['frame_id'] == 'tool0'
    measurements = yaml.safe_load((out / 'measurements.yaml').read_text())
    first = next(iter(measurements.values()))
    assert first['camera_joints'] == [] and len(first['target_joints']) == 6
    assert set(first['pose']) == {'x', 'y', 'z', 'qw', 'qx', 'qy', 'qz'}
    guesses = yaml.safe_load((out / 'pose_initial_guesses.yaml').read_text())
    assert guesses['target_mount_to_target_guess']['z'] == ROBOT.flange_to_smr_m[2]

    # The exported capture poses are a pose list collect accepts.
    again = tmp_path / 'again.yaml'
    assert _cli('collect', '--pose-list', str(out / 'capture_poses.yaml'), '--out',
                str(again), *fast) == 0
    np.testing.assert_allclose(procedures.read_data(again).joint_positions_rad,
                               loaded.joint_positions_rad, atol=1e-12)


def test_cli_reports_bad_input_with_exit_code_2(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('format: something else\n')
    assert _cli('identify', '--data', str(bad), '--out', str(tmp_path / 'r.yaml')) == 2
    assert 'not a trackerpose_robot_calibration_data/1 file' in capsys.readouterr().err
