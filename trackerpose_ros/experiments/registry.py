"""Registry of experiments and the files every experiment writes.

An experiment is a function ``run(out_dir, seed, quick) -> ExperimentResult`` registered with
:func:`experiment`. It writes ``NAME.png`` itself (matplotlib, Agg); the registry writes
``NAME.json`` (its numbers, the seed and the rows comparing it with the paper) and, for
``all``, ``summary.md`` with one row per paper table/figure.
"""

from __future__ import annotations

import importlib
import json
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

# Modules that register experiments (imported on first use).
EXPERIMENT_MODULES: tuple[str, ...] = (
    'trackerpose_ros.experiments.psd_bench',
    'trackerpose_ros.experiments.errors',
    'trackerpose_ros.experiments.path_adjustment',
    'trackerpose_ros.experiments.robot_calibration',
    'trackerpose_ros.experiments.distance_modes',
    'trackerpose_ros.experiments.warmup',
    'trackerpose_ros.experiments.uncertainty',
    'trackerpose_ros.experiments.fusion',
    'trackerpose_ros.experiments.control',
    'trackerpose_ros.experiments.latency',
    'trackerpose_ros.experiments.positioning_summary',
)


@dataclass(frozen=True)
class PaperComparison:
    """One row of ``summary.md``: a paper table/figure, its number, ours, and the verdict."""

    item: str        # e.g. 'Table 2', 'Fig. 6'
    quantity: str    # what is compared
    paper: str       # the paper's value, as it reports it
    ours: str        # our value, with units
    verdict: str     # 'agrees' / 'differs: why'


@dataclass
class ExperimentResult:
    numbers: dict[str, Any]
    comparisons: list[PaperComparison] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    run: Callable[[Path, int, bool], ExperimentResult]


_REGISTRY: dict[str, Experiment] = {}


def experiment(name: str, description: str) -> Callable:
    """Register ``run(out_dir, seed, quick) -> ExperimentResult`` under ``name``."""
    def register(run: Callable[[Path, int, bool], ExperimentResult]) -> Callable:
        _REGISTRY[name] = Experiment(name, description, run)
        return run
    return register


def experiments() -> dict[str, Experiment]:
    """Every registered experiment by name."""
    for module in EXPERIMENT_MODULES:
        importlib.import_module(module)
    return dict(sorted(_REGISTRY.items()))


def _jsonable(value: Any) -> Any:
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and value != value:
        return None
    return value


def run_experiment(name: str, out_dir: Path, seed: int = 42, quick: bool = False) -> dict:
    """Run one experiment into ``out_dir``; write and return its JSON record."""
    known = experiments()
    if name not in known:
        raise KeyError(f'unknown experiment {name!r}; known: {", ".join(known)}')
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result = known[name].run(out_dir, seed, quick)
    record = {
        'experiment': name, 'description': known[name].description, 'seed': seed,
        'quick': quick, 'wall_time_s': round(time.perf_counter() - start, 3),
        'numbers': _jsonable(result.numbers),
        'comparisons': [asdict(c) for c in result.comparisons],
        'figures': result.figures or [f'{name}.png'],
    }
    (out_dir / f'{name}.json').write_text(json.dumps(record, indent=2) + '\n')
    return record


def summary_markdown(records: list[dict]) -> str:
    """The ``summary.md`` table: one row per compared paper item."""
    lines = ['| paper | quantity | paper value | ours | verdict | experiment |',
             '|---|---|---|---|---|---|']
    for record in records:
        for row in record['comparisons']:
            lines.append(f'| {row["item"]} | {row["quantity"]} | {row["paper"]} | {row["ours"]} '
                         f'| {row["verdict"]} | `{record["experiment"]}` |')
    return '\n'.join(lines) + '\n'


def in_workers(fn: Callable[..., Any], calls: Iterable[tuple], jobs: int = 1
               ) -> Iterator[tuple[tuple, Any]]:
    """``(args, fn(*args))`` for each ``args`` of ``calls``: in order in this process with
    ``jobs`` <= 1, else as they complete in ``jobs`` worker processes (each experiment runs on
    one core; the machine has two). ``fn`` must be importable (a module-level function)."""
    if jobs <= 1:
        for args in calls:
            yield args, fn(*args)
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(fn, *args): args for args in calls}
        for future in as_completed(futures):
            yield futures[future], future.result()


def run_in_worker(name: str, out_dir: Path, seed: int, quick: bool) -> dict:
    """:func:`run_experiment` in a worker process (figures with matplotlib's Agg backend)."""
    import matplotlib
    matplotlib.use('Agg')
    return run_experiment(name, out_dir, seed, quick)


def run_many(names: Sequence[str], out_dir: Path, seed: int = 42, quick: bool = False,
             jobs: int = 1, log: Callable[[str], None] = print) -> list[dict]:
    """Run the named experiments (``jobs`` at a time); their records in the order of ``names``
    (every run is seeded, so the numbers do not depend on ``jobs``)."""
    log(f'experiments: {", ".join(names)}' + (f' ({jobs} at a time)' if jobs > 1 else ''))
    records = {}
    for (name, *_), record in in_workers(run_in_worker,
                                         [(n, out_dir, seed, quick) for n in names], jobs):
        records[name] = record
        log(f'experiment {name}: done in {record["wall_time_s"]:.1f} s '
            f'({len(records)}/{len(names)})')
    return [records[n] for n in names]


def run_all(out_dir: Path, seed: int = 42, quick: bool = False,
            log: Callable[[str], None] = print, jobs: int = 1) -> list[dict]:
    """Run every experiment (``jobs`` at a time), then write ``summary.md``."""
    records = run_many(list(experiments()), out_dir, seed, quick, jobs, log)
    kind = ('--quick: shortened runs for smoke tests, their numbers are not the reference ones'
            if quick else 'full runs')
    (Path(out_dir) / 'summary.md').write_text(
        f'# The paper\'s tables and figures, reproduced (seed {seed}; {kind})\n\n'
        + summary_markdown(records))
    return records
