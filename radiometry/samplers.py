"""Point sets in [0, 1)^d that drive every warp and every BRDF sampler.

One function, :func:`points`, returns ``n`` points of dimension ``d`` of a
named kind. Each call is an *independent randomized* point set: a fresh
jitter for ``stratified``, a fresh Owen scramble for ``sobol``. Progressive
estimators therefore treat successive calls as independent replicates, and
the spread of their means is an honest standard error for every kind
(randomized quasi-Monte Carlo, Owen 1997; L'Ecuyer & Lemieux 2002).

Randomness only comes from the ``numpy.random.Generator`` passed in, so the
same seed gives the same bits.

References
----------
Owen (1997), "Scrambled net variance for integrals of smooth functions",
Annals of Statistics 25(4). Sobol' (1967). scipy.stats.qmc.Sobol.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.stats import qmc

from .validation import non_negative_int, positive_int

__all__ = ["KINDS", "points", "point_sets", "as_generator", "stratified", "sobol", "independent"]

KINDS = ("independent", "stratified", "sobol")


def as_generator(seed) -> np.random.Generator:
    """A ``numpy.random.Generator`` from an int seed, a SeedSequence or a Generator."""
    if isinstance(seed, np.random.Generator):
        return seed
    # A bool is an int to Python, but True as a seed is a mistake, not seed 1.
    if seed is None or (isinstance(seed, (int, np.integer, np.random.SeedSequence))
                        and not isinstance(seed, (bool, np.bool_))):
        if isinstance(seed, (int, np.integer)) and seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed}")
        return np.random.default_rng(seed)
    raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")


def _shape(n, d) -> tuple[int, int]:
    """The checked point count ``n >= 0`` and dimension ``d >= 1``."""
    return non_negative_int("n", n), positive_int("d", d)


def independent(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` independent uniform points in [0, 1)^d, shape ``(n, d)``."""
    n, d = _shape(n, d)
    return rng.random((n, d))


def _near_square_factors(n: int) -> tuple[int, int]:
    """``(a, b)`` with ``a * b == n`` and ``a`` the largest divisor <= sqrt(n)."""
    a = math.isqrt(n)
    while n % a:
        a -= 1
    return a, n // a


def stratified(n: int, d: int, rng: np.random.Generator, sets: int = 1) -> np.ndarray:
    """Jittered stratified points, shape ``(n, d)`` (or ``(sets, n, d)``).

    Dimensions are taken in pairs; each pair is a jittered ``a x b`` grid
    with ``a * b = n`` as close to square as ``n`` allows, and the pairs are
    joined by independent random permutations (pbrt's padding of 2D strata),
    so every 2D projection that a warp consumes is stratified. An odd last
    dimension gets 1D jitter. With ``sets > 1``, that many independent sets
    are drawn at once.
    """
    n, d = _shape(n, d)
    sets = positive_int("sets", sets)
    out = np.empty((sets, n, d))
    if n == 0:
        return out if sets > 1 else out[0]
    a, b = _near_square_factors(n)

    def perm():
        # Independent random permutations of range(n), one per set.
        return np.argsort(rng.random((sets, n)), axis=1)

    for k in range(0, d - 1, 2):
        cell = perm()
        i, j = cell % a, cell // a
        jitter = rng.random((sets, n, 2))
        out[:, :, k] = (i + jitter[:, :, 0]) / a
        out[:, :, k + 1] = (j + jitter[:, :, 1]) / b
    if d % 2:
        out[:, :, d - 1] = (perm() + rng.random((sets, n))) / n
    # (i + jitter) / a can round up to exactly 1.0 for the last cell.
    np.minimum(out, np.nextafter(1.0, 0.0), out=out)
    return out if sets > 1 else out[0]


def sobol(n: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """The first ``n`` points of a freshly Owen-scrambled Sobol' sequence.

    Sobol' points are balanced for powers of two; other ``n`` are allowed
    (the estimate stays unbiased) but converge more slowly, so estimators
    pick power-of-two chunks.
    """
    n, d = _shape(n, d)
    if d > qmc.Sobol.MAXDIM:
        # scipy's own message does not name the argument.
        raise ValueError(f"d must be at most {qmc.Sobol.MAXDIM} for sobol points (scipy's direction numbers), got {d}")
    engine = qmc.Sobol(d, scramble=True, seed=rng)
    with warnings.catch_warnings():
        # scipy warns on non-power-of-two n; the docstring states the trade-off.
        warnings.simplefilter("ignore", UserWarning)
        return engine.random(n)


_KIND_FUNCS = {"independent": independent, "stratified": stratified, "sobol": sobol}


def points(kind: str, n: int, d: int, rng) -> np.ndarray:
    """``n`` points of dimension ``d`` of the named kind, shape ``(n, d)``.

    Parameters
    ----------
    kind : {'independent', 'stratified', 'sobol'}
    n : int >= 0
    d : int >= 1
    rng : numpy.random.Generator or int seed

    Returns
    -------
    (n, d) float64 in [0, 1)
    """
    return _KIND_FUNCS[_kind(kind)](n, d, as_generator(rng))


def _kind(kind) -> str:
    if kind not in _KIND_FUNCS:
        raise ValueError(f"sampler must be one of {', '.join(KINDS)}, got {kind!r}")
    return kind


def point_sets(kind: str, sets: int, n: int, d: int, rng) -> np.ndarray:
    """``sets`` point sets of ``n`` points each, shape ``(sets, n, d)``: one per pixel.

    ``independent`` and ``stratified`` sets are mutually independent. For
    ``sobol`` the sets are consecutive blocks of one scrambled sequence:
    each block of a power-of-two length of a Sobol' (t, s)-sequence is
    itself a (t, m, s)-net, so every set is well balanced, and drawing them
    from one engine costs one scramble instead of one per set.
    ``sets >= 0``, ``n >= 0`` and ``d >= 1`` are integers.
    """
    kind = _kind(kind)
    sets = non_negative_int("sets", sets)
    n, d = _shape(n, d)
    rng = as_generator(rng)
    if sets == 0:
        return np.empty((0, n, d))
    if kind == "independent":
        return rng.random((sets, n, d))
    if kind == "stratified":
        return stratified(n, d, rng, sets=sets).reshape(sets, n, d)
    return sobol(sets * n, d, rng).reshape(sets, n, d)
