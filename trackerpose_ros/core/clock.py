"""The rig's hardware trigger clock: trigger instants on an exact integer-nanosecond grid.

Every sample of the rig is taken at a trigger instant ``t_k = t0 + k / rate_hz`` (CONTRACT.md,
"Time"). Instants are kept as integer nanoseconds so that stamps compare exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.params import param, validate

NS_PER_S = 1_000_000_000


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class RigTiming:
    """Parameters shared by every node of the rig (the ``/**`` section of ``config/rig.yaml``)."""

    seed: int = param(42, 'master seed of every random source of the rig', low=0, high=2**31 - 1)
    trigger_rate_hz: float = param(1000.0, 'hardware trigger rate', 'Hz', low=1.0, high=20000.0)
    start_time_s: float = param(1.0, 'rig time t0 of trigger 0 (scenario time 0)', 's',
                                low=0.0, high=1e9)

    def __post_init__(self) -> None:
        validate(self)


class TriggerClock:
    """Maps trigger indices to rig instants and back.

    Parameters
    ----------
    timing : RigTiming
        Rate and start time.
    """

    def __init__(self, timing: RigTiming) -> None:
        self.timing = timing
        self._t0_ns = round(Fraction(timing.start_time_s) * NS_PER_S)
        self._period_ns = Fraction(NS_PER_S) / Fraction(timing.trigger_rate_hz)
        # A whole number of nanoseconds (every rate dividing 1 GHz): integer arithmetic gives
        # the same values as the Fraction and is ~20x faster (the rig calls this per trigger).
        whole = self._period_ns.denominator == 1
        self._period_int_ns = int(self._period_ns) if whole else None

    @property
    def t0_ns(self) -> int:
        """Rig time of trigger 0 [ns]."""
        return self._t0_ns

    def stamp_ns(self, k: int) -> int:
        """Rig time of trigger ``k`` [ns], exact on the integer grid."""
        if self._period_int_ns is not None:
            return self._t0_ns + k * self._period_int_ns
        return self._t0_ns + round(k * self._period_ns)

    def scenario_time_s(self, k: int) -> float:
        """Scenario time of trigger ``k`` [s] (0 at trigger 0)."""
        if self._period_int_ns is not None:
            return float(k * self._period_int_ns) / NS_PER_S
        return float(k * self._period_ns) / NS_PER_S

    def index_of(self, stamp_ns: int) -> int | None:
        """Trigger index of a stamp, or ``None`` if the stamp is not on the trigger grid."""
        if self._period_int_ns is not None:
            k, rest = divmod(stamp_ns - self._t0_ns, self._period_int_ns)
            return k if k >= 0 and rest == 0 else None
        k = round((stamp_ns - self._t0_ns) / self._period_ns)
        return k if k >= 0 and self.stamp_ns(k) == stamp_ns else None

    def index_of_time(self, tau_s: float) -> int | None:
        """Trigger index whose scenario time is exactly ``tau_s``, or ``None`` off the grid."""
        k = round(tau_s * self.timing.trigger_rate_hz)
        return k if k >= 0 and self.scenario_time_s(k) == tau_s else None

    def decimation(self, sensor_rate_hz: float) -> int:
        """Triggers per sample of a sensor at ``sensor_rate_hz``; must divide the trigger rate."""
        ratio = Fraction(self.timing.trigger_rate_hz) / Fraction(sensor_rate_hz)
        if ratio.denominator != 1 or ratio < 1:
            raise ValueError(f'sensor rate {sensor_rate_hz:g} Hz must divide the trigger rate '
                             f'{self.timing.trigger_rate_hz:g} Hz')
        return int(ratio)


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class TriggerClockParams:
    """How the trigger clock paces the rig (node ``trigger_clock``)."""

    mode: str = param('realtime', 'realtime: paced by the wall clock; lockstep: trigger k+1 after '
                      'the loop outputs of trigger k', choices=('realtime', 'lockstep'))
    real_time_factor: float = param(1.0, 'rig seconds per wall second (realtime mode)', '',
                                    low=0.001, high=100.0)
    clock_rate_hz: float = param(100.0, 'rate of /clock messages', 'Hz', low=1.0, high=20000.0)
    duration_s: float = param(0.0, 'rig time after which the clock stops and exits (0 = run '
                              'until stopped)', 's', low=0.0, high=1e7)
    wait_for_subscribers: int = param(0, '/rig/trigger subscribers to wait for before trigger 0',
                                      low=0, high=1000)
    lockstep_wait_topics: tuple = param((), 'topics whose message stamped t_k must arrive before '
                                        'trigger k+1 (lockstep mode)', element=str)
    # A consumer that reads an output at least two triggers old (mirror_controller: /fusion/odom)
    # lets it overlap the next trigger without changing what any node computes.
    lockstep_pipelined_topics: tuple = param((), 'of lockstep_wait_topics, those whose output of '
                                             't_k need only arrive before trigger '
                                             'k+1+lockstep_pipeline_triggers', element=str)
    # ekf_fusion waits for delayed sensors (core.fusion_history): its estimate of t_k can only
    # come once the samples of t_k, published D triggers later, are in.
    lockstep_pipeline_triggers: int = param(1, 'triggers a pipelined output may lag behind: '
                                            'its output of t_k must arrive before trigger '
                                            'k+1+this', low=1, high=100000)
    # Paced lockstep: deterministic and lossless, yet never ahead of the wall clock (for live
    # views, or nodes of the user's that run on wall-clock timers); where the graph is slower
    # than the pace, it is plain lockstep.
    lockstep_max_real_time_factor: float = param(
        0.0, 'lockstep mode: trigger k not before wall time k / (rate x this) after trigger 0 '
        '(0 = as fast as the graph answers)', '', low=0.0, high=100.0)
    lockstep_timeout_s: float = param(2.0, 'wall time to wait for the lockstep outputs of one '
                                      'trigger before going on (counted as a stall)', 's',
                                      low=0.001, high=3600.0)
    start_timeout_s: float = param(30.0, 'wall time to wait for subscribers and lockstep '
                                   'publishers before giving up', 's', low=0.1, high=3600.0)

    def __post_init__(self) -> None:
        validate(self)
        if any(not isinstance(t, str) or not t.startswith('/') for t in self.lockstep_wait_topics):
            raise ValueError('lockstep_wait_topics must be absolute topic names, got '
                             f'{list(self.lockstep_wait_topics)}')
        extra = sorted(set(self.lockstep_pipelined_topics) - set(self.lockstep_wait_topics))
        if extra:
            raise ValueError(f'lockstep_pipelined_topics {extra} are not lockstep_wait_topics')


class LockstepBarrier:
    """Records which loop outputs have arrived per trigger stamp.

    Trigger k+1 may go out once every *direct* topic has its output for ``t_k`` and every
    *pipelined* one for ``t_{k-L}`` (:meth:`complete`; ``L`` is
    ``TriggerClockParams.lockstep_pipeline_triggers``): a pipelined output overlaps the next
    ``L`` triggers. Only outputs of triggers already issued count (:meth:`issue`): a node cannot
    answer a trigger it has not had, so a later stamp is junk, rejected rather than kept (it
    would stay in memory forever, as entries are dropped only once their trigger completes).

    Parameters
    ----------
    topics : sequence of str
        The outputs that close the loop for one trigger.
    pipelined : sequence of str
        Those of ``topics`` due ``L`` triggers later.
    """

    def __init__(self, topics: tuple[str, ...], pipelined: tuple[str, ...] = ()) -> None:
        self.topics = frozenset(topics)
        self.pipelined = frozenset(pipelined) & self.topics
        self.direct = self.topics - self.pipelined
        self._arrived: dict[int, set[str]] = {}
        self._issued_ns: int | None = None

    def issue(self, stamp_ns: int) -> None:
        """The trigger stamped ``stamp_ns`` goes out now (call before publishing it)."""
        self._issued_ns = stamp_ns

    def arrive(self, topic: str, stamp_ns: int) -> bool:
        """Note that ``topic`` published its output for the trigger at ``stamp_ns``; False (and
        nothing kept) for a stamp after the last issued trigger."""
        if self._issued_ns is None or stamp_ns > self._issued_ns:
            return False
        if topic in self.topics:
            self._arrived.setdefault(stamp_ns, set()).add(topic)
        return True

    def missing(self, stamp_ns: int | None, previous_ns: int | None = None) -> set[str]:
        """Direct topics without an output for ``stamp_ns``, pipelined ones without one for
        ``previous_ns`` (``None``: not due)."""
        out: set[str] = set()
        if stamp_ns is not None:
            out |= self.direct - self._arrived.get(stamp_ns, set())
        if previous_ns is not None:
            out |= self.pipelined - self._arrived.get(previous_ns, set())
        return out

    def complete(self, stamp_ns: int | None, previous_ns: int | None = None) -> bool:
        """True once nothing is :meth:`missing`; the entries that are no longer needed (up to
        ``stamp_ns``, or ``previous_ns`` with pipelined topics) are dropped."""
        done = not self.missing(stamp_ns, previous_ns)
        newest = previous_ns if self.pipelined else stamp_ns
        if done and newest is not None:
            for old in [s for s in self._arrived if s <= newest]:
                del self._arrived[old]
        return done

    @property
    def pending(self) -> int:
        """Trigger stamps with some outputs kept."""
        return len(self._arrived)
