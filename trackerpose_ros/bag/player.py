"""Play a bag into the graph, like ``ros2 bag play``.

Messages go out as recorded (serialized bytes), each topic with the profile its publishers
offered when it was recorded, paced by the recorded receive times scaled by ``rate``. With
``clock_hz`` the player publishes ``/clock`` from bag time, so ``use_sim_time`` nodes follow the
playback (a recorded ``/clock`` is then not replayed). Services on the node (std_srvs/Trigger):
``~/pause``, ``~/resume``, ``~/toggle_paused``, and ``~/play_next`` (while paused: publish the
next message now). Playback runs in its own thread; the executor serves timers and services.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.msgtypes import UnknownTypeError, message_class
from trackerpose_ros.bag.options import PlayOptions, absolute, parse_remaps
from trackerpose_ros.bag.qos import offer_for_recorded
from trackerpose_ros.bag.reading import Bag
from trackerpose_ros.nodes.params import ParameterError
from trackerpose_ros.nodes.qos import MATCH_SETTLE_S

_NS_PER_S = 1_000_000_000
# How long the end of playback waits, in all, for subscribers to acknowledge the last messages.
ACK_TIMEOUT_S = 1.0
# How often the wait for subscribers looks at the publishers' match counts [s].
SUBSCRIBER_POLL_S = 0.05
# Longest single wait of the playback thread, so pause and stop are noticed promptly.
_MAX_WAIT_S = 0.1


class PlaybackClock:
    """Bag time as a function of a monotonic wall clock: ``bag = anchor + rate · elapsed``,
    frozen while paused.

    Parameters
    ----------
    start_ns : int
        Bag time [ns] at the moment of construction.
    rate : float
        Bag seconds per wall second.
    paused : bool
        Start frozen.
    now_ns : callable
        The wall clock [ns]; ``time.monotonic_ns`` by default.
    """

    def __init__(self, start_ns: int, rate: float, paused: bool = False,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._rate = rate
        self._now = now_ns
        self._bag0 = start_ns
        self._wall0 = now_ns()
        self.paused = paused

    def bag_ns(self) -> int:
        """The current bag time [ns]."""
        if self.paused:
            return self._bag0
        return self._bag0 + round((self._now() - self._wall0) * self._rate)

    def wait_s(self, bag_ns: int) -> float:
        """Wall seconds until bag time reaches ``bag_ns`` (``inf`` while paused)."""
        if self.paused:
            return float('inf')
        return max(0.0, (bag_ns - self.bag_ns()) / self._rate / _NS_PER_S)

    def set(self, bag_ns: int) -> None:
        """Jump to ``bag_ns`` (a step, a loop back to the start)."""
        self._bag0, self._wall0 = bag_ns, self._now()

    def pause(self) -> None:
        if not self.paused:
            self.set(self.bag_ns())
            self.paused = True

    def resume(self) -> None:
        if self.paused:
            self.paused = False
            self.set(self._bag0)


class Player:
    """Play ``options.bag`` through ``node``; :attr:`done` turns true at the end (no loop).

    Raises
    ------
    BagError
        The bag cannot be opened, or none of its (selected) topics can be published.
    ParameterError
        ``start_offset`` is past the end of the bag.
    """

    def __init__(self, node: Node, options: PlayOptions) -> None:
        self._node = node
        self._options = options
        self._bag = Bag(options.bag)
        self._start_ns = self._bag.start_ns + round(options.start_offset * _NS_PER_S)
        if self._start_ns > self._bag.end_ns:
            duration_s = (self._bag.end_ns - self._bag.start_ns) / _NS_PER_S
            self._bag.close()
            raise ParameterError(f'start_offset = {options.start_offset:g} s is past the end of '
                                 f'{self._bag.path}, which lasts {duration_s:.9g} s')
        self._publishers = self._create_publishers(parse_remaps(options.remap))
        # Frozen while waiting for subscribers, so playback starts at the bag's start after it.
        self._clock = PlaybackClock(self._start_ns, options.rate,
                                    options.start_paused or options.wait_for_subscribers_s > 0)
        self._cv = threading.Condition()
        self._step_request = False
        self._step_result: bool | None = None
        self._stopping = False
        self.done = False
        self.played = 0
        self.error: BagError | None = None
        if options.clock_hz:
            self._clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=1))
            node.create_timer(1.0 / options.clock_hz, self._publish_clock)
        for name, handler in (('pause', self._pause), ('resume', self._resume),
                              ('toggle_paused', self._toggle), ('play_next', self._play_next)):
            node.create_service(Trigger, f'~/{name}', handler)
        self._thread = threading.Thread(target=self._run, name='bag_player', daemon=True)
        self._thread.start()

    @property
    def topics(self) -> list[str]:
        """The bag topics being played."""
        return list(self._publishers)

    def _create_publishers(self, remaps: dict[str, str]) -> dict:
        """Publishers by bag topic name; names compare as absolute (``AAA`` is ``/AAA``)."""
        log = self._node.get_logger()
        by_name = {absolute(name): topic for name, topic in self._bag.topics.items()}
        excluded = {absolute(name) for name in self._options.exclude_topics}
        for name in sorted(excluded - set(by_name)):
            log.warning(f'{self._bag.path} has no topic {name} to exclude')
        wanted = [n for n in self._options.topics or list(by_name) if absolute(n) not in excluded]
        publishers = {}
        for name in wanted:
            topic = by_name.get(name)
            if topic is None:
                log.warning(f'{self._bag.path} has no topic {name}')
                continue
            if name == '/clock' and self._options.clock_hz:
                log.info('not replaying the recorded /clock: the player publishes /clock')
                continue
            try:
                msg_class = message_class(topic.msgtype)
            except UnknownTypeError as err:
                log.warning(f'{self._bag.path}: not playing {name}: {err}')
                continue
            qos, agreed = offer_for_recorded(topic.offered_qos)
            if not agreed:
                log.warning(f'{name}: the recorded publishers offered different QoS; '
                            'publishing with the default (reliable, volatile)')
            publishers[topic.name] = self._node.create_publisher(
                msg_class, remaps.get(name, name), qos)
        if not publishers:
            raise BagError(f'{self._bag.path}: nothing to play (no topic whose type is installed '
                           f'among {", ".join(wanted) or "no topics"})')
        return publishers

    def _publish_clock(self) -> None:
        with self._cv:
            bag_ns = self._clock.bag_ns()
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, _NS_PER_S)
        self._clock_pub.publish(msg)

    def _messages(self) -> Iterator[tuple[str, int, bytes]]:
        while True:
            # No offset: every message, also any before the bag's recorded start time.
            yield from self._bag.messages(list(self._publishers),
                                          self._start_ns if self._options.start_offset else None)
            if not self._options.loop:
                return
            with self._cv:
                self._clock.set(self._start_ns)

    def _wait_until_due(self, time_ns: int) -> bool:
        """Block until ``time_ns`` is due or a step is requested; ``False`` when stopping."""
        with self._cv:
            while not self._stopping:
                if self._step_request:
                    self._clock.set(time_ns)
                    return True
                wait = self._clock.wait_s(time_ns)
                if wait <= 0.0:
                    return True
                self._cv.wait(min(wait, _MAX_WAIT_S))
            return False

    def _wait_for_subscribers(self) -> None:
        """Hold playback until every played topic has a subscriber, or the wait is over."""
        deadline = time.monotonic() + self._options.wait_for_subscribers_s
        while not self._stopping and time.monotonic() < deadline:
            alone = [t for t, p in self._publishers.items() if p.get_subscription_count() == 0]
            if not alone:
                # A subscriber matches us a few ms after we match it (qos.MATCH_SETTLE_S).
                time.sleep(MATCH_SETTLE_S)
                break
            time.sleep(SUBSCRIBER_POLL_S)
        else:
            if not self._stopping:
                self._node.get_logger().warning(
                    'playing although no subscriber after '
                    f'{self._options.wait_for_subscribers_s:g} s: ' + ', '.join(alone))
        if not self._options.start_paused:
            with self._cv:
                self._clock.resume()
                self._cv.notify_all()

    def _run(self) -> None:
        last_ns = self._start_ns
        if self._options.wait_for_subscribers_s > 0:
            self._wait_for_subscribers()
        try:
            for topic, time_ns, data in self._messages():
                if not self._wait_until_due(time_ns):
                    return
                self._publishers[topic].publish(bytes(data))
                self.played += 1
                last_ns = time_ns
                with self._cv:
                    if self._step_request:
                        self._step_request, self._step_result = False, True
                        self._cv.notify_all()
        except BagError as err:
            self.error = err
        with self._cv:
            self._clock.pause()
            self._clock.set(last_ns)  # bag time stays at the last message
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for publisher in self._publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))
        with self._cv:
            if self._step_request:
                self._step_request, self._step_result = False, False
                self._cv.notify_all()
        self.done = True

    def _control(self, response: Trigger.Response, change: Callable[[], None]) -> Trigger.Response:
        with self._cv:
            change()
            self._cv.notify_all()
            response.success = True
            response.message = 'paused' if self._clock.paused else 'playing'
        return response

    def _pause(self, request, response):
        return self._control(response, self._clock.pause)

    def _resume(self, request, response):
        return self._control(response, self._clock.resume)

    def _toggle(self, request, response):
        return self._control(response, self._clock.resume if self._clock.paused
                             else self._clock.pause)

    def _play_next(self, request, response):
        with self._cv:
            if not self._clock.paused or self.done:
                response.success = False
                response.message = 'play_next needs paused playback' if not self.done \
                    else 'playback has ended'
                return response
            self._step_request, self._step_result = True, None
            self._cv.notify_all()
            self._cv.wait_for(lambda: self._step_result is not None, timeout=1.0)
            response.success = bool(self._step_result)
            response.message = 'published the next message' if response.success \
                else 'no message left'
        return response

    def stop(self) -> None:
        """Stop playing and close the bag (raises the ``BagError`` that ended playback, if any)."""
        with self._cv:
            self._stopping = True
            self._cv.notify_all()
        self._thread.join()
        self._bag.close()
        if self.error is not None:
            raise self.error
