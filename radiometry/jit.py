"""Compiled kernels: one decorator for every hot loop of the lab.

The numpy layer makes a pass over memory per operation, and a shading step
takes dozens of them; a kernel makes one pass per batch. Kernels are
compiled by numba on first use and cached on disk (``cache=True``), release
the GIL (``nogil=True``) so render tiles run in parallel threads, and keep
IEEE semantics: no fast-math, so the same inputs give the same bits on a
machine. A kernel follows the numpy expression it replaced operation for
operation, but its exp, log and atan2 are the C library's, not numpy's SIMD
loops, and a few sums group differently, so results can differ from the
numpy code's in the last bits. ``error_model="numpy"`` makes a division
by zero give inf or NaN as in numpy instead of raising; kernels guard their
divisions anyway.

A kernel that calls a kernel of another module caches the callee's code
inside its own cache entry, and numba checks only the caller's source file
for changes, so an edited callee (``warps.sphere_point``, ``frames._dot3``)
would leave stale code behind. The cache therefore lives in a directory
named for a digest of the whole package's source: any edit starts a fresh
cache, and the caches of older sources are removed. A fresh checkout
compiles every kernel once (about 10 s in all). Setting ``NUMBA_CACHE_DIR``
overrides the location (numba's setting is process-wide).

References
----------
Lam, Pitrou, Seibert (2015), "Numba: a LLVM-based Python JIT compiler",
LLVM-HPC '15.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numba

__all__ = ["kernel"]


def _source_digest(package: Path) -> str:
    """A short digest of every Python source file of ``package``."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _use_source_keyed_cache() -> None:
    """Point numba's cache at ``__pycache__/numba-<digest>``; drop stale siblings (best effort)."""
    package = Path(__file__).resolve().parent
    current = package / "__pycache__" / f"numba-{_source_digest(package)}"
    for old in current.parent.glob("numba-*"):
        if old != current:
            shutil.rmtree(old, ignore_errors=True)
    numba.config.CACHE_DIR = str(current)


if "NUMBA_CACHE_DIR" not in os.environ:
    _use_source_keyed_cache()


def kernel(fn=None, **options):
    """``numba.njit`` with the lab's options: cached, GIL-free, IEEE arithmetic.

    Use bare (``@kernel``) or with extra numba options (``@kernel(inline="always")``).
    """
    opts = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy", **options}
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)
