"""A very short run of the whole bench: every part runs and the report has every field, with sane
types (the figures themselves are not asserted: they depend on the machine and its load)."""

import json

import pytest

from trackerpose_ros import config as cfg
from trackerpose_ros.bench import report as rep
from trackerpose_ros.bench.listener import grid_loss
from trackerpose_ros.bench.stats import distribution
from trackerpose_ros.bench.suite import PARTS, BenchSettings, run_bench

pytestmark = pytest.mark.integration

# One layout (the rig's separate-process start is the orchestrator's own, tested there): each
# rig run costs its start-up, ~8 s on this machine.
TINY = BenchSettings(throughput_rates_hz=(500.0, 1000.0), throughput_step_s=0.3,
                     chain_duration_s=0.3, realtime_duration_s=1.0, lockstep_duration_s=0.3,
                     startup_repeats=1, offline_duration_s=0.2, ekf_triggers=40,
                     recorder_scales=(0.2,), recorder_step_s=0.5, layouts=('composed',),
                     parts=PARTS)
DIST_KEYS = {'count', 'p50_ms', 'p99_ms', 'max_ms', 'mean_ms'}


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def test_distribution_and_grid_loss_count_what_they_are_given():
    d = distribution([1.0, 2.0, 3.0, 4.0, 100.0])
    assert (d.count, d.p50_ms, d.max_ms) == (5, 3.0, 100.0)
    assert distribution([]).p99_ms is None
    # grid t0 + k·period, every 2nd trigger of 10: stamps 0, 2, 4, 6, 8; 4 and 8 missing
    stamps = [100, 100 + 2 * 7, 100 + 6 * 7]
    assert grid_loss(stamps, 100, 7, 2, 10) == (5, 2)


def test_a_tiny_bench_run_reports_every_field(ros_domain, tmp_path):
    config = cfg.load_rig_config(cfg.default_config_path())
    report = run_bench(config, TINY, tmp_path)
    assert {'machine', 'settings', 'throughput', 'chain', 'hollow_realtime', 'hollow_lockstep',
            'rig_realtime', 'rig_lockstep', 'startup', 'offline', 'ekf_us', 'recorder',
            'ratios'} <= set(report)
    assert isinstance(report['machine']['cores'], int)
    t = report['throughput']
    assert len(t['sent']) == len(t['received']) == 2
    assert t['max_lossless_hz'] is None or _number(t['max_lossless_hz'])
    for layout in TINY.layouts:
        chain = report['chain'][layout]
        assert set(chain['latency']) == DIST_KEYS and chain['sent'] == 300
        for mode in ('hollow_realtime', 'hollow_lockstep', 'rig_realtime', 'rig_lockstep'):
            rig = report[mode][layout]
            assert rig['outcome'] == 'trigger_clock reached the end of its duration'
            assert rig['triggers_expected'] == round(1000 * (1.0 if mode.endswith('realtime')
                                                               else 0.3))
            assert _number(rig['achieved_rate_hz']) and rig['achieved_rate_hz'] > 0
            assert '/rig/trigger' in rig['topics'] and '/psd/centroid' in rig['topics']
            for loss in rig['topics'].values():
                assert isinstance(loss['received'], int)
            assert set(rig['latency']) >= {'/psd/centroid', '/fusion/odom'}
            for d in rig['latency'].values():
                assert set(d) == DIST_KEYS
            assert rig['cpu_cores'] and all(v is None or v >= 0 for v in rig['cpu_cores'].values())
            assert all(v > 0 for v in rig['peak_rss_mib'].values())
            assert _number(rig['load_avg_1min_before'])
        assert 'robot_motion+imu_publisher+encoder_publisher+environment_sensors' in \
            report['hollow_lockstep'][layout]['cpu_cores']
        # Lockstep loses nothing, with or without the computation.
        topics = report['hollow_lockstep'][layout]['topics']
        assert all(loss['lost'] in (0, None) for loss in topics.values()), topics
        assert set(report['ratios'][layout]) == {
            'command_p50', 'command_p99', 'centroid_p50', 'centroid_p99',
            'command_p50_vs_hollow', 'cpu_vs_hollow', 'lockstep_rate_vs_hollow'}
    nodes = report['startup']['nodes']
    assert set(nodes) == set(cfg.node_names(config))
    for v in nodes.values():
        assert 0 < v['import_s'] < v['process_s'] and v['rss_mib'] > 10
    # The sensors and the loop's devices start without scipy's heavy subpackages (~0.2-0.5 s
    # each of a 2-core rig start).
    for name in ('tracker_head', 'psd_adc_emulator', 'imu_publisher', 'encoder_publisher',
                 'environment_sensors', 'environment_compensator'):
        assert not set(nodes[name]['scipy']) & {'signal', 'stats', 'spatial', 'optimize'}, name
    assert report['offline']['real_time_factor'] > 0
    assert {'predict_imu', 'update_tracker_point', 'update_encoders'} <= set(report['ekf_us'])
    steps = report['recorder']['steps']
    assert steps and steps[0]['published'] > 0 and isinstance(steps[0]['lost'], int)
    # The outputs: table, JSON (without the latency samples), figure.
    text = rep.table(report)
    assert '| figure | value | load avg (1 min) |' in text and 'offline runner' in text
    assert 'hollow graph, lockstep, composed: triggers per wall second' in text
    assert 'rig start lockstep, composed: processes started → first trigger received' in text
    assert '| ekf_fusion |' in text  # the start-up table
    rep.write_json(report, tmp_path / 'bench.json')
    loaded = json.loads((tmp_path / 'bench.json').read_text())
    assert '_samples' not in loaded and loaded['rig_realtime'].keys() == set(TINY.layouts)
    assert rep.figure(report, tmp_path / 'latency.png').stat().st_size > 0


def test_a_replaced_node_runs_as_its_own_process_in_the_bench_rig(ros_domain, tmp_path):
    import sys

    config = cfg.load_rig_config(cfg.default_config_path())
    command = f'{sys.executable} -m trackerpose_ros.nodes.mirror_controller'
    settings = BenchSettings(lockstep_duration_s=0.3, layouts=('composed',), parts=('lockstep',))
    report = run_bench(config, settings, tmp_path, replace={'mirror_controller': command})
    rig = report['rig_lockstep']['composed']
    # Not composed into the loop's process: started with the user's command, on its own.
    assert 'mirror_controller' in rig['processes']
    assert 'tracker_head+psd_adc_emulator+fpga_centroid' in rig['processes']
    assert rig['outcome'] == 'trigger_clock reached the end of its duration'
    assert all(loss['lost'] in (0, None) for loss in rig['topics'].values())
    assert report['replaced'] == {'mirror_controller': command}
    assert f'mirror_controller = `{command}`' in rep.table(report)


def test_the_bench_refuses_a_replacement_for_a_node_the_rig_does_not_have(capsys):
    from trackerpose_ros.cli import main

    assert main(['bench', '--replace', 'no_such_node=python x.py', '--parts', 'offline']) == 2
    assert '--replace no_such_node: not a node of the rig config' in capsys.readouterr().err
