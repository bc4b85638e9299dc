"""The columnar IMU and Odometry readers against rosbags' deserialiser, and what they recover from damaged files."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from imu_velocity import bagio, cdr_columns, rawbag
from imu_velocity.bagio import IMU_TYPE, read_imu
from imu_velocity.bagwriter import BagWriter, imu_message

FRAMES = ('a', 'imu_link', 'a_much_longer_frame_name_x', '')


def _bag(path, storage='mcap', compress=True, n=3000):
    rng = np.random.default_rng(1)
    with BagWriter(path, storage=storage, compress=compress) as writer:
        writer.add_topic('/imu', IMU_TYPE)
        writer.add_topic('/other_imu', IMU_TYPE)
        for i in range(n):
            # frame ids of every length modulo 8 put the doubles at different offsets
            msg = imu_message(1_700_000_000.0 + i * 0.01, rng.normal(size=3), rng.normal(size=3),
                              FRAMES[i % len(FRAMES)] + 'x' * (i % 9))
            writer.write('/imu', 1_700_000_000.0 + i * 0.01, msg)
            if i % 10 == 0:
                writer.write('/other_imu', 1_700_000_000.0 + i * 0.01, msg)
    return path


def _file(bag):
    return next(f for f in bag.iterdir() if f.suffix in ('.mcap', '.db3'))


@pytest.mark.parametrize('storage,compress', [('mcap', True), ('mcap', False), ('sqlite3', False)])
def test_columns_equal_rosbags(tmp_path, storage, compress):
    bag = _bag(tmp_path / 'bag', storage, compress)
    fast, notes = bagio._read_imu_columns(bag, '/imu')
    slow = bagio._read_imu_objects(bag, '/imu')
    assert notes == []
    assert fast.stamp.size == 3000
    for a, b in ((fast.stamp, slow.stamp), (fast.stamp_ns, slow.stamp_ns), (fast.accel, slow.accel),
                 (fast.gyro, slow.gyro)):
        assert np.array_equal(a, b)
    assert fast.frame_id == slow.frame_id == 'a'


def test_file_compressed_bag_falls_back_to_rosbags(tmp_path):
    bag = _bag(tmp_path / 'bag', 'sqlite3', compress=True, n=200)
    with pytest.raises(rawbag.NotHandled):
        bagio._read_imu_columns(bag, '/imu')
    assert len(read_imu(bag, '/imu')) == 200


@pytest.mark.parametrize('compress', [True, False])
def test_a_cut_off_mcap_gives_what_comes_before_the_cut(tmp_path, compress):
    whole = read_imu(_bag(tmp_path / 'bag', compress=compress, n=20000), '/imu')
    data = _file(tmp_path / 'bag').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * 0.6)])
    part = read_imu(cut, '/imu')
    assert 0.3 * len(whole) < len(part) < len(whole)
    assert np.array_equal(part.accel, whole.accel[:len(part)])
    assert len(part.skipped) == 1 and 'cut.mcap: stopped at byte' in part.skipped[0]
    assert f'{len(part)} IMU messages read from it' in part.skipped[0]


def test_garbage_in_a_record_length_loses_only_the_rest_of_its_chunk(tmp_path):
    bag = _bag(tmp_path / 'bag', compress=False, n=5000)
    data = bytearray(_file(bag).read_bytes())
    # the length field of the message record found a third of the way in
    at = data.index(b'\x05', len(data) // 3)
    while struct.unpack_from('<Q', data, at + 1)[0] > 1000:
        at = data.index(b'\x05', at + 1)
    data[at + 1:at + 9] = b'\xff' * 8
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    series = read_imu(damaged, '/imu')
    whole = read_imu(bag, '/imu')
    assert 0.7 * len(whole) < len(series) < len(whole)
    assert set(series.t) <= set(whole.t)
    assert len(series.skipped) == 1 and 'is damaged' in series.skipped[0] and 'later messages are lost' in series.skipped[0]


def test_a_chunk_that_fails_its_crc_is_left_out_and_said(tmp_path):
    import zlib

    bag = _bag(tmp_path / 'bag', compress=False, n=5000)
    data = bytearray(_file(bag).read_bytes())
    chunk = 8 + 9 + struct.unpack_from('<Q', data, 9)[0]  # after the magic and the header record
    assert data[chunk] == 0x06
    body = chunk + 9
    (name_len,) = struct.unpack_from('<I', data, body + 28)
    assert name_len == 0  # uncompressed
    (n,) = struct.unpack_from('<Q', data, body + 32)
    records = body + 40
    # rosbags leaves the CRC 0 (none); other writers fill it: fill it as they would
    struct.pack_into('<I', data, body + 24, zlib.crc32(bytes(data[records:records + n])))
    whole = tmp_path / 'with_crc.mcap'
    whole.write_bytes(bytes(data))
    assert len(read_imu(whole, '/imu')) == 5000
    data[records + n // 2] ^= 0x40  # one bit of the chunk: lengths stay right, a value goes wrong
    flipped = tmp_path / 'flipped.mcap'
    flipped.write_bytes(bytes(data))
    series = read_imu(flipped, '/imu')
    assert len(series) < 5000 and any('fail their CRC' in line for line in series.skipped)


def test_a_file_cut_before_any_message_names_the_cut(tmp_path):
    data = _file(_bag(tmp_path / 'bag', n=500)).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:30])
    with pytest.raises(bagio.BagError, match=r'no sensor_msgs/msg/Imu topic.*cut\.mcap: stopped at byte'):
        read_imu(cut)


def test_decode_refuses_what_it_does_not_know():
    msg = bytes(imu_message(1.0, (0, 0, 9.8), (0, 0, 0), 'imu_link').__class__.__name__, 'ascii')
    with pytest.raises(rawbag.NotHandled):
        cdr_columns.decode_imu([b'\x00\x00\x00\x00' + msg])  # big-endian CDR
    with pytest.raises(rawbag.NotHandled):
        cdr_columns.decode_imu([b'\x00\x01\x00\x00' + b'\x00' * 20])  # shorter than an Imu


def test_a_message_record_that_is_no_longer_one_is_counted_against_the_statistics(tmp_path):
    """A changed opcode turns a message into a record nobody reads: the summary's Statistics record
    still counts it, so the loss is said rather than silent."""
    bag = _bag(tmp_path / 'bag', compress=False, n=2000)
    data = bytearray(_file(bag).read_bytes())
    at = data.index(b'\x05', len(data) // 2)
    while struct.unpack_from('<Q', data, at + 1)[0] > 1000 or struct.unpack_from('<H', data, at + 9)[0] != 1:
        at = data.index(b'\x05', at + 1)
    data[at] = 0x07  # an attachment inside a chunk: skipped by any reader
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    series = read_imu(damaged, '/imu')
    assert len(series) == 1999
    assert any('1 of the 2000 messages the file states on /imu are unreadable' in line for line in series.skipped)
    assert read_imu(bag, '/imu').skipped == ()


def test_a_message_that_is_no_imu_cdr_is_left_out_and_counted():
    good = [bytes(_serialize(imu_message(1.0 + i * 0.01, (0, 0, 9.8), (0, 0, i), 'imu_link'))) for i in range(5)]
    damaged = list(good)
    damaged[2] = b'\x07\x01' + good[2][2:]  # its encapsulation header
    damaged[3] = good[3][:40]  # cut short
    columns = cdr_columns.decode_imu(damaged)
    assert columns.undecodable == 2
    assert np.array_equal(columns.gyro[:, 2], [0, 1, 4])
    assert columns.frame_id == 'imu_link'


def _serialize(msg):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY).serialize_cdr(msg, IMU_TYPE)


def test_a_compressed_chunk_damaged_inside_gives_its_messages_before_the_damage(tmp_path):
    bag = _bag(tmp_path / 'bag', compress=True, n=20000)
    whole = read_imu(bag, '/imu')
    data = bytearray(_file(bag).read_bytes())
    chunk = 8 + 9 + struct.unpack_from('<Q', data, 9)[0]
    assert data[chunk] == 0x06
    (length,) = struct.unpack_from('<Q', data, chunk + 1)
    data[chunk + 9 + length // 2:chunk + 9 + length // 2 + 64] = b'\xa5' * 64
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    series = read_imu(damaged, '/imu')
    assert 0 < len(series) < len(whole)
    at = np.searchsorted(whole.t, series.t)
    assert np.array_equal(whole.t[at], series.t) and np.array_equal(whole.accel[at], series.accel)
    assert at[0] == 0  # the damaged chunk is the first: its messages before the damage are there
    assert any('cannot decompress' in line and 'messages before the damage are read' in line
               for line in series.skipped)


@pytest.mark.parametrize('damage', ['cut', 'page'])
def test_a_damaged_sqlite3_bag_is_read_page_by_page_and_the_loss_said(tmp_path, damage):
    """SQLite refuses a file cut short (the messages table's interior pages are at its end) and one
    with a damaged page; the whole leaf pages still hold their rows."""
    bag = _bag(tmp_path / 'bag', 'sqlite3', compress=False, n=6000)
    whole = read_imu(bag, '/imu')
    file = _file(bag)
    data = bytearray(file.read_bytes())
    if damage == 'cut':
        data = data[:len(data) // 2]
    else:
        data[len(data) // 2:len(data) // 2 + 512] = b'\xa5' * 512
    file.write_bytes(bytes(data))
    series = read_imu(bag, '/imu')
    assert 0.3 * len(whole) < len(series) < len(whole)
    at = np.searchsorted(whole.t, series.t)
    assert np.array_equal(whole.t[at], series.t) and np.array_equal(whole.gyro[at], series.gyro)
    said = ' '.join(series.skipped)
    assert 'read page by page' in said
    assert ('cut short at page' if damage == 'cut' else 'message rows before the last one found are lost') in said
    assert f'{6000 - len(series)} of the 6000 messages metadata.yaml states on /imu are not in the file' in said


def test_a_folder_without_metadata_and_a_cut_file_still_gives_imu_and_truth(tmp_path):
    """What a killed recorder leaves: no metadata.yaml, its MCAP cut off mid-chunk."""
    from imu_velocity.bagio import read_truth
    from imu_velocity.bagwriter import write_bag
    from imu_velocity.simulator import simulate

    imu, truth = simulate(2, rate_hz=100.0, seed=1)
    bag = write_bag(tmp_path / 'rec', imu, truth)
    (bag / 'metadata.yaml').unlink()
    file = _file(bag)
    file.write_bytes(file.read_bytes()[:len(file.read_bytes()) * 2 // 3])
    series, cut_truth = read_imu(bag), read_truth(bag)
    assert 0.3 * len(imu) < len(series) < len(imu)
    assert 0.3 * len(truth.t) < len(cut_truth.t) < len(truth.t)
    assert np.array_equal(cut_truth.xy, truth.xy[:len(cut_truth.t)])
    assert any('runs past the end of the file' in note for note in cut_truth.notes)


def test_salvage_of_a_whole_file_gives_what_sqlite_gives(tmp_path):
    import sqlite3

    from imu_velocity.sqlite_salvage import salvage

    file = _file(_bag(tmp_path / 'bag', 'sqlite3', compress=False, n=3000))
    found = salvage(file.read_bytes())
    db = sqlite3.connect(file)
    topics = {i: (name, kind, fmt) for i, name, kind, fmt in db.execute(
        'SELECT id, name, type, serialization_format FROM topics')}
    rows = db.execute('SELECT topic_id, timestamp, id, data FROM messages ORDER BY id').fetchall()
    db.close()
    assert found.topics == topics
    assert found.stated_pages == found.pages and found.lost_rows == found.damaged_pages == 0
    assert sorted((topic, *row) for topic, got in found.messages.items() for row in got) == \
        sorted((topic, stamp, rowid, bytes(data)) for topic, stamp, rowid, data in rows)
    with pytest.raises(ValueError, match='not an SQLite file'):
        salvage(b'not a database' * 20)


def test_odometry_columns_equal_rosbags_for_frame_ids_of_every_length():
    """Both strings before the doubles shift them: every pair of lengths modulo 8, and a cut message."""
    from imu_velocity.bagio import ODOM_TYPE, typestore
    from imu_velocity.bagwriter import odometry_message

    rng = np.random.default_rng(3)
    messages = []
    for i in range(64):
        msg = odometry_message(1_700_000_000.0 + i * 0.2, *rng.normal(size=2), rng.uniform(-3, 3),
                               rng.uniform(0, 20), 'o' * (i % 8), 'b' * (i // 8))
        msg.twist.twist.linear.y = float(rng.normal())
        messages.append(bytes(typestore().serialize_cdr(msg, ODOM_TYPE)))
    columns = cdr_columns.decode_odometry(messages + [messages[5][:200]])
    assert columns.undecodable == 1
    objects = [typestore().deserialize_cdr(m, ODOM_TYPE) for m in messages]
    assert np.array_equal(columns.stamp_ns, [o.header.stamp.sec * 10**9 + o.header.stamp.nanosec for o in objects])
    assert np.array_equal(columns.position, [[o.pose.pose.position.x, o.pose.pose.position.y,
                                              o.pose.pose.position.z] for o in objects])
    q = [o.pose.pose.orientation for o in objects]
    assert np.array_equal(columns.orientation, [[r.x, r.y, r.z, r.w] for r in q])
    assert np.array_equal(columns.linear, [[o.twist.twist.linear.x, o.twist.twist.linear.y,
                                            o.twist.twist.linear.z] for o in objects])
    with pytest.raises(rawbag.NotHandled):
        cdr_columns.decode_odometry([b'\x01\x00' + m[2:] for m in messages[:3]])  # big-endian: rosbags reads it


def _record(op: int, content: bytes) -> bytes:
    return struct.pack('<BQ', op, len(content)) + content


def _string(text: str) -> bytes:
    return struct.pack('<I', len(text)) + text.encode()


def _message(channel: int, log_time: int, data: bytes) -> bytes:
    return _record(0x05, struct.pack('<HIQQ', channel, 0, log_time, log_time) + data)


def _mcap(*records: bytes) -> bytes:
    schema = _record(0x03, struct.pack('<H', 1) + _string(IMU_TYPE) + _string('ros2msg') + _string(''))
    channels = [_record(0x04, struct.pack('<HH', ch, 1) + _string(topic) + _string('cdr') + struct.pack('<I', 0))
                for ch, topic in ((1, '/imu'), (2, '/other'))]
    return (rawbag.MCAP_MAGIC + schema + b''.join(channels) + b''.join(records) + _record(0x02, bytes(20))
            + rawbag.MCAP_MAGIC)


def test_message_records_too_short_for_their_header(tmp_path):
    """A message record too short to hold its log time is damaged where its messages are wanted: reading stops
    there and says so, with every message before it. On a channel not wanted it is only counted; one too short
    to name its channel stops reading anywhere."""
    wanted = rawbag.keep_raw(lambda topic, _type: topic == '/imu')
    path = tmp_path / 'x.mcap'
    whole = [_message(1, 10 + i, bytes([i]) * 7) for i in range(3)]
    path.write_bytes(_mcap(*whole, struct.pack('<BQ', 0x05, 3) + b'\x02\x00\x00', *whole))
    found = rawbag.scan(path, wanted)
    assert found.problem is None and found.counts == {'/imu': 6, '/other': 1}
    assert found.messages['/imu'].messages == [bytes([i]) * 7 for i in (0, 0, 1, 1, 2, 2)]  # in log-time order
    short_kept = struct.pack('<BQ', 0x05, 3) + b'\x01\x00\x00'
    path.write_bytes(_mcap(*whole, short_kept, *whole))
    found = rawbag.scan(path, wanted)
    assert found.counts == {'/imu': 4, '/other': 0}
    assert 'a damaged record (opcode 0x05)' in found.problem and found.messages['/imu'].messages[:3] == \
        [bytes([i]) * 7 for i in range(3)]
    path.write_bytes(_mcap(whole[0], struct.pack('<BQ', 0x05, 1) + b'\x02', *whole))
    found = rawbag.scan(path, wanted)
    assert found.counts == {'/imu': 1, '/other': 0} and 'a damaged record (opcode 0x05)' in found.problem


def test_imu_columns_built_batch_by_batch_equal_one_decode():
    """The reader decodes each chunk's messages as it finds them: arrays sized by the stated count or grown,
    batches out of log-time order put back in order, a damaged message left out and counted."""
    rng = np.random.default_rng(4)
    messages = [bytes(_serialize(imu_message(1_700_000_000.0 + i * 0.01, rng.normal(size=3), rng.normal(size=3),
                                             FRAMES[i % len(FRAMES)]))) for i in range(500)]
    messages[17] = b'\x00\x01\x00\x00' + b'\x00' * 20
    whole = cdr_columns.decode_imu(messages)
    for reserve in (0, 500):
        builder = cdr_columns.ImuColumnsBuilder()
        builder.reserve(reserve)
        for a, b in ((300, 450), (0, 123), (123, 300), (450, 500)):  # out of order; their log times sort them
            batch = messages[a:b]
            lengths = np.array([len(m) for m in batch])
            ends = np.cumsum(lengths)
            builder.add(b''.join(batch), ends - lengths, ends, np.arange(a, a + len(batch), dtype=np.uint64))
        built = builder.columns()
        assert len(builder) == 500 and built.undecodable == whole.undecodable == 1
        for name in ('stamp_ns', 'accel', 'gyro'):
            assert np.array_equal(getattr(built, name), getattr(whole, name))
        assert built.frame_id == whole.frame_id == 'a'
