"""Paced lockstep (``trackerpose rig --clock lockstep --pace F``): the real trigger clock, with the
hollow graph (trackerpose_ros.bench.hollow) answering every trigger as fast as it can.

Trigger k may not go out before ``k / (rate × F)`` of wall time after trigger 0, and nothing is
lost (unpaced, the same graph answers 400-600 triggers per wall second here: README, Performance).
"""

import pytest

from trackerpose_ros import config as cfg
from trackerpose_ros.bench import rigrun
from trackerpose_ros.bench.hollow import hollow_rig

pytestmark = pytest.mark.integration

RATE_HZ = 1000.0  # config/rig.yaml
TRIGGERS = 300
# The outside listener times triggers on arrival: trigger 0 may arrive late by up to this much.
ARRIVAL_SLACK_S = 0.05


def _run(tmp_path, name: str, pace: float) -> rigrun.RigRunResult:
    config = cfg.apply_set(cfg.load_rig_config(cfg.default_config_path()),
                           [f'trigger_clock.lockstep_max_real_time_factor={pace}'])
    graph = hollow_rig(config, 'composed')
    return rigrun.run_rig(graph.config, tmp_path / name, clock='lockstep',
                          duration_s=TRIGGERS / RATE_HZ, replace=graph.replace,
                          remote=graph.remote, exclude=graph.exclude)


def test_paced_lockstep_never_runs_ahead_of_its_pace_and_loses_nothing(ros_domain, tmp_path):
    pace = 0.2  # 200 triggers per wall second: well below what the hollow graph answers here
    paced = _run(tmp_path, 'paced', pace)
    assert paced.outcome == 'trigger_clock reached the end of its duration'
    assert paced.triggers_received == TRIGGERS
    assert paced.wall_s >= (TRIGGERS - 1) / (RATE_HZ * pace) - ARRIVAL_SLACK_S
    assert all(loss.lost in (0, None) for loss in paced.topics.values())

