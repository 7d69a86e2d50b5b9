"""The scenario at trigger instants, evaluated for aligned blocks of triggers at once.

Robot motion and air depend on scenario time alone, so at the trigger instants they can be
evaluated vectorised, :data:`BLOCK_TRIGGERS` triggers at a time, instead of once per sample
(``RobotMotion.sample`` alone costs ~100 µs; a block costs ~10 µs per trigger). Blocks are
aligned (block ``b`` holds triggers ``b·B … (b+1)·B − 1``), so every user of a trigger instant
(a node, several nodes composed in one process, the offline runner) gets the value from the same
vectorised evaluation: identical to the last bit. :func:`trigger_block` is memoised, so nodes
composed in one process evaluate each block once.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from trackerpose_ros.core.clock import RigTiming, TriggerClock
from trackerpose_ros.core.environment import AirState, EnvironmentParams, air_state
from trackerpose_ros.core.kinematics import RobotParams
from trackerpose_ros.core.robot_motion import MotionSample, MotionSamples, motion_samples
from trackerpose_ros.core.trajectory import TrajectoryParams

# 0.25 s at 1 kHz: ~3 ms per block, so a node's per-block pause stays well inside the loop's
# latency budget, and the per-call overhead of numpy is spread over 250 instants.
BLOCK_TRIGGERS = 250


class TriggerBlock(NamedTuple):
    """Triggers ``first … first + BLOCK_TRIGGERS − 1``: their scenario times, motion and air."""

    first: int
    tau_s: np.ndarray
    motion: MotionSamples
    air: AirState


@lru_cache(maxsize=8)
def trigger_block(robot: RobotParams, trajectory: TrajectoryParams,
                  environment: EnvironmentParams, timing: RigTiming, block: int) -> TriggerBlock:
    """Block ``block`` of the trigger grid, evaluated at once (memoised)."""
    clock = TriggerClock(timing)
    first = block * BLOCK_TRIGGERS
    tau = np.array([clock.scenario_time_s(k) for k in range(first, first + BLOCK_TRIGGERS)])
    return TriggerBlock(first, tau, motion_samples(robot, trajectory, tau),
                        air_state(environment, tau))


class TriggerTable:
    """Looks up trigger instants in the blocks (keeps the current block)."""

    def __init__(self, robot: RobotParams, trajectory: TrajectoryParams,
                 environment: EnvironmentParams, timing: RigTiming) -> None:
        self._key = (robot, trajectory, environment, timing)
        self.clock = TriggerClock(timing)
        self._block: TriggerBlock | None = None
        # Where blocks come from by index: None evaluates them here (memoised); the offline
        # runner's scenario feed (sim/scenario_feed.py) hands in the ones a worker evaluated.
        self.source: Callable[[int], TriggerBlock] | None = None

    def index(self, tau_s: float) -> int | None:
        """The trigger whose scenario time is exactly ``tau_s``, or ``None`` off the grid."""
        return self.clock.index_of_time(tau_s)

    def block(self, k: int) -> TriggerBlock:
        """The block holding trigger ``k``."""
        block = self._block
        if block is None or not block.first <= k < block.first + BLOCK_TRIGGERS:
            index = k // BLOCK_TRIGGERS
            block = self._block = trigger_block(*self._key, index) if self.source is None \
                else self.source(index)
        return block

    def motion(self, k: int) -> MotionSample:
        """The true robot state at trigger ``k``."""
        block = self.block(k)
        return block.motion.at(k - block.first)

    def smr_position(self, k: int) -> np.ndarray:
        """The true SMR centre in ``tracker`` [m] at trigger ``k`` (a view; no full sample)."""
        block = self.block(k)
        return block.motion.p_smr_m[k - block.first]

    def air(self, k: int) -> AirState:
        """The true air and light at trigger ``k`` (floats, as ``air_state`` of one instant)."""
        block = self.block(k)
        i = k - block.first
        return AirState(*(float(values[i]) for values in block.air))  # type: ignore[index]  # arrays
