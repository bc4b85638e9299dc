from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from imu_velocity.bagio import IMU_TYPE, list_topics, read_imu, read_truth
from imu_velocity.bagwriter import BagWriter, imu_message, write_bag
from imu_velocity.errors import BagError, TimestampError
from imu_velocity.types import GroundTruth, ImuSeries


def series(n=50, t0=1_700_000_000.0):
    t = t0 + np.arange(n) * 0.01
    rng = np.random.default_rng(0)
    return ImuSeries(t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


def truth(n=5, t0=1_700_000_000.0):
    t = t0 + np.arange(n) * 0.1
    return GroundTruth(t, np.stack([np.arange(n), np.zeros(n)], 1).astype(float), np.ones(n), np.zeros(n))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip(tmp_path, storage):
    s = series()
    write_bag(tmp_path / 'bag', s, truth(), storage=storage, accel_var=0.01, gyro_var=0.001)
    back = read_imu(tmp_path / 'bag')
    np.testing.assert_allclose(back.t, s.t, atol=1e-9)
    np.testing.assert_allclose(back.accel, s.accel)
    np.testing.assert_allclose(back.gyro, s.gyro)
    tr = read_truth(tmp_path / 'bag')
    np.testing.assert_allclose(tr.xy[:, 0], np.arange(5))
    topics = {t.name: t for t in list_topics(tmp_path / 'bag')}
    assert topics['/imu/data_raw'].count == 50 and topics['/ground_truth/odom'].msgtype == 'nav_msgs/msg/Odometry'


def test_custom_topic_name_and_bare_mcap_file(tmp_path):
    write_bag(tmp_path / 'bag', series(), imu_topic='/robot/imu')
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    assert len(read_imu(mcap, '/robot/imu')) == 50
    assert len(read_imu(tmp_path / 'bag')) == 50


def test_ros1_bag(tmp_path):
    store = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / 'old.bag'
    with Writer1(path) as writer:
        conn = writer.add_connection('/imu', IMU_TYPE, typestore=store)
        for i in range(20):
            msg = imu_message(100.0 + i * 0.02, (0, 0, 9.8), (0, 0, 0.1), 'imu_link')
            ros1 = store.types[IMU_TYPE](**{**msg.__dict__, 'header': store.types['std_msgs/msg/Header'](
                seq=i, stamp=store.types['builtin_interfaces/msg/Time'](sec=msg.header.stamp.sec,
                                                                        nanosec=msg.header.stamp.nanosec),
                frame_id='imu_link')})
            writer.write(conn, int((100.0 + i * 0.02) * 1e9), store.serialize_ros1(ros1, IMU_TYPE))
    s = read_imu(path)
    assert len(s) == 20
    np.testing.assert_allclose(s.gyro[:, 2], 0.1)


def test_missing_topic_lists_topics(tmp_path):
    write_bag(tmp_path / 'bag', series(), truth())
    with pytest.raises(BagError, match=r'no topic /nope; topics in the bag: /imu/data_raw \(sensor_msgs/msg/Imu, 50\), /ground_truth/odom'):
        read_imu(tmp_path / 'bag', '/nope')


def test_wrong_type(tmp_path):
    write_bag(tmp_path / 'bag', series(), truth())
    with pytest.raises(BagError, match='is nav_msgs/msg/Odometry, expected sensor_msgs/msg/Imu'):
        read_imu(tmp_path / 'bag', '/ground_truth/odom')


def test_no_imu_topic(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry')
    with pytest.raises(BagError, match='no sensor_msgs/msg/Imu topic'):
        read_imu(tmp_path / 'bag')


def test_empty_bag(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/imu/data_raw', IMU_TYPE)
    with pytest.raises(BagError, match='no messages'):
        read_imu(tmp_path / 'bag')


def test_unreadable_file(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all')
    with pytest.raises(BagError, match='junk.mcap: cannot read bag'):
        read_imu(junk)
    with pytest.raises(BagError, match='no such file'):
        read_imu(tmp_path / 'absent')


def test_duplicate_timestamps(tmp_path):
    s = series()
    t = s.t.copy()
    t[10] = t[9]
    write_bag(tmp_path / 'bag', ImuSeries(t, s.accel, s.gyro))
    with pytest.raises(TimestampError, match='duplicate timestamp at sample 10'):
        read_imu(tmp_path / 'bag')


def test_aborted_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / 'bag') as bag:
            bag.add_topic('/imu/data_raw', IMU_TYPE)
            raise RuntimeError('crash')
    assert list(tmp_path.iterdir()) == []


def test_refuses_to_overwrite(tmp_path):
    write_bag(tmp_path / 'bag', series())
    with pytest.raises(BagError, match='exists already'):
        write_bag(tmp_path / 'bag', series())


def test_readings_pinned_at_a_full_scale_are_taken_as_saturated(tmp_path):
    """A bag does not say its range; readings sitting at one of the MPU-6050's full scales show it."""
    s = series(n=200)
    gyro = s.gyro.copy()
    gyro[50:60, 2] = np.radians(250.0) * 32767 / 32768  # pinned at +32767 LSB of +-250 deg/s
    write_bag(tmp_path / 'bag', ImuSeries(s.t, s.accel, gyro))
    back = read_imu(tmp_path / 'bag')
    assert back.gyro_range == pytest.approx(np.radians(250.0)) and back.accel_range is None
    assert any('10 gyro readings pinned at +-250 deg/s' in line for line in back.skipped)
    plain = read_imu(write_bag(tmp_path / 'plain', s))
    assert plain.gyro_range is None and not plain.skipped


def test_a_few_stamps_out_of_order_are_skipped_a_run_going_back_is_an_error(tmp_path):
    s = ImuSeries(np.arange(1000) * 0.01, np.zeros((1000, 3)), np.zeros((1000, 3)), source='x')
    t = s.t.copy()
    t[300] = 99.0  # a damaged stamp
    t[500], t[501] = t[501], t[500]  # a swapped pair
    kept = ImuSeries(t, s.accel, s.gyro, source='x').usable()
    assert len(kept) == 998 and 99.0 not in kept.t
    assert any('2 IMU sample(s) with a stamp out of order skipped (the first: sample 300)' in line
               for line in kept.skipped)
    t = s.t.copy()
    t[600:] -= 3.0  # a clock set back: 400 samples, not damage
    with pytest.raises(TimestampError, match='non-monotonic timestamp at sample 600'):
        ImuSeries(t, s.accel, s.gyro, source='x').usable()
