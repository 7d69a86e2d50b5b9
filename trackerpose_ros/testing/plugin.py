"""The pytest plugin of trackerpose_ros (entry point ``pytest11``): fixtures over a live rig.

``ros_domain``
    A ``ROS_DOMAIN_ID`` no other test or run holds (ini option ``trackerpose_domain_range``,
    default ``100-200``) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (and the rig's Fast DDS
    profile unless one is set); restored after.
``ros_session``
    A :class:`~trackerpose_ros.orchestrator.RosSession` (rclpy node on rig time) in that domain.
``rig``
    A :class:`~trackerpose_ros.testing.rig.RigFactory`: ``rig(...)`` starts a rig and returns a
    :class:`~trackerpose_ros.testing.rig.RunningRig`; every rig is stopped at teardown, also on
    failure or Ctrl-C. When the test fails, each rig's logs and topic summary go into the report.
``probe``
    A :class:`~trackerpose_ros.testing.probe.Probe` on the same session.
``publish``
    An :class:`~trackerpose_ros.testing.inject.Injector`: ``publish(topic, msg)``.
"""

from __future__ import annotations

import os

import pytest

from trackerpose_ros.middleware import DDS_PROFILE_VARIABLES, dds_profile_path
from trackerpose_ros.orchestrator import RosSession
from trackerpose_ros.testing.domain import DomainLease, parse_range
from trackerpose_ros.testing.inject import Injector
from trackerpose_ros.testing.probe import Probe
from trackerpose_ros.testing.rig import RigFactory

RIGS = pytest.StashKey[list]()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addini('trackerpose_domain_range', 'ROS_DOMAIN_ID range of the ros_domain fixture '
                  '(FIRST-LAST)', default='100-200')


@pytest.fixture
def ros_domain(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch):
    """A ROS domain id exclusive to this test, with localhost discovery."""
    lease = DomainLease(parse_range(request.config.getini('trackerpose_domain_range')))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not any(os.environ.get(v) for v in DDS_PROFILE_VARIABLES):
        monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(dds_profile_path()))
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_session(ros_domain: int):
    """An rclpy session on rig time (``use_sim_time``) in the test's domain."""
    session = RosSession('trackerpose_test', use_sim_time=True)
    yield session
    session.close()


@pytest.fixture
def probe(ros_session: RosSession) -> Probe:
    """Subscribe to rig topics and compare them with ground truth."""
    return Probe(ros_session)


@pytest.fixture
def publish(ros_session: RosSession) -> Injector:
    """Inject messages into the rig, stamped on the rig clock."""
    return Injector(ros_session)


@pytest.fixture
def rig(request: pytest.FixtureRequest, ros_session: RosSession, probe: Probe, tmp_path):
    """Start rigs with ``rig(...)``; all are stopped at teardown."""
    rigs = request.node.stash.setdefault(RIGS, [])
    factory = RigFactory(ros_session, probe, tmp_path, on_start=rigs.append)
    yield factory
    factory.stop_all()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    if report.failed:
        for i, running in enumerate(item.stash.get(RIGS, [])):
            report.sections.append((f'trackerpose rig {i}', running.report()))
    return report
