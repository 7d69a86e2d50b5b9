"""What the tracker reports with every sample, and the state it is in.

Modelled on the statuses the tracker interfaces report (Leica emScon/LMF, FARO, API): every
sample carries one :class:`SampleStatus`, the instrument one :class:`TrackerState`.

Sample status, by precedence (the first that applies):

1. ``TRIGGER_TIME_VIOLATION``: the trigger came sooner than ``min_trigger_interval_s`` after the
   last sample taken; the tracker takes no measurement at it.
2. ``NO_TARGET``: the beam is broken: no return on the PSD (blocked, lock lost), the SMR out of
   range, or the beam outside its acceptance angle.
3. ``SPEED_EXCEEDED``: the SMR moves faster (or accelerates harder) across the beam than the
   tracking loop follows; lock is lost, which breaks the beam for the distance meter.
4. ``NO_DISTANCE``: the beam is on the SMR but the distance is not valid yet (IFM waiting to be
   homed, ADM acquiring, homing in progress; ``distance_modes``).
5. ``SPEED_WARNING``: near a tracking limit (valid reading, reduced confidence), or the PSD
   spot more than ``spot_warning_offset_m`` off centre: the loop lags the SMR, and the angle
   correction from the spot leaves the PSD's linear zone.
6. ``ALL_OK``.

Only ``ALL_OK`` samples are good measurements (published on ``/tracker/spherical``).

Tracker state: ``WARMING_UP`` for ``warm_up_s`` after start; then ``BUSY`` while a distance
procedure runs (ADM acquisition, homing), ``NOT_READY`` while the beam is broken or the distance
is lost, ``READY`` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.distance_modes import DistancePhase
from trackerpose_ros.core.params import param, validate


class SampleStatus(IntEnum):
    """Quality of one tracker sample (the code is the integer value)."""

    ALL_OK = 0
    SPEED_WARNING = 1
    SPEED_EXCEEDED = 2
    NO_TARGET = 3
    NO_DISTANCE = 4
    TRIGGER_TIME_VIOLATION = 5


class TrackerState(IntEnum):
    """State of the instrument."""

    WARMING_UP = 0
    READY = 1
    BUSY = 2
    NOT_READY = 3


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class TrackerStatusParams:
    """Status reporting of the tracker (YAML prefix ``status.`` of ``tracker_head``)."""

    # 0: the emulated tracker starts warm (a cold head reports WARMING_UP for this long).
    warm_up_s: float = param(0.0, 'time after start the tracker reports WARMING_UP', 's',
                             low=0.0, high=1e5)
    # Tracker output rate 1000 points/s (FARO Vantage certificate, DESIGN.md table).
    min_trigger_interval_s: float = param(1e-3, 'shortest interval between two samples the '
                                          'tracker takes; a sooner trigger is a trigger-time '
                                          'violation', 's', low=0.0, high=10.0)

    # The PSD's pin-cushion error grows as r³ (0.8 % at 8 mm, core.psd): 1 µm at a 2 mm spot
    # offset, 0.5 µm across the beam at the SMR, below the angle noise (2.4 µm at 1 m); at 7-10
    # mm it is 43-125 µm: a realtime run that lost the loop put out ALL_OK points 42-86 µm wrong.
    spot_warning_offset_m: float = param(2e-3, 'PSD spot offset from centre above which a '
                                         'sample is a SPEED_WARNING (not a good point)', 'm',
                                         low=0.0, high=0.1)

    def __post_init__(self) -> None:
        validate(self)


def sample_status(trigger_ok: bool, target_seen: bool, speed_exceeded: bool,
                  speed_warning: bool, distance_valid: bool) -> SampleStatus:
    """The status of one sample (precedence as in the module docstring).

    Parameters
    ----------
    trigger_ok : bool
        The trigger respected the minimum interval.
    target_seen : bool
        The PSD sees the return and the SMR is in range and facing the beam.
    speed_exceeded, speed_warning : bool
        The SMR's lateral motion is beyond / near a tracking limit.
    distance_valid : bool
        The distance meter has a valid reading.
    """
    if not trigger_ok:
        return SampleStatus.TRIGGER_TIME_VIOLATION
    if not target_seen:
        return SampleStatus.NO_TARGET
    if speed_exceeded:
        return SampleStatus.SPEED_EXCEEDED
    if not distance_valid:
        return SampleStatus.NO_DISTANCE
    if speed_warning:
        return SampleStatus.SPEED_WARNING
    return SampleStatus.ALL_OK


def tracker_state(tau_s: float, warm_up_s: float, beam_on_target: bool,
                  phase: DistancePhase) -> TrackerState:
    """The tracker's state at scenario time ``tau_s``.

    ``beam_on_target`` means the beam is locked on the SMR (no break of any kind); ``phase`` is
    the distance meter's.
    """
    if tau_s < warm_up_s:
        return TrackerState.WARMING_UP
    if phase in (DistancePhase.ACQUIRING, DistancePhase.HOMING):
        return TrackerState.BUSY
    if not beam_on_target or phase == DistancePhase.LOST:
        return TrackerState.NOT_READY
    return TrackerState.READY
