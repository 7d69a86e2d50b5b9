"""Running several experiments: in worker processes (``--jobs``) or one after the other, the same
records, in the order asked for; ``all`` writes one summary row per comparison of every experiment.
"""

import os

import pytest

from trackerpose_ros.experiments import registry
from trackerpose_ros.experiments.registry import (
    ExperimentResult,
    PaperComparison,
    experiments,
    run_experiment,
    run_many,
)


@pytest.fixture
def seeded_experiments():
    """Two experiments whose number is a function of the seed and their name; they also say
    which process ran them."""
    names = ('registry_test_a', 'registry_test_b')
    for offset, name in enumerate(names):
        def run(out_dir, seed, quick, offset=offset):
            return ExperimentResult({'value': 10 * seed + offset, 'pid': os.getpid()})
        registry.experiment(name, 'a seeded number')(run)
    yield names
    for name in names:
        registry._REGISTRY.pop(name)


def test_worker_processes_give_the_records_in_the_order_asked(seeded_experiments, tmp_path):
    names = list(reversed(seeded_experiments))
    records = run_many(names, tmp_path, seed=3, jobs=2, log=lambda _: None)
    assert [r['experiment'] for r in records] == names
    assert [r['numbers']['value'] for r in records] == [31, 30]
    assert all(r['numbers']['pid'] != os.getpid() for r in records)  # in the workers
    alone = run_many(names, tmp_path, seed=3, jobs=1, log=lambda _: None)
    assert [r['numbers']['pid'] for r in alone] == [os.getpid()] * 2
    assert (tmp_path / 'registry_test_a.json').exists()


def test_real_experiments_give_the_same_numbers_in_workers_as_in_this_process(tmp_path):
    names = ['psd_linearity', 'psd_z_sensitivity', 'path_adjustment_single']
    parallel = run_many(names, tmp_path / 'workers', seed=5, quick=True, jobs=2,
                        log=lambda _: None)
    for name, record in zip(names, parallel, strict=True):
        assert record['numbers'] == run_experiment(name, tmp_path / 'here', 5, True)['numbers']


def test_the_summary_has_every_comparison_of_every_experiment_in_registry_order(tmp_path):
    result = ExperimentResult({}, [PaperComparison('Table 9', 'q', '1', '1', 'agrees')])
    registry.experiment('registry_test_summary', 'one row')(lambda out, seed, quick: result)
    try:
        records = [run_experiment(name, tmp_path, 1, True) for name in
                   ('psd_z_sensitivity', 'registry_test_summary')]
    finally:
        registry._REGISTRY.pop('registry_test_summary')
    lines = registry.summary_markdown(records).splitlines()
    rows = [line for line in lines[2:] if line.startswith('| ')]
    expected = sum(len(r['comparisons']) for r in records)
    assert len(rows) == expected and rows[-1] == \
        '| Table 9 | q | 1 | 1 | agrees | `registry_test_summary` |'
    assert 'psd_z_sensitivity' in experiments()


def test_the_cli_runs_named_experiments_and_refuses_unknown_ones(tmp_path, capsys):
    from trackerpose_ros.cli import main

    assert main(['experiment', 'run', 'psd_z_sensitivity', 'psd_linearity', '--quick',
                 '--jobs', '2', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(':')[0] for line in out] == ['psd_z_sensitivity', 'psd_linearity']
    assert (tmp_path / 'psd_linearity.json').exists() and (tmp_path / 'psd_linearity.png').exists()
    assert main(['experiment', 'run', 'no_such_experiment', '--out', str(tmp_path)]) == 2
    assert 'unknown experiment(s): no_such_experiment' in capsys.readouterr().out


@pytest.mark.parametrize('quick', [True, False])
def test_summary_md_says_which_seed_and_whether_the_runs_were_quick(tmp_path, monkeypatch,
                                                                    quick):
    result = ExperimentResult({}, [PaperComparison('Table 9', 'q', '1', '1', 'agrees')])
    monkeypatch.setattr(registry, '_REGISTRY', {})
    registry.experiment('registry_test_header', 'one row')(lambda out, seed, quick: result)
    registry.run_all(tmp_path, 7, quick, log=lambda line: None)
    first = (tmp_path / 'summary.md').read_text().splitlines()[0]
    assert 'seed 7' in first
    assert ('--quick' in first) is quick and ('full runs' in first) is not quick
