"""The recorder as a real process, fed by publishers in this (outside) process: completeness and
order (checked with the independent ``mcap`` reader), the rig load without loss, SIGKILL and a
full disk. Each test has its own ROS domain; every wait is on a condition, with a timeout."""

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from trackerpose_ros.bag.loadgen import LOAD, publish_load, stamp_of
from trackerpose_ros.bag.msgtypes import message_class
from trackerpose_ros.bag.reading import Bag
from trackerpose_ros.bag.recorder import FLUSH_INTERVAL_S, MAX_HELD_BEFORE_CLOCK
from trackerpose_ros.bag.reindex import reindex
from trackerpose_ros.nodes.qos import MATCH_SETTLE_S
from trackerpose_ros.testing.domain import DomainLease

BAG_CLI = ('import argparse, sys\nfrom trackerpose_ros.bag import cli\n'
           'p = argparse.ArgumentParser()\ncli.add_arguments(p)\n'
           'sys.exit(cli.run(p.parse_args(sys.argv[1:])))')


class Graph:
    """A ROS domain of its own: environment for child processes, a node, its executor."""

    def __init__(self) -> None:
        self._lease = DomainLease(range(100, 201))  # exclusive to this test while it runs
        self.domain = self._lease.domain_id
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain),
                        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = Node('bag_test', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients = {}

    def until(self, condition, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what} did not happen within {timeout_s:g} s')
            self.executor.spin_once(timeout_sec=0.02)

    def client(self, srv_type, name: str):
        """A service client of this node, made once per service and ready to call."""
        if name not in self._clients:
            self._clients[name] = self.node.create_client(srv_type, name)
            self.until(self._clients[name].service_is_ready, 20, f'service {name}')
        return self._clients[name]

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._lease.release()


@pytest.fixture
def graph(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    g = Graph()
    yield g
    g.close()


def _recorder(graph: Graph, *params: str, preexec_fn=None) -> subprocess.Popen:
    ros_args = [a for p in params for a in ('-p', p)]
    return subprocess.Popen(
        [sys.executable, '-m', 'trackerpose_ros.nodes.bag_recorder', '--ros-args', *ros_args],
        env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=preexec_fn)


def _stop(process: subprocess.Popen, sig=signal.SIGINT) -> str:
    process.send_signal(sig)
    output, _ = process.communicate(timeout=30)
    return output


def _independent(bag: Path) -> list[str]:
    """``data`` of every message in the bag's MCAP files, read by the ``mcap`` library."""
    texts = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            texts += [m.data for *_, m in reader.iter_decoded_messages()]
    return texts


def wait_recorder_matched(graph: Graph, publisher) -> None:
    """Until the recorder's subscription is matched with ``publisher``, from both sides."""
    graph.until(lambda: publisher.get_subscription_count() > 0, 20, 'recorder subscription')
    time.sleep(MATCH_SETTLE_S)  # the recorder matches us a few ms after we match it


def _publish_paced(publisher, count: int, rate_hz: float, text=str) -> list[int]:
    """Publish ``text(i)`` for ``i < count`` at ``rate_hz``; returns the send times [ns]."""
    sent = []
    start = time.perf_counter()
    for i in range(count):
        while time.perf_counter() < start + i / rate_hz:
            pass
        publisher.publish(String(data=text(i)))
        sent.append(time.time_ns())
    return sent


def test_outside_publishers_500_messages_are_recorded_completely_and_in_order(graph, tmp_path):
    bag = tmp_path / 'chatter'
    recorder = _recorder(graph, f'output:={bag}', 'topics:=[/chatter]')
    publisher = graph.node.create_publisher(String, '/chatter', QoSProfile(depth=100))
    wait_recorder_matched(graph, publisher)
    _publish_paced(publisher, 500, 1000.0)
    output = _stop(recorder)  # right away: the recorder takes what is in flight first
    assert recorder.returncode == 0, output
    assert _independent(bag) == [str(i) for i in range(500)]
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert (info['version'], info['storage_identifier'], info['message_count']) == \
        (9, 'mcap', 500)
    (topic,) = info['topics_with_message_count']
    assert topic['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'


def test_recorder_keeps_up_with_the_rig_load_without_losing_a_message(graph, tmp_path):
    bag = tmp_path / 'rig'
    recorder = _recorder(graph, f'output:={bag}', 'all_topics:=true', 'max_bag_size:=1000000')
    counts = publish_load(graph.node, graph.executor, duration_s=2.0)
    output = _stop(recorder)
    assert recorder.returncode == 0, output
    assert sum(counts.values()) == round(2.0 * sum(rate for *_, rate in LOAD))
    rates = {topic: rate for topic, _, rate in LOAD}
    assert len(list(bag.glob('*.mcap'))) >= 2  # ~2 MB of load split at 1 MB
    with Bag(bag) as reader:
        stamps = {}
        for topic, _, data in reader.messages(list(counts)):
            msg = deserialize_message(data, message_class(reader.topics[topic].msgtype))
            stamps.setdefault(topic, []).append(stamp_of(msg))
    for topic, count in counts.items():
        assert stamps[topic] == [round(i * 1e9 / rates[topic]) for i in range(count)], topic


def test_sigkilled_recorder_loses_at_most_its_last_flush_interval(graph, tmp_path):
    bag = tmp_path / 'killed'
    recorder = subprocess.Popen(
        [sys.executable, '-c', BAG_CLI, 'record', '-o', str(bag), '--topics', '/chatter'],
        env=graph.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    publisher = graph.node.create_publisher(String, '/chatter', QoSProfile(depth=100))
    wait_recorder_matched(graph, publisher)
    sent = _publish_paced(publisher, 1500, 1000.0)
    recorder.kill()
    killed_ns = time.time_ns()
    recorder.wait(timeout=10)
    assert not (bag / 'metadata.yaml').exists()
    reindex(bag)
    with Bag(bag) as reader:
        texts = [deserialize_message(d, String).data for _, _, d in reader.messages()]
    assert texts == [str(i) for i in range(len(texts))]  # a gap-free prefix, in order
    # Everything sent up to one flush interval before the kill is there (0.5 s of slack for
    # scheduling on a shared machine).
    bound_ns = killed_ns - int((FLUSH_INTERVAL_S + 0.5) * 1e9)
    assert len(texts) >= sum(t <= bound_ns for t in sent) > 0


def _received(bag: Path) -> list[tuple[str, int]]:
    """``(data, receive time [ns])`` of every message in the bag, in bag order."""
    with Bag(bag) as reader:
        return [(deserialize_message(d, String).data, t) for _, t, d in reader.messages()]


def test_messages_before_the_first_clock_do_not_start_the_bag_before_rig_time(graph, tmp_path):
    """Under use_sim_time, what comes before the first /clock (as the rig's /diagnostics do) is
    recorded at rig time, not at 0: the bag starts and ends within the /clock span."""
    bag = tmp_path / 'sim'
    recorder = _recorder(graph, f'output:={bag}', 'topics:=[/chatter]', 'use_sim_time:=true')
    chatter = graph.node.create_publisher(String, '/chatter', QoSProfile(depth=100))
    clock = graph.node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
    wait_recorder_matched(graph, chatter)
    graph.until(lambda: clock.get_subscription_count() > 0, 20, "recorder's /clock subscription")
    for i in range(5):
        chatter.publish(String(data=f'early {i}'))
    assert chatter.wait_for_all_acked(Duration(seconds=10))  # in the recorder before any /clock
    first_clock_s = 5
    for i in range(5):
        clock.publish(Clock(clock=Time(sec=first_clock_s + i)))
        chatter.publish(String(data=f'late {i}'))
    assert chatter.wait_for_all_acked(Duration(seconds=10))
    output = _stop(recorder)
    assert recorder.returncode == 0, output
    received = _received(bag)
    assert [text for text, _ in received] == [f'early {i}' for i in range(5)] + [
        f'late {i}' for i in range(5)]
    assert all(first_clock_s * 10**9 <= t <= (first_clock_s + 4) * 10**9 for _, t in received)
    with Bag(bag) as reader:
        assert reader.start_ns >= first_clock_s * 10**9


def test_without_a_clock_held_messages_are_written_at_time_0_beyond_the_bound(graph, tmp_path):
    """Under use_sim_time with no /clock at all, the messages held for it are bounded: past
    MAX_HELD_BEFORE_CLOCK they are written (at time 0, with a warning) and survive a SIGKILL."""
    bag = tmp_path / 'no_clock'
    recorder = _recorder(graph, f'output:={bag}', 'topics:=[/chatter]', 'use_sim_time:=true')
    chatter = graph.node.create_publisher(String, '/chatter', QoSProfile(depth=2000))
    wait_recorder_matched(graph, chatter)
    _publish_paced(chatter, MAX_HELD_BEFORE_CLOCK + 100, 2000.0)
    assert chatter.wait_for_all_acked(Duration(seconds=10))
    time.sleep(FLUSH_INTERVAL_S + 0.5)  # the bounded part is written and flushed by now
    recorder.kill()
    output, _ = recorder.communicate(timeout=10)
    assert f'no /clock after {MAX_HELD_BEFORE_CLOCK} messages' in output
    reindex(bag)
    received = _received(bag)
    assert [text for text, _ in received] == [str(i) for i in range(MAX_HELD_BEFORE_CLOCK)]
    assert {t for _, t in received} == {0}


def _limit_file_size():
    # Files may not grow past 2 MB: writes then fail with EFBIG, as on a full disk.
    resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))


def test_full_disk_stops_the_recorder_with_an_error_naming_the_file(graph, tmp_path):
    bag = tmp_path / 'full'
    recorder = _recorder(graph, f'output:={bag}', 'topics:=[/big]',
                         preexec_fn=_limit_file_size)
    publisher = graph.node.create_publisher(String, '/big', QoSProfile(depth=100))
    wait_recorder_matched(graph, publisher)
    text = json.dumps(list(range(2000)))  # ~10 kB
    sent = 0
    while recorder.poll() is None and sent < 2000:
        _publish_paced(publisher, 10, 500.0, lambda i, first=sent: f'{first + i:05d}{text}')
        sent += 10
        graph.executor.spin_once(timeout_sec=0.0)
    output, _ = recorder.communicate(timeout=30)
    assert recorder.returncode == 1, output
    assert f'cannot write {bag}/full_0.mcap' in output
    assert f'trackerpose bag reindex {bag}' in output
    assert 'Traceback' not in output
    reindex(bag)
    with Bag(bag) as reader:
        texts = [deserialize_message(d, String).data[:5] for _, _, d in reader.messages()]
    assert texts == [f'{i:05d}' for i in range(len(texts))]
    assert len(texts) > 50


def test_nothing_to_record_names_the_options_and_the_parameters(tmp_path):
    run = subprocess.run([sys.executable, '-c', BAG_CLI, 'record', '-o', str(tmp_path / 'bag')],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.startswith('error: nothing to record: ')
    assert len(run.stderr.splitlines()) == 1
    for name in ('--topics', '-a', '-e', 'topics:=', 'all_topics:=true', 'regex:='):
        assert name in run.stderr
    assert not (tmp_path / 'bag').exists()


def test_bad_parameter_is_refused_naming_it_and_the_allowed_values(graph, tmp_path):
    run = subprocess.run(
        [sys.executable, '-m', 'trackerpose_ros.nodes.bag_recorder', '--ros-args', '-p',
         f'output:={tmp_path / "bag"}', '-p', 'all_topics:=true', '-p', 'storage:=tape'],
        env=graph.env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert "storage = 'tape' is not one of mcap, sqlite3" in run.stderr
    assert not (tmp_path / 'bag').exists()
