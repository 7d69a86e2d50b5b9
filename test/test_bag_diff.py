"""``trackerpose bag diff``: messages matched by stamp (or order) and compared field by field.

Bags with known differences are written from rclpy messages (serialised by rclpy, not by the
rosbags store the diff reads with); rosbag2's own fixtures check the counts on real bags.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from trackerpose_ros.bag.diff import TopicsNotInBagsError, diff_bags, format_diff
from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.msgtypes import describe
from trackerpose_ros.bag.writer import BagWriter

FIXTURES = Path(__file__).resolve().parent / 'fixtures' / 'bags'  # rosbag2's own
ODOM, NAMES, ONLY_B = '/odom', '/names', '/only_b'


def odometry(stamp_s: int, x: float) -> bytes:
    msg = Odometry()
    msg.header.stamp.sec = stamp_s
    msg.header.frame_id = 'tracker'
    msg.pose.pose.position.x = x
    msg.pose.pose.orientation.w = 1.0
    return serialize_message(msg)


def write_bag(path: Path, topics: dict[str, tuple[str, list[bytes]]]) -> Path:
    writer = BagWriter(path)
    for name, (msgtype, messages) in topics.items():
        msgdef, digest = describe(msgtype)
        index = writer.add_topic(name, msgtype, msgdef, digest, [])
        for i, data in enumerate(messages):
            writer.write(index, 10**9 * (i + 1), data)
    writer.close()
    return path


@pytest.fixture
def bags(tmp_path):
    """A: /odom at 1…5 s (x = stamp), /names 'a' 'b' 'c'. B: /odom x of 3 s off by 1e-4, 5 s
    missing, 6 s extra, received in another order; /names 'b' → 'B'; /only_b."""
    a = write_bag(tmp_path / 'a', {
        ODOM: ('nav_msgs/msg/Odometry', [odometry(s, float(s)) for s in range(1, 6)]),
        NAMES: ('std_msgs/msg/String', [serialize_message(String(data=t)) for t in 'abc'])})
    b = write_bag(tmp_path / 'b', {
        ODOM: ('nav_msgs/msg/Odometry', [odometry(2, 2.0), odometry(1, 1.0),
                                         odometry(3, 3.0 + 1e-4), odometry(4, 4.0),
                                         odometry(6, 6.0)]),
        NAMES: ('std_msgs/msg/String', [serialize_message(String(data=t)) for t in 'aBc']),
        ONLY_B: ('std_msgs/msg/String', [serialize_message(String(data='x'))])})
    return a, b


def by_name(diffs):
    return {d.name: d for d in diffs}


def test_known_differences_are_found_where_they_are(bags):
    diffs = by_name(diff_bags(*bags))
    odom = diffs[ODOM]
    assert (odom.count_a, odom.count_b, odom.matched, odom.differing, odom.only_a,
            odom.only_b) == (5, 5, 4, 1, 1, 1)
    assert odom.by_stamp and odom.first.key == (3 * 10**9, 0)
    assert odom.first.field == 'pose.pose.position.x'
    assert odom.max_abs == pytest.approx(1e-4, rel=1e-9)
    assert odom.max_abs_field == 'pose.pose.position.x'
    names = diffs[NAMES]
    assert not names.by_stamp and (names.matched, names.differing) == (3, 1)
    assert (names.first.key, names.first.field, names.first.a, names.first.b) == (1, 'data',
                                                                                 'b', 'B')
    assert (diffs[ONLY_B].type_a, diffs[ONLY_B].only_b) == (None, 1)
    assert not any(d.identical() for d in diffs.values())
    text = format_diff(list(diffs.values()))
    assert '/odom: first difference at stamp 3.000000000 s: pose.pose.position.x' in text
    assert '0 of 3 topics identical' in text


def test_tolerance_and_matched_only(bags):
    diffs = by_name(diff_bags(*bags, tolerance=2e-4))
    assert diffs[ODOM].differing == 0 and not diffs[ODOM].identical()  # 5 s and 6 s unmatched
    assert diffs[ODOM].identical(matched_only=True)
    assert diffs[NAMES].differing == 1  # text is compared exactly whatever the tolerance
    only = by_name(diff_bags(*bags, topics=[ODOM], tolerance=0.5e-4))
    assert list(only) == [ODOM] and only[ODOM].differing == 1


def test_a_bag_equals_itself_and_nan_equals_nan(tmp_path):
    values = [math.nan, 1.0, -0.0]
    a = write_bag(tmp_path / 'a', {ODOM: ('nav_msgs/msg/Odometry',
                                          [odometry(i, v) for i, v in enumerate(values)])})
    b = write_bag(tmp_path / 'b', {ODOM: ('nav_msgs/msg/Odometry',
                                          [odometry(0, math.nan), odometry(1, math.nan),
                                           odometry(2, 0.0)])})
    assert diff_bags(a, a)[0].identical()
    (odom,) = diff_bags(a, b)
    # NaN = NaN; NaN against 1.0 differs; −0.0 and 0.0 are equal numbers (bytes differ).
    assert (odom.matched, odom.differing, odom.first.key) == (3, 1, (10**9, 0))
    assert math.isnan(odom.max_abs)


def test_repeated_stamps_are_matched_by_occurrence(tmp_path):
    a = write_bag(tmp_path / 'a', {ODOM: ('nav_msgs/msg/Odometry',
                                          [odometry(1, 1.0), odometry(1, 2.0)])})
    b = write_bag(tmp_path / 'b', {ODOM: ('nav_msgs/msg/Odometry',
                                          [odometry(1, 1.0), odometry(1, 2.5)])})
    (odom,) = diff_bags(a, b)
    assert (odom.matched, odom.differing, odom.first.key) == (2, 1, (10**9, 1))
    assert odom.max_abs == 0.5


def test_a_type_change_is_a_difference(tmp_path):
    a = write_bag(tmp_path / 'a', {NAMES: ('std_msgs/msg/String',
                                           [serialize_message(String(data='a'))])})
    b = write_bag(tmp_path / 'b', {NAMES: ('nav_msgs/msg/Odometry', [odometry(1, 1.0)])})
    (names,) = diff_bags(a, b)
    assert not names.identical() and 'types differ' in names.note


def test_rosbag2_fixtures_equal_themselves_with_their_documented_counts():
    split = diff_bags(FIXTURES / 'wbag_mcap_split', FIXTURES / 'wbag_mcap_split')
    assert sum(d.matched for d in split) == 6074 and len(split) == 8
    assert all(d.identical() and not d.by_stamp for d in split)
    # test_msgs types: read with the definitions stored in the bag.
    cdr = by_name(diff_bags(FIXTURES / 'cdr_test_sqlite3', FIXTURES / 'cdr_test_sqlite3'))
    assert (cdr['/test_topic'].matched, cdr['/array_topic'].matched) == (3, 4)
    assert all(not d.note for d in cdr.values())


def cli(*args):
    return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'bag', 'diff',
                           *map(str, args)], capture_output=True, text=True, timeout=60)


def test_cli_exits_like_diff_and_names_a_broken_bag(bags, tmp_path):
    a, b = bags
    same = cli(a, a)
    assert same.returncode == 0 and '2 of 2 topics identical' in same.stdout
    different = cli(a, b, '--topics', ODOM, '--tolerance', '1e-3')
    assert different.returncode == 1
    assert '/odom: 1 messages only in A, 1 only in B' in different.stdout
    assert cli(a, b, '--topics', ODOM, '--tolerance', '1e-3', '--matched-only').returncode == 0
    report = tmp_path / 'diff.json'
    assert cli(a, b, '--json', report).returncode == 1
    written = json.loads(report.read_text())
    odom = next(t for t in written['topics'] if t['topic'] == ODOM)
    assert written['identical'] is False and odom['identical'] is False
    assert (odom['matched'], odom['differing'], odom['only_a'], odom['only_b']) == (4, 1, 1, 1)
    assert odom['first_difference'] == {'stamp_ns': 3 * 10**9, 'field': 'pose.pose.position.x',
                                        'a': '3.0', 'b': repr(3.0 + 1e-4)}
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(b'\x89MCAP0\r\n' + b'junk' * 10)
    result = cli(a, broken)
    assert result.returncode == 2 and str(broken) in result.stderr
    with pytest.raises(BagError, match='no such bag'):
        diff_bags(a, tmp_path / 'missing')


def test_cli_refuses_a_topic_in_neither_bag_listing_what_the_bags_have(bags):
    a, b = bags
    refused = cli(a, b, '--topics', '/nope', ODOM)
    assert refused.returncode == 2 and refused.stdout == ''
    assert refused.stderr == (f'error: --topics /nope: in neither bag; A ({a}) has /names, '
                              f'/odom; B ({b}) has /names, /odom, /only_b\n')
    with pytest.raises(TopicsNotInBagsError, match='/nope'):
        diff_bags(a, b, topics=['/nope'])
    # In one bag only: compared, and a difference.
    one_sided = cli(a, b, '--topics', ONLY_B)
    assert one_sided.returncode == 1 and '/only_b: only in bag B' in one_sided.stdout


def test_cli_refuses_an_invalid_exclude_regex_as_a_usage_error(bags):
    refused = cli(*bags, '-x', '[')
    assert refused.returncode == 2 and refused.stdout == ''
    assert refused.stderr.startswith("error: -x/--exclude = '[' is not a valid regular "
                                     'expression: unterminated character set')
    assert 'Traceback' not in refused.stderr


def record_lockstep(tmp_path, name, *options):
    run = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'rig', '--clock', 'lockstep',
         '--duration', '0.5', '--record', name, '--run-dir', f'run_{name}', *options],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    return tmp_path / name


def test_two_recorded_lockstep_rig_runs_are_identical_on_every_topic(ros_domain, tmp_path):
    """The whole default rig, recorded twice with `trackerpose rig --record`, once with every
    node in its own process and once composed: every topic the rig publishes compares equal
    bit for bit; another seed changes the noisy measurements but not the ground truth."""
    first = record_lockstep(tmp_path, 'first', '--compose')
    second = record_lockstep(tmp_path, 'second')
    other = record_lockstep(tmp_path, 'other', '--compose', '--seed', '7')
    same = by_name(diff_bags(first, second))
    for topic in ('/rig/trigger', '/psd/adc', '/psd/centroid', '/tracker/head/command',
                  '/tracker/spherical', '/tracker/point', '/imu/data', '/joint_states',
                  '/fusion/odom', '/rig/truth/odom'):
        assert same[topic].matched >= 100, topic
    # One per trigger of the 0.5 s run (500 at 1 kHz), none lost by the recorder.
    assert same['/fusion/odom'].matched == same['/psd/centroid'].matched \
        == same['/rig/trigger'].matched == 500
    assert [d.name for d in same.values() if not d.identical()] == []
    seeded = by_name(diff_bags(first, other))
    assert seeded['/rig/truth/odom'].identical()
    for topic in ('/psd/adc', '/imu/data', '/fusion/odom'):
        assert seeded[topic].differing == seeded[topic].matched > 0, topic
