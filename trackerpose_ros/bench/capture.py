"""A listener process that writes what it received to a file: for a rig on another "host".

``python -m trackerpose_ros.bench.capture --out FILE [--raw] [--count N] TOPIC=pkg/msg/Type ...``
subscribes (raw, reliable, like :class:`~trackerpose_ros.bench.listener.StampListener`) to each
topic, prints ``ready`` once subscribed, and on SIGINT/SIGTERM, or once every topic has ``N``
messages, writes ``FILE`` (JSON: per topic the header stamps [ns], the receive times
[``perf_counter_ns``, i.e. ``CLOCK_MONOTONIC``, shared by every network namespace of the
machine] and, with ``--raw``, the CDR bytes in base64) and exits 0. Run it inside a namespace
with :class:`~trackerpose_ros.bench.netns.HostPair` to watch a split rig from one side.
"""

from __future__ import annotations

import argparse
import base64
import json
import signal
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from trackerpose_ros.cdr import header_stamp_ns
from trackerpose_ros.middleware import use_dds_profile
from trackerpose_ros.orchestrator import RosSession, message_class

READY = 'ready'


@dataclass(frozen=True)
class Capture:
    """What a capture process received on one topic, in arrival order."""

    stamps_ns: tuple[int, ...]
    receive_ns: tuple[int, ...]
    raw: tuple[bytes, ...]


def read_capture(path: Path) -> dict[str, Capture]:
    """The file a capture process wrote: topic → :class:`Capture`."""
    data = json.loads(Path(path).read_text())
    return {topic: Capture(tuple(d['stamps_ns']), tuple(d['receive_ns']),
                           tuple(base64.b64decode(r) for r in d.get('raw', ())))
            for topic, d in data.items()}


class _Recorder:
    def __init__(self, topics: Sequence[str], keep_raw: bool, count: int) -> None:
        self.series: dict[str, tuple[list[int], list[int], list[bytes]]] = {
            t: ([], [], []) for t in topics}
        self.keep_raw = keep_raw
        self.count = count
        self.done = threading.Event()

    def callback(self, topic: str):
        stamps, times, raws = self.series[topic]
        now = time.perf_counter_ns

        def on_message(raw: bytes) -> None:
            times.append(now())
            stamps.append(header_stamp_ns(raw))
            if self.keep_raw:
                raws.append(bytes(raw))
            if self.count and all(len(s[0]) >= self.count for s in self.series.values()):
                self.done.set()
        return on_message

    def write(self, path: Path) -> None:
        out = {}
        for topic, (stamps, times, raws) in self.series.items():
            n = min(len(stamps), len(times))
            entry = {'stamps_ns': stamps[:n], 'receive_ns': times[:n]}
            if self.keep_raw:
                entry['raw'] = [base64.b64encode(r).decode() for r in raws[:n]]
            out[topic] = entry
        partial = path.with_suffix('.partial')
        partial.write_text(json.dumps(out))
        partial.replace(path)


def capture(topics: Mapping[str, str], out: Path, *, keep_raw: bool = False, count: int = 0,
            depth: int = 1000) -> None:
    """Subscribe, say :data:`READY`, wait for ``count`` messages per topic or a signal, write."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    recorder = _Recorder(list(topics), keep_raw, count)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: recorder.done.set())
    use_dds_profile()
    session = RosSession('trackerpose_capture')
    try:
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                         reliability=ReliabilityPolicy.RELIABLE)

        def subscribe() -> None:
            for topic, type_name in topics.items():
                session.node.create_subscription(message_class(type_name), topic,
                                                 recorder.callback(topic), qos, raw=True)

        session.call(subscribe)
        print(READY, flush=True)
        while not recorder.done.wait(0.2):
            pass
    finally:
        session.close()
    recorder.write(out)


def _topic(text: str) -> tuple[str, str]:
    topic, sep, type_name = text.partition('=')
    if not sep or not topic.startswith('/') or type_name.count('/') != 2:
        raise argparse.ArgumentTypeError(f'{text!r}: expected /topic=pkg/msg/Type')
    return topic, type_name


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m trackerpose_ros.bench.capture',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('topics', type=_topic, nargs='+', metavar='TOPIC=TYPE')
    parser.add_argument('--out', type=Path, required=True, metavar='FILE')
    parser.add_argument('--raw', action='store_true', help='keep the CDR bytes of every message')
    parser.add_argument('--count', type=int, default=0, metavar='N',
                        help='exit once every topic has N messages (0: on a signal only)')
    args = parser.parse_args(argv)
    capture(dict(args.topics), args.out, keep_raw=args.raw, count=args.count)
    return 0


if __name__ == '__main__':
    sys.exit(main())
