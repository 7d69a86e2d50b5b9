"""The per-trigger modules compiled with mypyc, and the choice between them and their sources.

The modules of :data:`COMPILED_MODULES` (the blocks every trigger runs: head, PSD, centroid,
controller, the scenario they sample, the offline runner) are compiled to C extensions by
``setup.py`` when mypyc is at hand (``pip install -e .`` and ``colcon build`` do it; the
compiled code is the same source, so nodes and runner stay bit for bit equal). The build
records a SHA-256 of each source as mypyc translated it in :data:`MANIFEST`, once the extensions
are built (a build that fails leaves the old record). At import (``trackerpose_ros/__init__``)
:func:`select` keeps the compiled modules only if every source still has its recorded hash;
otherwise (a source edited after the build, ``TRACKERPOSE_PURE_PYTHON=1``, no build) all of
them are imported from their sources, so a stale extension never shadows an edit. Compiled
modules call each other natively, hence all or none.

No import of numpy or of the rest of the package here: ``setup.py`` runs this file alone.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
MANIFEST = PACKAGE_DIR / 'compiled_sources.json'
PURE_PYTHON_ENV = 'TRACKERPOSE_PURE_PYTHON'

COMPILED_MODULES = tuple(f'trackerpose_ros.{name}' for name in (
    'calibration.nest_scenario', 'core.centroid', 'core.clock', 'core.command_latency',
    'core.devices', 'core.direction_predictor', 'core.distance_modes', 'core.encoder',
    'core.environment', 'core.error_models', 'core.fuzzy', 'core.imu', 'core.kinematics',
    'core.lqr', 'core.mirror_control', 'core.motor', 'core.obstacles', 'core.occlusion',
    'core.params', 'core.pid', 'core.psd', 'core.quaternion', 'core.randomness',
    'core.reflectors', 'core.refractive_index', 'core.robot_motion', 'core.scenario',
    'core.spherical', 'core.target_search', 'core.tracker_head', 'core.tracker_status',
    'core.trajectory', 'core.transport', 'core.trigger_table', 'core.vibration',
    'core.visibility', 'core.warmup', 'sim.rig', 'sim.scenario_feed'))


class StaleBuildWarning(UserWarning):
    """The compiled modules do not match their sources; the sources run instead."""


def source_path(module: str) -> Path:
    """The ``.py`` file of a module of :data:`COMPILED_MODULES`."""
    return PACKAGE_DIR.joinpath(*module.split('.')[1:]).with_suffix('.py')


def source_digests() -> dict[str, str]:
    """SHA-256 of each compiled module's source, by module name."""
    return {module: hashlib.sha256(source_path(module).read_bytes()).hexdigest()
            for module in COMPILED_MODULES}


def write_manifest(digests: dict[str, str], path: Path | str = MANIFEST) -> None:
    """Record the digests of the compiled sources (``setup.py``, once they are built)."""
    Path(path).write_text(json.dumps(digests, indent=1, sort_keys=True) + '\n')


def _has_extension(module: str) -> bool:
    stem = source_path(module).with_suffix('')
    return any(stem.with_name(stem.name + suffix).is_file()
               for suffix in importlib.machinery.EXTENSION_SUFFIXES)


def stale_reason() -> str | None:
    """Why the compiled modules cannot be used (None: they match their sources)."""
    if os.environ.get(PURE_PYTHON_ENV, '') not in ('', '0'):
        return f'{PURE_PYTHON_ENV} is set'
    if not MANIFEST.is_file() or not all(_has_extension(m) for m in COMPILED_MODULES):
        return 'not compiled (mypyc was not at hand when the package was built)'
    recorded = json.loads(MANIFEST.read_text())
    changed = [m for m, digest in source_digests().items() if recorded.get(m) != digest]
    if changed:
        names = ', '.join(str(source_path(m).relative_to(PACKAGE_DIR)) for m in changed[:3])
        more = f' and {len(changed) - 3} more' if len(changed) > 3 else ''
        return f'{names}{more} changed since the compiled build'
    return None


class _SourceFinder:
    """Meta-path finder importing the modules of :data:`COMPILED_MODULES` from their sources."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        if name not in COMPILED_MODULES:
            return None
        return importlib.util.spec_from_file_location(name, source_path(name))


# What this process runs: 'compiled' or 'pure Python (<why>)'; set by :func:`select`.
mode = 'unselected'


def select() -> str:
    """Choose compiled modules or their sources for this process (once); returns :data:`mode`."""
    global mode
    if mode != 'unselected':
        return mode
    reason = stale_reason()
    if reason is None:
        mode = 'compiled'
        return mode
    sys.meta_path.insert(0, _SourceFinder())
    mode = f'pure Python ({reason})'
    if MANIFEST.is_file() and os.environ.get(PURE_PYTHON_ENV, '') in ('', '0'):
        warnings.warn(f'trackerpose_ros: {reason}; running the sources, about twice as slow '
                      '(`make setup` or `pip install -e .` rebuilds)', StaleBuildWarning,
                      stacklevel=2)
    return mode
