"""Importers for the thesis logger's text files and for plain CSV.

Thesis logger (Listing A.1): file ``G{g}A{a}R{r}.txt``, one sample per line,
``ax ay az gx gy gz t_ms`` — raw signed 16-bit readings scaled by the gyro
and accel full-scale codes ``g`` and ``a`` of the file name, and integer
milliseconds since the recording started. Gravity is included.

CSV: a header line naming the columns ``t, ax, ay, az, gx, gy, gz``
(any order; extra columns ignored): ``t`` in seconds, accelerations in
m/s² (gravity included), rates in rad/s, body frame x forward / y left /
z up. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import csv
import re
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .errors import InputFormatError
from .mpu6050 import accel_range, accel_scale, gyro_range, gyro_scale, to_counts, with_pinned_ranges
from .types import ImuSeries

__all__ = ['CSV_COLUMNS', 'THESIS_NAME', 'read_csv', 'read_thesis_txt', 'write_csv', 'write_thesis_txt']

_NOT_INTEGERS = re.compile(r'[^0-9+\-\s]')
"""a character no integer field of a thesis log has"""

THESIS_NAME = re.compile(r'G([0-3])A([0-3])R(\d+)', re.IGNORECASE)
CSV_COLUMNS = ('t', 'ax', 'ay', 'az', 'gx', 'gy', 'gz')


def thesis_codes(path: Path) -> tuple[int, int]:
    match = THESIS_NAME.search(path.stem)
    if not match:
        raise InputFormatError(
            f'{path}: file name must contain G{{g}}A{{a}}R{{r}} (full-scale codes 0-3), e.g. G0A0R1.txt')
    return int(match.group(1)), int(match.group(2))


def read_thesis_txt(path: str | Path) -> ImuSeries:
    path = Path(path)
    g_code, a_code = thesis_codes(path)
    text, skipped = _read_text(path)
    # all at once only where every field is an integer (digits and signs: what int() takes); numpy's
    # own int64 parser crashed the interpreter under the fuzz tests (numpy 2, loadtxt), so floats are
    # parsed and the text checked
    data = None if _NOT_INTEGERS.search(text) else _plain_block(text, 0, 7, None, None)
    if data is None or np.any((data[:, :6] < -32768) | (data[:, :6] > 32767)):
        # not all plain integers within int16: line by line, for the exact error or the cut last line
        lines = [(n, line) for n, line in enumerate(_lines_of(text), start=1) if line.split()]
        rows, skipped = _parse_lines(path, text, lines, _thesis_row, skipped)
        if not rows:
            raise InputFormatError(f'{path}: no samples')
        data = np.array(rows, dtype=float)
    return ImuSeries(data[:, 6] / 1000.0, data[:, 0:3] * accel_scale(a_code), data[:, 3:6] * gyro_scale(g_code),
                     source=str(path), accel_range=accel_range(a_code), gyro_range=gyro_range(g_code),
                     skipped=skipped).usable()


def _thesis_row(path: Path, number: int, line: str) -> list[int]:
    fields = line.split()
    if len(fields) != 7:
        raise InputFormatError(f'{path}:{number}: expected 7 fields "ax ay az gx gy gz t_ms", got {len(fields)}')
    try:
        values = [int(f) for f in fields]
    except ValueError:
        raise InputFormatError(f'{path}:{number}: fields must be integers, got {line.strip()!r}') from None
    if any(not -32768 <= v <= 32767 for v in values[:6]):
        raise InputFormatError(f'{path}:{number}: readings must be signed 16-bit (-32768..32767)')
    return values


MAX_DAMAGED_LINES = 0.01
"""the largest share of a text log's lines that may be damaged (a line that does not parse, bytes that
are not UTF-8): those lines are skipped and said; more is an error naming the first"""


def _read_text(path: Path) -> tuple[str, tuple[str, ...]]:
    """A text file as a logger leaves it: a UTF-8 byte-order mark is dropped, and so is the run of NUL
    or 0xFF bytes an SD card's unwritten block leaves at the end (said in the notes). Bytes that are
    not UTF-8 in a few lines become U+FFFD, so those lines fail to parse and are skipped (said)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputFormatError(f'{path}: cannot read: {exc.strerror or exc}') from exc
    notes: tuple[str, ...] = ()
    padding = len(data) - len(data.rstrip(b'\x00\xff'))
    if padding:
        kinds = ' and '.join(name for byte, name in ((0x00, 'NUL'), (0xFF, '0xFF')) if byte in data[-padding:])
        data = data[:len(data) - padding]
        notes = (f'{padding} {kinds} bytes at the end ignored (an unwritten block of the logger\'s card)',)
    try:
        return data.decode('utf-8-sig'), notes
    except UnicodeDecodeError as exc:
        first = exc.start
        error = InputFormatError(f'{path}: not UTF-8 text (byte {first}): {exc.reason}')
    text = data.decode('utf-8-sig', errors='replace')
    damaged = sum(1 for line in _lines_of(text) if '\ufffd' in line)
    if damaged > MAX_DAMAGED_LINES * (text.count('\n') + 1):
        raise error
    return text, notes + (f'bytes that are not UTF-8 in {damaged} line(s) (the first at byte {first})',)


def _parse_lines(path: Path, text: str, lines: list[tuple[int, str]], parse, notes: tuple[str, ...]):
    """Every line through ``parse``. A last line without its newline that does not parse is what a
    writer killed mid-line leaves: only it is lost (said in the notes). Other lines that do not parse
    are skipped and said when they are at most :data:`MAX_DAMAGED_LINES` of them; else the first is
    the error."""
    rows, failed = [], []
    for number, line in lines:
        try:
            rows.append(parse(path, number, line))
        except InputFormatError as exc:
            if number == lines[-1][0] and not text.endswith(('\n', '\r')):
                notes += (f'line {_where_in(path, exc)} (an unfinished last line, skipped)',)
            else:
                failed.append(exc)
    if failed:
        if len(failed) > MAX_DAMAGED_LINES * len(lines):
            raise failed[0]
        notes += (f'{len(failed)} damaged line(s) skipped (the first: line {_where_in(path, failed[0])})',)
    return rows, notes


def _where_in(path: Path, exc: InputFormatError) -> str:
    """A line's error without the file name it starts with (``12: expected 7 fields``)."""
    return str(exc).removeprefix(f'{path}:')


def write_thesis_txt(path: str | Path, series: ImuSeries, gyro_code: int, accel_code: int) -> Path:
    """Write in the logger's format (readings quantised and clipped to int16, t_ms from 0)."""
    path = Path(path)
    accel = to_counts(series.accel, accel_scale(accel_code)).astype(int)
    gyro = to_counts(series.gyro, gyro_scale(gyro_code)).astype(int)
    t_ms = np.round((series.t - series.t[0]) * 1000.0).astype(int)
    tmp = path.with_name(path.name + '.partial')
    with tmp.open('w') as f:
        for a, g, t in zip(accel, gyro, t_ms):
            f.write(f'{a[0]} {a[1]} {a[2]} {g[0]} {g[1]} {g[2]} {t}\n')
    tmp.replace(path)
    return path


def read_csv(path: str | Path) -> ImuSeries:
    path = Path(path)
    text, skipped = _read_text(path)
    header_number, header = _first_line(path, text)
    names = [h.strip().lower() for h in next(csv.reader([header]))]
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        hint = next((f' (the header is split by {name}; columns must be split by commas)'
                     for sep, name in ((';', 'semicolons'), ('\t', 'tabs')) if sep in header and ',' not in header), '')
        raise InputFormatError(f'{path}:{header_number}: header lacks column(s) {", ".join(missing)}; '
                               f'expected {",".join(CSV_COLUMNS)}{hint}')
    index = [names.index(c) for c in CSV_COLUMNS]
    data = _plain_block(text, header_number, len(names), ',', '#')
    if data is None:  # something in it is not plain: line by line, for the exact error or the cut last line
        lines = [(n, line) for n, line in enumerate(_lines_of(text), start=1)
                 if n > header_number and line.strip() and not line.lstrip().startswith('#')]
        rows, skipped = _parse_lines(path, text, lines, lambda p, n, line: _csv_row(p, n, line, names, index),
                                     skipped)
        if not rows:
            raise InputFormatError(f'{path}: header but no samples')
        data = np.array(rows)
    else:
        data = data[:, index]
    series = ImuSeries(data[:, 0], data[:, 1:4], data[:, 4:7], source=str(path), skipped=skipped).usable()
    _check_seconds(path, series.t)
    return with_pinned_ranges(series)


def _check_seconds(path: Path, t: np.ndarray) -> None:
    """A CSV's ``t`` must be seconds: stamps in ms, µs or ns make an IMU look slower than 1 Hz."""
    if t.size < 2:
        return
    step = float(np.median(np.diff(t)))
    if step > 1.0:
        raise InputFormatError(
            f'{path}: column t steps by {step:g} (median): an IMU samples faster than once a second, so t is '
            f'not in seconds (in ms that would be {1e3 / step:.3g} Hz, in us {1e6 / step:.3g} Hz, in ns '
            f'{1e9 / step:.3g} Hz); write t in seconds')


def _first_line(path: Path, text: str) -> tuple[int, str]:
    """The first line that is neither blank nor a ``#`` comment (a CSV's header), and its number."""
    for number, line in enumerate(_lines_of(text), start=1):
        if line.strip() and not line.lstrip().startswith('#'):
            return number, line
    raise InputFormatError(f'{path}: empty file; expected a header {",".join(CSV_COLUMNS)}')


def _lines_of(text: str) -> Iterator[str]:
    """The lines of a text one at a time, without their line ends (``io.StringIO`` would hold four bytes
    a character; ``splitlines`` a list of every line). CR LF, LF and a CR alone all end a line."""
    if '\r' in text:
        text = text.replace('\r\n', '\n').replace('\r', '\n')
    start, end = 0, len(text)
    while start < end:
        stop = text.find('\n', start)
        stop = end if stop < 0 else stop
        yield text[start:stop]
        start = stop + 1


def _plain_block(text: str, skip_lines: int, width: int, delimiter: str | None,
                 comments: str | None) -> np.ndarray | None:
    """Every line after the first ``skip_lines`` at once, straight from the text (numpy's C parser: a
    million rows in a second, no Python object per line), or None when any line is not ``width`` plain
    finite numbers (quotes, a missing field, a word, NaN, a cut last line) or there is none: the caller
    then reads line by line, for the exact error or what can be recovered."""
    try:
        with warnings.catch_warnings():  # "input contained no data": an empty file is the caller's to say
            warnings.simplefilter('ignore', UserWarning)
            data = np.loadtxt(_lines_of(text), delimiter=delimiter, comments=comments, skiprows=skip_lines,
                              ndmin=2, dtype=float)
    except ValueError:
        return None
    if data.shape[0] == 0 or data.shape[1] != width or not np.all(np.isfinite(data)):
        return None
    return data


def _csv_row(path: Path, number: int, line: str, names: list[str], index: list[int]) -> list[float]:
    """One CSV line's values in CSV_COLUMNS order."""
    fields = next(csv.reader([line]))
    if len(fields) != len(names):
        raise InputFormatError(f'{path}:{number}: expected {len(names)} fields, got {len(fields)}')
    try:
        values = [float(fields[i]) for i in index]
    except ValueError:
        raise InputFormatError(f'{path}:{number}: not a number in {line.strip()!r}') from None
    return values  # a NaN or infinite value is one skipped sample (ImuSeries.usable)


def write_csv(path: str | Path, series: ImuSeries) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + '.partial')
    with tmp.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for i in range(len(series)):
            writer.writerow([f'{series.t[i]:.9f}', *(f'{v:.9g}' for v in series.accel[i]),
                             *(f'{v:.9g}' for v in series.gyro[i])])
    tmp.replace(path)
    return path
