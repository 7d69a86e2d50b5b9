"""Record topics of a running graph into a bag, like ``ros2 bag record``.

Every :data:`DISCOVERY_PERIOD_S` the recorder looks at the graph; each selected topic that has a
publisher gets a raw subscription (serialized bytes, nothing re-encoded) with a profile that
every offer can serve, and is declared in the bag with its type, definition, hash and the
offered profiles of its publishers. Callbacks only stamp a message with the receive time (the
node clock: simulated time under ``use_sim_time``) and queue it; a writer thread writes the
queue and flushes the bag every :data:`FLUSH_INTERVAL_S`. Under ``use_sim_time``, messages
received before the first ``/clock`` are held and stamped with the first rig time after it.

Loss bound after SIGKILL: what was received in the last :data:`FLUSH_INTERVAL_S` (plus the
queue backlog, reported as ``max_backlog``); everything flushed before is recoverable with
``trackerpose bag reindex``. A clean stop (:meth:`Recorder.stop`) writes everything.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from queue import Empty, SimpleQueue

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosbags.interfaces import MessageDefinition, Qos

from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.msgtypes import UnknownTypeError, describe, message_class
from trackerpose_ros.bag.options import RecordOptions
from trackerpose_ros.bag.qos import request_for_offers, to_bag_qos
from trackerpose_ros.bag.writer import BagWriter

DISCOVERY_PERIOD_S = 0.1  # rosbag2's default topic polling interval
FLUSH_INTERVAL_S = 0.5
# At a clean stop, keep taking messages until none has come for DRAIN_QUIET_S (at most
# DRAIN_MAX_S), so what was in flight when the stop was asked for is recorded too.
DRAIN_QUIET_S = 0.1
DRAIN_MAX_S = 1.0
# Subscription history: absorbs a stall of the executor of up to 1 s of a 1 kHz topic.
SUBSCRIPTION_DEPTH = 1000
# Under use_sim_time, at most this many messages wait for the first /clock (a lockstep rig run
# sends ~130 before it); beyond it they are written at time 0, so memory and the loss at a
# SIGKILL stay bounded when /clock never comes.
MAX_HELD_BEFORE_CLOCK = 1000
_NS_PER_S = 1_000_000_000
_STOP = object()


@dataclass(frozen=True)
class _Declare:
    name: str
    msgtype: str
    msgdef: MessageDefinition
    type_hash: str
    offered_qos: list[Qos]


def default_output() -> Path:
    """rosbag2's default bag name, in the working directory."""
    return Path(datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))


class Recorder:
    """Record the topics ``options`` selects, using ``node`` for discovery and subscriptions.

    The bag folder is created at once (a :class:`BagError` names it if that fails). To finish,
    :meth:`drain` the executor, then :meth:`stop`; :attr:`error` is set if writing failed.
    """

    def __init__(self, node: Node, options: RecordOptions) -> None:
        self._node = node
        self._options = options
        self._clock = node.get_clock()
        self.bag_dir = Path(options.output) if options.output else default_output()
        self._writer = BagWriter(
            self.bag_dir, options.storage, options.compression == 'zstd',
            options.max_bag_size, int(options.max_bag_duration * _NS_PER_S))
        self._queue: SimpleQueue = SimpleQueue()
        self._subscriptions = {}
        self._skipped: set[str] = set()
        self._before_clock: list[tuple[int, bytes]] = []
        self.error: BagError | None = None
        self.received = 0
        self.max_backlog = 0
        self._thread = threading.Thread(target=self._write_loop, name='bag_writer', daemon=True)
        self._thread.start()
        # Steady clock: under use_sim_time a ROS-time timer would not fire before /clock starts.
        self._timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.discover()

    def discover(self) -> None:
        """Subscribe to the selected topics that have appeared since the last look."""
        for name, types in self._node.get_topic_names_and_types():
            if name in self._subscriptions or name in self._skipped:
                continue
            if self._options.selects(name):
                self._subscribe(name, types)

    def _subscribe(self, name: str, types: list[str]) -> None:
        offers = self._node.get_publishers_info_by_topic(name)
        if not offers:
            return
        msgtype = types[0]
        if len(types) > 1:
            self._node.get_logger().warning(
                f'{name} carries several types {types}; recording {msgtype} only')
        try:
            msg_class = message_class(msgtype)
            msgdef, type_hash = describe(msgtype)
        except UnknownTypeError as err:
            self._skipped.add(name)
            self._node.get_logger().warning(f'not recording {name}: {err}')
            return
        graph_hash = str(offers[0].topic_type_hash)
        self._queue.put(_Declare(name, msgtype, msgdef,
                                 graph_hash if graph_hash.startswith('RIHS01_') else type_hash,
                                 [to_bag_qos(o.qos_profile) for o in offers]))
        index = len(self._subscriptions)
        clock, put, before_clock = self._clock, self._queue.put, self._before_clock

        def on_message(data: bytes) -> None:
            self.received += 1
            time_ns = clock.now().nanoseconds
            # Time 0 is ROS's "clock not started": under use_sim_time, before the first /clock
            # (e.g. /diagnostics on a wall-clock timer while the rig waits for its subscribers).
            # There is no rig time to give such a message, and 0 would start the bag long before
            # the rig's clock does. rosbag2 does not subscribe until /clock has started, but the
            # rig's trigger clock starts /clock only once the recorder has subscribed: hold the
            # message and stamp it with the rig time at the next message (the latest /clock: in
            # the rig the first one, as /clock itself and 1 kHz topics follow it at once).
            if not time_ns:
                before_clock.append((index, data))
                if len(before_clock) >= MAX_HELD_BEFORE_CLOCK:
                    self._node.get_logger().warning(
                        f'use_sim_time, but no /clock after {MAX_HELD_BEFORE_CLOCK} messages: '
                        'recording them at time 0', once=True)
                    self._release_before_clock(0)
                return
            if before_clock:
                self._release_before_clock(time_ns)
            put((index, time_ns, data))

        self._subscriptions[name] = self._node.create_subscription(
            msg_class, name, on_message,
            request_for_offers([o.qos_profile for o in offers], SUBSCRIPTION_DEPTH), raw=True)
        self._node.get_logger().info(f'recording {name} ({msgtype})')

    def _release_before_clock(self, time_ns: int) -> None:
        """Queue the messages held for the clock to start, stamped ``time_ns``, in order."""
        for index, data in self._before_clock:
            self._queue.put((index, time_ns, data))
        self._before_clock.clear()

    def _write_loop(self) -> None:
        next_flush = time.monotonic() + FLUSH_INTERVAL_S
        try:
            while True:
                try:
                    item = self._queue.get(timeout=max(0.0, next_flush - time.monotonic()))
                except Empty:
                    item = None
                if item is _STOP:
                    break
                if isinstance(item, tuple):
                    self._writer.write(*item)
                elif item is not None:
                    self._writer.add_topic(item.name, item.msgtype, item.msgdef,
                                           item.type_hash, item.offered_qos)
                if time.monotonic() >= next_flush:
                    self.max_backlog = max(self.max_backlog, self._queue.qsize())
                    self._writer.flush()
                    next_flush = time.monotonic() + FLUSH_INTERVAL_S
            self._writer.close()
        except BagError as err:
            self.error = err

    def drain(self, executor) -> None:
        """Spin ``executor`` until no message has arrived for :data:`DRAIN_QUIET_S` (not after a
        write error: nothing more can be written)."""
        if self.error is not None or not self._node.context.ok():
            return
        now = time.monotonic()
        deadline, quiet_since, seen = now + DRAIN_MAX_S, now, self.received
        while (now := time.monotonic()) < deadline and now - quiet_since < DRAIN_QUIET_S:
            executor.spin_once(timeout_sec=DRAIN_QUIET_S / 5)
            if self.received != seen:
                quiet_since, seen = time.monotonic(), self.received

    def stop(self) -> dict[str, int]:
        """Stop subscribing, write what is queued, finish the bag; returns counts by topic.

        Raises
        ------
        BagError
            Writing failed (the message names the file and how to recover).
        """
        self._timer.cancel()
        for subscription in self._subscriptions.values():
            self._node.destroy_subscription(subscription)
        # Still held only if no message came after the first /clock: stamped with the clock now
        # (still 0 if it never started: then the bag has no rig time at all).
        self._release_before_clock(self._clock.now().nanoseconds)
        self._queue.put(_STOP)
        self._thread.join()
        if self.error is not None:
            raise self.error
        return {t.name: t.count for t in self._writer.topics}
