"""Seeded results that do not depend on AVX-512: the command line's numpy dispatch setting.

numpy picks the loops of its transcendental ufuncs (exp, log, sin, cos,
power, arctan2, ...) by CPU at import time. On x86-64 below AVX-512 its
float64 loops call the C library (measured: ``np.exp`` equals ``math.exp``
bit for bit with and without AVX2), but on an AVX-512 CPU it uses its own
vectorized AVX512F / SVML loops, which round differently in the last ulp.
Those ulps reach the seeded numbers of the report, so the same seed gave
different ``results.json`` files on different machines. The command line
therefore asks numpy, before it is imported, to leave the AVX-512 loops
unused (``NPY_DISABLE_CPU_FEATURES``): every x86-64 machine then evaluates
the same libm functions. numba kernels need no setting: they keep IEEE
semantics without fast-math and call the C library too.

This is process-wide and only possible before numpy is imported, so the
library never does it on import; the ``radiometry`` command line does, and
its worker processes inherit it. A ``NPY_DISABLE_CPU_FEATURES`` already in
the environment is the user's choice and is kept. What stays machine
dependent (another C library, a CPU without FMA, another architecture) is
bounded in the README and in each ``results.json``.

References
----------
numpy manual, "CPU build options" / "Runtime dispatch" (``NPY_DISABLE_CPU_FEATURES``).
"""

from __future__ import annotations

import os
import sys
from importlib import metadata

__all__ = ["AVX512_FEATURES", "pin_numpy_dispatch"]

# numpy >= 2.4 groups AVX-512 as X86_V4 (plus two later groups); older numpy names each subset.
AVX512_FEATURES = {
    "grouped": "X86_V4 AVX512_ICL AVX512_SPR",
    "named": "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR",
}


def _numpy_version() -> tuple[int, int]:
    """(major, minor) of the installed numpy, read from its metadata without importing it."""
    try:
        major, minor = metadata.version("numpy").split(".")[:2]
        return int(major), int("".join(ch for ch in minor if ch.isdigit()) or 0)
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0)


def pin_numpy_dispatch(environ=None) -> str | None:
    """Set ``NPY_DISABLE_CPU_FEATURES`` to numpy's AVX-512 features unless it is set already.

    Parameters
    ----------
    environ : mapping, optional
        The environment to change (default ``os.environ``).

    Returns
    -------
    str or None
        A note when the setting cannot take effect (numpy already imported), else None.
    """
    environ = os.environ if environ is None else environ
    if "NPY_DISABLE_CPU_FEATURES" in environ:
        return None
    if "numpy" in sys.modules:
        return "note: numpy was imported before its AVX-512 loops could be disabled; results may differ by machine"
    environ["NPY_DISABLE_CPU_FEATURES"] = AVX512_FEATURES["grouped" if _numpy_version() >= (2, 4) else "named"]
    return None
