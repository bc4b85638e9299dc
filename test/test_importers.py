from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.bagio import read_imu, read_recording_imu
from imu_velocity.cli import main
from imu_velocity.errors import InputFormatError, TimestampError
from imu_velocity.importers import read_csv, read_thesis_txt, write_csv, write_thesis_txt
from imu_velocity.mpu6050 import accel_scale, gyro_scale
from imu_velocity.types import GRAVITY, ImuSeries


def sample_series(n=100):
    t = np.arange(n) * 0.01
    accel = np.tile([0.5, -0.2, GRAVITY], (n, 1))
    gyro = np.tile([0.01, 0.0, -0.1], (n, 1))
    return ImuSeries(t, accel, gyro)


@pytest.mark.parametrize('g_code,a_code', [(0, 0), (3, 3), (1, 2)])
def test_thesis_txt_scaling_by_file_name(tmp_path, g_code, a_code):
    path = write_thesis_txt(tmp_path / f'G{g_code}A{a_code}R3.txt', sample_series(), g_code, a_code)
    s = read_thesis_txt(path)
    np.testing.assert_allclose(s.accel[0], [0.5, -0.2, GRAVITY], atol=accel_scale(a_code))
    np.testing.assert_allclose(s.gyro[0], [0.01, 0.0, -0.1], atol=gyro_scale(g_code))
    assert s.accel_range == pytest.approx([2, 4, 8, 16][a_code] * GRAVITY)


def test_raw_lsb_of_the_logger(tmp_path):
    path = tmp_path / 'G0A0R1.txt'
    path.write_text('0 0 16384 131 0 0 0\n0 0 16384 131 0 0 10\n0 0 16384 131 0 0 21\n')
    s = read_thesis_txt(path)
    assert s.accel[0, 2] == pytest.approx(GRAVITY)
    assert s.gyro[0, 0] == pytest.approx(np.radians(1.0))
    np.testing.assert_allclose(s.t, [0.0, 0.01, 0.021])


def test_malformed_line_names_file_and_line(tmp_path):
    path = tmp_path / 'G0A0R0.txt'
    path.write_text('1 2 3 4 5 6 0\n1 2 3 4 5 6\n')
    with pytest.raises(InputFormatError, match=r'G0A0R0.txt:2: expected 7 fields'):
        read_thesis_txt(path)
    path.write_text('1 2 3 4 5 6 0\n1 2 x 4 5 6 10\n')
    with pytest.raises(InputFormatError, match=r'G0A0R0.txt:2: fields must be integers'):
        read_thesis_txt(path)


def test_thesis_name_required(tmp_path):
    path = tmp_path / 'log.txt'
    path.write_text('1 2 3 4 5 6 0\n')
    with pytest.raises(InputFormatError, match='G\\{g\\}A\\{a\\}R\\{r\\}'):
        read_thesis_txt(path)


def test_duplicate_ms_stamp_is_an_error(tmp_path):
    path = tmp_path / 'G0A0R0.txt'
    path.write_text('1 2 3 4 5 6 0\n1 2 3 4 5 6 10\n1 2 3 4 5 6 10\n')
    with pytest.raises(TimestampError, match='duplicate timestamp at sample 2'):
        read_thesis_txt(path)


def test_csv_round_trip_and_errors(tmp_path):
    path = write_csv(tmp_path / 'imu.csv', sample_series())
    s = read_csv(path)
    np.testing.assert_allclose(s.accel[5], [0.5, -0.2, GRAVITY])
    bad = tmp_path / 'bad.csv'
    bad.write_text('t,ax,ay,az,gx,gy\n0,1,2,3,4,5\n')
    with pytest.raises(InputFormatError, match='bad.csv:1: header lacks column'):
        read_csv(bad)
    bad.write_text('t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,6\n0.01,1,2,oops,4,5,6\n')
    with pytest.raises(InputFormatError, match='bad.csv:3: not a number'):
        read_csv(bad)


def test_csv_cut_mid_line_keeps_every_whole_line(tmp_path):
    path = tmp_path / 'live.csv'
    path.write_text('t,ax,ay,az,gx,gy,gz\n' + ''.join(f'{i * 0.01},0,0,9.8,0,0,0\n' for i in range(10)) + '0.1,0,0')
    s = read_csv(path)
    assert len(s) == 10 and len(s.skipped) == 1 and 'unfinished last line' in s.skipped[0]
    path.write_text(path.read_text() + '\n')  # a short line that the file goes on after is an error
    with pytest.raises(InputFormatError, match=r'live.csv:12: expected 7 fields, got 3'):
        read_csv(path)


def test_a_bom_and_a_cards_nul_padding_are_read_past(tmp_path):
    csv_path = tmp_path / 'imu.csv'
    csv_path.write_bytes(b'\xef\xbb\xbft,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n' + b'\x00' * 512)
    s = read_csv(csv_path)
    assert len(s) == 2 and '512 NUL bytes at the end ignored' in s.skipped[0]
    txt = tmp_path / 'G0A0R1.txt'
    txt.write_bytes(b'\xef\xbb\xbf0 0 16384 0 0 0 0\n0 0 16384 0 0 0 10\n0 0 163' + b'\x00' * 100)
    s = read_thesis_txt(txt)
    assert len(s) == 2 and len(s.skipped) == 2 and 'unfinished last line' in s.skipped[1]


def test_convert_to_bag(tmp_path):
    txt = write_thesis_txt(tmp_path / 'G0A0R2.txt', sample_series(), 0, 0)
    assert main(['convert', str(txt), str(tmp_path / 'bag')]) == 0
    s = read_imu(tmp_path / 'bag')
    np.testing.assert_allclose(s.accel, read_recording_imu(txt).accel)


def test_csv_columns_in_any_order_read_at_once_or_line_by_line_alike(tmp_path):
    rng = np.random.default_rng(3)
    values = rng.normal(size=(50, 7))
    values[:, 0] = np.arange(50) * 0.01
    order = [3, 0, 6, 1, 5, 2, 4]
    names = ['t', 'ax', 'ay', 'az', 'gx', 'gy', 'gz']
    body = '\n'.join(','.join(repr(float(values[i, k])) for k in order) + ',x' for i in range(50))
    plain = tmp_path / 'plain.csv'
    plain.write_text(','.join(names[k] for k in order) + ',extra\n' + body.replace(',x', ',1') + '\n')
    quoted = tmp_path / 'quoted.csv'  # a word in a column that is not read: the line-by-line path
    quoted.write_text(','.join(names[k] for k in order) + ',extra\n' + body + '\n')
    fast, slow = read_csv(plain), read_csv(quoted)
    for s in (fast, slow):
        np.testing.assert_array_equal(s.t, values[:, 0])
        np.testing.assert_array_equal(s.accel, values[:, 1:4])
        np.testing.assert_array_equal(s.gyro, values[:, 4:7])
    from imu_velocity import importers

    assert importers._plain_block(plain.read_text(), 1, 8, ',', '#') is not None  # read at once
    assert importers._plain_block(quoted.read_text(), 1, 8, ',', '#') is None


def test_text_logs_read_at_once_or_line_by_line_alike(tmp_path):
    """A thesis log of plain integer lines is read by numpy's parser; the same lines with one that is
    not (a word) go line by line and give the same error the line reader always gave."""
    rows = np.array([[-508, 745, 15329, 294, 693, 247, 0], [-323, 309, 15389, 313, 638, 284, 8],
                     [-463, -83, 16420, 461, 591, 266, 19], [-32768, 32767, 0, 0, 0, 0, 27]])
    text = '\n'.join(' '.join(str(v) for v in row) for row in rows) + '\n'
    from imu_velocity import importers

    assert importers._plain_block(text, 0, 7, None, None) is not None
    plain = tmp_path / 'G0A0R1.txt'
    plain.write_text(text)
    cr_only = tmp_path / 'G0A0R2.txt'
    cr_only.write_text(text.replace('\n', '\r'), newline='')
    for path in (plain, cr_only):
        s = read_thesis_txt(path)
        np.testing.assert_array_equal(s.t, rows[:, 6] / 1000.0)
    out_of_range = tmp_path / 'G0A0R3.txt'
    out_of_range.write_text(text.replace('32767', '32768'))
    with pytest.raises(InputFormatError, match=r'G0A0R3.txt:4: readings must be signed 16-bit'):
        read_thesis_txt(out_of_range)
    fractional = tmp_path / 'G0A0R4.txt'
    fractional.write_text(text.replace(' 8\n', ' 8.5\n'))
    with pytest.raises(InputFormatError, match=r'G0A0R4.txt:2: fields must be integers'):
        read_thesis_txt(fractional)


@pytest.mark.parametrize('step,unit_rate', [(10.0, 'in ms that would be 100 Hz'), (1e7, 'in ns 100 Hz')])
def test_csv_stamps_that_are_not_seconds_are_refused(tmp_path, step, unit_rate):
    t = np.arange(100) * step
    data = np.column_stack([t, np.zeros((100, 2)), np.full(100, 9.81), np.zeros((100, 3))])
    path = tmp_path / 'ms.csv'
    np.savetxt(path, data, delimiter=',', header='t,ax,ay,az,gx,gy,gz', comments='')
    with pytest.raises(InputFormatError, match=rf'ms.csv: column t steps by .*not in seconds .*{unit_rate}'):
        read_csv(path)


@pytest.mark.parametrize('field', ['8.0', '1e3'])
def test_a_text_log_field_that_is_not_an_integer_is_refused_as_the_line_reader_refuses_it(tmp_path, field):
    """The all-at-once reader takes a thesis log only where the line reader would: plain integers."""
    path = tmp_path / 'G0A0R1.txt'
    path.write_text(f'0 0 16384 0 0 0 0\n0 0 16384 0 0 0 {field}\n0 0 16384 0 0 0 20\n')
    with pytest.raises(InputFormatError, match=r'G0A0R1.txt:2: fields must be integers'):
        read_thesis_txt(path)


def test_a_csv_sample_with_nan_is_skipped_and_said(tmp_path):
    path = write_csv(tmp_path / 'imu.csv', sample_series())
    lines = path.read_text().splitlines()
    fields = lines[5].split(',')
    fields[2] = 'nan'
    lines[5] = ','.join(fields)
    path.write_text('\n'.join(lines) + '\n')
    s = read_csv(path)
    assert len(s) == len(sample_series()) - 1
    assert any('1 IMU sample(s) with a NaN or infinite value skipped (the first: sample 4)' in line
               for line in s.skipped)


def test_a_few_damaged_lines_are_skipped_and_said_many_are_an_error(tmp_path):
    path = write_csv(tmp_path / 'imu.csv', sample_series(1000))
    lines = path.read_bytes().split(b'\n')
    damaged = list(lines)
    damaged[10] = b'0.1,\xff\xfe,3'  # bytes that are not UTF-8, and fields lost
    damaged[20] = damaged[20].rstrip(b'\r') + b',7\r'  # a field too many
    path.write_bytes(b'\n'.join(damaged) + b'\xff' * 300)
    s = read_csv(path)
    assert len(s) == 998
    said = ' '.join(s.skipped)
    assert '300 0xFF bytes at the end ignored' in said and 'bytes that are not UTF-8 in 1 line(s)' in said
    assert '2 damaged line(s) skipped (the first: line 11: expected 7 fields, got 3)' in said
    many = list(lines)
    for i in range(5, 1000, 50):  # 20 lines of 1000: more than damage
        many[i] = b'x'
    path.write_bytes(b'\n'.join(many))
    with pytest.raises(InputFormatError, match=r'imu.csv:6: expected 7 fields'):
        read_csv(path)
