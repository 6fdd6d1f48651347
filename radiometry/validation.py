"""Validation of inputs at the library boundary.

Every public function of the lab checks its arguments here, so that bad
input raises a :class:`ValueError` that names the argument, the offending
value and what is allowed, instead of a traceback from deep inside numpy or
a silent NaN.

The checks sit on the estimators' hot paths (every light query and frame
validates its directions), so the common case of valid float64 input costs
one compiled pass; the error messages are composed only when a check fails.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel

__all__ = [
    "as_array",
    "as_rows",
    "as_vectors",
    "as_directions",
    "check_range",
    "check_unit",
    "positive_int",
    "non_negative_int",
    "unit3",
    "broadcast",
    "describe",
    "as_color",
]


def describe(value) -> str:
    """A short printable form of ``value`` for error messages."""
    arr = np.asarray(value)
    if arr.ndim == 0:
        return repr(arr.item()) if arr.dtype != object else repr(value)
    if arr.size <= 6:
        return np.array2string(arr, separator=", ")
    return f"array of shape {arr.shape}"


def as_array(name: str, value, *, dtype=np.float64, finite: bool = True) -> np.ndarray:
    """Convert ``value`` to a float array, rejecting NaN and inf.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        Input.
    finite : bool
        When true (default), NaN and inf are rejected.

    Returns
    -------
    ndarray of ``dtype``.
    """
    if np.iscomplexobj(value):
        # numpy would drop the imaginary part with only a ComplexWarning.
        raise ValueError(f"{name} must be real, got complex {describe(value)}")
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if finite and arr.size and not _is_finite(arr):
        bad = arr[~np.isfinite(arr)].flat[0]
        raise ValueError(f"{name} must be finite, got {bad} in {describe(arr)}")
    return arr


def _is_finite(arr: np.ndarray) -> bool:
    """Whether every element of the non-empty ``arr`` is finite."""
    if arr.dtype != np.float64:
        # Other dtypes come from explicit ``dtype=`` requests, off the hot paths.
        return bool(np.all(np.isfinite(arr)))
    return _all_finite_bits(_kernel_operand(arr).reshape(-1).view(np.uint64))


_EXPONENT = np.uint64(0x7FF0000000000000)


@kernel
def _all_finite_bits(bits):
    """Whether no float64 in ``bits`` (their ``uint64`` view, (M,)) is NaN or inf.

    NaN and inf are the values whose exponent field is all ones (IEEE 754-2019,
    3.4). Testing the bits with an integer OR-reduction lets LLVM vectorize
    the loop, which a floating-point ``isfinite`` test with an early exit prevents.
    """
    bad = False
    for i in range(bits.shape[0]):
        bad |= (bits[i] & _EXPONENT) == _EXPONENT
    return not bad


def as_vectors(name: str, value, *, dim: int = 3, finite: bool = True) -> np.ndarray:
    """Convert ``value`` to float64 vectors of shape ``(..., dim)``, finite unless ``finite=False``."""
    arr = as_array(name, value, finite=finite)
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise ValueError(
            f"{name} must have shape (..., {dim}), got shape {arr.shape}"
        )
    return arr


def as_directions(name: str, value, *, normalize: bool = True, eps: float = 1e-300) -> np.ndarray:
    """Finite, non-zero 3-vectors, normalized to unit length by default.

    Raises
    ------
    ValueError
        If any vector has zero (or sub-``eps``) length.
    """
    arr = as_array(name, value, finite=False)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        as_vectors(name, arr)  # raises the finiteness or the shape error, in that order
    _, (rows,) = as_rows(arr)
    out = np.empty_like(rows)
    status = _unit_rows(rows, float(eps), bool(normalize), out)
    if status == _NOT_FINITE:
        as_array(name, arr)  # raises, naming the first non-finite value
    if status == _ZERO_LENGTH:
        raise ValueError(
            f"{name} must be non-zero directions, got a zero-length vector in {describe(arr)}"
        )
    return out.reshape(arr.shape) if normalize else arr


_VALID, _NOT_FINITE, _ZERO_LENGTH = 0, 1, 2


@kernel
def _unit_rows(v, eps, normalize, out):
    """Check 3-vectors and write them normalized: one pass for :func:`as_directions`.

    Parameters
    ----------
    v : (M, 3) float64
        Vectors of any length.
    eps : float
        A vector whose largest component is ``<= eps`` counts as zero length.
    normalize : bool
        Write ``v / |v|`` to ``out``; when false only check.
    out : (M, 3) float64
        Output, unit vectors.

    Returns
    -------
    int
        ``_NOT_FINITE`` if any component is NaN or inf (checked over all rows
        first, as :func:`as_array` would), else ``_ZERO_LENGTH`` if any vector
        is zero, else ``_VALID``.
    """
    status = _VALID
    for i in range(v.shape[0]):
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return _NOT_FINITE
        big = max(abs(x), abs(y), abs(z))
        if big <= eps:
            status = _ZERO_LENGTH
        if status != _VALID or not normalize:
            continue
        out[i, 0], out[i, 1], out[i, 2] = unit3(x, y, z)
    return status


@kernel(inline="always")
def unit3(x, y, z):
    """``v / |v|`` of one finite, non-zero 3-vector, safe from over- and underflow of |v|²."""
    # Summed in numpy einsum's order, as radiometry.frames.dot (which imports this module).
    n2 = (x * x + z * z) + y * y
    # |v|² overflows for |v| > 1e154 and underflows for |v| < 1e-154:
    # there the vector is first scaled by its largest component.
    if math.isfinite(n2) and n2 > 1e-300:
        n = math.sqrt(n2)
    else:
        big = max(abs(x), abs(y), abs(z))
        x, y, z = x / big, y / big, z / big
        n = math.sqrt((x * x + z * z) + y * y)
    return x / n, y / n, z / n


def as_rows(*arrays, dims=None) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Broadcast vector arrays ``(..., d)`` together, as kernel operands of shape ``(M, d)``.

    Kernels take C-contiguous, writeable float64 arrays (numba compiles once
    per array type, and read-only arrays are a type of their own). An
    operand with a single vector is passed as one row ``(1, d)``, which the
    kernel reuses for every output row, instead of being copied M times.

    Parameters
    ----------
    *arrays : (..., d) array_like of float
        Operands; their leading axes broadcast against each other (numpy rules).
    dims : int or tuple of int, optional
        Length of each operand's rows (one int for all); an operand's
        trailing axis is broadcast to it. By default all operands get the
        broadcast of their trailing axes, as in an elementwise numpy expression.

    Returns
    -------
    lead : tuple of int
        The broadcast leading shape; the kernel writes ``M = prod(lead)`` rows.
    rows : list of (M, d) or (1, d) float64 ndarray
        One per operand; a view of it when it is contiguous and writeable already.

    Raises
    ------
    ValueError
        If the shapes do not broadcast.
    """
    arrs = []
    for a in arrays:
        a = np.asarray(a, dtype=np.float64)
        arrs.append(a if a.ndim else a.reshape(1))
    shapes = [a.shape for a in arrs]
    if dims is None:
        trailing = {sh[-1] for sh in shapes}
        (d,) = trailing if len(trailing) == 1 else np.broadcast_shapes(*((t,) for t in trailing))
        dims = (d,) * len(arrs)
    elif isinstance(dims, int):
        dims = (dims,) * len(arrs)
    leads = {sh[:-1] for sh in shapes}
    if len(leads) == 1:
        lead = leads.pop()
    else:
        try:
            lead = np.broadcast_shapes(*leads)
        except ValueError:
            np.broadcast_shapes(*shapes)  # numpy's message, naming the full shapes
            raise
    m = math.prod(lead)
    rows = []
    for a, d in zip(arrs, dims):
        if a.shape[-1] != d:
            a = np.broadcast_to(a, a.shape[:-1] + (d,))
        if a.shape[:-1] == lead:
            r = a.reshape(m, d)
        elif a.size == d:
            r = a.reshape(1, d)
        else:
            r = np.broadcast_to(a, lead + (d,)).reshape(m, d)
        rows.append(_kernel_operand(r))
    return lead, rows


# ndarray.flags.num bits: C-contiguous, writeable (numpy C API) and the
# warn-on-write bit that np.broadcast_arrays sets on its outputs.
_C_CONTIGUOUS, _WRITEABLE, _WARN_ON_WRITE = 0x1, 0x400, 1 << 31


def _kernel_operand(arr: np.ndarray) -> np.ndarray:
    """``arr``, or a copy of it unless it is C-contiguous and plainly writeable.

    Read-only arrays would compile a kernel a second time (numba types them
    apart), and for warn-on-write arrays numba's typing (like reading
    ``flags.writeable``) emits a FutureWarning; the raw bits are read instead.
    """
    if arr.flags.num & (_C_CONTIGUOUS | _WRITEABLE | _WARN_ON_WRITE) != _C_CONTIGUOUS | _WRITEABLE:
        return arr.copy()
    return arr


def positive_int(name: str, value) -> int:
    """``value`` as an int >= 1 (numpy integers too; bools and floats refused)."""
    return _int_at_least(name, value, 1, "a positive")


def non_negative_int(name: str, value) -> int:
    """``value`` as an int >= 0 (numpy integers too; bools and floats refused)."""
    return _int_at_least(name, value, 0, "a non-negative")


def _int_at_least(name: str, value, minimum: int, what: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be {what} integer, got {value!r}")
    return int(value)


def check_range(
    name: str,
    value,
    low: float = -np.inf,
    high: float = np.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> np.ndarray:
    """Check that every element of ``value`` lies in the stated interval.

    Returns the value as a float64 array. The error message states the
    interval in mathematical notation, e.g. ``alpha_x must be in (0, 1], got -0.2``.
    """
    arr = as_array(name, value)
    lo_ok = arr > low if low_open else arr >= low
    hi_ok = arr < high if high_open else arr <= high
    ok = lo_ok & hi_ok
    if not np.all(ok):
        bad = arr[~ok].flat[0] if arr.ndim else arr.item()
        interval = (
            ("(" if low_open else "[")
            + _fmt(low)
            + ", "
            + _fmt(high)
            + (")" if high_open else "]")
        )
        raise ValueError(f"{name} must be in {interval}, got {_fmt(float(bad))}")
    return arr


def check_unit(name: str, value) -> np.ndarray:
    """``value`` as float64, checked to lie in the closed unit interval [0, 1].

    For the uniform numbers that drive warps and table samplers: one
    compiled pass on valid input, the message of :func:`check_range` (which
    also rejects NaN and inf) otherwise.
    """
    arr = as_array(name, value, finite=False)
    if not arr.size or _all_in_unit(_kernel_operand(arr).reshape(-1)):
        return arr
    return check_range(name, arr, 0.0, 1.0)


@kernel
def _all_in_unit(x):
    """Whether every element of ``x`` (M,) lies in [0, 1]; NaN does not."""
    ok = True
    for i in range(x.shape[0]):
        # One non-short-circuit test per element lets LLVM vectorize the loop.
        ok &= (x[i] >= 0.0) & (x[i] <= 1.0)
    return ok


def broadcast(**arrays) -> tuple[np.ndarray, ...]:
    """Broadcast named arrays together, naming them if their shapes clash.

    Vector arguments keep their trailing axis: pass them as they are and
    they are broadcast over the leading axes only when every argument is a
    vector of the same trailing length.
    """
    try:
        return tuple(np.broadcast_arrays(*arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in arrays.items())
        raise ValueError(f"shapes do not broadcast: {shapes}") from None


def as_color(name: str, value, *, channels: int = 3):
    """A non-negative, finite scalar or colour of shape ``(channels,)``.

    For light intensities and reflection coefficients, which are either
    grey (a scalar) or RGB.

    Returns
    -------
    float, or a new float64 ndarray of shape ``(channels,)``.
    """
    arr = as_array(name, value)
    if arr.shape not in ((), (channels,)):
        raise ValueError(
            f"{name} must be a scalar or have shape ({channels},), got shape {arr.shape}"
        )
    arr = check_range(name, arr, 0.0, np.inf, high_open=True)
    return float(arr) if arr.ndim == 0 else arr.copy()


def _fmt(x: float) -> str:
    if np.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"
