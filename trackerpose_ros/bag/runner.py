"""Run ``bag_recorder`` / ``bag_player`` like every rig node, plus bag errors and a finish step.

Like :func:`trackerpose_ros.nodes.runner.run_node`, with what a bag needs besides: a
:class:`~trackerpose_ros.bag.errors.BagError` (output exists, truncated input, full disk) is
logged and gives exit status 1 instead of a traceback; the node's ``finish(executor)``
(spinning out what is in flight, finishing the bag) runs after the main loop and can still fail
the run; and SIGINT/SIGTERM stop the spinning
without shutting the context down first (rclpy's own handlers would), so ``finish()`` still
logs through a valid node.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.middleware import use_rig_defaults
from trackerpose_ros.nodes.params import ParameterError
from trackerpose_ros.nodes.runner import EXIT_BAD_PARAMETER

EXIT_BAG_ERROR = 1


def run_bag_node(factory: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Build the node, spin until SIGINT/SIGTERM, shutdown or ``node.done``, then
    ``node.finish(executor)``; returns the exit status."""
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    use_rig_defaults()  # started by hand: localhost, the rig's DDS profile (if unset)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(name)
    node = executor = None
    code = 0
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except ParameterError as exc:
        logger.fatal(str(exc))
        code = EXIT_BAD_PARAMETER
    except BagError as exc:
        logger.fatal(str(exc))
        code = EXIT_BAG_ERROR
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            try:
                node.finish(executor)
            except BagError as exc:
                logger.error(str(exc))
                code = EXIT_BAG_ERROR
            node.destroy_node()
        rclpy.try_shutdown()
    return code
