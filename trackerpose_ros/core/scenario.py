"""The deterministic scenario every block evaluates at a trigger instant.

Robot trajectory (true kinematics), air and light, and beam occlusion are functions of scenario
time ``tau_s`` alone, so a sensor can evaluate them at its own trigger instead of subscribing to
a 1 kHz truth stream (DESIGN.md §1, budget), and the offline runner gets the same values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mypy_extensions import mypyc_attr

from trackerpose_ros.core.clock import RigTiming
from trackerpose_ros.core.environment import AirState, EnvironmentParams, air_state
from trackerpose_ros.core.error_models import ErrorParams, SystematicErrors
from trackerpose_ros.core.kinematics import RobotParams, smr_position_tracker
from trackerpose_ros.core.obstacles import ObstacleParams, beam_blocked_by_obstacles
from trackerpose_ros.core.occlusion import OcclusionParams, beam_blocked
from trackerpose_ros.core.randomness import block_rng
from trackerpose_ros.core.robot_motion import MotionSample, RobotMotion
from trackerpose_ros.core.trajectory import TrajectoryParams, joint_trajectory
from trackerpose_ros.core.trigger_table import TriggerTable


@mypyc_attr(native_class=False)  # a Python class: validate() names bad values
@dataclass(frozen=True)
class ScenarioParams:
    """The shared parameter groups (``/**`` section of the rig config)."""

    timing: RigTiming = RigTiming()
    robot: RobotParams = RobotParams()
    trajectory: TrajectoryParams = TrajectoryParams()
    environment: EnvironmentParams = EnvironmentParams()
    occlusion: OcclusionParams = OcclusionParams()
    errors: ErrorParams = ErrorParams()
    obstacles: ObstacleParams = ObstacleParams()


class Scenario:
    """Evaluates the scenario at scenario time ``tau_s`` [s]."""

    def __init__(self, params: ScenarioParams) -> None:
        self.params = params
        self.motion = RobotMotion(params.robot, params.trajectory)
        # The systematic errors of this trial (the sphere deviation is drawn once, here).
        self.errors = SystematicErrors(params.errors, block_rng(params.timing.seed,
                                                                'target_sphere'))
        # Trigger instants come from blocks evaluated at once (core.trigger_table).
        self.table = TriggerTable(params.robot, params.trajectory, params.environment,
                                  params.timing)
        # Several devices evaluate the same trigger instant: remember the last one of each.
        self._robot_at: tuple[float, MotionSample] | None = None
        self._air_at: tuple[float, AirState] | None = None
        self._smr_at: tuple[float, np.ndarray] | None = None

    def trajectory_motion(self, tau_s: float) -> MotionSample:
        """The robot on its trajectory at ``tau_s`` (what :meth:`robot` gives unless a subclass
        holds it elsewhere); from the trigger table at trigger instants."""
        k = self.table.index(tau_s)
        return self.motion.sample(tau_s) if k is None else self.table.motion(k)

    def robot(self, tau_s: float) -> MotionSample:
        if self._robot_at is None or self._robot_at[0] != tau_s:
            self._robot_at = (tau_s, self.trajectory_motion(tau_s))
        return self._robot_at[1]

    def smr_position(self, tau_s: float) -> np.ndarray:
        """True SMR centre in ``tracker`` [m]; cheaper than :meth:`robot` when only it is needed."""
        if self._robot_at is not None and self._robot_at[0] == tau_s:
            return self._robot_at[1].p_smr_m
        if self._smr_at is None or self._smr_at[0] != tau_s:
            k = self.table.index(tau_s)
            if k is not None:
                self._smr_at = (tau_s, self.table.smr_position(k))
            else:
                q_rad, _, _ = joint_trajectory(self.params.trajectory, tau_s)
                self._smr_at = (tau_s, smr_position_tracker(self.params.robot, q_rad, true=True))
        return self._smr_at[1]

    def air(self, tau_s: float) -> AirState:
        if self._air_at is None or self._air_at[0] != tau_s:
            k = self.table.index(tau_s)
            self._air_at = (tau_s, air_state(self.params.environment, tau_s) if k is None
                            else self.table.air(k))
        return self._air_at[1]

    def instrument_target_m(self, tau_s: float) -> np.ndarray:
        """The point the tracker measures, in its instrument frame (the SMR centre without
        errors; see ``error_models``)."""
        return self.errors.instrument_target_m(self.smr_position(tau_s), tau_s)

    def beam_blocked(self, tau_s: float) -> bool:
        return (beam_blocked(self.params.occlusion, tau_s)
                or beam_blocked_by_obstacles(self.smr_position(tau_s), self.params.obstacles,
                                             tau_s))
