"""Broken bags: truncated MCAP, missing metadata.yaml, interrupted sqlite3 — a clear error
naming the path, and ``reindex`` restoring what was written."""

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from trackerpose_ros.bag import cli
from trackerpose_ros.bag.errors import BagError
from trackerpose_ros.bag.msgtypes import describe
from trackerpose_ros.bag.reading import Bag
from trackerpose_ros.bag.reindex import BACKUP_SUFFIX, reindex
from trackerpose_ros.bag.writer import BagWriter

FIXTURES = Path(__file__).resolve().parent / 'fixtures' / 'bags'  # rosbag2's own
TYPE = 'std_msgs/msg/String'
T0_NS = 1_700_000_000_000_000_000
STEP_NS = 1_000_000


def _bag(bag_dir: Path, count: int, flush_every: int, **options) -> None:
    writer = BagWriter(bag_dir, **options)
    index = writer.add_topic('/chatter', TYPE, *describe(TYPE), [])
    for i in range(count):
        writer.write(index, T0_NS + i * STEP_NS, serialize_message(String(data=str(i))))
        if i % flush_every == flush_every - 1:
            writer.flush()
    writer.close()


def _texts(bag: Path) -> list[str]:
    with Bag(bag) as reader:
        return [deserialize_message(d, String).data for _, _, d in reader.messages()]


def _messages_in_chunks_before(path: Path, cut: int) -> int:
    """Messages in the chunks that end before byte ``cut``, from the complete file's index
    (read by the ``mcap`` library): what a reader of the cut file can still find."""
    with path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    ends = [c.message_end_time for c in summary.chunk_indexes
            if c.chunk_start_offset + c.chunk_length <= cut]
    return (max(ends) - T0_NS) // STEP_NS + 1 if ends else 0


def _cut(path: Path, fraction: float) -> int:
    size = int(path.stat().st_size * fraction)
    with path.open('r+b') as stream:
        stream.truncate(size)
    return size


def test_truncated_mcap_is_refused_naming_the_file(tmp_path):
    bag = tmp_path / 'cut'
    _bag(bag, 1000, 100)
    _cut(bag / 'cut_0.mcap', 0.6)
    with pytest.raises(BagError, match=f'{bag}/cut_0.mcap: cannot be read') as err:
        Bag(bag)
    assert f'trackerpose bag reindex {bag}' in str(err.value)


def test_lone_truncated_mcap_is_refused_naming_it(tmp_path):
    bag = tmp_path / 'cut'
    _bag(bag, 1000, 100)
    lone = tmp_path / 'lone.mcap'
    shutil.copy(bag / 'cut_0.mcap', lone)
    _cut(lone, 0.5)
    with pytest.raises(BagError, match=f'{lone}: cannot be read'):
        Bag(lone)


def test_reindex_keeps_every_complete_chunk_of_a_truncated_file(tmp_path):
    bag = tmp_path / 'cut'
    _bag(bag, 1000, 100)
    complete = tmp_path / 'complete.mcap'
    shutil.copy(bag / 'cut_0.mcap', complete)
    cut = _cut(bag / 'cut_0.mcap', 0.6)
    (bag / 'metadata.yaml').unlink()
    expected = _messages_in_chunks_before(complete, cut)
    assert 0 < expected < 1000
    _, (repair,) = reindex(bag)
    assert repair.messages == expected
    assert (bag / f'cut_0.mcap{BACKUP_SUFFIX}').stat().st_size == cut
    assert _texts(bag) == [str(i) for i in range(expected)]
    with (bag / 'cut_0.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        independent = [m.data for *_, m in reader.iter_decoded_messages()]
    assert independent == [str(i) for i in range(expected)]


def test_missing_metadata_is_reported_and_reindex_rebuilds_the_same(tmp_path):
    bag = tmp_path / 'split'
    _bag(bag, 600, 50, max_file_bytes=4000)
    original = yaml.safe_load((bag / 'metadata.yaml').read_text())
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match=f'{bag}: no metadata.yaml.*reindex {bag}'):
        Bag(bag)
    _, repairs = reindex(bag)
    assert repairs == []
    rebuilt = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert rebuilt == original
    assert len(original['rosbag2_bagfile_information']['files']) > 2


_KILLED_SQLITE = """
import os, sys
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from trackerpose_ros.bag.msgtypes import describe
from trackerpose_ros.bag.writer import BagWriter
writer = BagWriter(sys.argv[1], storage='sqlite3')
index = writer.add_topic('/chatter', 'std_msgs/msg/String', *describe('std_msgs/msg/String'), [])
for i in range(5000):
    writer.write(index, 1 + i, serialize_message(String(data=str(i) + 'x' * 500)))
    if i == 2999:
        writer.flush()
os._exit(0)  # like SIGKILL: the open transaction is never committed
"""


def test_reindex_of_an_interrupted_sqlite3_bag_keeps_the_committed_messages(tmp_path):
    bag = tmp_path / 'db'
    subprocess.run([sys.executable, '-c', _KILLED_SQLITE, str(bag)], check=True, timeout=60)
    assert (bag / 'db_0.db3-journal').exists()  # what reindex rolls back
    with pytest.raises(BagError, match=f'no metadata.yaml.*trackerpose bag reindex {bag}'):
        Bag(bag)
    reindex(bag)
    texts = _texts(bag)
    assert texts == [str(i) + 'x' * 500 for i in range(3000)]


def test_reindex_of_a_folder_without_storage_files_names_it(tmp_path):
    with pytest.raises(BagError, match=f'{tmp_path}: no .mcap or .db3 files'):
        reindex(tmp_path)


def _info(path: str | Path, capsys) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    status = cli.run(parser.parse_args(['info', str(path)]))
    return status, capsys.readouterr().err


def test_info_of_a_folder_without_bag_files_says_so_without_a_reindex_hint(tmp_path, capsys):
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert _info(f'{empty}/', capsys) == (
        1, f'error: {empty}: not a bag (no metadata.yaml, no .mcap or .db3 files)\n')


def test_damaged_sqlite3_file_is_not_sent_to_reindex_which_cannot_repair_it(tmp_path, capsys):
    bag = tmp_path / 'cut_db'
    shutil.copytree(FIXTURES / 'cdr_test_sqlite3', bag)
    database = bag / 'cdr_test_0.db3'
    for path in (bag, database, bag / 'metadata.yaml'):  # the fixture is read-only
        path.chmod(0o755)
    _cut(database, 0.2)  # no journal beside it: nothing to roll back
    status, err = _info(bag, capsys)
    assert status == 1 and err.startswith(f'error: {database}: cannot be read (')
    assert err.endswith('`trackerpose bag reindex` cannot repair it\n')
    (bag / 'metadata.yaml').unlink()
    assert _info(bag, capsys)[1] == err  # the damaged file, not the missing metadata
    # Reindex indeed cannot: the hint would have sent the user in a circle.
    with pytest.raises(BagError, match=f'{database}: cannot be indexed'):
        reindex(bag)
