"""``trackerpose bench``: measure the rig and the middleware side by side, on this machine."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

from trackerpose_ros import config as cfg
from trackerpose_ros.bench import report as rep
from trackerpose_ros.bench.soak import soak_settings
from trackerpose_ros.bench.suite import FULL, LAYOUTS, OPTIONAL_PARTS, PARTS, QUICK, run_bench
from trackerpose_ros.middleware import use_dds_profile
from trackerpose_ros.orchestrator import build_config, replacement_option
from trackerpose_ros.schema import check_config


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(',') if n.strip())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``trackerpose bench``."""
    parser.description = (
        'Measure, one after the other in one run: raw rclpy publisher -> subscriber '
        'throughput; the bare 4-delivery forwarding chain at 1 kHz in separate processes and '
        'composed; the hollow graph (the rig\'s topics, types and publishing pattern without its '
        'computation: the middleware floor of this graph) in both layouts, realtime and '
        'lockstep; the realtime rig (trigger rate, lost samples by stamp grid, trigger -> '
        'command / fused pose latency from an outside listener, CPU and peak RSS per process) '
        'in both layouts; the lockstep rig; how long each rig run took to start; each node\'s '
        'start-up (its module imported in a fresh interpreter: time, RSS, scipy loaded); the '
        'offline runner; EKF update cost; recorder '
        'throughput. Prints a Markdown table with the machine and the load average of each '
        'figure.')
    parser.add_argument('--quick', action='store_true',
                        help='short runs (realtime rig 10 s instead of 60 s, ...)')
    parser.add_argument('--json', type=Path, metavar='FILE', help='write the report as JSON')
    parser.add_argument('--figure', type=Path, metavar='FILE',
                        help='latency figure (default: OUT_DIR/bench_latency.png)')
    parser.add_argument('--table', type=Path, metavar='FILE', help='write the Markdown table')
    parser.add_argument('--out-dir', type=Path, metavar='DIR',
                        help='run directories and logs (default: a fresh temporary directory)')
    parser.add_argument('--config', type=Path, metavar='FILE',
                        help='rig config (default: config/rig.yaml)')
    parser.add_argument('--scenario', metavar='NAME', help='merge scenarios/NAME.yaml over it')
    parser.add_argument('--set', nargs='+', action='extend', default=[], dest='sets',
                        metavar='NODE.PARAM=VALUE', help='override a rig parameter')
    parser.add_argument('--replace', type=replacement_option, action='append', default=[],
                        metavar='NODE=COMMAND',
                        help='run COMMAND instead of NODE in the rig runs (as trackerpose rig '
                             '--replace): your own node measured in the rig')
    parser.add_argument('--parts', type=_names, default=PARTS, metavar='A,B',
                        help=f'measure only these (of {",".join(PARTS + OPTIONAL_PARTS)})')
    parser.add_argument('--split', action='store_true',
                        help='also run the rig split across two network namespaces joined by a '
                             'veth pair (estimator and controller on the second "host"): '
                             'trigger -> command / fused pose latency and lockstep triggers/s '
                             'next to the single-host figures (needs root; skipped otherwise)')
    parser.add_argument('--soak', action='store_true',
                        help='instead of the bench: the realtime rig (composed, '
                             'real_time_factor 0.25 unless set) for --soak-duration s of wall '
                             'time, sampling RSS per process and messages per topic; reports '
                             'memory growth [MiB/h], rate drift, lost samples by stamp grid; '
                             'JSON (--json, default OUT_DIR/soak.json), figure (--figure, '
                             'default OUT_DIR/soak.png), --table')
    parser.add_argument('--soak-duration', type=float, default=1800.0, metavar='S',
                        help='soak wall time (default 1800 s)')
    parser.add_argument('--layouts', type=_names, default=LAYOUTS, metavar='A,B',
                        help=f'process layouts of the chain and the rig (of {",".join(LAYOUTS)})')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='realtime rig duration (default 60 s, --quick 10 s)')
    parser.add_argument('--domain-id', type=int, metavar='N',
                        help='ROS_DOMAIN_ID (default: inherited, else a free one in 100-200)')


def run(args: argparse.Namespace) -> int:
    """Run the bench; print the table; 0 on success, 2 on a bad option or config."""
    from trackerpose_ros.testing.domain import DomainLease

    try:
        parts = args.parts + (('split',) if args.split and 'split' not in args.parts else ())
        settings = dataclasses.replace(QUICK if args.quick else FULL, parts=parts,
                                       layouts=args.layouts)
        if args.duration is not None:
            if not args.duration > 0:
                raise ValueError(f'--duration {args.duration!r}: must be positive')
            settings = dataclasses.replace(settings, realtime_duration_s=args.duration)
        soak = soak_settings(args.soak_duration) if args.soak else None
        config = build_config(args.config, args.scenario, args.sets)
        check_config(config)  # before any part runs (the rig runs check it again)
        unknown = [name for name, _ in args.replace if name not in config or name == '/**']
        if unknown:
            raise ValueError(f'--replace {unknown[0]}: not a node of the rig config (nodes: '
                             f'{", ".join(n for n in config if n != "/**")})')
    except cfg.ParameterError as exc:
        print(f'trackerpose bench: error: {cfg.locate(exc, args.config, args.scenario, args.sets)}',
              file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as exc:
        print(f'trackerpose bench: error: {exc}', file=sys.stderr)
        return 2
    lease = None
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    elif 'ROS_DOMAIN_ID' not in os.environ:
        lease = DomainLease(range(100, 201))
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    use_dds_profile()
    out_dir = args.out_dir or Path(tempfile.mkdtemp(prefix='trackerpose_bench_'))

    def say(line: str) -> None:
        print(f'[bench] {line}', file=sys.stderr, flush=True)

    say(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}; run directories in {out_dir}')
    try:
        if soak is not None:
            return _soak(args, config, soak, out_dir, say)
        report = run_bench(config, settings, out_dir, say, replace=dict(args.replace))
    finally:
        if lease is not None:
            lease.release()
    text = rep.table(report)
    print(text)
    if args.table:
        args.table.write_text(text)
    if args.json:
        rep.write_json(report, args.json)
    figure = rep.figure(report, args.figure or out_dir / 'bench_latency.png')
    if figure is not None:
        say(f'latency figure: {figure}')
    return 0


def _soak(args: argparse.Namespace, config, settings, out_dir: Path, say) -> int:
    from trackerpose_ros.bench import soak

    report = soak.run_soak(config, out_dir, settings, say)
    text = soak.table(report)
    print(text)
    if args.table:
        args.table.write_text(text)
    json_path, figure = args.json or out_dir / 'soak.json', args.figure or out_dir / 'soak.png'
    soak.write(report, json_path, figure)
    say(f'soak report: {json_path}, figure: {figure}')
    return 0
