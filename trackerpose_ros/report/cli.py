"""``trackerpose report BAG [--out DIR]``: plot a recorded rig run and summarise it.

Writes ``DIR/summary.md`` and one PNG per aspect the bag has (``overview``, ``positions``,
``errors``, ``spot``, ``effort``, ``environment``), and prints the summary. Needs no ROS: the bag
is read with rosbags. An unreadable bag prints ``error: …`` and exits with status 1; an output
folder that cannot be written, with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.report.extract import read_run
from trackerpose_ros.report.figures import FIGURES
from trackerpose_ros.report.series import NS_PER_S
from trackerpose_ros.report.summary import comparisons, markdown

EXIT_BAG_ERROR = 1


def default_out_dir(bag: Path) -> Path:
    """``runs/bag1`` → ``runs/bag1_report``; ``x.mcap`` → ``x_report``."""
    return bag.with_name(f'{bag.stem if bag.is_file() else bag.name}_report')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', type=Path, help='bag folder, or a lone .mcap / .db3 file')
    parser.add_argument('--out', type=Path, metavar='DIR',
                        help='where to write summary.md and the PNGs (default: BAG_report '
                             'next to the bag)')
    parser.add_argument('--tolerance', type=float, default=0.0, metavar='S',
                        help='match an estimate with the nearest truth sample within S seconds '
                             '(default 0: equal stamps only)')
    parser.add_argument('--dpi', type=int, default=100, help='resolution of the PNGs')


def write_report(bag: Path, out_dir: Path, tolerance_s: float = 0.0, dpi: int = 100) -> str:
    """Write the report of ``bag`` into ``out_dir``; returns the summary text."""
    run = read_run(bag)
    comps = comparisons(run, round(tolerance_s * NS_PER_S))
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in FIGURES.items():
        fig = make(run, comps)
        if fig is not None:
            fig.savefig(out_dir / f'{name}.png', dpi=dpi)
            written.append(f'{name}.png')
    text = markdown(run, comps, written)
    (out_dir / 'summary.md').write_text(text)
    return text


def run(args: argparse.Namespace) -> int:
    if args.tolerance < 0:
        print(f'error: --tolerance {args.tolerance:g}: must be >= 0', file=sys.stderr)
        return 2
    out_dir = args.out or default_out_dir(args.bag)
    try:
        text = write_report(args.bag, out_dir, args.tolerance, args.dpi)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return EXIT_BAG_ERROR
    except OSError as err:
        print(f'error: --out {out_dir}: cannot write {err.filename or out_dir}: '
              f'{err.strerror or err}', file=sys.stderr)
        return 2
    print(text, end='')
    print(f'wrote {out_dir}/summary.md and its figures')
    return 0
