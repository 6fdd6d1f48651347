"""Keep freed temporaries in the heap: an application-level allocator setting.

A render makes dozens of temporaries of about a megabyte per batch. glibc's
malloc serves blocks above its (dynamic) mmap threshold with fresh ``mmap``
pages and returns freed heap tops to the system, so every batch faults its
temporaries' pages in again: 10 to 20 % of a render's time on this lab's
benchmark scenes. :func:`retain_freed_memory` raises the thresholds, so the
freed blocks are reused instead. The cost is resident memory: up to
``trim`` bytes of freed heap per malloc arena stay mapped.

This is process-wide, so the library never calls it on import; the
``radiometry`` command line does, before any verb runs.

References
----------
glibc manual, "Malloc Tunable Parameters" (``mallopt``: ``M_MMAP_THRESHOLD``,
``M_TRIM_THRESHOLD``, ``M_TOP_PAD``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["retain_freed_memory"]

# mallopt parameter numbers, from glibc's <malloc.h>.
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
_C_INT_MAX = 2**31 - 1


def retain_freed_memory(mmap_threshold: int = 32 << 20, trim: int = 128 << 20, top_pad: int = 16 << 20) -> bool:
    """Ask glibc's malloc to reuse freed blocks instead of unmapping them.

    Parameters
    ----------
    mmap_threshold : int
        Bytes; smaller blocks come from the heap, not from fresh mmap pages.
    trim : int
        Bytes of free heap top kept before returning memory to the system.
    top_pad : int
        Bytes of extra heap obtained on each growth.

    Each is in [0, 2**31 - 1]: mallopt takes a C int, and ctypes would wrap
    a larger value silently (4 GiB becomes 0, which mallopt accepts).

    Returns
    -------
    bool
        Whether all three settings took effect (False off Linux/glibc).

    Raises
    ------
    ValueError
        If a setting is not an integer in [0, 2**31 - 1].
    """
    settings = ((_M_MMAP_THRESHOLD, mmap_threshold), (_M_TRIM_THRESHOLD, trim), (_M_TOP_PAD, top_pad))
    for name, value in zip(("mmap_threshold", "trim", "top_pad"), (mmap_threshold, trim, top_pad)):
        # Checked here, not with radiometry.validation: the CLI calls this before
        # any verb, and `--help` must not import numpy.
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _C_INT_MAX:
            raise ValueError(f"{name} must be an integer in [0, 2**31 - 1] bytes (a C int), got {value!r}")
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl and other C libraries have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(mallopt(param, value) == 1 for param, value in settings)
