"""The scenario of the calibration procedures: the robot parked, the SMR in a fixed nest.

A subclass of :class:`~trackerpose_ros.core.scenario.Scenario`, in a module of its own so that it
is compiled with it (``trackerpose_ros.compilation``: a compiled class takes no interpreted
subclasses).
"""

from __future__ import annotations

import numpy as np

from trackerpose_ros.core.environment import AirState
from trackerpose_ros.core.error_models import apparent_target_m
from trackerpose_ros.core.robot_motion import MotionSample
from trackerpose_ros.core.scenario import Scenario, ScenarioParams


class NestScenario(Scenario):
    """The scenario with the robot parked at its pose at τ = 0 and the SMR in a nest.

    Parameters
    ----------
    params : ScenarioParams
        The scenario (errors, air); the trajectory only sets where the robot is parked.
    nest_m : array_like (3,)
        Where the SMR sits.
    frame : str
        ``'tracker'`` or ``'instrument'`` (a nest on the tracker's base).
    """

    def __init__(self, params: ScenarioParams, nest_m: np.ndarray, frame: str = 'tracker') -> None:
        super().__init__(params)
        self._parked = super().robot(0.0)
        self.illuminance_lx: float | None = None
        self.move(nest_m, frame)

    def move(self, nest_m: np.ndarray, frame: str = 'tracker') -> None:
        """Put the SMR into the nest at ``nest_m`` (in ``frame``)."""
        if frame not in ('tracker', 'instrument'):
            raise ValueError(f'frame must be tracker or instrument, got {frame!r}')
        self.frame = frame
        self.nest_m = np.asarray(nest_m, dtype=float)
        rotation, translation = self.errors.instrument_pose(0.0)
        p_tracker = self.nest_m if frame == 'tracker' else rotation @ self.nest_m + translation
        self._sample = self._parked._replace(p_smr_m=p_tracker)

    def robot(self, tau_s: float) -> MotionSample:
        return self._sample

    def smr_position(self, tau_s: float) -> np.ndarray:
        return self._sample.p_smr_m

    def instrument_target_m(self, tau_s: float) -> np.ndarray:
        if self.frame == 'instrument':
            return apparent_target_m(self.nest_m, self.errors.sphere_deviation_m)
        return super().instrument_target_m(tau_s)

    def air(self, tau_s: float) -> AirState:
        air = super().air(tau_s)
        if self.illuminance_lx is None:
            return air
        return air._replace(illuminance_lx=float(self.illuminance_lx))
