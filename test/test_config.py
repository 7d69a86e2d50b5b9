"""The rig config: params-file loading, merge rules, --set, scenarios, and the file rcl reads."""

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from trackerpose_ros import config as cfg
from trackerpose_ros.graph import NODE_NAMES

RIG = """\
/**:
  ros__parameters:
    seed: 42
    trigger_rate_hz: 1000.0
    robot:
      dh_a_m: [0.0, 0.3, 0.025]
      name: arm
    trajectory.speed_mps: 0.3
/tracker_head:
  ros__parameters:
    gain: 1e-3
    limits: [1.0, 2.0]
  restart: on-failure
fpga_centroid:
  ros__parameters:
    channel_offsets: [6.0, 9.0, 4.0, 7.0]
"""


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def rig_file(tmp_path):
    return write(tmp_path / 'config' / 'rig.yaml', RIG)


def test_sections_are_shared_or_node_names_without_slash_and_dotted_keys_nest(rig_file):
    config = cfg.load_rig_config(rig_file)
    assert list(config) == ['/**', 'tracker_head', 'fpga_centroid']
    assert cfg.node_names(config) == ['tracker_head', 'fpga_centroid']
    shared = config['/**']['ros__parameters']
    assert shared['trajectory'] == {'speed_mps': 0.3}
    assert cfg.get_param(config, '/**', 'robot.name') == 'arm'
    assert config['tracker_head']['restart'] == 'on-failure'


def test_exponent_floats_are_numbers_as_rcl_reads_them(rig_file):
    value = cfg.get_param(cfg.load_rig_config(rig_file), 'tracker_head', 'gain')
    assert isinstance(value, float) and value == 0.001


def test_unknown_section_keys_and_bad_section_names_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown key.*restrat.*'tracker_head'"):
        cfg.load_rig_config(write(tmp_path / 'a.yaml', 'tracker_head:\n  restrat: never\n'))
    with pytest.raises(ValueError, match='must be /\\*\\* or a node name'):
        cfg.load_rig_config(write(tmp_path / 'b.yaml', '/ns/node:\n  ros__parameters: {}\n'))
    with pytest.raises(FileNotFoundError, match='missing.yaml'):
        cfg.load_rig_config(tmp_path / 'missing.yaml')


def test_mappings_merge_recursively_and_other_values_replace_whole():
    base = {'a': {'b': 1, 'c': [1.0, 2.0, 3.0]}, 'd': 'x'}
    merged = cfg.deep_merge(base, {'a': {'c': [5.0]}, 'e': True})
    assert merged == {'a': {'b': 1, 'c': [5.0]}, 'd': 'x', 'e': True}
    assert base == {'a': {'b': 1, 'c': [1.0, 2.0, 3.0]}, 'd': 'x'}  # inputs untouched


def test_integers_replacing_floats_stay_floats_for_ros_typing():
    merged = cfg.deep_merge({'rate_hz': 10.0, 'v': [0.0, 1.0], 'n': 3},
                            {'rate_hz': 20, 'v': [2, 3], 'n': 4})
    assert merged == {'rate_hz': 20.0, 'v': [2.0, 3.0], 'n': 4}
    assert isinstance(merged['rate_hz'], float) and isinstance(merged['n'], int)
    assert all(isinstance(v, float) for v in merged['v'])


def test_null_deletes_a_key_and_a_null_section_removes_the_node(rig_file):
    config = cfg.load_rig_config(rig_file)
    merged = cfg.merge_config(config, {'/**': {'ros__parameters': {'robot': {'name': None}}},
                                       'fpga_centroid': None})
    assert 'name' not in merged['/**']['ros__parameters']['robot']
    assert cfg.node_names(merged) == ['tracker_head']


def test_a_mapping_and_a_value_cannot_replace_each_other():
    with pytest.raises(ValueError, match='robot: cannot replace a mapping by a value'):
        cfg.deep_merge({'robot': {'a': 1}}, {'robot': 3})
    with pytest.raises(ValueError, match='seed: cannot replace a value by a mapping'):
        cfg.deep_merge({'seed': 1}, {'seed': {'a': 1}})


def test_scenario_is_merged_from_the_scenarios_directory_next_to_the_config(rig_file):
    write(rig_file.parent / 'scenarios' / 'warm.yaml', """\
        /**:
          ros__parameters:
            robot.dh_a_m: [1, 2, 3]
        environment_sensors:
          ros__parameters: {rate_hz: 10.0}
        """)
    config = cfg.apply_scenario(cfg.load_rig_config(rig_file), 'warm', rig_file)
    assert cfg.get_param(config, '/**', 'robot.dh_a_m') == [1.0, 2.0, 3.0]
    assert cfg.get_param(config, '/**', 'robot.name') == 'arm'
    assert cfg.node_names(config)[-1] == 'environment_sensors'
    assert 'warm' in cfg.list_scenarios(rig_file)


def test_unknown_scenario_lists_the_available_ones(rig_file):
    write(rig_file.parent / 'scenarios' / 'cold.yaml', '{}\n')
    with pytest.raises(ValueError, match="unknown scenario 'hot'; available: .*cold"):
        cfg.apply_scenario(cfg.load_rig_config(rig_file), 'hot', rig_file)


def test_a_scenario_may_be_given_as_a_yaml_path(rig_file, tmp_path):
    path = write(tmp_path / 'elsewhere' / 'mine.yaml',
                 'tracker_head:\n  ros__parameters: {gain: 2.5}\n')
    config = cfg.apply_scenario(cfg.load_rig_config(rig_file), str(path), rig_file)
    assert cfg.get_param(config, 'tracker_head', 'gain') == 2.5


def test_set_items_address_nodes_or_all_with_dotted_names_and_yaml_values(rig_file):
    config = cfg.apply_set(cfg.load_rig_config(rig_file), [
        'all.seed=7', 'tracker_head.head.ideal_lag_s=2e-4', 'tracker_head.limits=[3, 4]',
        'fpga_centroid.frame=psd', 'tracker_head.enabled=true'])
    assert cfg.get_param(config, '/**', 'seed') == 7
    assert cfg.get_param(config, 'tracker_head', 'head.ideal_lag_s') == 2e-4
    assert cfg.get_param(config, 'tracker_head', 'limits') == [3.0, 4.0]
    assert cfg.get_param(config, 'fpga_centroid', 'frame') == 'psd'
    assert cfg.get_param(config, 'tracker_head', 'enabled') is True


@pytest.mark.parametrize('item, message', [
    ('imu_publisher.rate_hz=5.0', "node 'imu_publisher' is not in the rig config; nodes: "
                                  'tracker_head, fpga_centroid'),
    ('tracker_head.gain', 'expected NODE.PARAM=VALUE'),
    ('tracker_head=3', 'expected NODE.PARAM=VALUE'),
    ('tracker_head.a..b=3', 'expected NODE.PARAM=VALUE'),
    ('tracker_head.gain={a: 1}', 'scalar or a list of scalars'),
    ('tracker_head.gain=', 'scalar or a list of scalars'),
    ('tracker_head.gain=[1', 'not valid YAML'),
])
def test_bad_set_items_are_rejected_with_the_item_named(rig_file, item, message):
    with pytest.raises(ValueError, match=re.escape(f'--set {item!r}') + '.*' + re.escape(message)):
        cfg.apply_set(cfg.load_rig_config(rig_file), [item])


def test_params_file_drops_orchestrator_keys_and_empty_lists(rig_file, tmp_path):
    config = cfg.apply_set(cfg.load_rig_config(rig_file), ['tracker_head.topics=[]'])
    doc = yaml.safe_load(cfg.write_params_file(config, tmp_path / 'p.yaml').read_text())
    assert doc['/tracker_head'] == {'ros__parameters': {'gain': 0.001, 'limits': [1.0, 2.0]}}
    assert set(doc) == {'/**', '/tracker_head', '/fpga_centroid'}


def test_rcl_reads_the_written_file_as_dotted_typed_parameters(rig_file, tmp_path, monkeypatch):
    rclpy = pytest.importorskip('rclpy')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    path = cfg.write_params_file(cfg.load_rig_config(rig_file), tmp_path / 'p.yaml')
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    try:
        node = rclpy.create_node('tracker_head', context=context, enable_rosout=False,
                                 automatically_declare_parameters_from_overrides=True)
        values = {name: p.value for name, p in node._parameters.items()}
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert values['robot.dh_a_m'] == [0.0, 0.3, 0.025]
    assert values['trajectory.speed_mps'] == 0.3
    assert values['gain'] == 0.001 and isinstance(values['gain'], float)
    assert values['seed'] == 42
    assert 'channel_offsets' not in values  # another node's section


def test_config_dir_prefers_the_checkout_and_falls_back_to_the_ament_share(tmp_path,
                                                                          monkeypatch):
    checkout = Path(cfg.__file__).resolve().parent.parent / 'config'
    assert cfg.config_dir() == checkout
    share = tmp_path / 'share' / 'trackerpose_ros'
    write(share / 'config' / 'rig.yaml', '{}\n')
    packages = pytest.importorskip('ament_index_python.packages')
    monkeypatch.setattr(cfg, '__file__', str(tmp_path / 'site' / 'trackerpose_ros' / 'config.py'))
    monkeypatch.setattr(packages, 'get_package_share_directory', lambda name: str(share))
    assert cfg.config_dir() == share / 'config'


def test_shipped_rig_config_names_only_known_nodes():
    config = cfg.load_rig_config(cfg.default_config_path())
    assert config['/**']['ros__parameters']['use_sim_time'] is True
    assert set(cfg.node_names(config)) <= set(NODE_NAMES)


def rig_dry_run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    """``trackerpose rig ARGS --dry-run`` (nothing is started)."""
    return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'rig', *args, '--dry-run',
                           '--run-dir', str(tmp_path / 'run')],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)


def test_invalid_yaml_is_named_by_file_line_and_column(rig_file, tmp_path):
    bad = write(tmp_path / 'bad.yaml', 'tracker_head:\n  ros__parameters:\n    a: [1, 2\n')
    where = f'{bad}, line 4, column 1: expected \',\' or \']\''
    with pytest.raises(ValueError, match=re.escape(where)):
        cfg.load_rig_config(bad)
    with pytest.raises(ValueError, match=re.escape(where)):
        cfg.apply_scenario(cfg.load_rig_config(rig_file), str(bad), rig_file)
    result = rig_dry_run(tmp_path, '--config', str(bad))
    assert result.returncode == 2
    assert result.stderr.startswith(f'trackerpose rig: error: {where}')
    assert len(result.stderr.splitlines()) == 1 and '<unicode string>' not in result.stderr
    check = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'config', 'check',
                            str(bad)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 1 and check.stdout.startswith(where), check.stdout


def test_a_rig_config_without_node_sections_is_refused_naming_the_file(tmp_path):
    shared_only = write(tmp_path / 'shared.yaml', '/**:\n  ros__parameters: {seed: 1}\n')
    with pytest.raises(ValueError, match=re.escape(f'{shared_only}: the rig config has no node '
                                                   'sections')):
        cfg.load_rig_config(shared_only)
    result = rig_dry_run(tmp_path, '--config', str(shared_only))
    assert result.returncode == 2
    assert f'{shared_only}: the rig config has no node sections' in result.stderr
    assert 'params file' not in result.stdout


def test_a_bad_parameter_is_located_in_the_input_that_set_it_last(tmp_path):
    from trackerpose_ros.schema import check_config
    good = write(tmp_path / 'rig.yaml', """\
        /**:
          ros__parameters: {seed: 1}
        mirror_controller:
          ros__parameters: {controller: pid}
        environment_compensator:
          ros__parameters: {index_model: edlen}
        """)
    bad = write(tmp_path / 'bad.yaml', good.read_text().replace('pid', 'pdi')
                .replace('seed: 1', 'seed: 1, trigger_rate_hz: -5.0'))
    write(tmp_path / 'scenarios' / 'pdi.yaml',
          'mirror_controller: {ros__parameters: {controller: pdi}}\n')
    scenario = write(tmp_path / 'scenarios' / 'group.yaml',
                     'environment_compensator: {ros__parameters: {index_kind: group}}\n')

    def located(path, scenario=None, sets=()):
        config = cfg.load_rig_config(path)
        if scenario:
            config = cfg.apply_scenario(config, scenario, path)
        with pytest.raises(cfg.ParameterError) as error:
            check_config(cfg.apply_set(config, sets))
        return cfg.locate(error.value, path, scenario, sets)

    assert located(bad) == f'{bad}: /**.trigger_rate_hz [Hz] = -5.0 is outside the allowed range ' \
        '[1, 20000]'
    bad.write_text(good.read_text().replace('pid', 'pdi'))
    pdi = "mirror_controller.controller = 'pdi' is not one of pid, lqr, fuzzy"
    assert located(bad) == f'{bad}: {pdi}'
    assert located(good, 'pdi') == f'{tmp_path / "scenarios" / "pdi.yaml"}: {pdi}'
    assert located(good, 'pdi', ['mirror_controller.controller=pdi']) == \
        f"--set 'mirror_controller.controller=pdi': {pdi}"
    assert located(good, sets=['all.trigger_rate_hz=-5']).startswith(
        "--set 'all.trigger_rate_hz=-5': /**.trigger_rate_hz [Hz] = -5.0")
    # Two values fine alone but not together: the input that set one of them last.
    assert located(good, 'group') == f'{scenario}: environment_compensator.index_kind = group ' \
        "needs index_model = ciddor, got 'edlen'"


def config_check(tmp_path, *files):
    return subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'config', 'check',
                           *map(str, files)], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path)


def test_config_check_refuses_what_the_rig_would_refuse_before_it_starts(tmp_path):
    """It said 'ok' to a misspelt node section, a file of no sections and a config whose
    calibration file the compensator then refused; each is named as the rig names it."""
    bad_calibration = write(tmp_path / 'cal.yaml', 'trackerpose_calibration:\n'
                            '  sphere: {offset_m: 0.03, uncertainty_m: 1.0e-6, placements: 4}\n')
    cases = {
        write(tmp_path / 'typo.yaml', 'environment_compensater:\n  ros__parameters: {}\n'):
            "section 'environment_compensater' is not a rig node and has no command; did you "
            "mean environment_compensator?",
        write(tmp_path / 'scalar.yaml', 'foo: 1\n'): "section 'foo' must be a mapping",
        write(tmp_path / 'empty.yaml', '# nothing\n'): 'no sections',
        write(tmp_path / 'uses.yaml', 'environment_compensator:\n  ros__parameters: '
              '{calibration_file: cal.yaml}\n'):
            'parameter environment_compensator.calibration_file: cal.yaml: sphere.offset_m [m] '
            '= 0.03 is outside the allowed range',
        write(tmp_path / 'regression.yaml', 'environment_compensator:\n  ros__parameters: '
              '{index_model: regression}\n'):
            'parameter environment_compensator.index_model = regression needs a calibration '
            'file with an index section',
        bad_calibration: 'sphere.offset_m [m] = 0.03 is outside the allowed range',
    }
    for path, message in cases.items():
        result = config_check(tmp_path, path)
        assert result.returncode == 1, (path, result.stdout)
        assert result.stdout.startswith(f'{path}: ') and message in result.stdout, result.stdout
    own = write(tmp_path / 'own.yaml', 'my_fusion:\n  command: python my_fusion.py\n'
                '  ros__parameters: {}\n')
    good = write(tmp_path / 'good.yaml', 'trackerpose_calibration:\n'
                 '  sphere: {offset_m: 3.0e-5, uncertainty_m: 1.0e-6, placements: 4}\n')
    result = config_check(tmp_path, cfg.default_config_path(), own, good)
    assert result.returncode == 0, result.stdout
    assert result.stdout.splitlines()[-1] == f'{good}: ok (calibration file)'


def test_the_regression_index_without_its_calibration_is_refused_before_any_node_starts(
        tmp_path):
    result = rig_dry_run(tmp_path, '--set', 'environment_compensator.index_model=regression')
    assert result.returncode == 2
    assert 'environment_compensator.index_model = regression needs a calibration file with an ' \
        'index section' in result.stderr


def test_a_misspelt_set_parameter_gets_the_closest_declared_names(tmp_path):
    for item, hint in (('environment_compensator.co2ppm=400', 'co2ppm (did you mean co2_ppm?)'),
                       ('mirror_controller.pid.kp=4', 'pid.kp (did you mean pid.kp_v_per_rad?)')):
        result = rig_dry_run(tmp_path, '--set', item)
        assert result.returncode == 2 and hint in result.stderr, result.stderr


def test_a_sensor_rate_that_does_not_divide_the_trigger_rate_is_refused_by_name(tmp_path):
    """A sensor samples on every n-th trigger: the node refused 300 Hz only once started;
    --dry-run and config check said ok."""
    result = rig_dry_run(tmp_path, '--set', 'imu_publisher.rate_hz=300')
    assert result.returncode == 2
    assert 'imu_publisher.rate_hz: sensor rate 300 Hz must divide the trigger rate 1000 Hz' \
        in result.stderr
    scenario = write(tmp_path / 'slow.yaml', 'encoder_publisher:\n  ros__parameters: '
                     '{rate_hz: 2000.0}\n')
    check = config_check(tmp_path, scenario)
    assert check.returncode == 1 and 'encoder_publisher.rate_hz: sensor rate 2000 Hz' \
        in check.stdout


def test_a_trajectory_beyond_the_joint_limits_is_refused_before_the_run(tmp_path):
    """The robot used to run past its limits silently."""
    result = rig_dry_run(tmp_path, '--set', 'all.robot.joint_upper_rad=[1,1,1,1,1,1]')
    assert result.returncode == 2
    assert 'trajectory: joint 3 swings over [0.46, 1.36] rad' in result.stderr
    assert "--set 'all.robot.joint_upper_rad=[1,1,1,1,1,1]'" in result.stderr


def test_the_joint_range_bounds_the_sampled_trajectory():
    import numpy as np

    from trackerpose_ros.core.trajectory import TrajectoryParams, joint_range_rad, joint_trajectory

    params = TrajectoryParams(frequency_hz=(0.1, 0.15, 0.15, 0.15, 0.0, 0.23))  # joint 5 held
    low, high = joint_range_rad(params)
    q, _, _ = joint_trajectory(params, np.arange(0.0, 200.0, 0.005))
    assert np.all(q >= low - 1e-12) and np.all(q <= high + 1e-12)
    # Reached: the sines sweep their whole amplitude, the held joint its one value.
    np.testing.assert_allclose(q.min(axis=0), low, atol=1e-4)
    np.testing.assert_allclose(q.max(axis=0), high, atol=1e-4)


def test_config_check_lists_every_problem_of_a_file(tmp_path):
    """It stopped at the first problem: fixing a file took one run per mistake. One bad node no
    longer hides another, and a shared problem is listed once, not once per node."""
    bad = write(tmp_path / 'bad.yaml', """\
        /**:
          ros__parameters: {seed: 1, trigger_rate_hz: -5.0}
        mirror_controller:
          ros__parameters: {controller: pdi}
        tracker_head:
          ros__parameters: {distance: {mode: laser}}
        environment_compensater:
          ros__parameters: {}
        """)
    result = config_check(tmp_path, bad, cfg.default_config_path())
    assert result.returncode == 1
    lines = result.stdout.splitlines()
    expected = ['/**.trigger_rate_hz [Hz] = -5.0 is outside the allowed range',
                "mirror_controller.controller = 'pdi' is not one of pid, lqr, fuzzy",
                "tracker_head.distance.mode = 'laser' is not one of ifm, adm, ifm_set_by_adm",
                "section 'environment_compensater' is not a rig node"]
    assert len(lines) == len(expected) + 1, result.stdout
    for line, message in zip(lines, expected, strict=False):
        assert line.startswith(f'{bad}: ') and message in line, result.stdout
    assert lines[-1] == f'{cfg.default_config_path()}: ok'
