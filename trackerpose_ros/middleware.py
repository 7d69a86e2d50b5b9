"""The middleware settings every process of the rig starts with, unless the user sets them.

* ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST``: an emulator must not put motor
  commands on a lab network by accident (ROS 2 Jazzy's own default is ``SUBNET``); a split rig
  opts in (``trackerpose rig --discovery-range subnet``).
* Without a Fast DDS profile file of the user's, the rig's (:data:`DDS_PROFILE`).

The orchestrator gives them to every node it starts (``orchestrator.child_environment``), and
every node process of ours takes them at start-up (``nodes.runner``), so a node started by hand
(``ros2 run``, ``trackerpose node``) behaves as in the rig.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

# Fast DDS re-announces a participant every 3 s by default, and on this machine the first
# announcements of a new process were often missed: a node took 0-4 s to appear in the graph, and
# the trigger clock as long to see its subscribers. Re-announcing every 0.5 s cut the trigger
# clock's wait from 3.8 s to 1.6 s (6 runs each of a 5-node stand-in rig), for a few datagrams
# a second per process.
# A reliable writer sends a heartbeat every 3 s by default (WriterTimes.heartbeat_period,
# Fast DDS API reference), and a reader acknowledges, and asks for a sample it missed, only in
# answer to one: across processes a writer learnt that 100 samples had arrived 2.6 s after
# sending them (wait_for_all_acked, 5 trials), and a sample the transport dropped held back
# every later one of its topic until then (a bench listener lost 357 of 400 samples of a fast
# lockstep run that way: the rig had stopped before the repair; a lockstep rig waits as long).
# Every 0.1 s: acknowledged after 0.10 s (5 of 5). Used only when the user has no Fast DDS
# profile file of their own.
DDS_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
DDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="trackerpose_rig" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="trackerpose_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def dds_profile_path() -> Path:
    """The rig's Fast DDS profile, written once to ``TMPDIR/trackerpose_ros/fastdds.xml``."""
    path = Path(tempfile.gettempdir()) / 'trackerpose_ros' / 'fastdds.xml'
    if not path.is_file() or path.read_text() != DDS_PROFILE:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f'.{os.getpid()}.tmp')
        partial.write_text(DDS_PROFILE)
        os.replace(partial, path)
    return path


def use_dds_profile(environ: MutableMapping[str, str] = os.environ) -> None:
    """Make the rig's Fast DDS profile the default of ``environ`` (this process's environment:
    Fast DDS reads it once, before the first participant), unless a profile file is set."""
    if not any(environ.get(v) for v in DDS_PROFILE_VARIABLES):
        environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(dds_profile_path())


def use_rig_defaults(environ: MutableMapping[str, str] = os.environ) -> None:
    """Localhost discovery and the rig's Fast DDS profile in ``environ`` where it sets neither
    (this process's environment by default: read once, before the first participant)."""
    environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    use_dds_profile(environ)
