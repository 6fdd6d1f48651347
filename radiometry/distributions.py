"""Piecewise-constant 1D and 2D distributions on the unit interval and square.

A non-negative function tabulated on ``n`` equal bins of [0, 1) defines the
density ``p(x) = f[floor(n x)] / ∫f`` (∫f = Σf / n). Sampling inverts its
piecewise-linear CDF: one uniform number gives a bin, and its position
between the bin's CDF values gives the offset inside the bin, so the map
from ``u`` to ``x`` is monotone and continuous, which keeps stratified and
Sobol points well distributed. A 2D table is sampled as a marginal over rows
followed by the conditional over columns of the chosen row, the construction
environment maps use.

Sampling runs in compiled kernels, one pass per batch: a bin is found by a
binary search on a CDF row, exact in float64 (no per-row offsets that would
round). :func:`invert_2d` is the scalar step, shared with the kernels of
other modules that sample a table inside a larger fused loop (the
environment-map light).

References
----------
Pharr, Jakob, Humphreys (2023), *Physically Based Rendering*, 4th ed.,
§2.3.2 (``PiecewiseConstant1D``), §2.4.2 (marginal and conditional
densities) and §A.5 (``PiecewiseConstant2D``).
"""

from __future__ import annotations

import numpy as np

from .jit import kernel
from .validation import as_array, as_vectors, check_unit, describe

__all__ = ["Distribution1D", "Distribution2D", "invert_2d"]

# The largest float64 below 1: samples stay in [0, 1) after rounding.
_ONE_MINUS = np.nextafter(1.0, 0.0)


def _as_table(name: str, func, ndim: int) -> np.ndarray:
    arr = as_array(name, func)
    if arr.ndim != ndim or min(arr.shape) < 1:
        raise ValueError(f"{name} must be a non-empty {ndim}D array, got shape {arr.shape}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be non-negative, got {arr[arr < 0].flat[0]:g} in {describe(arr)}")
    return arr.copy()


def _cdf_rows(func: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-row normalized CDFs ``(m, n + 1)`` and row sums ``(m,)`` of ``func (m, n)``.

    A row summing to zero gets the CDF of the uniform distribution, so it can
    still be sampled (it is never chosen by a marginal that gives it
    probability zero, but a 1D table of zeros must stay usable).
    """
    m, n = func.shape
    sums = func.sum(axis=1)
    cdf = np.zeros((m, n + 1))
    np.cumsum(func, axis=1, out=cdf[:, 1:])
    zero = sums <= 0
    cdf[zero, 1:] = np.arange(1, n + 1) / n
    cdf[~zero] /= sums[~zero, None]
    # The running sum can end a few ulps off 1; the last edge must be exactly 1
    # so that every u < 1 falls in a bin.
    cdf[:, -1] = 1.0
    return cdf, sums


@kernel
def _find_bin(cdf, u):
    """Largest bin index ``j`` in [0, n) with ``cdf[j] <= u`` for one CDF row ``(n + 1,)``.

    Bins of zero width (``cdf[j] == cdf[j + 1]``) are never returned for
    ``u`` in [0, 1): the search moves past them to the last edge ``<= u``,
    the bin ``np.searchsorted(cdf, u, side="right") - 1``. A ``u`` outside
    [0, 1) gives bin 0 (below, or NaN) or ``n - 1`` (at or above 1).
    """
    # Invariant: cdf[lo] <= u < cdf[hi] (cdf[0] = 0 and cdf[n] = 1 start it off).
    lo = 0
    hi = cdf.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cdf[mid] <= u:
            lo = mid
        else:
            hi = mid
    return lo


@kernel
def _offset_in_bin(cdf, j, u):
    """``(j + t) / n`` with t in [0, 1] the position of ``u`` between the edges of bin ``j``.

    Capped at the largest float below 1; NaN ``u`` gives NaN.
    """
    n = cdf.shape[0] - 1
    lo = cdf[j]
    width = cdf[j + 1] - lo
    # width > 0 for every bin _find_bin returns for u in [0, 1); the guard keeps 0/0 out otherwise.
    t = (u - lo) / (width if width > 0.0 else 1.0)
    # Comparisons, not min/max, so that a NaN passes through as in np.clip.
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    x = (j + t) / n
    if x > _ONE_MINUS:
        x = _ONE_MINUS
    return x


@kernel
def invert_2d(marginal_cdf, cond_cdf, u0, u1):
    """Invert a 2D table's CDFs at one point ``(u0, u1)`` of [0, 1)².

    ``u1`` picks the row from the marginal CDF, ``u0`` the column from that
    row's conditional CDF (:class:`Distribution2D`).

    Parameters
    ----------
    marginal_cdf : (n_rows + 1,) float64
        :attr:`Distribution2D.marginal` ``.cdf``.
    cond_cdf : (n_rows, n_cols + 1) float64
        :attr:`Distribution2D.cond_cdf`.
    u0, u1 : float

    Returns
    -------
    x, y : float in [0, 1)
        The point; ``x`` along the row, ``y`` down the rows.
    row, col : int
        The cell it lies in.
    """
    row = _find_bin(marginal_cdf, u1)
    y = _offset_in_bin(marginal_cdf, row, u1)
    cdf = cond_cdf[row]
    col = _find_bin(cdf, u0)
    return _offset_in_bin(cdf, col, u0), y, row, col


@kernel
def _sample_1d(cdf, density, u):
    """Points ``(N,)``, densities ``(N,)`` and bins ``(N,)`` of a 1D table for ``u (N,)``."""
    n = u.shape[0]
    x = np.empty(n)
    pdf = np.empty(n)
    bins = np.empty(n, dtype=np.int64)
    for i in range(n):
        j = _find_bin(cdf, u[i])
        x[i] = _offset_in_bin(cdf, j, u[i])
        pdf[i] = density[j]
        bins[i] = j
    return x, pdf, bins


@kernel
def _sample_2d(marginal_cdf, cond_cdf, density, u):
    """Points ``(N, 2)``, densities ``(N,)`` and cells ``(N, 2)`` of a 2D table for ``u (N, 2)``."""
    n = u.shape[0]
    xy = np.empty((n, 2))
    pdf = np.empty(n)
    texel = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        x, y, row, col = invert_2d(marginal_cdf, cond_cdf, u[i, 0], u[i, 1])
        xy[i, 0] = x
        xy[i, 1] = y
        pdf[i] = density[row, col]
        texel[i, 0] = row
        texel[i, 1] = col
    return xy, pdf, texel


class Distribution1D:
    """A piecewise-constant density on [0, 1) from ``n`` non-negative bin values.

    Parameters
    ----------
    func : (n,) array_like of float
        Bin values, finite and >= 0, n >= 1. All zero is allowed and gives the
        uniform density (the convention of pbrt's ``PiecewiseConstant1D``).

    Attributes
    ----------
    func : (n,) float64
    cdf : (n + 1,) float64
        Normalized CDF at the bin edges, ``cdf[0] = 0``, ``cdf[n] = 1``.
    integral : float
        ∫₀¹ f(x) dx = Σ func / n (0 for an all-zero table).

    References
    ----------
    PBRT 4th ed. §2.3.2 (``PiecewiseConstant1D``).
    """

    def __init__(self, func):
        self.func = _as_table("func", func, 1)
        cdf, sums = _cdf_rows(self.func[None, :])
        self.cdf = cdf[0]
        self.integral = float(sums[0]) / len(self.func)
        # The density actually sampled: the table itself, or uniform when it is all zero.
        self._density = self.func / self.integral if self.integral > 0 else np.ones_like(self.func)

    def __len__(self) -> int:
        return len(self.func)

    def sample_continuous(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Invert the CDF at ``u``.

        Parameters
        ----------
        u : (...) array_like of float in [0, 1]
            Outside [0, 1] (or NaN) is an error: the table's inverse would
            clamp it into the first or last bin.

        Returns
        -------
        x : (...) float64 in [0, 1)
            The sample.
        pdf : (...) float64
            Its density ``p(x)`` with respect to dx (> 0 for every sample).
        bin : (...) int64
            The bin ``x`` lies in.
        """
        u = check_unit("u", u)
        x, pdf, j = _sample_1d(self.cdf, self._density, np.ascontiguousarray(u).reshape(-1))
        return x.reshape(u.shape), pdf.reshape(u.shape), j.reshape(u.shape)

    def pdf(self, x) -> np.ndarray:
        """Density ``p(x)`` (1/unit x) at finite ``x`` ``(...)``; 0 outside [0, 1)."""
        x = as_array("x", x)
        n = len(self.func)
        inside = (x >= 0.0) & (x < 1.0)
        j = np.clip(np.floor(np.where(inside, x, 0.0) * n).astype(np.int64), 0, n - 1)
        return np.where(inside, self._density[j], 0.0)


class Distribution2D:
    """A piecewise-constant density on [0, 1)² from a table ``func[row, col]``.

    The point ``(x, y)`` has column ``floor(x * n_cols)`` and row
    ``floor(y * n_rows)``, so ``x`` runs along a row (the image's width) and
    ``y`` down the rows. Sampling draws ``y`` from the marginal density of
    the rows and then ``x`` from the conditional density of the chosen row;
    the joint density is ``func[row, col] / ∫∫f``.

    Parameters
    ----------
    func : (n_rows, n_cols) array_like of float
        Finite and >= 0. All zero gives the uniform density.

    Attributes
    ----------
    marginal : Distribution1D
        The density of the rows (row sums over ``n_cols``).
    cond_cdf : (n_rows, n_cols + 1) float64
        The normalized CDF of each row along its columns.

    References
    ----------
    PBRT 4th ed. §A.5 (``PiecewiseConstant2D``).
    """

    def __init__(self, func):
        self.func = _as_table("func", func, 2)
        n_rows, n_cols = self.func.shape
        self.cond_cdf, row_sums = _cdf_rows(self.func)
        self.marginal = Distribution1D(row_sums / n_cols)
        self.integral = self.marginal.integral
        if self.integral > 0:
            self._density = self.func / self.integral
        else:
            self._density = np.ones_like(self.func)

    @property
    def shape(self) -> tuple[int, int]:
        return self.func.shape

    def sample_continuous(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Map ``u`` ``(..., 2)`` in [0, 1]² to points of the density.

        ``u[..., 0]`` drives the column within the row, ``u[..., 1]`` the row,
        so ``(x, y)`` follows the same axis order as ``u``.

        Returns
        -------
        xy : (..., 2) float64 in [0, 1)²
        pdf : (...) float64
            Joint density ``p(x, y)`` (> 0 for every sample).
        texel : (..., 2) int64
            ``(row, col)`` of the cell the point lies in.
        """
        # A third column would be dropped unseen: the shape must be exact.
        u = check_unit("u", as_vectors("u", u, dim=2))
        lead = u.shape[:-1]
        pairs = np.ascontiguousarray(u).reshape(-1, 2)
        xy, pdf, texel = _sample_2d(self.marginal.cdf, self.cond_cdf, self._density, pairs)
        return xy.reshape(lead + (2,)), pdf.reshape(lead), texel.reshape(lead + (2,))

    def pdf(self, xy) -> np.ndarray:
        """Joint density at finite points ``xy`` ``(..., 2)``; 0 outside [0, 1)²."""
        xy = as_vectors("xy", xy, dim=2)
        n_rows, n_cols = self.func.shape
        x, y = xy[..., 0], xy[..., 1]
        inside = (x >= 0.0) & (x < 1.0) & (y >= 0.0) & (y < 1.0)
        col = np.clip(np.floor(np.where(inside, x, 0.0) * n_cols).astype(np.int64), 0, n_cols - 1)
        row = np.clip(np.floor(np.where(inside, y, 0.0) * n_rows).astype(np.int64), 0, n_rows - 1)
        return np.where(inside, self._density[row, col], 0.0)
