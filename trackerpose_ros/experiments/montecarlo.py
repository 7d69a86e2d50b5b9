"""Monte-Carlo over seeds: one experiment run with many seeds, and the statistics of its numbers.

Every run is an ordinary :func:`~trackerpose_ros.experiments.registry.run_experiment` into its own
directory (``OUT/NAME/seed_S``), so each seed's JSON and figure stay inspectable. The scalar
numbers of the runs (nested keys joined with ``.``, list elements as ``key[i]``) are collected
and summarised per quantity: mean, sample standard deviation, minimum, maximum and the 95 %
confidence interval of the mean (Student t). Runs are spread over ``jobs`` worker processes (the
rig is single-threaded; the machine has two cores).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from trackerpose_ros.experiments.registry import in_workers, run_in_worker


@dataclass(frozen=True)
class QuantityStatistics:
    """Statistics of one number over the seeds."""

    quantity: str
    count: int
    mean: float
    std: float
    minimum: float
    maximum: float
    ci95_low: float
    ci95_high: float


def scalar_numbers(numbers: Mapping[str, Any], prefix: str = '') -> dict[str, float]:
    """The finite scalar leaves of an experiment's ``numbers`` by dotted key."""
    out: dict[str, float] = {}
    for key, value in numbers.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(scalar_numbers(value, f'{name}.'))
        elif isinstance(value, (list, tuple)):
            for i, element in enumerate(value):
                if isinstance(element, Mapping):
                    out.update(scalar_numbers(element, f'{name}[{i}].'))
                elif _is_number(element):
                    out[f'{name}[{i}]'] = float(element)
        elif _is_number(value):
            out[name] = float(value)
    return out


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def summarise(runs: Iterable[Mapping[str, float]]) -> list[QuantityStatistics]:
    """Per quantity present in at least two runs: mean, std (ddof 1), range, 95 % CI of the mean."""
    values: dict[str, list[float]] = {}
    for run in runs:
        for key, value in run.items():
            values.setdefault(key, []).append(value)
    out = []
    for key in sorted(values):
        x = np.asarray(values[key])
        if x.size < 2:
            continue
        mean, std = float(x.mean()), float(x.std(ddof=1))
        half = float(stats.t.ppf(0.975, x.size - 1)) * std / math.sqrt(x.size)
        out.append(QuantityStatistics(key, int(x.size), mean, std, float(x.min()),
                                      float(x.max()), mean - half, mean + half))
    return out


def run_seeds(name: str, seeds: list[int], out_dir: Path, quick: bool = False, jobs: int = 1,
              log: Callable[[str], None] = print) -> dict[int, dict]:
    """Run experiment ``name`` once per seed into ``out_dir/name/seed_S``; records by seed."""
    base = Path(out_dir) / name
    records: dict[int, dict] = {}
    calls = [(name, base / f'seed_{seed}', seed, quick) for seed in seeds]
    for (_, _, seed, _), record in in_workers(run_in_worker, calls, jobs):
        records[seed] = record
        log(f'{name}: seed {seed} done ({len(records)}/{len(seeds)}, '
            f'{record["wall_time_s"]:.1f} s)')
    return records


def markdown_table(name: str, table: list[QuantityStatistics]) -> str:
    lines = [f'# Monte-Carlo: `{name}`', '',
             '| quantity | n | mean | std | min | max | 95 % CI of the mean |',
             '|---|---|---|---|---|---|---|']
    for q in table:
        lines.append(f'| {q.quantity} | {q.count} | {q.mean:.6g} | {q.std:.3g} | '
                     f'{q.minimum:.6g} | {q.maximum:.6g} | [{q.ci95_low:.6g}, {q.ci95_high:.6g}] |')
    return '\n'.join(lines) + '\n'


def plot(name: str, table: list[QuantityStatistics], runs: dict[int, dict[str, float]],
         path: Path, limit: int = 24) -> None:
    """Each quantity's seeds as points relative to its mean (in standard deviations)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    shown = [q for q in table if q.std > 0.0][:limit]
    fig, ax = plt.subplots(figsize=(9, 0.32 * max(len(shown), 4) + 1.2))
    for row, q in enumerate(shown):
        z = [(run[q.quantity] - q.mean) / q.std for run in runs.values() if q.quantity in run]
        ax.plot(z, np.full(len(z), row), 'o', ms=3, alpha=0.6, color='tab:blue')
    ax.set_yticks(range(len(shown)), [q.quantity for q in shown], fontsize=7)
    ax.axvline(0.0, color='k', lw=0.8)
    ax.set_xlabel('(value − mean) / std over the seeds')
    ax.set_title(f'{name}: {len(runs)} seeds'
                 + (f' (first {limit} of {len(table)} quantities)' if len(table) > limit else ''))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def monte_carlo(name: str, seeds: list[int], out_dir: Path, quick: bool = False, jobs: int = 1,
                log: Callable[[str], None] = print) -> list[QuantityStatistics]:
    """Run the seeds, then write ``NAME_montecarlo.json``, ``.md`` and ``.png`` into
    ``out_dir``; returns the table."""
    if len(seeds) < 2:
        raise ValueError(f'Monte-Carlo needs at least two seeds, got {seeds!r}')
    records = run_seeds(name, seeds, out_dir, quick, jobs, log)
    runs = {seed: scalar_numbers(records[seed]['numbers']) for seed in sorted(records)}
    table = summarise(runs.values())
    out_dir = Path(out_dir)
    (out_dir / f'{name}_montecarlo.json').write_text(json.dumps(
        {'experiment': name, 'seeds': sorted(records), 'quick': quick,
         'statistics': [asdict(q) for q in table],
         'runs': {str(s): r for s, r in runs.items()}}, indent=2) + '\n')
    (out_dir / f'{name}_montecarlo.md').write_text(markdown_table(name, table))
    plot(name, table, runs, out_dir / f'{name}_montecarlo.png')
    return table


def parse_seeds(text: str) -> list[int]:
    """``'1-20'`` or ``'1,5,9'`` (or both, comma-separated) → the list of seeds."""
    seeds: list[int] = []
    for part in text.split(','):
        part = part.strip()
        if '-' in part[1:]:
            first, last = part.split('-', 1)
            if int(last) < int(first):
                raise ValueError(f'seed range {part!r} runs backwards')
            seeds.extend(range(int(first), int(last) + 1))
        elif part:
            seeds.append(int(part))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f'seeds {text!r} repeat a seed')
    return seeds

