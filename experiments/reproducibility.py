"""How far a seeded ``results.json`` can move between machines, and the comparison that allows for it.

Same seed, same machine class, same bits: with the command line's numpy and
OpenBLAS dispatch settings (:mod:`radiometry.cpu_dispatch`) every x86-64 CPU
with AVX2 and FMA evaluates the same C-library transcendental functions and
the same BLAS kernels, so a run reproduces the committed ``results.json``
byte for byte given the same versions of numpy, scipy, numba, OpenBLAS and
glibc. Where those round differently in the last ulp (another libm or its
non-FMA variant, other BLAS kernels, another architecture, the settings
overridden), the numbers move. Measured by rerunning the quick experiments
with glibc's non-FMA variants (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``,
which changes ``exp``, ``log``, ``sin``, ``cos``, ``pow``, ``atan2`` in the
last ulp; all 11 experiments) and with OpenBLAS's pre-AVX kernels
(``OPENBLAS_CORETYPE=Prescott``; ambient-vs-hemisphere and shading): 6
experiments moved (speed-vs-error's own RMSEs did not); no value moved by
more than 1.2e-13 of itself, except values that are themselves rounding
errors (a standard error of an exact 1, an RMSE of two equal images, of
order 1e-16 and below), which moved by up to their own size, i.e. by less
than 1e-16 in absolute terms; stability's errors against mpmath did not
move here, but measure rounding error and would under another libm.
:data:`RTOL` and :data:`ATOL` bound the first two with margin;
:func:`compare` applies them, and every ``results.json`` states them under
``"reproducibility"``.
"""

from __future__ import annotations

import json
import math
import sys

__all__ = ["RTOL", "ATOL", "BOUND", "bound_for", "compare", "compare_records", "main"]

RTOL = 1e-12
"""Relative tolerance between machines: measured moves up to 1.2e-13 of the value."""

ATOL = 1e-15
"""Absolute tolerance between machines, for rounding-level values (measured moves below 1e-16)."""

BOUND = {
    "same_machine": "bit-identical for the same seed",
    "across_machines": (
        "bit-identical on x86-64 with AVX2 and FMA (the command line disables numpy's AVX-512 loops and "
        "selects OpenBLAS's Haswell kernels) and the same numpy, scipy, numba, OpenBLAS and glibc; where the "
        "C library's transcendental functions or the BLAS kernels round differently, "
        "every float a within |a - b| <= rtol * max(|a|, |b|) + atol of the committed b, except below "
        "rounding_error_paths: values that measure rounding errors themselves (and the strings formatted "
        "from them), bounded only by their own size; their structure, counts and verdicts are exact"),
    "rtol": RTOL,
    "atol": ATOL,
}
"""What every ``results.json`` states under ``"reproducibility"`` (with its ``rounding_error_paths``)."""


def bound_for(module) -> dict:
    """:data:`BOUND` with the experiment module's ``ROUNDING_ERROR_PATHS`` (key paths, default none)."""
    return {**BOUND, "rounding_error_paths": list(getattr(module, "ROUNDING_ERROR_PATHS", ()))}


def compare_records(fresh: dict, committed: dict) -> list[str]:
    """:func:`compare` two ``results.json`` records within the bound the committed one states.

    Raises
    ------
    ValueError
        When the committed record states no ``"reproducibility"`` bound (written before it was recorded).
    """
    bound = committed.get("reproducibility")
    if not isinstance(bound, dict):
        raise ValueError(f"committed results.json of {committed.get('name')!r} states no reproducibility bound; "
                         "regenerate it with `radiometry run NAME --quick`")
    return compare(fresh, committed, bound["rtol"], bound["atol"], bound["rounding_error_paths"])


def compare(fresh, committed, rtol: float = RTOL, atol: float = ATOL, loose=(), path: str = "") -> list[str]:
    """Where two ``results.json`` trees disagree beyond the stated bound.

    Parameters
    ----------
    fresh, committed : JSON values
        The trees to compare: dicts must have the same keys, lists the same length, strings, booleans,
        None and integers must be equal; floats must satisfy ``|a - b| <= rtol max(|a|, |b|) + atol``
        (NaN equals NaN, infinities must be equal).
    rtol, atol : float
        Relative and absolute tolerance.
    loose : iterable of str
        Prefixes of key paths (such as ``"/results/references"``) of values that measure rounding errors
        themselves, or text formatted from them: below them only the structure, integers, booleans and
        the finiteness of floats must agree; floats and strings may differ.
    path : str
        Prefix of the key paths in the messages.

    Returns
    -------
    list of str
        One line per disagreement, naming its key path and both values; empty when they agree.
    """
    loose = tuple(loose)
    is_loose = any(path.startswith(p) for p in loose)
    if isinstance(committed, dict) and isinstance(fresh, dict):
        out = [f"{path}/{k}: only in the committed file" for k in committed if k not in fresh]
        out += [f"{path}/{k}: only in the fresh file" for k in fresh if k not in committed]
        for k in committed:
            if k in fresh:
                out += compare(fresh[k], committed[k], rtol, atol, loose, f"{path}/{k}")
        return out
    if isinstance(committed, list) and isinstance(fresh, list):
        if len(committed) != len(fresh):
            return [f"{path}: {len(fresh)} items, committed {len(committed)}"]
        return [m for i, (a, b) in enumerate(zip(fresh, committed))
                for m in compare(a, b, rtol, atol, loose, f"{path}[{i}]")]
    if isinstance(committed, float) and isinstance(fresh, float):
        if (math.isnan(fresh) and math.isnan(committed)) or fresh == committed:
            return []
        if is_loose and math.isfinite(fresh) and math.isfinite(committed):
            return []
        if math.isfinite(fresh) and math.isfinite(committed) and (
                abs(fresh - committed) <= rtol * max(abs(fresh), abs(committed)) + atol):
            return []
    elif type(fresh) is type(committed) and (fresh == committed or (is_loose and isinstance(fresh, str))):
        return []
    return [f"{path}: {fresh!r}, committed {committed!r}"]


def main(argv=None) -> int:
    """``python -m experiments.reproducibility FRESH COMMITTED``: exit 1 listing what moved beyond the bound."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m experiments.reproducibility FRESH/results.json COMMITTED/results.json", file=sys.stderr)
        return 2
    a, b = (json.loads(open(p, encoding="utf-8").read()) for p in argv)
    diffs = compare_records(a, b)
    print("\n".join(diffs) or "agree within the committed file's reproducibility bound")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
