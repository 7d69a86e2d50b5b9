"""``trackerpose experiment list | run NAME... | all --out DIR | montecarlo NAME --seeds 1-20``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from trackerpose_ros.experiments.montecarlo import monte_carlo, parse_seeds
from trackerpose_ros.experiments.registry import experiments, run_all, run_many


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='action', required=True)
    sub.add_parser('list', help='list the experiments')
    run = sub.add_parser('run', help='run named experiments')
    run.add_argument('names', nargs='+', metavar='NAME')
    every = sub.add_parser('all', help='run every experiment and write summary.md')
    carlo = sub.add_parser('montecarlo', help='run one experiment with many seeds and write the '
                           'statistics of its numbers (NAME_montecarlo.json/.md/.png)')
    carlo.add_argument('name', metavar='NAME')
    carlo.add_argument('--seeds', type=parse_seeds, default=parse_seeds('1-10'),
                       help="seeds, e.g. '1-20' or '3,7,11' (default 1-10)")
    carlo.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    for p, jobs in ((run, 1), (every, 2)):
        p.add_argument('--jobs', type=int, default=jobs,
                       help='experiments run at a time, each in its own worker process '
                            f'(default {jobs}; 1: one after the other in this process)')
    for p in (run, every, carlo):
        p.add_argument('--out', type=Path, default=Path('out/experiments'),
                       help='output directory (PNG + JSON per experiment)')
        p.add_argument('--seed', type=int, default=42, help='seed of every random source')
        p.add_argument('--quick', action='store_true', help='shorter runs (for smoke tests)')


def run(args: argparse.Namespace) -> int:
    known = experiments()
    if args.action == 'list':
        for name, exp in known.items():
            print(f'{name:24s} {exp.description}')
        return 0
    if args.action == 'all':
        run_all(args.out, args.seed, args.quick, log=_progress, jobs=args.jobs)
        print(f'wrote {args.out}/summary.md')
        return 0
    if args.action == 'montecarlo':
        if args.name not in known:
            print(f'unknown experiment {args.name}; known: {", ".join(known)}')
            return 2
        table = monte_carlo(args.name, args.seeds, args.out, args.quick, args.jobs,
                            log=lambda line: print(line, file=sys.stderr, flush=True))
        print(f'{args.name}: {len(args.seeds)} seeds, {len(table)} quantities; wrote '
              f'{args.out}/{args.name}_montecarlo.md, .json and .png')
        return 0
    unknown = [n for n in args.names if n not in known]
    if unknown:
        print(f'unknown experiment(s): {", ".join(unknown)}; known: {", ".join(known)}')
        return 2
    for record in run_many(args.names, args.out, args.seed, args.quick, args.jobs, _progress):
        print(f'{record["experiment"]}: wrote {args.out}/{record["experiment"]}.json and '
              f'{", ".join(record["figures"])} in {record["wall_time_s"]:.1f} s')
    return 0


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
