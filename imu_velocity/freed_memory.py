"""Memory the process frees, given back to the operating system (glibc's allocator tuned for large arrays).

glibc serves an allocation past its mmap threshold with pages of its own, unmapped when freed; but each
time such a block is freed it raises that threshold to the block's size (up to 32 MB), and from then on
keeps blocks that large in its heap, where a few live objects between freed ones pin their pages. A
comparison that allocates and frees arrays of a few megabytes per block of samples for an hour at 1 kHz
then holds tens of megabytes it no longer uses. :func:`return_large_blocks` fixes the threshold at
:data:`LARGE_BLOCK` (a block larger than that costs one mmap, nothing next to the work it holds);
:func:`give_back_freed_memory` returns what the heap holds free (after reading a bag's thousands of chunk
buffers). Both do nothing where the C library has no such calls. ROS-free.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ['LARGE_BLOCK', 'give_back_freed_memory', 'return_large_blocks']

LARGE_BLOCK = 4 << 20
"""bytes from which an allocation gets pages of its own (returned when it is freed)"""
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
"""mallopt's parameter numbers (malloc.h)"""


@functools.cache
def _libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        libc.mallopt, libc.malloc_trim  # noqa: B018 - glibc's, or none
    except (OSError, AttributeError):
        return None
    return libc


def return_large_blocks() -> None:
    """Allocations past :data:`LARGE_BLOCK` mapped on their own and unmapped when freed, from now on; the heap's
    free top given back past twice that."""
    libc = _libc()
    if libc is not None:
        libc.mallopt(_M_MMAP_THRESHOLD, LARGE_BLOCK)
        libc.mallopt(_M_TRIM_THRESHOLD, 2 * LARGE_BLOCK)


def give_back_freed_memory() -> None:
    """Return the pages of freed heap memory to the operating system (glibc's ``malloc_trim(0)``)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)
