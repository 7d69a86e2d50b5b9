"""What every ``trackerpose calibrate`` procedure shares: options, config, the file update."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from trackerpose_ros.calibration.files import load_calibration, save_calibration
from trackerpose_ros.cli import bounded
from trackerpose_ros.config import apply_scenario, apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.compensation import Calibration
from trackerpose_ros.core.scenario import Scenario
from trackerpose_ros.sim.rig import rig_params

DEFAULT_CALIBRATION_FILE = Path('calibration.yaml')


class ProcedureResult(NamedTuple):
    """A procedure's new calibration section, a one-line summary and its raw data."""

    section: Any
    summary: str
    data: dict[str, Any]


Procedure = Callable[[Mapping[str, Any], Calibration, bool], ProcedureResult]


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--config', type=Path, default=None,
                        help='rig config (default: config/rig.yaml)')
    parser.add_argument('--scenario', default=None,
                        help='scenario merged over the config (e.g. errors)')
    parser.add_argument('--calibration', type=Path, default=DEFAULT_CALIBRATION_FILE,
                        help='calibration file to update (default: %(default)s)')
    parser.add_argument('--seed', type=bounded(int, 0), default=None,
                        help="seed of the emulated rig, >= 0 (default: the config's)")
    parser.add_argument('--quick', action='store_true', help='short dwells (smoke test)')


def load_config(args: argparse.Namespace) -> dict[str, Any]:
    """The rig config of the options: file, scenario, seed."""
    path = args.config or default_config_path()
    config = load_rig_config(path)
    if args.scenario:
        config = apply_scenario(config, args.scenario, path)
    if args.seed is not None:
        config = apply_set(config, [f'all.seed={args.seed}'])
    return config


def run_procedure(args: argparse.Namespace, name: str, procedure: Procedure) -> int:
    """Run one procedure and write its section into the calibration file; the exit code."""
    try:
        config = load_config(args)
        calibration = (load_calibration(args.calibration) if args.calibration.is_file()
                       else Calibration())
        result = procedure(config, calibration, args.quick)
    except (ValueError, FileNotFoundError) as exc:
        print(f'calibrate {name}: {exc}')
        return 2
    try:
        save_calibration(args.calibration,
                         dataclasses.replace(calibration, **{name: result.section}))
    except OSError as exc:
        print(f'calibrate {name}: --calibration {args.calibration}: cannot write '
              f'{exc.filename or args.calibration}: {exc.strerror or exc}')
        return 2
    print(f'calibrate {name}: {result.summary}; wrote {args.calibration}')
    return 0


def parked_smr_m(config: Mapping[str, Any]) -> np.ndarray:
    """Where the SMR is with the robot at its pose at τ = 0 (the default nest)."""
    return np.array(Scenario(rig_params(config).scenario).smr_position(0.0))


def floats(values: Any) -> tuple[float, ...]:
    """Plain floats for a calibration section (YAML cannot write numpy scalars)."""
    return tuple(float(v) for v in np.ravel(values))
