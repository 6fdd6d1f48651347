"""Seeded results that do not depend on the CPU: the command line's numpy and OpenBLAS settings.

numpy picks the loops of its transcendental ufuncs (exp, log, sin, cos,
power, arctan2, ...) by CPU at import time. On x86-64 below AVX-512 its
float64 loops call the C library (measured: ``np.exp`` equals ``math.exp``
bit for bit with and without AVX2), but on an AVX-512 CPU it uses its own
vectorized AVX512F / SVML loops, which round differently in the last ulp.
OpenBLAS likewise picks its matrix kernels by core type (measured: a 64 x 64
product and a least-squares solve differ in the last bits between its
Sandybridge and Haswell kernels, and the shading experiment's results with
them; AMD Zen already runs the Haswell kernels). Those ulps reach the seeded
numbers of the report, so the same seed gave different ``results.json``
files on different machines. The command line therefore, before numpy is
imported, asks numpy to leave its AVX-512 loops unused
(``NPY_DISABLE_CPU_FEATURES``) and, on a CPU with AVX2 and FMA, OpenBLAS to
use its Haswell kernels (``OPENBLAS_CORETYPE``): every such x86-64 machine
then evaluates the same libm functions and the same BLAS kernels. numba
kernels need no setting: they keep IEEE semantics without fast-math and call
the C library too (measured: identical results compiled for a generic CPU).

This is process-wide and only possible before numpy is imported, so the
library never does it on import; the ``radiometry`` command line does, and
its worker processes inherit it. A variable already in the environment is
the user's choice and is kept. What stays machine dependent (another C
library, a CPU without AVX2 and FMA, another architecture) is bounded in the
README and in each ``results.json``.

References
----------
numpy manual, "CPU build options" / "Runtime dispatch" (``NPY_DISABLE_CPU_FEATURES``);
OpenBLAS, "Runtime variables" (``OPENBLAS_CORETYPE``, DYNAMIC_ARCH builds).
"""

from __future__ import annotations

import os
import sys
from importlib import metadata

__all__ = ["AVX512_FEATURES", "BLAS_CORE", "pin_numeric_dispatch"]

# numpy >= 2.4 groups AVX-512 as X86_V4 (plus two later groups); older numpy names each subset.
AVX512_FEATURES = {
    "grouped": "X86_V4 AVX512_ICL AVX512_SPR",
    "named": "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR",
}

# OpenBLAS's kernels for AVX2 + FMA CPUs (Intel since Haswell, AMD since Zen; Zen maps to them already).
BLAS_CORE = "Haswell"


def _cpu_flags() -> set[str]:
    """The first CPU's feature flags from /proc/cpuinfo (empty off Linux x86)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _numpy_version() -> tuple[int, int]:
    """(major, minor) of the installed numpy, read from its metadata without importing it."""
    try:
        major, minor = metadata.version("numpy").split(".")[:2]
        return int(major), int("".join(ch for ch in minor if ch.isdigit()) or 0)
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0)


def pin_numeric_dispatch(environ=None, cpu_flags=None) -> bool:
    """Set ``NPY_DISABLE_CPU_FEATURES`` and ``OPENBLAS_CORETYPE`` unless they are set already.

    Parameters
    ----------
    environ : mapping, optional
        The environment to change (default ``os.environ``).
    cpu_flags : set of str, optional
        The CPU's feature flags (default: read from /proc/cpuinfo). ``OPENBLAS_CORETYPE`` is set only
        when they include ``avx2`` and ``fma``, since the Haswell kernels need both.

    Returns
    -------
    bool
        False, changing nothing, when numpy is imported already (its dispatch is fixed then: a program
        that imports numpy before calling the command line's ``main`` keeps it); True otherwise.
    """
    environ = os.environ if environ is None else environ
    if "numpy" in sys.modules:
        return False
    environ.setdefault("NPY_DISABLE_CPU_FEATURES",
                       AVX512_FEATURES["grouped" if _numpy_version() >= (2, 4) else "named"])
    if {"avx2", "fma"} <= (_cpu_flags() if cpu_flags is None else cpu_flags):
        environ.setdefault("OPENBLAS_CORETYPE", BLAS_CORE)
    return True
