"""Measurements for the calibration procedures: the emulated tracker reading SMRs in nests.

A :class:`NestSession` runs the offline rig (the very devices of the nodes, seeded from the
config) with the robot parked and the SMR in a fixed nest, dwelling in turn at each nest (or
light level) the procedure asks for, and records everything in one run. The head is pointed in
``ideal`` mode (it re-acquires a new nest within a few triggers; ``settle_s`` is discarded).
A nest is given in ``tracker`` (a reference network on the floor and walls) or in the instrument
frame (the tracker's own home nest, which moves with its base). The procedures see only what a
user has: the recorded measurements and the nests' reference values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from trackerpose_ros.calibration.nest_scenario import NestScenario
from trackerpose_ros.core.compensation import Calibration, CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.environment import EnvironmentParams
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, RigParams, rig_params


def calibration_params(config: Mapping[str, Any], trigger_rate_hz: float | None = None,
                       environment: EnvironmentParams | None = None) -> RigParams:
    """The rig parameters of ``config`` with ideal pointing, optionally another rate or air.

    At another trigger rate the IMU and joint encoders (unused here) sample at that rate.
    """
    params = rig_params(config)
    scenario = params.scenario
    if trigger_rate_hz is not None:
        rate = float(trigger_rate_hz)
        scenario = dataclasses.replace(scenario, timing=dataclasses.replace(
            scenario.timing, trigger_rate_hz=rate))
        params = dataclasses.replace(params, imu=dataclasses.replace(params.imu, rate_hz=rate),
                                     encoder=dataclasses.replace(params.encoder, rate_hz=rate))
    if environment is not None:
        scenario = dataclasses.replace(scenario, environment=environment)
    return dataclasses.replace(params, scenario=scenario,
                               mode=dataclasses.replace(params.mode, pointing_mode='ideal'))


class NestSession:
    """One calibration measurement run: dwell at nests or light levels in turn.

    Parameters
    ----------
    params : RigParams
        From :func:`calibration_params`.
    nest_m : array_like (3,)
        The first nest.
    frame : str
        Its frame (``'tracker'`` or ``'instrument'``).
    """

    def __init__(self, params: RigParams, nest_m: np.ndarray, frame: str = 'tracker') -> None:
        self.scenario = NestScenario(params.scenario, nest_m, frame)
        self.rig = Rig(params, scenario=self.scenario)
        self.recording = Recording()
        self.rate_hz = params.scenario.timing.trigger_rate_hz

    def dwell(self, duration_s: float, nest_m: np.ndarray | None = None, frame: str = 'tracker',
              illuminance_lx: float | None = None, settle_s: float = 0.02) -> tuple[float, float]:
        """Move (or change the light), wait ``settle_s``, measure ``duration_s``: the stamp
        window ``[start, end)`` [s] of the measurement."""
        if nest_m is not None:
            self.scenario.move(nest_m, frame)
        if illuminance_lx is not None:
            self.scenario.illuminance_lx = illuminance_lx
        self.rig.run(settle_s, recording=self.recording)
        start = self.rig.clock.stamp_ns(self.rig.k) * 1e-9
        self.rig.run(duration_s, recording=self.recording)
        return start, self.rig.clock.stamp_ns(self.rig.k) * 1e-9

    def points(self, calibration: Calibration, params: CompensatorParams | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """``(stamps_s, points_m)`` of the whole run through a compensator with ``calibration``
        (default parameters: Ciddor, nominal n0)."""
        compensator = EnvironmentCompensator(params or CompensatorParams(), calibration,
                                             self.rate_hz)
        return replay(self.recording, compensator)


def replay(recording: Recording, compensator: EnvironmentCompensator
           ) -> tuple[np.ndarray, np.ndarray]:
    """Feed a recording's ``/env`` and ``/tracker/spherical`` to a compensator in rig order.

    At equal stamps the spherical sample goes first, as the runner delivers them.
    """
    out = Recording()
    stage = CompensatorStage(compensator, out)
    events = [(s, 1, '/env', v) for s, v in zip(*recording.signals.get('/env', ([], [])),
                                                 strict=True)]
    events += [(s, 0, '/tracker/spherical', v) for s, v in zip(
        *recording.signals.get('/tracker/spherical', ([], [])), strict=True)]
    for stamp_s, _, topic, value in sorted(events, key=lambda e: (e[0], e[1])):
        stage.on_sample(topic, stamp_s, value, 0)
    if '/tracker/point' not in out.signals:
        return np.zeros(0), np.zeros((0, 3))
    return out.stamps('/tracker/point'), out.values('/tracker/point')


def window(stamps_s: np.ndarray, values: np.ndarray,
           span: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The samples with ``span[0] <= stamp < span[1]``."""
    keep = (stamps_s >= span[0] - 1e-9) & (stamps_s < span[1] - 1e-9)
    return stamps_s[keep], values[keep]
