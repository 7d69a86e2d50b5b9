"""Costs without the graph: node start-up, the offline runner, the EKF per measurement type,
the recorder.

* :func:`node_startup`: each rig node's module imported in a fresh interpreter, as its process
  starts it: import time, the interpreter's whole run and peak RSS (min/max over repeats), and
  which scipy subpackages it loaded (a rig start runs ~11 of these on 2 cores).

* :func:`offline_runner`: ``Rig(rig_params(config), parallel=...).run(duration_s)``
  (:mod:`trackerpose_ros.sim.rig`): rig seconds per wall second, and per CPU second of this
  process (on a shared machine the wall figure carries the other work; the CPU one less so).
* :func:`ekf_costs`: ``ErrorStateEkf`` (:mod:`trackerpose_ros.core.ekf`) with the rig's
  parameters, fed the scenario's true motion: median wall time per ``predict`` (with and
  without an IMU sample), tracker point update and encoder update.
* :func:`recorder_throughput`: a ``bag_recorder`` process with ``all_topics`` under the rig-like
  load of :mod:`trackerpose_ros.bag.loadgen` at increasing scales; the highest message rate that
  was recorded without losing a message.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from trackerpose_ros.orchestrator import child_environment


@dataclass(frozen=True)
class OfflineResult:
    duration_s: float
    wall_s: float
    cpu_s: float

    @property
    def real_time_factor(self) -> float:
        return self.duration_s / self.wall_s

    def as_dict(self) -> dict:
        return {'duration_s': self.duration_s, 'wall_s': self.wall_s, 'cpu_s': self.cpu_s,
                'real_time_factor': self.real_time_factor,
                'cpu_real_time_factor': self.duration_s / self.cpu_s}


# Run in a fresh interpreter: import one module, print what it cost.
_IMPORT_PROBE = """
import importlib, json, sys, time
start = time.perf_counter()
importlib.import_module(sys.argv[1])
import_s = time.perf_counter() - start
scipy = sorted({m.split('.')[1] for m in sys.modules
                if m.startswith('scipy.') and not m.split('.')[1].startswith(('_', 'version'))})
# VmHWM: the peak RSS of this process's own memory (ru_maxrss keeps the parent's across exec).
status = open('/proc/self/status').read().split('VmHWM:')[1]
rss_kib = int(status.split()[0])
print(json.dumps({'import_s': import_s, 'rss_kib': rss_kib, 'scipy': scipy}))
"""


def node_startup(config: Mapping[str, Any], repeats: int = 3) -> dict[str, dict[str, Any]]:
    """Per node of ``config``: ``import_s`` (its module's import, fastest of ``repeats``),
    ``process_s`` (the whole interpreter run, fastest), ``rss_mib`` (peak RSS after the import)
    and ``scipy`` (the scipy subpackages the import loaded)."""
    from trackerpose_ros import config as cfg
    from trackerpose_ros.orchestrator import node_command

    out = {}
    for name in cfg.node_names(config):
        module = node_command(name)[-1]
        runs = []
        for _ in range(repeats):
            start = time.perf_counter()
            done = subprocess.run([sys.executable, '-c', _IMPORT_PROBE, module], check=True,
                                  capture_output=True, text=True, env=child_environment())
            runs.append((time.perf_counter() - start, json.loads(done.stdout)))
        out[name] = {'import_s': min(r['import_s'] for _, r in runs),
                     'process_s': min(wall for wall, _ in runs),
                     'rss_mib': max(r['rss_kib'] for _, r in runs) / 1024.0,
                     'scipy': runs[-1][1]['scipy']}
    return out


def offline_runner(config: Mapping[str, Any], duration_s: float,
                   parallel: bool = False) -> OfflineResult:
    """Run the offline runner over ``duration_s`` of scenario time; wall time taken (CPU time of
    this process: with ``parallel`` the scenario side runs in a worker, ``sim.scenario_feed``)."""
    from trackerpose_ros.sim.rig import Rig, rig_params

    with Rig(rig_params(config), parallel=parallel) as rig:
        start, cpu = time.perf_counter(), time.process_time()
        rig.run(duration_s)
        return OfflineResult(duration_s, time.perf_counter() - start, time.process_time() - cpu)


def ekf_costs(config: Mapping[str, Any], n: int) -> dict[str, float]:
    """Median wall time [µs] of each EKF step over ``n`` triggers of the scenario's motion."""
    from trackerpose_ros.core.ekf import EkfParams, ErrorStateEkf
    from trackerpose_ros.core.scenario import Scenario
    from trackerpose_ros.schema import node_parameters
    from trackerpose_ros.sim.fusion_stage import fusion_params, nominal_fk
    from trackerpose_ros.sim.rig import rig_params

    scenario_params = rig_params(config).scenario
    params = fusion_params(node_parameters(config, 'ekf_fusion')[EkfParams],
                           scenario_params.robot, scenario_params.timing)
    scenario = Scenario(scenario_params)
    ekf = ErrorStateEkf(params, nominal_fk(scenario_params.robot))
    dt_s = 1.0 / scenario_params.timing.trigger_rate_hz
    first = scenario.robot(0.0)
    ekf.initialize(first.p_smr_m, first.quaternion_xyzw, 1e-8 * np.eye(3))
    samples = [scenario.robot(i * dt_s) for i in range(n)]
    times: dict[str, list[int]] = {'predict_imu': [], 'predict_no_imu': [],
                                   'update_tracker_point': [], 'update_encoders': []}
    clock = time.perf_counter_ns
    for i, sample in enumerate(samples):
        u = np.concatenate((sample.specific_force_imu_mps2, sample.angular_rate_imu_radps))
        key = 'predict_imu' if i % 2 == 0 else 'predict_no_imu'
        start = clock()
        ekf.predict(dt_s, u if key == 'predict_imu' else None)
        times[key].append(clock() - start)
        start = clock()
        ekf.update_tracker(sample.p_smr_m)
        times['update_tracker_point'].append(clock() - start)
        if i % 4 == 0:
            start = clock()
            ekf.update_encoders(sample.q_rad)
            times['update_encoders'].append(clock() - start)
    return {k: float(np.median(v)) * 1e-3 for k, v in times.items() if v}


@dataclass(frozen=True)
class RecorderStep:
    scale: float
    offered_per_s: float
    published: int
    recorded: int

    @property
    def lost(self) -> int:
        return self.published - self.recorded

    def as_dict(self) -> dict:
        return {'scale': self.scale, 'offered_msgs_per_s': self.offered_per_s,
                'published': self.published, 'recorded': self.recorded, 'lost': self.lost}


def _recorded_count(bag: Path, topics: set[str]) -> int:
    """Messages of ``topics`` in the bag (from its ``metadata.yaml``)."""
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return sum(t['message_count'] for t in info['topics_with_message_count']
               if t['topic_metadata']['name'] in topics)


def recorder_throughput(out_dir: Path, scales: Sequence[float],
                        step_s: float) -> list[RecorderStep]:
    """The recorder under the loadgen load at each scale (stops after the first loss)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from trackerpose_ros.bag.loadgen import LOAD, publish_load

    steps = []
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = Node('trackerpose_bench_load', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    try:
        for i, scale in enumerate(scales):
            bag = out_dir / f'recorder_{i}'
            proc = subprocess.Popen(
                [sys.executable, '-m', 'trackerpose_ros.nodes.bag_recorder', '--ros-args',
                 '-p', f'output:={bag}', '-p', 'all_topics:=true'],
                env=child_environment(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                start_new_session=True)
            try:
                counts = publish_load(node, executor, step_s, scale, wait_s=60.0)
            finally:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(timeout=30.0)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
            published = sum(counts.values())
            offered = scale * sum(rate for *_, rate in LOAD)
            steps.append(RecorderStep(scale, offered, published,
                                      _recorded_count(bag, set(counts))))
            if steps[-1].lost:
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return steps
