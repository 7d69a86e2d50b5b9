"""``trackerpose experiment list | run NAME... | all --out DIR | montecarlo NAME --seeds 1-20``."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from trackerpose_ros.cli import bounded
from trackerpose_ros.experiments.montecarlo import monte_carlo, parse_seeds
from trackerpose_ros.experiments.registry import experiments, run_all, run_many

_SEEDS_FORMAT = 'expected N, A-B with A <= B, or a comma list of these (no seed twice)'


def _seed_list(text: str) -> list[int]:
    """The argparse type of ``montecarlo --seeds``: at least two distinct seeds >= 0."""
    try:
        seeds = parse_seeds(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{_SEEDS_FORMAT}; got {text!r}') from None
    if len(seeds) < 2:
        raise argparse.ArgumentTypeError(f'Monte-Carlo needs at least two seeds; got {text!r}')
    if min(seeds) < 0:
        raise argparse.ArgumentTypeError(f'seeds must be >= 0; got {text!r}')
    return seeds


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='action', required=True)
    sub.add_parser('list', help='list the experiments')
    run = sub.add_parser('run', help='run named experiments')
    run.add_argument('names', nargs='+', metavar='NAME',
                     help="experiment names ('trackerpose experiment list' shows them)")
    every = sub.add_parser('all', help='run every experiment and write summary.md')
    carlo = sub.add_parser('montecarlo', help='run one experiment with many seeds and write the '
                           'statistics of its numbers (NAME_montecarlo.json/.md/.png)')
    carlo.add_argument('name', metavar='NAME')
    carlo.add_argument('--seeds', type=_seed_list, default='1-10', metavar='SEEDS',
                       help="the seeds: NAME runs once per seed, each seed being the master seed "
                            "of every random source of that run (what --seed is to 'experiment "
                            "run'), e.g. '1-20' or '3,7,11' (default %(default)s)")
    carlo.add_argument('--jobs', type=bounded(int, 1), default=2,
                       help='worker processes (default %(default)s)')
    for p, jobs in ((run, 1), (every, 2)):
        p.add_argument('--jobs', type=bounded(int, 1), default=jobs,
                       help='experiments run at a time, each in its own worker process '
                            f'(default {jobs}; 1: one after the other in this process)')
        p.add_argument('--seed', type=bounded(int, 0), default=42,
                       help='master seed of every random source, >= 0 (default %(default)s; '
                            "'experiment montecarlo' takes --seeds instead)")
    for p, what in ((run, 'a PNG and a JSON per experiment'),
                    (every, 'a PNG and a JSON per experiment, and summary.md'),
                    (carlo, 'NAME/seed_S/ per seed, and NAME_montecarlo.json / .md / .png')):
        p.add_argument('--out', type=Path, default=Path('out/experiments'), metavar='DIR',
                       help=f'output directory: {what} (default: %(default)s in the current '
                            'directory)')
        p.add_argument('--quick', action='store_true', help='shorter runs (for smoke tests)')


def _unwritable(out: Path) -> str | None:
    """Why no file can be written in ``out`` (created with its parents if missing), or None."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        return f'--out {out}: cannot write there: {exc.strerror or exc}'
    return None


def run(args: argparse.Namespace) -> int:
    known = experiments()
    if args.action == 'list':
        for name, exp in known.items():
            print(f'{name:24s} {exp.description}')
        return 0
    if args.action == 'montecarlo' and args.name not in known:
        print(f'unknown experiment {args.name}; known: {", ".join(known)}')
        return 2
    unknown = [n for n in args.names if n not in known] if args.action == 'run' else []
    if unknown:
        print(f'unknown experiment(s): {", ".join(unknown)}; known: {", ".join(known)}')
        return 2
    problem = _unwritable(args.out)
    if problem:
        print(f'trackerpose experiment {args.action}: {problem}', file=sys.stderr)
        return 2
    if args.action == 'all':
        run_all(args.out, args.seed, args.quick, log=_progress, jobs=args.jobs)
        print(f'wrote {args.out}/summary.md')
        return 0
    if args.action == 'montecarlo':
        table = monte_carlo(args.name, args.seeds, args.out, args.quick, args.jobs,
                            log=lambda line: print(line, file=sys.stderr, flush=True))
        print(f'{args.name}: {len(args.seeds)} seeds, {len(table)} quantities; wrote '
              f'{args.out}/{args.name}_montecarlo.md, .json and .png')
        return 0
    for record in run_many(args.names, args.out, args.seed, args.quick, args.jobs, _progress):
        print(f'{record["experiment"]}: wrote {args.out}/{record["experiment"]}.json and '
              f'{", ".join(record["figures"])} in {record["wall_time_s"]:.1f} s')
    return 0


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
