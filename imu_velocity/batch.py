"""Comparing many recordings at once: one worker each, errors kept to their recording, one run per folder.

What ``imu-velocity compare`` runs: each recording in its own worker process (``--jobs``), its
failure (an :class:`ImuVelocityError`, an unexpected exception, a dead worker) said and the others
kept, Ctrl-C writing what is done, and an advisory lock so two runs never write one ``--out``.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from .config import CompareConfig, EstimatorConfig
from .errors import ImuVelocityError, interruption
from .freed_memory import give_back_freed_memory, return_large_blocks

__all__ = ['DEBUG_ENV', 'OutLock', 'compare_all', 'writable_folder']

DEBUG_ENV = 'IMU_VELOCITY_DEBUG'
"""set (by ``imu-velocity --debug``): an error in a recording stops the run with its traceback"""


def _progress(label: str):
    state = {'last': 0.0, 'method': None}

    def report(method: str, fraction: float) -> None:
        now = time.monotonic()
        if method != state['method'] or fraction >= 1.0 or now - state['last'] > 1.0:
            state['last'], state['method'] = now, method
            print(f'  {label}: {method} {100 * fraction:5.1f} %', file=sys.stderr, flush=True)

    return report


def _compare_one(bag: str, name: str, compare: CompareConfig, estimator: EstimatorConfig, out: Path,
                 figures: bool, odometry_bag: bool, progress: bool,
                 threads: int) -> tuple[object | None, dict[str, str], str | None]:
    """One recording, start to finish: (result, its files, None) or (None, {}, the error). Nothing it
    raises stops the other recordings: an error this package does not expect is reported as one."""
    from .analysis import compare_recording
    from .bagio import read_recording, read_recording_imu
    from .report import recording_folder, write_bag_outputs
    from .types import GroundTruth
    import numpy as np

    return_large_blocks()  # an hour at 1 kHz frees arrays of megabytes by the thousand
    try:
        if compare.truth_distance > 0:
            series = read_recording_imu(Path(bag), compare.imu_topic or None)
            truth = GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=compare.truth_distance)
        else:
            series, truth = read_recording(Path(bag), compare.imu_topic or None, compare.truth_topic or None)
        series = replace(series, stamp_ns=None)  # compare works in seconds; the exact stamps are for replays
        give_back_freed_memory()  # what reading the bag's chunks left
        for line in series.skipped:
            print(f'warning: {bag}: {line}', file=sys.stderr)
        if truth is not None and truth.notes:
            series = replace(series, skipped=series.skipped + truth.notes)
            for line in truth.notes:
                print(f'warning: {bag}: {line}', file=sys.stderr)
        result = compare_recording(name, series, truth, compare, estimator,
                                   _watched(_progress(name) if progress else None), threads=threads,
                                   keep_paths=figures or odometry_bag)
        for line in result.series.skipped[len(series.skipped):]:
            print(f'warning: {bag}: {line}', file=sys.stderr)
        files = write_bag_outputs(result, out) if figures else {}
        if odometry_bag:
            from .bagwriter import write_odometry_bag

            target = out / recording_folder(name) / 'odometry'
            if target.exists():  # an earlier run's output, like the figures it sits beside
                shutil.rmtree(target)
            write_odometry_bag(target, result.paths.values())
            files['odometry'] = str(target.relative_to(out))
    except Exception as exc:  # noqa: BLE001 - one recording's failure must not lose the others
        interrupted = interruption(exc)
        if interrupted is not None:
            raise interrupted from None
        if os.environ.get(DEBUG_ENV):
            raise
        if isinstance(exc, ImuVelocityError):
            return None, {}, str(exc)
        return None, {}, (f'{bag}: unexpected {type(exc).__name__}: {exc} (a bug in imu_velocity: please '
                          'report it with this recording; --debug shows where)')
    return result, files, None


def _recording_names(bags: Sequence[str]) -> list[str]:
    """Each recording's name in the report: its file name, with -2, -3, ... on repeats (two folders'
    ``drive.mcap`` must not write over each other's figures)."""
    names: list[str] = []
    for bag in bags:
        name = base = Path(bag).name
        k = 1
        while name in names:
            k += 1
            name = f'{base}-{k}'
        names.append(name)
    return names


class OutLock:
    """One ``compare`` at a time per ``--out`` folder (an advisory lock on ``DIR/.lock``)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        self.file = (out / '.lock').open('a+')
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.file.seek(0)
            holder = self.file.read().strip() or '?'
            self.file.close()
            raise ImuVelocityError(f'--out {out}: another imu-velocity compare (pid {holder}) is writing there; '
                                   'wait for it or choose another folder') from None
        self.file.seek(0)
        self.file.truncate()
        self.file.write(str(os.getpid()))
        self.file.flush()

    def release(self) -> None:
        self.file.close()


def writable_folder(out: Path, option: str) -> Path:
    """``out``, created if need be, once a file could be written there: before any work, not after it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f'.write-test-{os.getpid()}'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise ImuVelocityError(f'{option} {out}: cannot write there: {exc.strerror or exc}') from exc
    return out


def _outcome(future, bag: str) -> tuple[object | None, dict[str, str], str | None]:
    """A worker's result; a worker that died (killed, out of memory) is that recording's error."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - BrokenProcessPool and whatever the pickling raises
        return None, {}, f'{bag}: its worker process failed ({type(exc).__name__}: {exc})'


class _Interrupted(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C is: stop, and write what is done."""


_SIGNALLED = threading.Event()
"""set by SIGTERM: a handler's exception raised inside a finalizer is swallowed ('Exception ignored in'),
so the work also checks this between chunks of samples (:func:`_watched`)"""


def _interrupt(_signum, _frame) -> None:
    _SIGNALLED.set()
    raise _Interrupted


def _quiet_unraisable(hook):
    """``sys.unraisablehook`` that leaves out SIGTERM's exception swallowed in a finalizer (the flag carries it)."""
    def call(unraisable) -> None:
        if not isinstance(unraisable.exc_value, _Interrupted):
            hook(unraisable)

    return call


def _unwind_on_sigterm() -> tuple[object, object]:
    """From here on SIGTERM unwinds the work as Ctrl-C does (:func:`_interrupt`); what to put back
    (:func:`_restore`): the previous handler and unraisable hook."""
    _SIGNALLED.clear()
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet_unraisable(sys.__unraisablehook__)
    return signal.signal(signal.SIGTERM, _interrupt), hook


def _restore(previous: tuple[object, object]) -> None:
    handler, sys.unraisablehook = previous
    signal.signal(signal.SIGTERM, handler)


def _watched(report: Callable[[str, float], None] | None) -> Callable[[str, float], None]:
    """A progress callback that stops the work once SIGTERM came, and reports through ``report``."""
    def call(method: str, fraction: float) -> None:
        if _SIGNALLED.is_set():
            raise _Interrupted
        if report is not None:
            report(method, fraction)

    return call


def _worker_start() -> None:
    """In each worker: Ctrl-C is the main process's to handle (it stops the workers); SIGTERM unwinds a
    recording like Ctrl-C (so no temporary file is left behind) and the worker then ends
    (:func:`_compare_in_worker`); an idle worker ends at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda _signum, _frame: os._exit(128 + signal.SIGTERM))


def _compare_in_worker(*work) -> tuple[object | None, dict[str, str], str | None]:
    previous = _unwind_on_sigterm()
    try:
        return _compare_one(*work)
    except KeyboardInterrupt:
        os._exit(128 + signal.SIGTERM)
    finally:
        _restore(previous)


def _stop_workers(pool, wait_s: float = 10.0) -> None:
    """End the workers now (an interrupted run does not wait for their recordings): SIGTERM each, then
    SIGKILL whatever is still running after ``wait_s``."""
    # ProcessPoolExecutor has no public way to stop running work before Python 3.14
    processes = list(pool._processes.values()) if isinstance(getattr(pool, '_processes', None), dict) else []
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + wait_s
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
    manager = getattr(pool, '_executor_manager_thread', None)
    pool.shutdown(wait=False, cancel_futures=True)
    # the manager thread closes its wake-up pipe as it ends; left running, it races the interpreter's exit
    # hook that writes to that pipe ("OSError: Bad file descriptor" printed at exit)
    if manager is not None:
        manager.join(wait_s)


def compare_all(bags: Sequence[str], compare: CompareConfig, estimator: EstimatorConfig, out: Path,
                jobs: int | None = None, figures: bool = True, odometry_bag: bool = False) -> int:
    """``imu-velocity compare``: every recording (``jobs`` at once, default: the cores), a table each,
    then the report and summary of all; returns the exit code."""
    from .report import format_table, write_report, write_summary

    asked = jobs or os.cpu_count() or 1
    jobs = min(asked, len(bags))
    names = _recording_names(bags)
    # jobs that no recording takes (fewer recordings than jobs): a recording runs its baselines and forward
    # filter beside its smoother
    threads = max(1, asked // jobs)
    work = [(bag, name, compare, estimator, out, figures, odometry_bag, jobs == 1, threads)
            for bag, name in zip(bags, names)]
    if jobs == 1:
        outcomes = (_compare_one(*w) for w in work)
    else:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(jobs, initializer=_worker_start)
        outcomes = (_outcome(f, bag) for f, bag in zip([pool.submit(_compare_in_worker, *w) for w in work], bags))
    results, files, failed = [], {}, []
    not_done: list[str] = []
    interrupted: KeyboardInterrupt | None = None
    previous = _unwind_on_sigterm()
    try:
        # in the order given, whatever the order they finish in: the same output as one job
        for name, (result, bag_files, error) in zip(names, outcomes):
            if error is not None:
                failed.append((name, error))
                print(f'error: {error}', file=sys.stderr)
                continue
            results.append(result)
            files[name] = bag_files
            print(format_table(result))
            print()
    except KeyboardInterrupt as exc:
        interrupted = exc
        not_done = names[len(results) + len(failed):]
        print('interrupted: writing what is done', file=sys.stderr)
    finally:
        _restore(previous)
        if jobs > 1 and interrupted is not None:
            _stop_workers(pool)
        elif jobs > 1:
            pool.shutdown(wait=True)
    errors = [error for _, error in failed]
    if interrupted is not None:
        errors.append(f'interrupted after {len(results) + len(failed)} of {len(bags)} recordings')
    complete = not errors
    write_report(results, files, out, errors)
    summary = write_summary(results, out, complete, failed, not_done)
    print(f'summary: {summary}')
    print(f'report: {out / "report.md"}')
    if interrupted is not None:
        return 128 + (signal.SIGTERM if isinstance(interrupted, _Interrupted) else signal.SIGINT)
    return 0 if complete else 1
