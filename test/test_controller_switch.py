"""Switching the tracking controller at runtime on the closed-loop offline rig: every ordered
pair keeps the beam on the SMR, as the README's 'switchable at runtime without a bump' says."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.mirror_control import CONTROLLERS
from trackerpose_ros.sim.rig import Recording, Rig, rig_params

SWITCH_S, END_S = 2.0, 3.0       # the switch ~2 s into the default trajectory, then 1 s after it
LINEAR_RANGE_M = 0.9e-3          # the PSD chain's linear range (paper Table 2)
PAIRS = [(a, b) for a in CONTROLLERS for b in CONTROLLERS if a != b]


def spot_after_switch(first: str, second: str | None) -> np.ndarray:
    """|spot| [m] of the centroids from ``SWITCH_S`` to ``END_S`` of the default scenario in
    closed loop, run with ``first`` and switched to ``second`` (None: no switch) at
    ``SWITCH_S`` the way ``mirror_controller`` reconfigures its block."""
    config = apply_set(apply_scenario(load_rig_config(default_config_path()), 'default'),
                       [f'mirror_controller.controller={first}'])
    rig = Rig(rig_params(config))
    recording = Recording()
    rig.run(SWITCH_S, recording=recording)
    if second is not None:
        block = rig.controller
        block.configure(dataclasses.replace(block.params, control=dataclasses.replace(
            block.params.control, controller=second)))
    rig.run(END_S - SWITCH_S, recording=recording)
    spot = recording.values('/psd/centroid')[round(SWITCH_S * 1000):, :2]
    return np.hypot(spot[:, 0], spot[:, 1])


@functools.cache
def own_rms_m(name: str) -> float:
    """RMS |spot| [m] over the same second with ``name`` in control from the start."""
    radial = spot_after_switch(name, None)
    return float(np.sqrt(np.mean(radial ** 2)))


@pytest.mark.parametrize('first, second', PAIRS)
def test_a_switch_keeps_the_spot_at_the_new_controllers_own_level(first, second):
    radial = spot_after_switch(first, second)
    # Locked throughout and inside the linear range (lqr → pid reached 2.5 mm here when the
    # PID's integral took over the LQR's last voltage).
    assert np.all(np.isfinite(radial))
    assert radial.max() < LINEAR_RANGE_M
    # The first second after the switch is within twice the new controller's own RMS there
    # (from the PID: the new controller first removes the PID's ≈ 70 µm lag).
    rms = np.sqrt(np.mean(radial ** 2))
    assert rms <= 2.0 * own_rms_m(second), (rms, own_rms_m(second))
