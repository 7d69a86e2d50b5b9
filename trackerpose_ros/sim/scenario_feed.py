"""The offline runner's scenario side in a second process: trigger blocks and sensors.

What the rig computes from scenario time alone does not depend on the closed loop: the trigger
table's blocks (robot motion and air at 250 triggers, ``core.trigger_table``) and the IMU,
joint encoders and environment sensors with their transport (:class:`~trackerpose_ros.sim.rig.
SensorSide`). A :class:`ScenarioFeed` runs them in a worker process one block ahead of the loop
and hands the results over by block: the same blocks, the same generators and the same calls
as in-process, so the values are the same to the last bit (tested), while the loop (head, PSD,
centroid, controller) has the first core to itself.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import traceback
import weakref
from multiprocessing.connection import Connection
from typing import Any, NamedTuple

from mypy_extensions import mypyc_attr

from trackerpose_ros.core.clock import TriggerClock
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.trigger_table import BLOCK_TRIGGERS, TriggerBlock
from trackerpose_ros.sim.rig import RigParams, SensorSide


class FeedBlock(NamedTuple):
    """Block ``number`` of the trigger grid and the sensor arrivals at each of its triggers."""

    number: int
    trigger_block: TriggerBlock
    arrivals: list[list[tuple[str, int, Any]]]


def serve(connection: Connection, params: RigParams) -> None:
    """The worker: evaluate the blocks asked for (in order, from 0) until ``None`` comes."""
    scenario = Scenario(params.scenario)
    sensors = SensorSide(params, scenario, TriggerClock(params.scenario.timing))
    expected = 0
    while True:
        try:
            index = connection.recv()
        except EOFError:
            return  # the rig's process ended
        if index is None:
            return
        try:
            if index != expected:
                raise RuntimeError(f'block {index} asked for, {expected} due (the sensors '
                                   'run in trigger order)')
            first = index * BLOCK_TRIGGERS
            block = scenario.table.block(first)
            arrivals = [sensors.arrivals(k) for k in range(first, first + BLOCK_TRIGGERS)]
            connection.send(FeedBlock(index, block, arrivals))
            expected += 1
        except Exception:  # reported to the rig, which raises it
            connection.send(traceback.format_exc())
            return


@mypyc_attr(native_class=False)  # a Python class: weakref.finalize ends the worker
class ScenarioFeed:
    """A worker process evaluating the scenario side of a rig one block ahead of it.

    Parameters
    ----------
    params : RigParams
        The rig's parameters (the worker builds its own scenario and sensors from them).
    """

    def __init__(self, params: RigParams) -> None:
        context = multiprocessing.get_context('fork')
        self._connection, child = context.Pipe()
        self._process = context.Process(target=serve, args=(child, params), daemon=True,
                                        name='trackerpose-scenario-feed')
        self._process.start()
        child.close()
        self._blocks: dict[int, FeedBlock] = {}
        self._asked = -1
        self._finalizer = weakref.finalize(self, _stop, self._connection, self._process)
        self._ask(0)

    def _ask(self, index: int) -> None:
        while self._asked < index:
            self._asked += 1
            self._connection.send(self._asked)

    def _block(self, index: int) -> FeedBlock:
        block = self._blocks.get(index)
        if block is None:
            self._ask(index)
            while index not in self._blocks:
                if not self._connection.poll(60.0):
                    raise RuntimeError('the scenario feed worker gave no block for 60 s')
                reply = self._connection.recv()
                if isinstance(reply, str):
                    raise RuntimeError(f'the scenario feed worker failed:\n{reply}')
                self._blocks[reply.number] = reply
            block = self._blocks[index]
            for old in [i for i in self._blocks if i < index]:
                del self._blocks[old]
            self._ask(index + 1)  # the next one is evaluated while the loop runs this one
        return block

    def trigger_block(self, index: int) -> TriggerBlock:
        """Block ``index`` of the trigger table (``TriggerTable.source``)."""
        return self._block(index).trigger_block

    def arrivals(self, k: int) -> list[tuple[str, int, Any]]:
        """The sensor samples arriving at trigger ``k`` (as ``SensorSide.arrivals``)."""
        return self._block(k // BLOCK_TRIGGERS).arrivals[k % BLOCK_TRIGGERS]

    def close(self) -> None:
        """Stop the worker (also when the feed is collected or the process exits)."""
        self._finalizer()


def _stop(connection: Connection, process: multiprocessing.process.BaseProcess) -> None:
    with contextlib.suppress(OSError):  # the worker ended already
        connection.send(None)
    process.join(timeout=5.0)
    if process.is_alive():
        process.terminate()
        process.join()
    connection.close()
