"""Emulated transport delay of a sensor link, counted in triggers.

A sample taken at trigger ``k`` is released at trigger ``k + delay_samples``; it keeps its
hardware stamp ``t_k`` unless the link is unsynchronised (then it is stamped at release).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate


class DelayLine:
    """FIFO that releases each sample ``delay_samples`` triggers after it was taken.

    Parameters
    ----------
    delay_samples : int
        Delay in triggers (0 = released at the trigger it was taken).
    """

    def __init__(self, delay_samples: int) -> None:
        if delay_samples < 0:
            raise ValueError(f'delay_samples must be >= 0, got {delay_samples}')
        self.delay_samples = int(delay_samples)
        self._queue: deque[tuple[int, Any]] = deque()

    def push(self, trigger_index: int, sample: Any) -> None:
        """Enter a sample taken at ``trigger_index``."""
        self._queue.append((int(trigger_index), sample))

    def release(self, trigger_index: int) -> list[tuple[int, Any]]:
        """Samples due at ``trigger_index``, as ``(taken_at_index, sample)`` in taking order."""
        due = []
        while self._queue and self._queue[0][0] + self.delay_samples <= trigger_index:
            due.append(self._queue.popleft())
        return due

    def __len__(self) -> int:
        return len(self._queue)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class LinkParams:
    """The sensor's link to the rest of the rig (every sensor node)."""

    transport_delay_samples: int = param(0, 'emulated transport delay, in samples of this sensor',
                                         low=0, high=100000)
    hardware_sync: bool = param(True, 'stamp with the trigger instant of the sample (true) or '
                                'with the rig time at publication (false, unsynchronised)')

    def __post_init__(self) -> None:
        validate(self)

    def stamp_lag_triggers(self, decimation: int) -> int:
        """Triggers from a sample's stamp to its arrival, for a sensor sampling every
        ``decimation`` triggers: the transport delay if hardware-stamped, else 0 (stamped at
        publication)."""
        return self.transport_delay_samples * decimation if self.hardware_sync else 0


class SensorSchedule:
    """When a sensor samples and when its samples arrive, counted in triggers.

    The sensor samples on every ``decimation``-th trigger; a sample taken at trigger ``k`` arrives
    at trigger ``k + transport_delay_samples × decimation``, stamped with the index of the trigger
    it was taken at (``hardware_sync``) or of the trigger it arrives at (unsynchronised).

    Parameters
    ----------
    link : LinkParams
        Delay and stamping.
    decimation : int
        Triggers per sample.
    """

    def __init__(self, link: LinkParams, decimation: int) -> None:
        self.link = link
        self.decimation = int(decimation)
        self._delay = DelayLine(link.transport_delay_samples * self.decimation)

    def on_trigger(self, k: int, take: Callable[[int], Any]) -> list[tuple[int, Any]]:
        """Take the sample of trigger ``k`` if due; return ``(stamp_index, sample)`` arrivals."""
        if k % self.decimation == 0:
            self._delay.push(k, take(k))
        elif not self._delay:
            return []  # nothing taken, nothing in flight: the common trigger of a slow sensor
        return [(taken if self.link.hardware_sync else k, sample)
                for taken, sample in self._delay.release(k)]
