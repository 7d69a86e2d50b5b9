"""Usage and input errors of the ``trackerpose`` command: one line naming the option or the file,
exit status 2, the usage of the subcommand concerned, never a traceback."""

import subprocess
import sys

import pytest

from trackerpose_ros import cli
from trackerpose_ros.cli import main as trackerpose


def _usage_error(capsys, *argv):
    """What ``trackerpose ARGV`` prints on stderr, asserting it exits 2 while parsing."""
    with pytest.raises(SystemExit) as exit_info:
        trackerpose(list(argv))
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    return err


def _help(capsys, *argv):
    with pytest.raises(SystemExit) as exit_info:
        trackerpose([*argv, '--help'])
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_invalid_yaml_data_names_the_file_and_the_position(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('format: [a\nb: c\n')
    code = trackerpose(['calibrate', 'robot', 'identify', '--data', str(bad), '--out',
                        str(tmp_path / 'r.yaml')])
    err = capsys.readouterr().err
    assert code == 2
    assert err == (f'trackerpose calibrate robot identify: {bad}: invalid YAML at line 2, '
                   "column 2: expected ',' or ']', but got ':'\n")


@pytest.mark.parametrize(('command', 'prog'), [
    (['experiment', 'run', 'psd_linearity'], 'trackerpose experiment run'),
    (['experiment', 'all'], 'trackerpose experiment all'),
    (['calibrate', 'sphere'], 'trackerpose calibrate sphere'),
    (['calibrate', 'all'], 'trackerpose calibrate all'),
    (['calibrate', 'robot', 'collect', '--out', 'unused.yaml'],
     'trackerpose calibrate robot collect'),
])
def test_a_negative_seed_is_a_usage_error_naming_seed(capsys, command, prog):
    err = _usage_error(capsys, *command, '--seed', '-3')
    assert err.startswith(f'usage: {prog} [-h]')
    assert err.endswith(f"{prog}: error: argument --seed: must be >= 0, got '-3'\n")


@pytest.mark.parametrize('command', [
    ['experiment', 'run', 'psd_linearity'], ['experiment', 'all'],
    ['experiment', 'montecarlo', 'psd_linearity']])
@pytest.mark.parametrize('jobs', ['0', '-2'])
def test_jobs_below_one_is_a_usage_error(capsys, command, jobs):
    err = _usage_error(capsys, *command, '--jobs', jobs)
    assert err.endswith(f"trackerpose {' '.join(command[:2])}: error: argument --jobs: must be "
                        f">= 1, got '{jobs}'\n")


@pytest.fixture
def afile(tmp_path):
    """A regular file: nothing can be created under it."""
    path = tmp_path / 'afile'
    path.write_text('')
    return path


def test_an_output_folder_that_cannot_be_created_is_one_line_naming_it(afile, capsys):
    out = afile / 'experiments'
    assert trackerpose(['experiment', 'run', 'psd_linearity', '--out', str(out)]) == 2
    assert capsys.readouterr().err == (f'trackerpose experiment run: --out {out}: cannot write '
                                       'there: Not a directory\n')


def test_a_calibration_file_that_cannot_be_written_is_one_line_naming_it(afile, capsys):
    target = afile / 'calibration.yaml'
    assert trackerpose(['calibrate', 'sphere', '--quick', '--calibration', str(target)]) == 2
    assert capsys.readouterr().out == (f'calibrate sphere: --calibration {target}: cannot write '
                                       f'{afile}: File exists\n')


@pytest.mark.parametrize(('argv', 'usage', 'extras'), [
    (['rig', '--duartion', '1'], 'trackerpose rig', '--duartion 1'),
    (['bag', 'info', 'r1', '--bogus'], 'trackerpose bag info', '--bogus'),
    (['--bogus', 'rig'], 'trackerpose', '--bogus'),
])
def test_unknown_options_show_the_usage_of_their_subcommand(capsys, argv, usage, extras):
    err = _usage_error(capsys, *argv)
    assert err.startswith(f'usage: {usage} [-h]')
    assert err.endswith(f'{usage}: error: unrecognized arguments: {extras}\n')


def test_node_arguments_and_help_still_pass_through(capsys, monkeypatch):
    calls = []
    monkeypatch.setattr(cli, 'run_node', lambda name, args: calls.append((name, args)) or 0)
    assert trackerpose(['node', 'tracker_head', '--ros-args', '-p', 'rate_hz:=5']) == 0
    assert calls == [('tracker_head', ['--ros-args', '-p', 'rate_hz:=5'])]
    assert _help(capsys).startswith('usage: trackerpose [-h] [--version] COMMAND ...')
    assert _help(capsys, 'rig').startswith('usage: trackerpose rig [-h]')
    assert _help(capsys, 'bag', 'info').startswith('usage: trackerpose bag info [-h]')


@pytest.mark.parametrize(('seeds', 'message'), [
    ('3-1', "expected N, A-B with A <= B, or a comma list of these (no seed twice); got '3-1'"),
    ('1,2,1', "expected N, A-B with A <= B, or a comma list of these (no seed twice); "
              "got '1,2,1'"),
    ('x', "expected N, A-B with A <= B, or a comma list of these (no seed twice); got 'x'"),
    ('5', "Monte-Carlo needs at least two seeds; got '5'"),
    ('-3,1', "seeds must be >= 0; got '-3,1'"),
])
def test_bad_montecarlo_seeds_say_what_is_expected(capsys, seeds, message):
    err = _usage_error(capsys, 'experiment', 'montecarlo', 'psd_linearity', f'--seeds={seeds}')
    assert err.endswith(f'trackerpose experiment montecarlo: error: argument --seeds: '
                        f'{message}\n')


def test_montecarlo_help_tells_seeds_from_seed_and_takes_no_seed(capsys):
    carlo = ' '.join(_help(capsys, 'experiment', 'montecarlo').split())
    assert "each seed being the master seed of every random source of that run (what --seed " \
           "is to 'experiment run'), e.g. '1-20' or '3,7,11' (default 1-10)" in carlo
    assert '--seed SEED' not in carlo
    run = ' '.join(_help(capsys, 'experiment', 'run').split())
    assert "--seed SEED master seed of every random source, >= 0 (default 42; 'experiment " \
           "montecarlo' takes --seeds instead)" in run
    # montecarlo ignored --seed; now it is argparse's abbreviation of --seeds
    err = _usage_error(capsys, 'experiment', 'montecarlo', 'psd_linearity', '--seed', '5')
    assert err.endswith("argument --seeds: Monte-Carlo needs at least two seeds; got '5'\n")


def test_collect_refuses_fewer_poses_than_one_naming_poses(capsys):
    err = _usage_error(capsys, 'calibrate', 'robot', 'collect', '--out', 'unused.yaml',
                       '--poses', '0')
    assert err.endswith("trackerpose calibrate robot collect: error: argument --poses: must be "
                        "in [1, 100000], got '0'\n")


def test_collect_refuses_timings_outside_their_range(capsys):
    err = _usage_error(capsys, 'calibrate', 'robot', 'collect', '--out', 'unused.yaml',
                       '--average-s', '0')
    assert err.endswith("error: argument --average-s: must be in [0.001, 60], got '0'\n")


def test_help_shows_the_experiment_output_default_and_the_collection_timings(capsys):
    run = ' '.join(_help(capsys, 'experiment', 'run').split())
    assert ('--out DIR output directory: a PNG and a JSON per experiment (default: '
            'out/experiments in the current directory)') in run
    collect = ' '.join(_help(capsys, 'calibrate', 'robot', 'collect').split())
    assert ('--move-s S time to move to each pose, nothing measured (the robot jumps: this '
            'only spaces the poses in scenario time, for air drift and occlusion), in seconds '
            '(default 2.0)') in collect
    assert ('--settle-s S wait at each pose before averaging, in seconds (default 0.05)'
            in collect)
    assert ('--average-s S averaging window of the tracker readings at each pose, in seconds '
            '(default 0.25)') in collect


def test_node_help_lists_the_parameters_without_starting_the_node():
    result = subprocess.run([sys.executable, '-m', 'trackerpose_ros.cli', 'node', 'fpga_centroid',
                             '--help'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('usage: trackerpose node fpga_centroid [--ros-args')
    assert 'lock_threshold: 0.05  # normalised total signal z below which lock is lost' \
        in result.stdout
    assert 'centroid with effective_length' not in result.stdout + result.stderr  # not started


def test_output_into_a_closed_pipe_is_no_traceback():
    """``trackerpose config defaults | head -1``: the reader goes away mid-output."""
    pipeline = subprocess.run(f'{sys.executable} -m trackerpose_ros.cli config defaults | head -1',
                              shell=True, capture_output=True, text=True, timeout=60)
    assert pipeline.stdout.startswith('/**:')
    assert 'Traceback' not in pipeline.stderr and 'BrokenPipe' not in pipeline.stderr, \
        pipeline.stderr


def test_version_is_the_package_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        trackerpose(['--version'])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f'trackerpose_ros {version("trackerpose_ros")}'
