from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from imu_velocity.bagio import IMU_TYPE, read_imu
from imu_velocity.bagwriter import BagWriter, imu_message, write_bag
from imu_velocity.cli import main
from imu_velocity.types import ImuSeries

from conftest import BAGS, REPO

CASE2 = BAGS / 'case02_straight_asphalt_fast_low'
METHOD_KEYS = {'distance_m', 'end_xy', 'final_speed_mps', 'distance_error_pct', 'end_error_m', 'path_rmse_m',
               'max_speed_mps', 'stood_while_moving_s'}


def test_compare_writes_summary_figures_csv_and_report(tmp_path, capsys):
    assert main(['compare', str(CASE2), '--out', str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert 'trapezoidal' in printed and 'dist err %' in printed
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert list(summary) == ['bags']
    bag = summary['bags'][0]
    assert set(bag) == {'bag', 'samples', 'duration_s', 'skipped', 'truth', 'methods'} and bag['skipped'] == []
    assert bag['samples'] == len(read_imu(CASE2))
    assert set(bag['truth']) == {'distance_m', 'end_xy'}
    assert bag['truth']['distance_m'] == pytest.approx(556.0, rel=1e-3)
    assert {'trapezoidal', 'triangles', 'kalman', 'kalman_thesis'} <= set(bag['methods'])
    for m in bag['methods'].values():
        assert set(m) == METHOD_KEYS
        assert len(m['end_xy']) == 2
    folder = tmp_path / CASE2.name
    for name in ('path.png', 'speed.png', 'signals.png', 'samples.csv'):
        assert (folder / name).stat().st_size > 1000
    report = (tmp_path / 'report.md').read_text()
    assert f'({CASE2.name}/path.png)' in report
    header = (folder / 'samples.csv').read_text().splitlines()[0]
    assert 'kalman_x' in header and 'trapezoidal_speed' in header
    assert not list(tmp_path.rglob('*.partial*'))


def test_truth_distance_option(tmp_path):
    assert main(['compare', str(CASE2), '--out', str(tmp_path), '--truth-distance', '600', '--no-figures']) == 0
    bag = json.loads((tmp_path / 'summary.json').read_text())['bags'][0]
    assert bag['truth'] == {'distance_m': 600.0, 'end_xy': None}
    assert bag['methods']['kalman']['end_error_m'] is None


def test_bad_input_fails_cleanly_and_keeps_good_results(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'garbage')
    out = tmp_path / 'out'
    code = main(['compare', str(CASE2), str(junk), '--out', str(out), '--no-figures'])
    assert code != 0
    err = capsys.readouterr().err
    assert 'junk.mcap: cannot read bag' in err
    assert not (out / 'summary.json').exists()
    kept = json.loads((out / 'summary.incomplete.json').read_text())
    assert [b['bag'] for b in kept['bags']] == [CASE2.name]
    assert [f['bag'] for f in kept['failed']] == ['junk.mcap'] and 'cannot read bag' in kept['failed'][0]['error']
    assert kept['not_done'] == []


@pytest.mark.parametrize('problem', ['missing_topic', 'empty', 'non_monotonic'])
def test_bad_bags_exit_nonzero_with_one_line(tmp_path, problem):
    bag = tmp_path / 'bag'
    t = 1.0 + np.arange(20) * 0.01
    if problem == 'non_monotonic':
        t[5], t[6] = t[6], t[5]
    s = ImuSeries(t, np.zeros((20, 3)), np.zeros((20, 3)))
    if problem in ('empty', 'non_monotonic'):
        with BagWriter(bag) as w:  # bag times in order; header stamps as given
            w.add_topic('/imu/data_raw', IMU_TYPE)
            if problem == 'non_monotonic':
                for i, stamp in enumerate(t):
                    w.write('/imu/data_raw', 1.0 + i * 0.01, imu_message(stamp, (0, 0, 9.8), (0, 0, 0), 'imu_link'))
    else:
        write_bag(bag, s)
    args = [sys.executable, '-m', 'imu_velocity.cli', 'compare', str(bag), '--out', str(tmp_path / 'o')]
    if problem == 'missing_topic':
        args += ['--imu-topic', '/other']
    proc = subprocess.run(args, capture_output=True, text=True, cwd=REPO)
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
    assert len(lines) == 1
    expected = {'missing_topic': 'no topic /other; topics in the bag: /imu/data_raw',
                'empty': 'no messages', 'non_monotonic': 'non-monotonic timestamp at sample 6'}[problem]
    assert expected in lines[0]
    assert not (tmp_path / 'o' / 'summary.json').exists()


def test_config_file_is_read(tmp_path):
    cfg = tmp_path / 'p.yaml'
    cfg.write_text('integration_comparison:\n  ros__parameters:\n    triangle_area: unsigned\n'
                   'velocity_estimator:\n  ros__parameters:\n    zupt:\n      enabled: false\n')
    assert main(['compare', str(CASE2), '--out', str(tmp_path / 'o'), '--config', str(cfg), '--no-figures']) == 0
    cfg.write_text('velocity_estimator:\n  ros__parameters:\n    zupt:\n      velocity_sigma: -1.0\n')
    assert main(['compare', str(CASE2), '--out', str(tmp_path / 'o2'), '--config', str(cfg)]) == 1


def test_a_config_file_for_no_node_of_the_package_is_refused(tmp_path, capsys):
    """A section under a name none of the nodes has would be ignored by every one of them: refused."""
    cfg = tmp_path / 'p.yaml'
    cfg.write_text('imu_velocity:\n  ros__parameters:\n    zupt:\n      enabled: false\n')
    assert main(['compare', str(CASE2), '--out', str(tmp_path / 'o'), '--config', str(cfg), '--no-figures']) == 1
    err = capsys.readouterr().err
    assert 'no section for any node of this package (top level: imu_velocity)' in err and 'velocity_estimator' in err
    cfg.write_text('other_node:\n  ros__parameters: {a: 1}\nvelocity_estimator:\n  ros__parameters: {}\n')
    assert main(['compare', str(CASE2), '--out', str(tmp_path / 'o'), '--config', str(cfg), '--no-figures']) == 0


@pytest.mark.parametrize('text,said', [
    ('truth_distance_m: [5\n', 'cannot read the truth sidecar: while parsing'),
    ('- 1\n- 2\n', 'expected a mapping with truth_distance_m, got a list'),
    (b'\xff\xfe\x00', "cannot read the truth sidecar: 'utf-8' codec can't decode"),
    ('truth_distance_m: -5\n', 'truth'),
])
def test_a_bad_truth_sidecar_is_an_error_naming_it(tmp_path, capsys, text, said):
    log = tmp_path / 'G0A0R1.txt'
    log.write_text('\n'.join(f'0 0 16384 0 0 0 {10 * i}' for i in range(500)) + '\n')
    sidecar = tmp_path / 'G0A0R1.truth.yaml'
    sidecar.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert main(['compare', str(log), '--out', str(tmp_path / 'o'), '--no-figures']) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith('error:')]
    assert len(err) == 1 and err[0].startswith(f'error: {sidecar}: ') and said in err[0], err
    assert 'a bug in imu_velocity' not in err[0]


def test_odometry_bag_holds_every_method(tmp_path):
    from imu_velocity.bagio import list_topics

    for _ in range(2):  # a second run replaces the first run's bag
        assert main(['compare', str(CASE2), '--out', str(tmp_path), '--no-figures', '--odometry-bag']) == 0
    bag = tmp_path / CASE2.name / 'odometry'
    topics = {t.name: t for t in list_topics(bag)}
    assert {'/kalman/odom', '/kalman_forward/odom', '/trapezoidal/odom'} <= set(topics)
    assert topics['/kalman/odom'].count == len(read_imu(CASE2))


def test_forward_pass_can_be_left_out(tmp_path):
    cfg = tmp_path / 'compare.yaml'
    cfg.write_text('integration_comparison:\n  ros__parameters:\n    forward: false\n')
    assert main(['compare', str(CASE2), '--out', str(tmp_path), '--no-figures', '--config', str(cfg)]) == 0
    methods = json.loads((tmp_path / 'summary.json').read_text())['bags'][0]['methods']
    assert 'kalman' in methods and 'kalman_forward' not in methods


def test_summary_is_strict_json_when_a_score_is_not_finite(tmp_path):
    """A truth distance of 0 leaves the error undefined: null in summary.json, never a bare NaN token."""
    from imu_velocity.analysis import BagResult, MethodScore
    from imu_velocity.report import write_summary
    from imu_velocity.simulator import simulate

    imu, _ = simulate(2)
    score = MethodScore(10.0, [1.0, float('nan')], float('inf'), None, None, None)
    result = BagResult('x', imu, None, {}, {'kalman': score})
    text = write_summary([result], tmp_path, complete=True).read_text()
    assert 'NaN' not in text and 'Infinity' not in text
    methods = json.loads(text)['bags'][0]['methods']['kalman']
    assert methods['end_xy'] == [1.0, None] and methods['final_speed_mps'] is None


def test_no_figures_never_imports_matplotlib(tmp_path):
    code = ('import sys\nfrom imu_velocity.cli import main\n'
            f'assert main(["compare", {str(CASE2)!r}, "--out", {str(tmp_path)!r}, "--no-figures"]) == 0\n'
            'print("matplotlib" in sys.modules)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == 'False'


def test_jobs_give_the_same_summary_as_one_job(tmp_path):
    case04 = next(BAGS.glob('case04_*'))
    bags = [str(CASE2), str(case04), str(tmp_path / 'missing')]
    one, two = tmp_path / 'one', tmp_path / 'two'
    assert main(['compare', *bags, '--out', str(one), '--no-figures', '--jobs', '1']) == 1
    assert main(['compare', *bags, '--out', str(two), '--no-figures', '--jobs', '2']) == 1
    first = json.loads((one / 'summary.incomplete.json').read_text())
    assert first == json.loads((two / 'summary.incomplete.json').read_text())
    assert [b['bag'] for b in first['bags']] == [CASE2.name, case04.name]


def test_the_forward_filter_beside_the_other_methods_changes_nothing(tmp_path):
    """One recording with two jobs: its forward filter runs in a thread of its own beside the smoother."""
    one, two = tmp_path / 'one', tmp_path / 'two'
    assert main(['compare', str(CASE2), '--out', str(one), '--no-figures', '--jobs', '1']) == 0
    assert main(['compare', str(CASE2), '--out', str(two), '--no-figures', '--jobs', '2']) == 0
    assert (one / 'summary.json').read_text() == (two / 'summary.json').read_text()


@pytest.mark.parametrize('cases, rate, message', [
    ('1-x', '100', "'1-x' is not a case number"), ('-1', '100', "'-1' is not a case number"),
    ('1-2-3', '100', "'1-2-3' is not a case number"), ('', '100', "'' is not a case number"),
    ('3-1', '100', "'3-1' runs backwards"), ('18', '100', 'out of range 1..17'),
    ('1', '0', '--rate: expected a sensor rate above 0 Hz'), ('1', '-5', '--rate: expected'),
    ('1', 'inf', 'at most 8000 Hz'), ('1', '1e9', 'at most 8000 Hz'), ('1', 'nan', '--rate: expected')])
def test_simulate_refuses_what_it_cannot_generate(tmp_path, capsys, cases, rate, message):
    assert main(['simulate', '--out', str(tmp_path / 'o'), '--cases', cases, '--rate', rate]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / 'o').exists()


def test_table_skips_what_it_cannot_score_and_refuses_what_is_not_a_summary(tmp_path, capsys):
    good = {'bags': [{'bag': 'a', 'truth': None, 'methods': {}},
                     {'bag': 'b', 'truth': {'distance_m': 0.0}, 'methods': {}},
                     {'bag': 'c', 'truth': {'distance_m': None}},
                     {'bag': 'd', 'truth': {'distance_m': 100.0}, 'methods': {'kalman': {'distance_error_pct': 1.5}}}]}
    (tmp_path / 's.json').write_text(json.dumps(good))
    assert main(['table', str(tmp_path / 's.json')]) == 0
    said = capsys.readouterr()
    rows = [r for r in said.out.splitlines() if r.startswith('| ') and '---' not in r][1:]
    assert len(rows) == 1 and rows[0].startswith('| d | 100 |') and '+1.5' in rows[0]
    assert [line.split(':')[1].strip() for line in said.err.splitlines() if 'left out of the table' in line] == [
        'a', 'b', 'c']
    (tmp_path / 'x.json').write_text(json.dumps({'results': []}))
    assert main(['table', str(tmp_path / 'x.json')]) != 0
    assert 'not a summary.json of imu-velocity compare' in capsys.readouterr().err


def test_an_out_that_cannot_be_written_fails_before_any_work(tmp_path, capsys):
    blocker = tmp_path / 'taken'
    blocker.write_text('a file, not a folder')
    for out in (blocker, blocker / 'below'):
        assert main(['compare', str(CASE2), '--out', str(out)]) != 0
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f'error: --out {out}: cannot write there')


@pytest.mark.parametrize('topic', ['bad topic!!', '/imu//raw', '/imu/', '9imu'])
def test_convert_refuses_a_topic_ros_would_not_take(tmp_path, capsys, topic):
    assert main(['convert', str(CASE2), str(tmp_path / 'b'), '--topic', topic]) != 0
    assert 'is not a ROS 2 topic name' in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_nan_sample_is_skipped_and_said_not_the_recording_lost(tmp_path, capsys):
    from imu_velocity.bagio import read_recording_imu
    from imu_velocity.bagwriter import write_bag

    series = read_recording_imu(CASE2)
    accel = series.accel.copy()
    accel[100, 1] = np.nan
    write_bag(tmp_path / 'nan', ImuSeries(series.t, accel, series.gyro))
    assert main(['compare', str(tmp_path / 'nan'), '--out', str(tmp_path / 'o'), '--no-figures']) == 0
    err = capsys.readouterr().err
    assert '1 IMU sample(s) with a NaN or infinite value skipped (the first: sample 100)' in err
    bag = json.loads((tmp_path / 'o' / 'summary.json').read_text())['bags'][0]
    assert bag['samples'] == len(series) - 1 and bag['skipped'] and bag['methods']['kalman']['distance_m'] > 0


def test_an_unexpected_error_in_one_recording_keeps_the_others(tmp_path, capsys, monkeypatch):
    import imu_velocity.analysis as analysis

    real = analysis.compare_recording

    def flaky(name, *args, **kwargs):
        if name == 'case02_straight_asphalt_fast_low-2':
            raise ZeroDivisionError('somewhere deep')
        return real(name, *args, **kwargs)

    monkeypatch.setattr(analysis, 'compare_recording', flaky)
    out = tmp_path / 'out'
    code = main(['compare', str(CASE2), str(CASE2), '--out', str(out), '--no-figures', '--jobs', '1'])
    assert code == 1
    assert 'unexpected ZeroDivisionError: somewhere deep (a bug in imu_velocity' in capsys.readouterr().err
    kept = json.loads((out / 'summary.incomplete.json').read_text())
    assert [b['bag'] for b in kept['bags']] == [CASE2.name]


def _returned_with_an_exception_set(depth: int) -> SystemError:
    """What a signal handler's exception looks like once ``depth`` compiled calls have returned through it."""
    from imu_velocity.batch import _Interrupted

    exc: BaseException = _Interrupted()
    for _ in range(depth):
        try:
            raise SystemError('CPUDispatcher(<function odometry>) returned a result with an exception set') from exc
        except SystemError as error:
            exc = error
    return exc


@pytest.mark.parametrize('depth', [1, 2])
def test_an_interruption_inside_compiled_code_is_an_interruption(tmp_path, capsys, monkeypatch, depth):
    """A signal handler's exception raised while a numba kernel returns surfaces as a SystemError caused by
    it (or by the SystemError of a kernel called inside, depth 2): that is SIGTERM (or Ctrl-C) all the same,
    not a failed recording."""
    import imu_velocity.analysis as analysis

    real = analysis.compare_recording

    def interrupted(name, *args, **kwargs):
        if name == 'case02_straight_asphalt_fast_low-2':
            raise _returned_with_an_exception_set(depth)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(analysis, 'compare_recording', interrupted)
    out = tmp_path / 'out'
    assert main(['compare', str(CASE2), str(CASE2), '--out', str(out), '--no-figures', '--jobs', '1']) == 143
    err = capsys.readouterr().err
    assert 'interrupted: writing what is done' in err and 'unexpected' not in err
    kept = json.loads((out / 'summary.incomplete.json').read_text())
    assert [b['bag'] for b in kept['bags']] == [CASE2.name] and kept['not_done'] == [f'{CASE2.name}-2']


def test_two_recordings_of_one_name_keep_their_own_outputs(tmp_path):
    other = tmp_path / 'elsewhere' / CASE2.name
    other.parent.mkdir()
    import shutil

    shutil.copytree(CASE2, other)
    out = tmp_path / 'out'
    assert main(['compare', str(CASE2), str(other), '--out', str(out), '--jobs', '1']) == 0
    bags = [b['bag'] for b in json.loads((out / 'summary.json').read_text())['bags']]
    assert bags == [CASE2.name, f'{CASE2.name}-2']
    assert (out / CASE2.name / 'path.png').exists() and (out / f'{CASE2.name}-2' / 'path.png').exists()


def test_a_second_compare_into_the_same_out_is_refused_while_the_first_runs(tmp_path, capsys):
    from imu_velocity.batch import OutLock

    out = tmp_path / 'out'
    out.mkdir()
    held = OutLock(out)
    try:
        assert main(['compare', str(CASE2), '--out', str(out), '--no-figures']) == 1
        assert 'another imu-velocity compare (pid ' in capsys.readouterr().err
    finally:
        held.release()
    assert main(['compare', str(CASE2), '--out', str(out), '--no-figures']) == 0


@pytest.mark.parametrize('jobs', [1, 2])
def test_sigterm_writes_what_is_done(tmp_path, jobs):
    """SIGTERM after the first recording: exit 143 at once (a worker still on the long urban drive is
    stopped, not waited for), the finished recording in summary.incomplete.json, no temporary file."""
    import signal
    import time

    out = tmp_path / 'out'
    urban = BAGS / 'case17_urban_asphalt_stopgo_low'
    proc = subprocess.Popen([sys.executable, '-m', 'imu_velocity.cli', 'compare', str(CASE2), str(urban),
                             '--out', str(out), '--jobs', str(jobs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = ''
    while 'kalman' not in first:  # the first recording's table
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        first += line
    time.sleep(0.5)
    signalled = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - signalled < 12.0, 'the run waited for the unfinished recording'
    assert proc.returncode == 143, err
    assert 'Traceback' not in err and 'interrupted: writing what is done' in err
    kept = json.loads((out / 'summary.incomplete.json').read_text())
    assert [b['bag'] for b in kept['bags']] == [CASE2.name]
    assert kept['failed'] == [] and kept['not_done'] == [urban.name]
    time.sleep(1.0)  # a worker left running would go on writing
    left = sorted(p.relative_to(out).as_posix() for p in out.rglob('*'))
    assert not [p for p in left if 'partial' in p or p.startswith(urban.name)], left


def test_a_gap_in_the_stamps_is_said_on_the_terminal_and_in_the_summary(tmp_path, capsys):
    from imu_velocity.bagio import read_recording_imu

    series = read_recording_imu(CASE2)
    keep = (series.t < series.t[0] + 20.0) | (series.t > series.t[0] + 25.0)
    write_bag(tmp_path / 'gappy', ImuSeries(series.t[keep], series.accel[keep], series.gyro[keep]))
    assert main(['compare', str(tmp_path / 'gappy'), '--out', str(tmp_path / 'out'), '--no-figures']) == 0
    assert 'gap(s) in the stamps longer than 0.2 s (the longest 5' in capsys.readouterr().err
    bag = json.loads((tmp_path / 'out' / 'summary.json').read_text())['bags'][0]
    assert any('gap(s)' in line for line in bag['skipped'])


def test_debug_shows_the_traceback(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'garbage')
    from imu_velocity.errors import BagError

    try:
        with pytest.raises(BagError, match='cannot read bag'):
            main(['--debug', 'compare', str(junk), '--out', str(tmp_path / 'out'), '--no-figures'])
    finally:
        import os

        os.environ.pop('IMU_VELOCITY_DEBUG', None)


def test_the_simulated_thesis_logger_files_read_back_like_the_bags(tmp_path):
    """``simulate --thesis-txt`` writes each case as the Arduino logger did (G{g}A{a}R{r}.txt, integer
    readings, millisecond stamps) with its route length beside it; compare gives the text file the
    numbers it gives the bag."""
    assert main(['simulate', '--out', str(tmp_path / 'bags'), '--cases', '10', '--rate', '50',
                 '--thesis-txt', str(tmp_path / 'txt')]) == 0
    text = tmp_path / 'txt' / 'G3A3R1.txt'
    first = text.read_text().splitlines()[0].split()
    assert len(first) == 7 and all(f.lstrip('-').isdigit() for f in first) and first[6] == '0'
    assert main(['compare', str(tmp_path / 'bags' / 'case10_straight_asphalt_fast_high'), str(text),
                 '--out', str(tmp_path / 'out'), '--no-figures', '--jobs', '1']) == 0
    bag, logged = json.loads((tmp_path / 'out' / 'summary.json').read_text())['bags']
    assert logged['samples'] == bag['samples']
    assert logged['truth']['distance_m'] == pytest.approx(bag['truth']['distance_m'], abs=1e-3)
    for method in ('trapezoidal', 'kalman'):
        assert logged['methods'][method]['distance_m'] == pytest.approx(bag['methods'][method]['distance_m'],
                                                                          rel=1e-6)
