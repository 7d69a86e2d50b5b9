"""A pytest kit for testing nodes against the emulated rig (``trackerpose_ros.testing.plugin``).

Fixtures ``ros_domain``, ``ros_session``, ``rig``, ``probe`` and ``publish``; see the plugin module.
"""

from trackerpose_ros.orchestrator import RigError
from trackerpose_ros.testing.inject import Injector
from trackerpose_ros.testing.probe import PositionError, Probe, lock_fraction, position_errors
from trackerpose_ros.testing.rig import RigFactory, RunningRig

__all__ = ['Injector', 'PositionError', 'Probe', 'RigError', 'RigFactory', 'RunningRig',
           'lock_fraction', 'position_errors']
