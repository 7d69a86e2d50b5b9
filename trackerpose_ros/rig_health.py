"""What ``trackerpose rig`` says at the end of a run: the problems in its nodes' last
``/diagnostics`` (the rules of ``trackerpose report``, :mod:`trackerpose_ros.report.checks`) and
how often a lockstep trigger went on without its outputs.

A lockstep timeout means the trigger clock gave up waiting for an output: the run no longer
equals another run with the same seed, so the rig exits with :data:`EXIT_LOCKSTEP_TIMEOUTS`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from trackerpose_ros.graph import TRIGGER_CLOCK
from trackerpose_ros.report.checks import Checks

EXIT_LOCKSTEP_TIMEOUTS = 3
LOCKSTEP_TIMEOUTS = 'lockstep_timeouts'  # trigger_clock's counter


class HealthListener:
    """Keeps the last ``/diagnostics`` status of each of ``nodes`` (those this rig runs, not
    another host's), on a session's thread.

    Reliable, so a node's final status at its stop (``Diagnostics.close``) waits to reach it.
    """

    def __init__(self, session: Any, nodes: Iterable[str]) -> None:
        self.session = session
        self.checks = Checks()
        self._names = {f'/{name}' for name in nodes}
        self._subscription = None

    def start(self) -> None:
        self.session.call(self._start)

    def _start(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from trackerpose_ros.nodes.qos import STATUS_QOS

        self._subscription = self.session.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, STATUS_QOS)

    def _on_diagnostics(self, msg: Any) -> None:
        msg.status = [s for s in msg.status if s.name in self._names]
        self.checks.add_diagnostics(msg)

    def stop(self) -> None:
        self.session.call(self._stop)

    def _stop(self) -> None:
        if self._subscription is not None:
            self.session.node.destroy_subscription(self._subscription)
            self._subscription = None

    def problems(self) -> list[str]:
        """One line per problem, as the report's Problems section lists them."""
        return self.checks.problems()

    def lockstep_timeouts(self) -> int:
        """Lockstep triggers the trigger clock sent on without every output (0: none)."""
        status = self.checks.nodes.get(f'/{TRIGGER_CLOCK}')
        return 0 if status is None else status.counters.get(LOCKSTEP_TIMEOUTS, 0)
