"""The mypyc-compiled per-trigger modules: in use where the package is built, equal to their
sources to the last bit, and never used once a source differs from the build."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import pytest

from trackerpose_ros import compilation

# A run of the default rig with the compensator and the EKF (the runner's stages), 0.6 s with a
# beam break in it; every number of every recorded signal is hashed.
RUN = """
import hashlib, json, numpy as np
from trackerpose_ros import compilation
from trackerpose_ros.config import apply_set, default_config_path, load_rig_config
from trackerpose_ros.core.compensation import CompensatorParams, EnvironmentCompensator
from trackerpose_ros.core.ekf import EkfParams
from trackerpose_ros.sim.fusion_stage import FusionFrontEnd, FusionStage
from trackerpose_ros.sim.rig import CompensatorStage, Recording, Rig, rig_params
params = rig_params(apply_set(load_rig_config(default_config_path()),
                              ['all.occlusion.windows_s=[0.3, 0.4]']))
recording = Recording()
stage = FusionStage(FusionFrontEnd(EkfParams(), params.scenario.robot, params.scenario.timing),
                    recording)
stages = [CompensatorStage(EnvironmentCompensator(CompensatorParams()), stage.tap(recording),
                           covariance=True), stage]
Rig(params, stages=stages).run(0.6, recording=recording)
stage.flush()
def flat(value):
    # Every number of a recorded value, exactly (repr of a float round-trips).
    if isinstance(value, (tuple, list, np.ndarray)):
        return [x for item in value for x in flat(item)]
    if hasattr(value, '__dataclass_fields__'):
        return [x for f in value.__dataclass_fields__ for x in flat(getattr(value, f))]
    return [repr(float(value))]
digests = {name: hashlib.sha256(repr((recording.stamps(name).tolist(),
                                       [flat(v) for v in recording.values(name)])).encode()
                                ).hexdigest() for name in recording.names()}
print(json.dumps({'mode': compilation.mode, 'digests': digests}))
"""


def run_rig(pure: bool) -> dict:
    env = dict(os.environ)
    env.pop(compilation.PURE_PYTHON_ENV, None)
    if pure:
        env[compilation.PURE_PYTHON_ENV] = '1'
    done = subprocess.run([sys.executable, '-c', RUN], env=env, capture_output=True, text=True,
                          timeout=300, check=True)
    return json.loads(done.stdout)


def test_this_installation_runs_the_compiled_modules():
    """`make setup` builds them (CI too): the runner's speed in the bench depends on it."""
    assert compilation.mode == 'compiled', compilation.mode
    for name in compilation.COMPILED_MODULES:
        module = sys.modules.get(name) or __import__(name, fromlist=['_'])
        assert not module.__file__.endswith('.py'), name


def test_compiled_and_source_runs_are_equal_to_the_last_bit():
    """The interpreter running the sources is the second implementation of every block."""
    compiled, pure = run_rig(pure=False), run_rig(pure=True)
    assert compiled['mode'] == 'compiled'
    assert pure['mode'].startswith('pure Python')
    assert {'/psd/centroid', '/tracker/spherical', '/tracker/point', '/tracker/point_cov',
            '/fusion/odom', '/imu/data'} <= set(compiled['digests'])
    assert compiled['digests'] == pure['digests']


def test_a_source_that_differs_from_the_build_makes_every_module_run_from_source(
        tmp_path, monkeypatch):
    recorded = compilation.source_digests()
    changed = compilation.COMPILED_MODULES[3]
    recorded[changed] = hashlib.sha256(b'an older version').hexdigest()
    manifest = tmp_path / 'compiled_sources.json'
    manifest.write_text(json.dumps(recorded))
    monkeypatch.setattr(compilation, 'MANIFEST', manifest)
    monkeypatch.setattr(compilation, '_has_extension', lambda module: True)
    reason = compilation.stale_reason()
    assert reason == f'{compilation.source_path(changed).relative_to(compilation.PACKAGE_DIR)} ' \
        'changed since the compiled build'
    manifest.write_text(json.dumps(compilation.source_digests()))
    assert compilation.stale_reason() is None
    monkeypatch.setenv(compilation.PURE_PYTHON_ENV, '1')
    assert compilation.stale_reason() == f'{compilation.PURE_PYTHON_ENV} is set'


@pytest.mark.parametrize('env', [{'TRACKERPOSE_PURE_PYTHON': '1'}, {}])
def test_a_process_imports_the_sources_or_the_extensions_all_together(env):
    script = ('import trackerpose_ros, sys; from trackerpose_ros import compilation as c\n'
              'import trackerpose_ros.sim.rig\n'
              'print(sorted({sys.modules[m].__file__.endswith(".py") for m in c.COMPILED_MODULES'
              ' if m in sys.modules}))')
    base = {k: v for k, v in os.environ.items() if k != compilation.PURE_PYTHON_ENV}
    out = subprocess.run([sys.executable, '-c', script], env={**base, **env},
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.strip() == ('[True]' if env else '[False]')
