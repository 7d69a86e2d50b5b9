"""The ``main()`` of every node: init, spin with the EventsExecutor, clean shutdown.

NOTES.md: ``EventsExecutor.spin()`` did not dispatch subscription callbacks in this rclpy build,
while a ``spin_once(timeout_sec=…)`` loop did, and the EventsExecutor cuts latency ~5× against
the SingleThreadedExecutor; so every node spins that way.

SIGINT and SIGTERM end the spin loop once the callback in progress has returned: rclpy's own
handlers raise ``KeyboardInterrupt`` wherever Python happens to be, and inside a callback (a busy
node) the executor logs that as a FATAL callback exception at every Ctrl-C.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from trackerpose_ros.middleware import use_rig_defaults
from trackerpose_ros.nodes.diagnostics import Diagnostics
from trackerpose_ros.nodes.overrides import undeclared_overrides
from trackerpose_ros.nodes.params import ParameterError

EXIT_BAD_PARAMETER = 2


class StopRequest:
    """Set by SIGINT/SIGTERM (installed by :meth:`install`); the spin loop checks it."""

    def __init__(self) -> None:
        self.requested = False

    def install(self) -> None:
        """Handle SIGINT and SIGTERM, also one this process inherited as ignored.

        A shell without job control (a script's ``node &``) starts background jobs with SIGINT
        ignored; rclpy's own handler stops a node on SIGINT regardless, so ``kill -INT`` must
        stop ours too (Python alone would leave it ignored).
        """
        for number in (signal.SIGINT, signal.SIGTERM):
            signal.signal(number, self._request)

    def _request(self, number: int, _frame: object) -> None:
        self.requested = True


# How often the spin loop looks at the stop conditions [s of wall time]. Looking after every
# event cost ~3.5 % of a busy node process's CPU (py-spy: rclpy.ok() and the nodes' done flags,
# ~3 µs per callback); the stop then waits for at most this, plus the callback in progress.
CHECK_PERIOD_S = 0.01
# How long a stopping process waits for its readers to acknowledge the nodes' final
# /diagnostics [s of wall time], all nodes at once: a loaded CI machine took > 0.2 s for one.
# Well inside the rig's 3 s grace between SIGINT and SIGKILL.
FINAL_STATUS_ACK_S = 1.0


def spin_until_done(executor: EventsExecutor, nodes: list[Node],
                    stop: StopRequest | None = None) -> None:
    """Spin until shutdown, a stop request, or until a node sets ``done = True`` (e.g. a
    finished trigger clock); the conditions are looked at every ``CHECK_PERIOD_S``."""
    clock = time.monotonic
    next_check = clock()
    while True:
        if clock() >= next_check:
            if not rclpy.ok() or (stop is not None and stop.requested) \
                    or any(getattr(n, 'done', False) for n in nodes):
                return
            next_check = clock() + CHECK_PERIOD_S
        try:
            executor.spin_once(timeout_sec=0.1)
        except RCLError:
            # SIGINT shut the context down while a queued callback was still publishing.
            if rclpy.ok():
                raise
            return


def run_nodes(factories: list[tuple[str, Callable[[], Node]]],
              args: list[str] | None = None) -> int:
    """Run nodes in this process on one EventsExecutor; return the exit code.

    Each node stays a separate rclpy Node (its own name, parameters and topics); composing them
    saves the inter-process hop (NOTES.md: ~3× lower median latency). Exit code 2 names a bad
    parameter; otherwise the first nonzero ``exit_code`` a node reports.
    """
    stop = StopRequest()
    stop.install()
    use_rig_defaults()  # a node started by hand: localhost, the rig's DDS profile (if unset)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    code = 0
    try:
        executor = EventsExecutor()
        for name, factory in factories:
            try:
                nodes.append(factory())
            except ParameterError as exc:
                rclpy.logging.get_logger(name).fatal(str(exc))
                return EXIT_BAD_PARAMETER
            executor.add_node(nodes[-1])
        unknown = undeclared_overrides(sys.argv if args is None else args, nodes)
        for problem in unknown:
            rclpy.logging.get_logger(nodes[0].get_name()).fatal(problem)
        if unknown:
            return EXIT_BAD_PARAMETER
        spin_until_done(executor, nodes, stop)
        code = next((c for c in (getattr(n, 'exit_code', 0) for n in nodes) if c), 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        published = []
        for node in nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            diagnostics = getattr(node, 'diagnostics', None)
            if isinstance(diagnostics, Diagnostics) and diagnostics.close():
                published.append(diagnostics)  # the run's last counters
        deadline = time.monotonic() + FINAL_STATUS_ACK_S
        for diagnostics in published:
            diagnostics.wait_acked(max(0.0, deadline - time.monotonic()))
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Run one node; return the process exit code (2 for a bad parameter)."""
    return run_nodes([(name, factory)], args)


def main_for(factory: Callable[[], Node], name: str) -> Callable[[list[str] | None], None]:
    """Build a console-script ``main(args=None)`` for a node factory."""
    def main(args: list[str] | None = None) -> None:
        sys.exit(run_node(factory, name, args))
    main.factory = factory  # for composition (trackerpose_ros.nodes.compose)
    return main
