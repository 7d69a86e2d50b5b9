"""The offline runner with its scenario side in a worker process (``Rig(parallel=True)``)."""

from __future__ import annotations

import numpy as np
import pytest

from trackerpose_ros.config import apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.compensation import CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.core.trigger_table import BLOCK_TRIGGERS
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params
from trackerpose_ros.sim.scenario_feed import ScenarioFeed


def run(parallel: bool, duration_s: float) -> Recording:
    # A beam break and an air step: the feed's blocks carry the air, its sensors the /env.
    params = rig_params(apply_set(load_rig_config(default_config_path()), [
        'all.occlusion.windows_s=[0.4, 0.5]', 'all.environment.temperature_step_c=0.5',
        'all.environment.temperature_step_time_s=0.3']))
    recording = Recording()
    stage = CompensatorStage(EnvironmentCompensator(CompensatorParams()), recording)
    with Rig(params, stages=[stage], parallel=parallel) as rig:
        rig.run(duration_s, recording=recording)
    return recording


def numbers(value) -> np.ndarray:
    """Every number of a recorded value (tuples of arrays, enums, floats) as one float array."""
    if isinstance(value, (tuple, list, np.ndarray)):
        return np.concatenate([numbers(item) for item in value]) if len(value) else np.zeros(0)
    return np.array([float(value)])


def test_a_parallel_run_equals_the_in_process_run_to_the_last_bit():
    """Across several blocks (2.6 blocks of 250 triggers), every recorded signal."""
    duration_s = 2.6 * BLOCK_TRIGGERS / 1000.0
    alone, parallel = run(False, duration_s), run(True, duration_s)
    assert alone.names() == parallel.names()
    assert {'/imu/data', '/joint_states', '/env', '/tracker/point', '/psd/centroid'} \
        <= set(alone.names())
    for name in alone.names():
        np.testing.assert_array_equal(alone.stamps(name), parallel.stamps(name), err_msg=name)
        for a, b in zip(alone.values(name), parallel.values(name), strict=True):
            np.testing.assert_array_equal(numbers(a), numbers(b), err_msg=name)


def test_close_ends_the_worker_and_a_collected_feed_ends_it_too():
    params = rig_params(load_rig_config(default_config_path()))
    rig = Rig(params, parallel=True)
    process = rig.sensors._process
    rig.run(0.01)
    assert process.is_alive()
    rig.close()
    assert not process.is_alive()
    feed = ScenarioFeed(params)
    process = feed._process
    del feed
    process.join(timeout=10.0)
    assert not process.is_alive()


def test_a_block_out_of_order_is_an_error_naming_both():
    feed = ScenarioFeed(rig_params(load_rig_config(default_config_path())))
    try:
        feed.trigger_block(0)
        with pytest.raises(RuntimeError, match='block 3 asked for, 2 due'):
            feed._connection.send(3)
            feed.trigger_block(3)
    finally:
        feed.close()


def test_a_scenario_of_ones_own_is_refused_in_parallel():
    params = rig_params(load_rig_config(default_config_path()))
    with pytest.raises(ValueError, match='config scenario only'):
        Rig(params, scenario=Scenario(params.scenario), parallel=True)
