"""Giving memory the process has freed back to the operating system.

glibc keeps the heap a reader's thousands of chunk buffers were allocated from after they are freed (a few
live objects between them pin it), so a process that read an hour's bag holds tens of megabytes it no longer
uses while it goes on to allocate its large arrays elsewhere. ``malloc_trim`` returns those pages. A no-op
where the C library has no such call. ROS-free.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ['give_back_freed_memory']


@functools.cache
def _malloc_trim():
    try:
        return ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6').malloc_trim
    except (OSError, AttributeError):
        return None


def give_back_freed_memory() -> None:
    """Return the pages of freed heap memory to the operating system (glibc's ``malloc_trim(0)``)."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)
