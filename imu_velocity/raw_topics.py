"""What a bag scan (:mod:`imu_velocity.rawbag`) finds, and what it gives a wanted topic's messages to.

A scan hands each wanted topic's messages, a batch at a time as it finds them, to a keeper
(:class:`MessageKeeper`): their bytes (:class:`RawMessages`), or columns decoded from them
(:class:`~imu_velocity.cdr_columns.ImuColumnsBuilder`). ROS-free.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ['Keep', 'MessageKeeper', 'NotHandled', 'RawMessages', 'RawTopics', 'keep_raw']


class NotHandled(Exception):
    """The fast reader does not handle this file or message layout; read it with rosbags."""


class MessageKeeper(Protocol):
    """What a scan gives a wanted topic's messages to, a batch at a time as it finds them (the messages'
    bytes, or columns decoded from them: :class:`~imu_velocity.cdr_columns.ImuColumnsBuilder`)."""

    def __len__(self) -> int:
        """messages added"""

    def reserve(self, more: int) -> None:
        """``more`` messages are to come (what the file states), beyond those reserved before."""

    def add(self, buf: memoryview | bytes, starts: np.ndarray, ends: np.ndarray, log_times: np.ndarray) -> None:
        """The messages ``buf[starts[i]:ends[i]]`` (int64 arrays), logged at ``log_times`` (uint64 ns); ``buf``
        is only valid during the call."""


Keep = Callable[[str, str], 'MessageKeeper | None']
"""the keeper of a topic's messages (topic name, message type), None for a topic not wanted"""


class RawMessages:
    """A :class:`MessageKeeper` of the messages' bytes."""

    def __init__(self) -> None:
        self._messages: list[bytes] = []
        self._log_times: list[int] = []

    def __len__(self) -> int:
        return len(self._messages)

    def reserve(self, more: int) -> None:
        pass

    def add(self, buf: memoryview | bytes, starts: np.ndarray, ends: np.ndarray, log_times: np.ndarray) -> None:
        view = memoryview(buf)
        self._messages.extend(bytes(view[a:b]) for a, b in zip(starts.tolist(), ends.tolist()))
        self._log_times.extend(log_times.tolist())

    @property
    def messages(self) -> list[bytes]:
        """in log-time order (the order rosbags reads them in)"""
        order = np.argsort(np.asarray(self._log_times, dtype=np.uint64), kind='stable')
        return [self._messages[i] for i in order]


def keep_raw(wanted: Callable[[str, str], bool]) -> Keep:
    """The bytes (:class:`RawMessages`) of each topic ``wanted(topic, msgtype)`` keeps."""
    return lambda topic, msgtype: RawMessages() if wanted(topic, msgtype) else None


@dataclass
class RawTopics:
    """What a scan found: topic name → message type, and the keepers of the wanted topics' messages."""

    types: dict[str, str]
    counts: dict[str, int]
    """messages per topic"""
    messages: dict[str, MessageKeeper] = field(default_factory=dict)
    kept: dict[str, int] = field(default_factory=dict)
    """messages per wanted topic this file gave its keeper"""
    problem: str | None = None
    """what of the file could not be read, and why (None: it read all of it)"""
