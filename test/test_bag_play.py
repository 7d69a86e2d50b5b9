"""The player as a real process, heard by subscribers in this process: a lone MCAP file from
Foxglove's ``mcap-ros2-support`` writer, the real rosbag2 fixtures, the services and /clock.

The player starts paused and is resumed (or stepped) over its services once the subscribers
here see its publishers, so no message is published before anyone listens."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as Ros2McapWriter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger
from test_bag_record import Graph
from test_msgs.msg import Arrays, BasicTypes

from trackerpose_ros.bag.player import PlaybackClock
from trackerpose_ros.bag.writer import BagWriter
from trackerpose_ros.nodes.qos import MATCH_SETTLE_S

BAGS = Path(__file__).resolve().parent / 'fixtures' / 'bags'  # from shared/bags
T0_NS = 1_000_000_000_000
STEP_NS = 10_000_000


@pytest.fixture(name='graph')
def _graph(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    graph = Graph()
    yield graph
    graph.close()


def _write_foxglove_mcap(path: Path, count: int) -> None:
    """``count`` std_msgs/String ``'0'``, ``'1'``… 10 ms apart, written by mcap-ros2-support."""
    with path.open('wb') as stream:
        writer = Ros2McapWriter(stream, compression=CompressionType.LZ4)
        schema = writer.register_msgdef('std_msgs/msg/String', 'string data')
        for i in range(count):
            writer.write_message('/chatter', schema, {'data': str(i)},
                                 log_time=T0_NS + i * STEP_NS)
        writer.finish()


def _player(graph: Graph, bag: Path, *params: str) -> subprocess.Popen:
    ros_args = [a for p in (f'bag:={bag}', *params) for a in ('-p', p)]
    return subprocess.Popen(
        [sys.executable, '-m', 'trackerpose_ros.nodes.bag_player', '--ros-args', *ros_args],
        env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _listen(graph: Graph, msg_type, topic: str) -> list:
    received = []
    graph.node.create_subscription(msg_type, topic, received.append, QoSProfile(depth=1000))
    return received


def _call(graph: Graph, service: str) -> Trigger.Response:
    future = graph.client(Trigger, f'/bag_player/{service}').call_async(Trigger.Request())
    graph.until(future.done, 10, f'{service} response')
    return future.result()


def _ready(graph: Graph, *topics: str) -> None:
    graph.until(lambda: all(graph.node.count_publishers(t) for t in topics), 20,
                f'player publishers on {topics}')
    graph.until(lambda: all(s.get_publisher_count() for s in graph.node.subscriptions), 20,
                'subscriptions matched')
    # We see the player matched a few ms before its writers have matched us, and a writer
    # sends nothing to a reader it has not matched yet: let that happen before playing.
    settled = time.monotonic() + MATCH_SETTLE_S
    graph.until(lambda: time.monotonic() >= settled, 5, 'the match to settle')


def _finish(graph: Graph, player: subprocess.Popen) -> str:
    graph.until(lambda: player.poll() is not None, 30, 'end of playback')
    output = player.stdout.read()
    assert player.returncode == 0, output
    return output


def test_lone_mcap_from_the_mcap_ros2_writer_plays_back_completely_and_in_order(graph,
                                                                                tmp_path):
    lone = tmp_path / 'foxglove.mcap'
    _write_foxglove_mcap(lone, 500)
    received, arrivals = [], []
    graph.node.create_subscription(
        String, '/chatter', lambda m: (received.append(m.data), arrivals.append(time.monotonic())),
        QoSProfile(depth=1000))
    player = _player(graph, lone, 'start_paused:=true', 'rate:=5.0')
    _ready(graph, '/chatter')
    assert _call(graph, 'resume').success
    graph.until(lambda: len(received) == 500, 30, '500 messages')
    _finish(graph, player)
    assert received == [str(i) for i in range(500)]
    # Paced by recorded time: 4.99 s of bag at rate 5 is about 1 s (unpaced would be ~0.05 s).
    assert 0.8 < arrivals[-1] - arrivals[0] < 3.0


def test_a_player_waiting_for_subscribers_loses_nothing_to_a_late_one(graph, tmp_path):
    lone = tmp_path / 'foxglove.mcap'
    _write_foxglove_mcap(lone, 500)
    player = _player(graph, lone, 'wait_for_subscribers_s:=30.0', 'rate:=5.0')
    graph.until(lambda: graph.node.count_publishers('/chatter'), 20, 'the player publisher')
    # Longer than the whole playback (1 s at rate 5) before anyone subscribes.
    started = time.monotonic()
    graph.until(lambda: time.monotonic() - started >= 2.0, 5, 'a late subscriber')
    received = []
    graph.node.create_subscription(String, '/chatter', lambda m: received.append(m.data),
                                   QoSProfile(depth=1000))
    graph.until(lambda: len(received) == 500, 30, '500 messages')
    _finish(graph, player)
    assert received == [str(i) for i in range(500)]


def test_a_player_gives_up_waiting_for_subscribers_with_a_warning(graph, tmp_path):
    lone = tmp_path / 'foxglove.mcap'
    _write_foxglove_mcap(lone, 5)
    output = _finish(graph, _player(graph, lone, 'wait_for_subscribers_s:=0.5'))
    assert 'playing although no subscriber after 0.5 s: /chatter' in output
    assert 'played 5 messages' in output


def test_real_sqlite3_fixture_with_test_msgs_plays(graph):
    basic = _listen(graph, BasicTypes, '/test_topic')
    arrays = _listen(graph, Arrays, '/array_topic')
    player = _player(graph, BAGS / 'cdr_test_sqlite3', 'start_paused:=true')
    _ready(graph, '/test_topic', '/array_topic')
    assert _call(graph, 'toggle_paused').message == 'playing'
    graph.until(lambda: (len(basic), len(arrays)) == (3, 4), 20, 'the 7 fixture messages')
    _finish(graph, player)
    assert [m.int32_value for m in basic] == [123, 123, 123]
    assert all(list(m.string_values) == ['Complex Hello1', 'Complex Hello2', 'Complex Hello3']
               for m in arrays)


def test_real_split_fixture_plays_a_filtered_and_renamed_topic(graph):
    renamed = _listen(graph, String, '/renamed')
    player = _player(graph, BAGS / 'wbag_mcap_split', 'start_paused:=true',
                     'topics:=[AAA]', 'remap:=["AAA:=/renamed"]')
    _ready(graph, '/renamed')
    assert _call(graph, 'resume').success
    graph.until(lambda: len(renamed) == 804, 20, "AAA's 804 messages")
    _finish(graph, player)
    assert graph.node.count_publishers('/BBB') == 0
    assert all(m.data.startswith('Hello, world!') for m in renamed)


def test_excluded_topics_of_the_real_split_fixture_are_not_played(graph):
    played = {t: _listen(graph, String, f'/{t}') for t in ('AAA', 'CCC')}
    player = _player(graph, BAGS / 'wbag_mcap_split', 'start_paused:=true',
                     'exclude_topics:=[BBB, /DDD, EEE, FFF, GGG, HHH, /nope]')
    _ready(graph, '/AAA', '/CCC')
    assert _call(graph, 'resume').success
    graph.until(lambda: (len(played['AAA']), len(played['CCC'])) == (804, 742), 20,
                "AAA's 804 and CCC's 742 messages")
    output = _finish(graph, player)
    assert 'played 1546 messages' in output
    assert 'has no topic /nope to exclude' in output


def test_paused_player_steps_with_play_next_and_publishes_bag_time_on_clock(graph, tmp_path):
    lone = tmp_path / 'steps.mcap'
    _write_foxglove_mcap(lone, 50)
    received = _listen(graph, String, '/chatter')
    clock = []
    graph.node.create_subscription(
        Clock, '/clock', lambda m: clock.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    player = _player(graph, lone, 'start_paused:=true', 'clock_hz:=100.0', 'start_offset:=0.1')
    _ready(graph, '/chatter', '/clock')
    steps = [_call(graph, 'play_next') for _ in range(3)]
    assert all(s.success for s in steps)
    graph.until(lambda: len(received) == 3, 10, 'three stepped messages')
    # The offset skips the first 0.1 s (10 messages); paused at the third step, /clock shows
    # that message's bag time, and nothing more is played.
    graph.until(lambda: clock and clock[-1] == T0_NS + 12 * STEP_NS, 10, '/clock at step 3')
    assert [m.data for m in received] == ['10', '11', '12']
    assert _call(graph, 'resume').message == 'playing'
    graph.until(lambda: len(received) == 40, 20, 'the rest of the bag')
    _finish(graph, player)
    assert [m.data for m in received] == [str(i) for i in range(10, 50)]
    assert clock == sorted(clock)
    # Bag time from the offset to the last message, where it stays at the end.
    assert clock[0] >= T0_NS + 10 * STEP_NS
    assert clock[-1] == T0_NS + 49 * STEP_NS


def test_looping_player_starts_again_at_the_end(graph, tmp_path):
    lone = tmp_path / 'loop.mcap'
    _write_foxglove_mcap(lone, 5)
    received = _listen(graph, String, '/chatter')
    player = _player(graph, lone, 'start_paused:=true', 'loop:=true', 'rate:=10.0')
    _ready(graph, '/chatter')
    assert _call(graph, 'resume').success
    graph.until(lambda: len(received) >= 12, 20, 'two and a half passes')
    player.send_signal(signal.SIGINT)
    player.communicate(timeout=30)
    assert player.returncode == 0
    passes = [m.data for m in received]
    assert passes[:12] == [str(i % 5) for i in range(12)]


def test_playback_clock_runs_at_the_rate_and_stands_still_while_paused():
    wall = [0]
    clock = PlaybackClock(start_ns=1_000, rate=2.0, now_ns=lambda: wall[0])
    wall[0] = 500
    assert clock.bag_ns() == 2_000
    assert clock.wait_s(3_000) == pytest.approx(500e-9)
    clock.pause()
    wall[0] = 10_000
    assert clock.bag_ns() == 2_000
    assert clock.wait_s(3_000) == float('inf')
    clock.resume()
    wall[0] = 10_250
    assert clock.bag_ns() == 2_500
    clock.set(100)
    assert clock.bag_ns() == 100


def _run_player(bag: Path, graph: Graph) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.nodes.bag_player', '--ros-args', '-p',
         f'bag:={bag}'], env=graph.env, capture_output=True, text=True, timeout=60)


def test_start_offset_past_the_end_is_refused_with_the_bags_duration(graph, tmp_path):
    lone = tmp_path / 'short.mcap'
    _write_foxglove_mcap(lone, 50)  # 49 steps of 10 ms: 0.49 s
    run = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.cli', 'bag', 'play', str(lone),
         '--start-offset', '100'], env=graph.env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert f'start_offset = 100 s is past the end of {lone}, which lasts 0.49 s' in run.stderr
    assert 'Traceback' not in run.stderr


def test_bag_of_an_unknown_type_is_refused_naming_the_bag_and_the_type(graph, tmp_path):
    bag = tmp_path / 'unknown'
    writer = BagWriter(bag)
    index = writer.add_topic('/mystery', 'foo_msgs/msg/Bar',
                             MessageDefinition(MessageDefinitionFormat.MSG, 'int32 x\n'), '', [])
    writer.write(index, T0_NS, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    writer.close()
    run = _run_player(bag, graph)
    assert run.returncode == 1
    assert f'{bag}: not playing /mystery: message type foo_msgs/msg/Bar' in run.stderr
    assert f'{bag}: nothing to play' in run.stderr
    assert 'Traceback' not in run.stderr


def test_truncated_bag_is_refused_by_the_player_naming_the_file(graph, tmp_path):
    lone = tmp_path / 'cut.mcap'
    _write_foxglove_mcap(lone, 100)
    with lone.open('r+b') as stream:
        stream.truncate(lone.stat().st_size // 2)
    run = _run_player(lone, graph)
    assert run.returncode == 1
    assert f'{lone}: cannot be read' in run.stderr
    assert 'Traceback' not in run.stderr
