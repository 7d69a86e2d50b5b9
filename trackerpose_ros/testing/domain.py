"""Unique ROS domain ids for tests running at the same time (``pytest -n``, parallel runs).

A lease is an exclusive ``flock`` on ``TMPDIR/trackerpose_ros_domains/ID.lock``: whichever
process holds it owns that ``ROS_DOMAIN_ID`` until it releases it or dies (the kernel drops the
lock with the process, so a crashed run never leaks an id).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

LOCK_DIR = Path(tempfile.gettempdir()) / 'trackerpose_ros_domains'


def parse_range(text: str) -> range:
    """``'100-200'`` -> ``range(100, 201)``; ids must lie in 0..232 (ROS 2 on Linux)."""
    low, sep, high = text.partition('-')
    try:
        first, last = int(low), int(high if sep else low)
    except ValueError:
        raise ValueError(f'domain range {text!r}: expected FIRST-LAST, e.g. 100-200') from None
    if not 0 <= first <= last <= 232:
        raise ValueError(f'domain range {text!r}: ids must satisfy 0 <= FIRST <= LAST <= 232')
    return range(first, last + 1)


class DomainLease:
    """An exclusively held ``ROS_DOMAIN_ID``.

    Parameters
    ----------
    ids : range
        Candidates, tried from an offset given by the process id, so parallel runs rarely
        contend, and moved on by one per lease of this process: consecutive tests get different
        domains, so endpoints the previous test's processes left in the graph (gone only once
        their removal is seen, or their DDS lease runs out) are never counted by the next test
        (e.g. as ``/rig/trigger`` subscribers the trigger clock waits for).
    """

    _leases = 0  # leases taken by this process

    def __init__(self, ids: range) -> None:
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        start = (os.getpid() + DomainLease._leases) % len(ids)
        DomainLease._leases += 1
        for offset in range(len(ids)):
            domain_id = ids[(start + offset) % len(ids)]
            fd = os.open(LOCK_DIR / f'{domain_id}.lock', os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.domain_id = domain_id
            self._fd: int | None = fd
            return
        raise RuntimeError(f'every ROS domain id in {ids.start}..{ids.stop - 1} is in use '
                           f'(locks in {LOCK_DIR})')

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
