"""``trackerpose report``: stamp matching and error statistics against hand-computed values, and
the report of synthetic bags (every topic, and only some) written with the bag writer.

The full bag has ten trigger instants 1 ms apart from rig time 1 s: truth; a tracker point with
a known error (3, 4, 0) µm at eight instants and (0, 0, 12) µm at one, plus one instant after the
last truth sample; a fused estimate 1 µm off in x with a NaN placeholder at t_0; a centroid that
loses lock at two instants; head voltages and currents; two temperature readings.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from trackerpose_ros.bag.msgtypes import describe
from trackerpose_ros.bag.writer import BagWriter
from trackerpose_ros.cli import main as trackerpose
from trackerpose_ros.report import figures
from trackerpose_ros.report.checks import is_trouble_counter
from trackerpose_ros.report.cli import default_out_dir, write_report
from trackerpose_ros.report.extract import cdr_stamp_ns, read_run
from trackerpose_ros.report.series import Series, compare, error_stats, match_stamps, rate_hz
from trackerpose_ros.report.summary import comparisons

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
T0_NS = 1_000_000_000
STEP_NS = 1_000_000
NAN = float('nan')
UM = 1e-6


def _header(k: int, frame: str = 'tracker'):
    sec, nanosec = divmod(T0_NS + k * STEP_NS, 1_000_000_000)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                           nanosec=nanosec),
                                    frame_id=frame)


def _point(xyz) -> object:
    return T['geometry_msgs/msg/Point'](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _point_stamped(k: int, xyz) -> object:
    return T['geometry_msgs/msg/PointStamped'](header=_header(k), point=_point(xyz))


def _odometry(k: int, xyz) -> object:
    msg = T['nav_msgs/msg/Odometry']
    pose = T['geometry_msgs/msg/PoseWithCovariance'](
        pose=T['geometry_msgs/msg/Pose'](
            position=_point(xyz),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36))
    zero = T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    twist = T['geometry_msgs/msg/TwistWithCovariance'](
        twist=T['geometry_msgs/msg/Twist'](linear=zero, angular=zero), covariance=np.zeros(36))
    return msg(header=_header(k), child_frame_id='smr', pose=pose, twist=twist)


def _point_cov(k: int, xyz, sigma_m: float) -> object:
    """A /tracker/point_cov message: the point with an isotropic position σ."""
    covariance = np.diag([sigma_m ** 2] * 3 + [-1.0] * 3).ravel()
    pose = T['geometry_msgs/msg/PoseWithCovariance'](
        pose=T['geometry_msgs/msg/Pose'](
            position=_point(xyz),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=covariance)
    return T['geometry_msgs/msg/PoseWithCovarianceStamped'](header=_header(k), pose=pose)


def _joint_state(k: int, names, position=(), effort=()) -> object:
    return T['sensor_msgs/msg/JointState'](header=_header(k, ''), name=list(names),
                                           position=np.array(position, dtype=float),
                                           velocity=np.array([], dtype=float),
                                           effort=np.array(effort, dtype=float))


def _temperature(k: int, celsius: float) -> object:
    return T['sensor_msgs/msg/Temperature'](header=_header(k, 'env'), temperature=celsius,
                                            variance=0.0)


def truth_m(k: int) -> np.ndarray:
    return np.array([1.0 + 0.001 * k, 2.0, 0.5])


MEASURED_ERROR_M = {**{k: np.array([3.0, 4.0, 0.0]) * UM for k in range(1, 9)},
                    9: np.array([0.0, 0.0, 12.0]) * UM}
POINT_SIGMA_M = 5 * UM  # the covariance /tracker/point_cov states: NEES 1 at k = 1…8, 5.76 at 9


def _write(bag_dir, messages: dict[str, tuple[str, list]]) -> None:
    """``{topic: (type, [(k, msg), ...])}``, written in stamp order, received at the stamp."""
    writer = BagWriter(bag_dir)
    rows = []
    for topic, (msgtype, items) in messages.items():
        index = writer.add_topic(topic, msgtype, *describe(msgtype), [])
        rows += [(T0_NS + k * STEP_NS, index, STORE.serialize_cdr(msg, msgtype))
                 for k, msg in items]
    for time_ns, index, data in sorted(rows, key=lambda r: (r[0], r[1])):
        writer.write(index, time_ns, data)
    writer.close()


def _full_messages() -> dict[str, tuple[str, list]]:
    measured = [(k, _point_stamped(k, truth_m(k) + MEASURED_ERROR_M[k])) for k in range(1, 10)]
    measured.append((10, _point_stamped(10, truth_m(10))))
    fused = [(k, _odometry(k, truth_m(k) + np.array([-UM, 0.0, 0.0]) if k else (NAN,) * 3))
             for k in range(10)]
    centroid = [(k, _point_stamped(k, (NAN, NAN, 0.001) if k in (3, 4)
                                   else (10 * UM * k, -5 * UM, 0.18))) for k in range(10)]
    return {
        '/rig/truth/odom': ('nav_msgs/msg/Odometry', [(k, _odometry(k, truth_m(k)))
                                                      for k in range(10)]),
        '/tracker/point': ('geometry_msgs/msg/PointStamped', measured),
        '/tracker/point_cov': ('geometry_msgs/msg/PoseWithCovarianceStamped', [
            (k, _point_cov(k, truth_m(k) + MEASURED_ERROR_M[k], POINT_SIGMA_M))
            for k in range(1, 10)]),
        '/fusion/odom': ('nav_msgs/msg/Odometry', fused),
        '/psd/centroid': ('geometry_msgs/msg/PointStamped', centroid),
        # names in another order than the report's: read by name
        '/tracker/spherical': ('sensor_msgs/msg/JointState', [
            (k, _joint_state(k, ('elevation', 'distance', 'azimuth'), (0.0, 2.0, math.pi / 2)))
            for k in range(10)]),
        '/tracker/head/command': ('sensor_msgs/msg/JointState', [
            (k, _joint_state(k, ('elevation', 'azimuth'), effort=(2.0, -1.0 + k)))
            for k in range(10)]),
        '/tracker/head/joint_states': ('sensor_msgs/msg/JointState', [
            (k, _joint_state(k, ('azimuth', 'elevation'), (0.0, 0.0), (0.01, 0.02)))
            for k in range(10)]),
        '/env/temperature': ('sensor_msgs/msg/Temperature', [(0, _temperature(0, 20.0)),
                                                             (5, _temperature(5, 20.5))]),
    }


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('report') / 'full'
    _write(bag, _full_messages())
    return bag


# ---------------------------------------------------------------------------------------------
# ROS-free computations, against hand-computed values


def test_series_sorts_by_stamp_and_keeps_the_last_of_equal_stamps():
    s = Series.from_samples([30, 10, 20, 10], [[3.0], [1.0], [2.0], [1.5]], ('v',), 'm')
    np.testing.assert_array_equal(s.stamps_ns, [10, 20, 30])
    np.testing.assert_array_equal(s.column('v'), [1.5, 2.0, 3.0])
    assert s.duplicates == 1


def test_exact_matching_pairs_equal_stamps_only():
    ia, ib = match_stamps(np.array([1, 2, 3, 5]), np.array([0, 2, 3, 4, 5]))
    np.testing.assert_array_equal(ia, [1, 2, 3])
    np.testing.assert_array_equal(ib, [1, 2, 4])


def test_tolerant_matching_takes_the_nearest_within_the_tolerance_and_the_earlier_on_a_tie():
    ia, ib = match_stamps(np.array([0, 10, 26, 40]), np.array([1, 12, 20, 31]), tolerance_ns=3)
    # 0 -> 1 (1 ns), 10 -> 12 (2 ns); 26 is 5 ns from 31, 40 is 9 ns from 31: unmatched
    np.testing.assert_array_equal(ia, [0, 1])
    np.testing.assert_array_equal(ib, [0, 1])
    _, tie = match_stamps(np.array([15]), np.array([10, 20]), tolerance_ns=5)
    np.testing.assert_array_equal(tie, [0])
    with pytest.raises(ValueError, match='tolerance_ns'):
        match_stamps(np.array([0]), np.array([0]), tolerance_ns=-1)


def test_error_statistics_are_the_rms_mean_and_max_of_the_error_norm_and_per_axis():
    # eight errors (3, 4, 0) µm (norm 5) and one (0, 0, 12) µm
    error = np.array([[3.0, 4.0, 0.0]] * 8 + [[0.0, 0.0, 12.0]]) * UM
    s = error_stats(error)
    assert s.count == 9
    np.testing.assert_allclose([s.rmse_m, s.mean_m, s.max_m],
                               [math.sqrt(344 / 9) * UM, 52 / 9 * UM, 12 * UM], rtol=1e-12)
    np.testing.assert_allclose(np.array(s.rmse_axes_m) / UM,
                               [math.sqrt(8), math.sqrt(128 / 9), 4.0], rtol=1e-12)
    np.testing.assert_allclose(np.array(s.bias_m) / UM, [24 / 9, 32 / 9, 12 / 9], rtol=1e-12)
    assert error_stats(np.empty((0, 3))) is None


def test_compare_counts_unmatched_and_non_finite_samples_and_leaves_them_out():
    truth = Series.from_samples([0, 1, 2], [[0, 0, 0], [1, 1, 1], [2, 2, 2]], ('x', 'y', 'z'), 'm')
    estimate = Series.from_samples([1, 2, 3], [[1, 1, 2], [NAN, 2, 2], [9, 9, 9]],
                                   ('x', 'y', 'z'), 'm')
    c = compare(estimate, truth)
    assert (c.unmatched, c.non_finite, c.stats.count) == (1, 1, 1)
    np.testing.assert_array_equal(c.stamps_ns, [1])
    np.testing.assert_array_equal(c.error_m, [[0.0, 0.0, 1.0]])


def test_rate_is_the_sample_count_over_the_stamp_span():
    # four samples over 4 ms: three periods
    assert rate_hz(4, 0, 4 * STEP_NS) == pytest.approx(750.0, rel=1e-12)
    assert math.isnan(rate_hz(1, 5, 5))
    assert math.isnan(rate_hz(3, None, None))


def test_the_report_package_does_not_import_rclpy():
    code = ('import sys, trackerpose_ros.report.cli; '
            "sys.exit('rclpy' in sys.modules)")
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


# ---------------------------------------------------------------------------------------------
# Reading a bag


def test_cdr_stamp_is_the_header_stamp():
    data = STORE.serialize_cdr(_point_stamped(7, (0, 0, 0)), 'geometry_msgs/msg/PointStamped')
    assert cdr_stamp_ns(data) == T0_NS + 7 * STEP_NS


def test_a_full_bag_gives_the_hand_computed_errors_rates_and_lock(full_bag):
    run = read_run(full_bag)
    assert run.missing == {'pressure': '/env/pressure not in the bag',
                           'humidity': '/env/humidity not in the bag',
                           'illuminance': '/env/illuminance not in the bag'}
    comps = comparisons(run)
    measured, fused = comps['measured'], comps['fused']
    assert (measured.stats.count, measured.unmatched, measured.non_finite) == (9, 1, 0)
    np.testing.assert_allclose([measured.stats.rmse_m, measured.stats.max_m],
                               [math.sqrt(344 / 9) * UM, 12 * UM], rtol=1e-9)
    assert (fused.stats.count, fused.non_finite) == (9, 1)
    np.testing.assert_allclose(fused.stats.rmse_m, UM, rtol=1e-9)
    # spherical: L = 2 m at azimuth 90°, elevation 0 -> (0, 2, 0) m
    np.testing.assert_allclose(run.series['spherical'].values[0], [0.0, 2.0, 0.0], atol=1e-15)
    np.testing.assert_array_equal(run.series['voltage'].column('azimuth'), np.arange(10) - 1.0)
    np.testing.assert_array_equal(run.series['voltage'].column('elevation'), np.full(10, 2.0))
    topics = {t.name: t for t in run.topics}
    assert topics['/tracker/point'].count == 10
    assert topics['/rig/truth/odom'].stamp_rate_hz == pytest.approx(1000.0, rel=1e-12)
    assert topics['/env/temperature'].stamp_rate_hz == pytest.approx(200.0, rel=1e-12)
    centroid = run.series['centroid']
    assert np.isfinite(centroid.column('x')).sum() == 8


def test_the_report_command_writes_every_figure_and_the_summary(full_bag, tmp_path, capsys):
    out = tmp_path / 'out'
    assert trackerpose(['report', str(full_bag), '--out', str(out)]) == 0
    for name in ('overview', 'positions', 'errors', 'spot', 'effort', 'environment'):
        assert (out / f'{name}.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
    summary = (out / 'summary.md').read_text()
    assert summary == capsys.readouterr().out.rsplit('wrote ', 1)[0]
    assert '| measured | /tracker/point | 9 | 6.18 | 5.78 | 12.00 | 2.83 / 3.77 / 4.00 ' in summary
    assert '| fused | /fusion/odom | 9 | 1.00 |' in summary
    assert '- lock: 80.00 % of 10 samples' in summary
    assert '| /rig/truth/odom | nav_msgs/msg/Odometry | 10 | 1000.0 | 1.000000 | 1.009000 |' \
        in summary


def test_a_bag_with_some_topics_plots_what_it_has_and_names_what_is_missing(tmp_path):
    bag = tmp_path / 'some'
    full = _full_messages()
    _write(bag, {t: full[t] for t in ('/tracker/point', '/psd/centroid')})
    out = tmp_path / 'out'
    summary = write_report(bag, out)
    assert sorted(p.name for p in out.iterdir()) == ['overview.png', 'positions.png',
                                                     'spot.png', 'summary.md']
    assert 'No comparison: /rig/truth/odom not in the bag.' in summary
    for topic in ('/fusion/odom', '/tracker/head/command', '/env/temperature'):
        assert f'{topic} not in the bag' in summary


def test_an_unreadable_bag_is_one_error_line_and_status_1(tmp_path, capsys):
    assert trackerpose(['report', str(tmp_path / 'nothing')]) == 1
    assert capsys.readouterr().err.startswith(f'error: {tmp_path / "nothing"}: no such bag')


def test_an_output_folder_that_cannot_be_written_is_one_error_line_and_status_2(
        full_bag, tmp_path, capsys):
    afile = tmp_path / 'afile'
    afile.write_text('')
    out = afile / 'report'
    assert trackerpose(['report', str(full_bag), '--out', str(out)]) == 2
    assert capsys.readouterr().err == (f'error: --out {out}: cannot write {out}: '
                                       'Not a directory\n')


def test_the_default_output_folder_is_next_to_the_bag(tmp_path, full_bag):
    assert default_out_dir(full_bag) == full_bag.parent / 'full_report'
    lone = tmp_path / 'run.mcap'
    lone.write_bytes(b'')
    assert default_out_dir(lone) == tmp_path / 'run_report'


# ---------------------------------------------------------------------------------------------
# Stamps from several clocks, figures, effort units

WALL_NS = 1_797_188_704_333_698_000


def _diagnostics(stamp_ns: int) -> object:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                            nanosec=nanosec),
                                      frame_id='')
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=header, status=[])


@pytest.mark.parametrize('stamps_ns', [
    # as recorded: 0 before the clock starts, rig time, trigger_clock's wall time, in order
    [0, T0_NS, T0_NS + STEP_NS, WALL_NS],
    # out of order: rig time after wall time
    [T0_NS, WALL_NS, T0_NS + 2 * STEP_NS],
    # in order, no zero: rig time then wall time, spanning 1.8e9 s over a few ms of receive time
    [T0_NS, T0_NS + STEP_NS, WALL_NS],
    # 0 among rig-time stamps only
    [0, T0_NS + STEP_NS, T0_NS + 2 * STEP_NS]], ids=['zero-rig-wall', 'unordered', 'rig-wall',
                                                    'zero-rig'])
def test_a_topic_stamped_from_several_clocks_has_no_stamps_or_rate_in_the_table(tmp_path,
                                                                               stamps_ns):
    bag = tmp_path / 'mixed'
    full = _full_messages()
    _write(bag, {'/rig/truth/odom': full['/rig/truth/odom'],
                 '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray',
                                  [(k, _diagnostics(t)) for k, t in enumerate(stamps_ns)])})
    topics = {t.name: t for t in read_run(bag).topics}
    assert topics['/diagnostics'].mixed_clocks
    assert not topics['/rig/truth/odom'].mixed_clocks
    summary = write_report(bag, tmp_path / 'out')
    assert ('| /diagnostics | diagnostic_msgs/msg/DiagnosticArray | '
            f'{len(stamps_ns)} | - | - | - |') in summary
    assert '| /rig/truth/odom | nav_msgs/msg/Odometry | 10 | 1000.0 | 1.000000 | 1.009000 |' \
        in summary
    assert 'stamps from several clocks' in summary


def test_a_topic_on_one_clock_keeps_its_stamps_in_the_table(tmp_path):
    bag = tmp_path / 'one'
    _write(bag, {'/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray',
                                  [(k, _diagnostics(T0_NS + 10 * k * STEP_NS))
                                   for k in range(3)])})
    assert not read_run(bag).topics[0].mixed_clocks
    assert '| /diagnostics | diagnostic_msgs/msg/DiagnosticArray | 3 | 100.0 | 1.000000 ' \
        '| 1.020000 |' in write_report(bag, tmp_path / 'out')


def test_the_error_series_and_histogram_have_independent_labelled_x_axes(full_bag):
    run = read_run(full_bag)
    fig = figures.errors(run, comparisons(run))
    series, histogram = fig.axes
    assert not series.get_shared_x_axes().joined(series, histogram)
    assert series.get_xlabel() == 'rig time [s]'
    assert histogram.get_xlabel() == '|estimate − truth| [µm]'
    # the series spans the rig time of the matched samples, not the histogram's µm range
    lo, hi = series.get_xlim()
    assert lo <= 1.001 and hi >= 1.009 and hi - lo < 0.1
    assert histogram.get_xlim()[1] >= 12.0


def test_the_positions_figure_shows_truth_in_metres_and_per_axis_errors_in_micrometres(full_bag):
    run = read_run(full_bag)
    fig = figures.positions(run, comparisons(run))
    truth_x, error_x, _, _, _, error_z = fig.axes
    assert truth_x.get_ylabel() == 'truth x [m]'
    assert error_x.get_ylabel() == 'error x [µm]'
    np.testing.assert_allclose(truth_x.get_lines()[0].get_ydata(), 1.0 + 0.001 * np.arange(10))
    measured, fused = error_x.get_lines()
    assert (measured.get_label(), fused.get_label()) == ('measured − truth', 'fused − truth')
    np.testing.assert_allclose(measured.get_ydata(), [3.0] * 8 + [0.0], atol=1e-6)
    np.testing.assert_allclose(fused.get_ydata(), [-1.0] * 9, atol=1e-6)
    np.testing.assert_allclose(error_z.get_lines()[0].get_ydata(), [0.0] * 8 + [12.0],
                               atol=1e-6)


def test_the_effort_levels_are_in_millivolts_and_milliamperes_with_three_digits(full_bag,
                                                                               tmp_path):
    summary = write_report(full_bag, tmp_path / 'out')
    assert ('- motor voltage commands, azimuth: mean 3500 mV, min -1000 mV, max 8000 mV, '
            'rms 4530 mV (10 samples)') in summary
    assert ('- motor currents, elevation: mean 20.0 mA, min 20.0 mA, max 20.0 mA, '
            'rms 20.0 mA (10 samples)') in summary


# ---------------------------------------------------------------------------------------------
# Problems: frames off the rig's contract, troubled nodes on /diagnostics


def _status(name: str, level: int, message: str, counters: dict[str, object]) -> object:
    return T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name=name, message=message, hardware_id='',
        values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=str(v))
                for k, v in counters.items()])


def _diagnostic_array(k: int, *statuses) -> object:
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(k, ''), status=list(statuses))


def test_a_clean_bag_has_no_problems_section(full_bag, tmp_path):
    run = read_run(full_bag)
    assert run.checks.problems() == []
    assert set(run.checks.frames) == {'/rig/truth/odom', '/tracker/point', '/fusion/odom'}
    summary = write_report(full_bag, tmp_path / 'out')
    assert '## Problems' not in summary
    assert '| fused | /fusion/odom | 9 | 1.00 |' in summary
    fused_row = summary.split('| fused | /fusion/odom |', 1)[1].split('\n', 1)[0]
    assert fused_row.endswith('| 0 | 1 | 0 |')


def test_odometry_in_another_frame_is_a_problem_naming_topic_frame_and_count(tmp_path):
    full = _full_messages()
    msgtype, fused = full['/fusion/odom']
    for _, msg in fused[:7]:
        msg.header.frame_id = 'map'
    fused[7][1].child_frame_id = 'base_link'
    full['/fusion/odom'] = (msgtype, fused)
    bag = tmp_path / 'frames'
    _write(bag, full)
    summary = write_report(bag, tmp_path / 'out')
    head, rest = summary.split('## Problems', 1)
    assert '## Topics' not in head and '## Topics' in rest
    problems = rest.split('## Topics', 1)[0]
    assert ("/fusion/odom: 7 of 10 messages have `header.frame_id` 'map' (expected 'tracker')"
            in problems)
    assert ("/fusion/odom: 1 of 10 messages have `child_frame_id` 'base_link' (expected 'smr')"
            in problems)
    assert '/tracker/point' not in problems.split('Frames are checked', 1)[0]
    fused_row = summary.split('| fused | /fusion/odom |', 1)[1].split('\n', 1)[0]
    assert fused_row.endswith('| 0 | 1 | 8 |')
    measured_row = summary.split('| measured | /tracker/point |', 1)[1].split('\n', 1)[0]
    assert measured_row.endswith('| 0 |')


def test_a_point_in_another_frame_is_a_problem(tmp_path):
    full = _full_messages()
    for _, msg in full['/tracker/point'][1][:2]:
        msg.header.frame_id = ''
    bag = tmp_path / 'point'
    _write(bag, full)
    problems = read_run(bag).checks.problems()
    assert problems == ["/tracker/point: 2 of 10 messages have `header.frame_id` '' "
                        "(expected 'tracker')"]


def test_lockstep_stalls_and_trouble_counters_on_diagnostics_are_problems(tmp_path):
    bag = tmp_path / 'stall'
    full = _full_messages()
    _write(bag, {'/rig/truth/odom': full['/rig/truth/odom'],
                 '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', [
                     (0, _diagnostic_array(0, _status('/trigger_clock', 0, 'running',
                                                      {'lockstep_timeouts': 0}))),
                     (1, _diagnostic_array(1, _status('/ekf_fusion', 1, 'waiting', {}))),
                     (2, _diagnostic_array(2, _status('/ekf_fusion', 0, 'fusing',
                                                      {'rejected_tracker_point': 0}))),
                     (3, _diagnostic_array(3, _status('/tracker_head', 1, 'late commands',
                                                      {'late_commands': 2}))),
                     (4, _diagnostic_array(4, _status('/tracker_head', 0, 'tracking',
                                                      {'late_commands': 2,
                                                       'command_latency_triggers': 1,
                                                       'samples_ok': 9}))),
                     (5, _diagnostic_array(5, _status(
                         '/trigger_clock', 1, 'lockstep stall at trigger 4',
                         {'lockstep_timeouts': 3, 'future_stamps': 0, 'trigger_index': 9,
                          'achieved_rate_hz': '12.5'}))),
                 ])})
    summary = write_report(bag, tmp_path / 'out')
    problems = summary.split('## Problems', 1)[1].split('## Topics', 1)[0]
    assert '/trigger_clock: last status WARN "lockstep stall at trigger 4"' in problems
    assert '/trigger_clock: `lockstep_timeouts` = 3' in problems
    assert 'future_stamps' not in problems.split('Frames are checked', 1)[0]
    # an earlier WARN with a counted trouble is named; a cleared start-up WARN is not a problem
    assert '/tracker_head: `late_commands` = 2 (last WARN: "late commands")' in problems
    assert 'command_latency_triggers' not in problems
    assert '/ekf_fusion' not in problems


def test_gate_rejections_are_trouble_only_beyond_what_a_consistent_gate_makes(tmp_path):
    """A 0.9999 gate rejects 0.6 of 6000 consistent innovations on average (walkthrough: one
    rejection was listed as a problem); P(Poisson(0.6) > 3) ≈ 0.3 %: 4 is not listed, 5 is
    (99.9 % quantile 4). Without gate_probability (another filter) any rejection is listed."""
    from scipy.stats import poisson

    from trackerpose_ros.report.checks import expected_gate_rejections_bound

    assert expected_gate_rejections_bound(6000, 0.9999) == 4
    assert poisson.sf(4, 0.6) < 1e-3 <= poisson.sf(3, 0.6)
    bag = tmp_path / 'gate'
    full = _full_messages()

    def fusion(rejected, probability=0.9999):
        values = {'tracker.fused': 6000 - rejected, 'tracker.gate_rejected': rejected}
        if probability is not None:
            values['gate_probability'] = probability
        return values

    _write(bag, {'/rig/truth/odom': full['/rig/truth/odom'],
                 '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', [
                     (0, _diagnostic_array(0, _status('/ekf_fusion', 0, 'fusing', fusion(4)))),
                     (1, _diagnostic_array(1, _status('/ekf_a', 0, 'fusing', fusion(5)))),
                     (2, _diagnostic_array(2, _status('/ekf_b', 0, 'fusing', fusion(1, None)))),
                 ])})
    problems = write_report(bag, tmp_path / 'out').split('## Problems', 1)[1]
    problems = problems.split('## Topics', 1)[0]
    assert '/ekf_fusion' not in problems
    assert '/ekf_a: `tracker.gate_rejected` = 5' in problems
    assert '/ekf_b: `tracker.gate_rejected` = 1' in problems


@pytest.mark.parametrize('key, trouble', [
    ('rejected_tracker_point', True), ('lockstep_timeouts', True), ('trigger_timeouts', True),
    ('future_stamps', True), ('late_commands', True), ('encoders_late', True),
    ('triggers_missed', True), ('triggers_out_of_order', True), ('duplicate_blocks', True),
    ('centroids_missing', True), ('command_latency_triggers', False), ('samples_ok', False),
    ('blocks', False), ('trigger_index', False), ('pressure_readings', False)])
def test_trouble_counters_are_matched_on_whole_words(key, trouble):
    assert is_trouble_counter(key) is trouble


def test_the_stated_covariance_is_checked_against_the_truth_by_nees(full_bag, tmp_path):
    """The report said nothing of whether the uncertainty statements held (walkthrough): NEES
    eᵀ Σ⁻¹ e per point, here 25/25 at eight instants and 144/25 at one; the fused estimate's
    zero covariance is singular and left out."""
    from trackerpose_ros.report.series import consistency

    run = read_run(full_bag)
    c = consistency(run.series['point_cov'], run.series['truth'])
    assert (c.count, c.within_95) == (9, 1.0)
    np.testing.assert_allclose([c.mean_nees, c.max_nees], [(8 + 5.76) / 9, 5.76], rtol=1e-9)
    assert consistency(run.series['fused'], run.series['truth']) is None
    write_report(full_bag, tmp_path / 'out')
    summary = (tmp_path / 'out' / 'summary.md').read_text()
    assert '| point_cov | /tracker/point_cov | 9 | 1.53 | 100.0 % | 5.76 |' in summary
    assert '| fused | /fusion/odom | 0 | - |' in summary


def test_the_worst_second_of_nees_is_where_the_covariance_understates_the_error():
    """3 s at 1 kHz with NEES 1, except the second from 2.0 s, where the error is 3σ (NEES 9),
    as after a beam break."""
    from trackerpose_ros.report.series import COVARIANCE_LABELS, consistency

    stamps = T0_NS + np.arange(3000) * STEP_NS
    scale = np.where((stamps >= T0_NS + 1_000_000_000) & (stamps < T0_NS + 2_000_000_000),
                     3.0, 1.0)
    sigma = 2 * UM
    truth = Series.from_samples(stamps, np.zeros((3000, 3)), ('x', 'y', 'z'), 'm')
    values = np.zeros((3000, 9))
    values[:, 0] = scale * sigma
    values[:, [3, 6, 8]] = sigma ** 2  # cxx, cyy, czz
    estimate = Series.from_samples(stamps, values, ('x', 'y', 'z', *COVARIANCE_LABELS), 'm')
    c = consistency(estimate, truth)
    np.testing.assert_allclose([c.mean_nees, c.worst_window_nees, c.max_nees],
                               [(2000 + 9000) / 3000, 9.0, 9.0], rtol=1e-9)
    assert c.worst_window_start_s == pytest.approx(2.0)
    assert c.within_95 == pytest.approx(2 / 3)
