"""Open a bag for reading — a rosbag2 folder, or a lone ``.mcap`` / ``.db3`` — with errors that
name the file at fault and what to do about it.

Reading is rosbags' (``rosbags.rosbag2.Reader``): metadata versions 1…9, MCAP (plain, lz4 or zstd
chunks) and sqlite3, split bags file after file, message definitions from the files.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Reader, ReaderError

from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.storage import STORAGE_SUFFIX

_STORAGE_OF_SUFFIX = {suffix: sid for sid, suffix in STORAGE_SUFFIX.items()}


@dataclass(frozen=True)
class BagTopic:
    """A topic of a bag: its type, message count and the offered profiles recorded with it."""

    name: str
    msgtype: str
    count: int
    offered_qos: list[Qos]
    connections: list[Connection]


def _storage_files(bag_dir: Path) -> list[Path]:
    return sorted(p for s in STORAGE_SUFFIX.values() for p in bag_dir.glob(f'*{s}'))


def _reindex_can_repair(path: Path) -> bool:
    """Reindex finishes a cut MCAP file, and lets sqlite3 recover an interrupted transaction from
    the journal or write-ahead log beside the file; a damaged sqlite3 file without either it
    cannot repair."""
    return path.suffix != STORAGE_SUFFIX['sqlite3'] or any(
        path.with_name(path.name + log).exists() for log in ('-journal', '-wal'))


def _damaged(path: Path, err: Exception, bag_dir: Path | None) -> BagError:
    if not _reindex_can_repair(path):
        return BagError(f'{path}: cannot be read ({err}); the sqlite3 file is damaged, and '
                        '`trackerpose bag reindex` cannot repair it')
    remedy = (f'rebuild it with `trackerpose bag reindex {bag_dir}`' if bag_dir is not None
              else 'put it in a folder of its own and run `trackerpose bag reindex FOLDER`')
    return BagError(f'{path}: cannot be read ({err}); the file is unfinished (recording was '
                    f'interrupted) or damaged: {remedy}')


def _first_unreadable(bag_dir: Path, paths: list[Path]) -> BagError | None:
    """The error naming the first of the files ``paths`` of ``bag_dir`` that rosbags cannot
    open, if any."""
    for path in paths:
        try:
            with Reader(path):
                pass
        except ReaderError as err:
            return _damaged(path, err, bag_dir)
    return None


def _diagnose(bag_dir: Path, err: ReaderError) -> BagError:
    """Name the storage file of ``bag_dir`` that rosbags could not open."""
    return _first_unreadable(bag_dir, _storage_files(bag_dir)) or BagError(
        f'{bag_dir}: cannot be read: {err}')


def _without_metadata(bag_dir: Path) -> BagError:
    """Why a folder without ``metadata.yaml`` cannot be read, and whether reindex can help."""
    files = _storage_files(bag_dir)
    if not files:
        return BagError(f'{bag_dir}: not a bag (no metadata.yaml, no .mcap or .db3 files)')
    unrepairable = [p for p in files if not _reindex_can_repair(p)]
    return _first_unreadable(bag_dir, unrepairable) or BagError(
        f'{bag_dir}: no metadata.yaml; if recording was interrupted, rebuild it with '
        f'`trackerpose bag reindex {bag_dir}`')


class Bag:
    """A bag open for reading; use as a context manager.

    Raises
    ------
    BagError
        The path does not exist, is not a bag, lacks ``metadata.yaml``, or a file is damaged.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag folder or file')
        if self.path.is_dir():
            if not (self.path / 'metadata.yaml').is_file():
                raise _without_metadata(self.path)
        elif self.path.suffix not in _STORAGE_OF_SUFFIX:
            raise BagError(f'{self.path}: not a bag (expected a folder, .mcap or .db3)')
        self._reader = Reader(self.path)
        try:
            self._reader.open()
        except ReaderError as err:
            raise (_diagnose(self.path, err) if self.path.is_dir()
                   else _damaged(self.path, err, None)) from None
        except FileNotFoundError as err:
            raise BagError(f'{self.path}: {err}') from None

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    @property
    def files(self) -> list[Path]:
        """The storage files, in order."""
        if not self.path.is_dir():
            return [self.path]
        return [Path(storage.path) for storage in self._reader.storage.storages]

    @property
    def storage_id(self) -> str:
        return _STORAGE_OF_SUFFIX.get(self.files[0].suffix, '') if self.files else ''

    @property
    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.files)

    @property
    def message_count(self) -> int:
        return self._reader.message_count

    @property
    def start_ns(self) -> int:
        """Receive time of the first message [ns] (0 for an empty bag)."""
        return self._reader.start_time if self.message_count else 0

    @property
    def end_ns(self) -> int:
        """Receive time of the last message [ns]."""
        return self._reader.end_time - 1 if self.message_count else 0

    @property
    def ros_distro(self) -> str:
        return self._reader.ros_distro or ''

    @property
    def topics(self) -> dict[str, BagTopic]:
        """Topics by name, in the order the bag lists them."""
        out = {}
        for name, info in self._reader.topics.items():
            qos = next((c.ext.offered_qos_profiles for c in info.connections
                        if c.ext.offered_qos_profiles), [])
            out[name] = BagTopic(name, info.msgtype or '', info.msgcount, list(qos),
                                 list(info.connections))
        return out

    def messages(self, topics: Sequence[str] | None = None, start_ns: int | None = None
                 ) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, receive time [ns], serialized data)`` in bag order from ``start_ns``."""
        all_topics = self.topics
        names = all_topics if topics is None else topics
        connections = [c for n in names if n in all_topics for c in all_topics[n].connections]
        if not connections:
            return
        try:
            for connection, time_ns, data in self._reader.messages(connections, start=start_ns):
                yield connection.topic, time_ns, data
        except ReaderError as err:
            raise BagError(f'{self.path}: reading failed: {err}') from None
