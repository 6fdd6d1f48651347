"""Monte Carlo and quadrature checks of the properties every BRDF claims.

Each check takes a model (see :mod:`radiometry.brdfs.base`) and returns a
small frozen result with ``to_dict()`` for JSON:

* :func:`albedo` / :func:`hemispherical_albedo` — the white furnace: the
  directional albedo ρ(wo) = ∫ f_r(wo, wi) cos θi dωi (or, with
  ``incident=True``, the reflectance R(w) = ∫ f_r(wo, w) cos θo dωo of light
  arriving from w) with a standard error, streamed in bounded chunks.
* :func:`energy_conservation` — R ≤ 1 at grazing-heavy angles over a
  parameter grid, violations where R > 1 + zσ.
* :func:`weak_furnace` — Heitz's weak white furnace ∫ G1 (wo·m)⁺ D / cos θo dm = 1
  of microfacet models, by Monte Carlo and by deterministic quadrature.
* :func:`reciprocity`, :func:`non_negativity` — over random and adversarial
  direction pairs (:func:`direction_pairs`).
* :func:`sampler_chi2` — Mitsuba's chi-square test of ``sample`` against
  ``pdf`` (through :func:`radiometry.chi2.chi2_directions`).
* :func:`weight_consistency` — that ``sample`` returns the ``value``,
  ``pdf`` and ``weight`` that ``eval`` and ``pdf`` give at the sampled
  direction, which the chi-square test cannot see.
* :func:`check_all` — all of the above as a table of :class:`CheckRow`.

Standard errors. With independent points every sample is one observation
and the error is the per-sample standard deviation over √n, accumulated
block by block with the pairwise update of Chan, Golub & LeVeque, so the
result does not depend on the chunk size and 10⁹ samples need no more
memory than 10⁶. With stratified or Sobol' points the samples of one point
set are not independent; each :func:`radiometry.samplers.points` call is a
fresh randomization, so the estimator draws at least 8 independent point
sets (replicates) and takes the spread of their means (randomized QMC,
Owen 1997; L'Ecuyer & Lemieux 2002).

Angles of this module's public API are in degrees; directions are unit
float64 vectors in the local frame (z = normal).

References
----------
Heitz (2014), "Understanding the Masking-Shadowing Function in
Microfacet-Based BRDFs", JCGT 3(2), sec. 4 (weak white furnace).
Jakob et al., Mitsuba 3 ``python/mitsuba/chi2.py``.
Pharr, Jakob, Humphreys, pbrt-v4 ``src/pbrt/bsdfs_test.cpp`` (energy
conservation, reciprocity and sampling consistency tests).
Chan, Golub & LeVeque (1983), "Algorithms for computing the sample
variance", The American Statistician 37(3).
Owen (1997), Annals of Statistics 25(4); L'Ecuyer & Lemieux (2002),
"Recent advances in randomized quasi-Monte Carlo methods".
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .brdfs import BRDF, MODELS, SAMPLE_DIMS, Flags, make_brdf
from .chi2 import _cell_integrals, chi2_directions, sidak
from .coverage import warn_unseen_lobe, warn_unseen_lobe_mean
from .frames import Frame, dot, reflect, spherical_direction
from .samplers import KINDS, as_generator, points
from .validation import as_directions, check_range
from .warps import square_to_cosine_hemisphere, square_to_uniform_hemisphere

__all__ = [
    "ESTIMATORS",
    "DEFAULT_THETAS",
    "AlbedoResult",
    "EnergyResult",
    "Violation",
    "WeakFurnaceResult",
    "ReciprocityResult",
    "NonNegativityResult",
    "SamplerChi2Result",
    "WeightResult",
    "CheckRow",
    "albedo",
    "hemispherical_albedo",
    "energy_conservation",
    "weak_furnace",
    "direction_pairs",
    "reciprocity",
    "non_negativity",
    "sampler_chi2",
    "weight_consistency",
    "check_all",
    "is_microfacet",
]

ESTIMATORS = ("brdf", "uniform", "cosine")
DEFAULT_THETAS = (0.0, 30.0, 60.0, 85.0, 89.0, 89.9)
# Polar angles of the sampler checks: normal, oblique, and two grazing ones.
CHI2_THETAS = (0.0, 45.0, 80.0, 89.0)
MIN_REPLICATES = 8
# Samples per block of the streaming variance: blocks are aligned to the
# sample index, not to the chunks, so the result is independent of ``chunk``.
_BLOCK = 4096
# Values below this are underflow noise, not BRDF values: relative errors
# are taken against max(|f|, _TINY).
_TINY = 1e-300
# Albedos of exactly 1 (a white Lambert or mirror) come out as 1 + 1 ulp or
# so; this much excess is rounding, never a violation.
_ROUNDING = 1e-12
# Base Gauss-Legendre orders tried in turn for the chi-square cell integrals.
# The adaptive refinement of radiometry.chi2 can be fooled when all nodes of
# a cell and its quarters miss a steep lobe tail inside it (both read ~0);
# raising the base order until the expected counts stop changing catches it.
_CHI2_ORDERS = (6, 12, 24)
# Convergence of the cell integrals between two orders: the change ΔE of
# the expected counts may bias the statistic by Σ ΔE² / E at most this many
# standard deviations sqrt(2 dof) of the chi-square distribution. A jump of
# the pdf inside a cell (a lobe clipped by the horizon) stays in a few
# cells and passes; a lobe missed by one order does not.
_CHI2_ORDER_TOL = 0.1
# Share of the uniform distribution in the quantiles that place the
# chi-square cells: this share of the cells covers the hemisphere evenly, so
# regions the pilot sample missed are still tested.
_UNIFORM_SHARE = 0.2
# Sharpest pdf (1/sr, the largest value at the pilot samples) the chi-square
# cells are integrated for. Beyond it — roughness below ~3e-3 near the
# normal, Phong exponents above ~3e5 — lobes whose sampler is correct
# failed the test on every partition: the quadrature, not the sampler, was
# wrong. The moderate lobes of the tests (roughness >= 0.05, exponents <=
# 1000) peak below 3e3/sr even at θo = 89°.
_CHI2_MAX_PEAK = 5e4
# Pilot samples that place the cells: ~2000 per row of 20.
_CHI2_PILOT = 40_000
# Relative agreement required of sample() with eval() and pdf(): both are
# meant to be the same arithmetic, so only rounding may separate them.
_CONSISTENCY_RTOL = 1e-8
# Reciprocal models are symmetric up to the rounding of sums taken in a
# different order; 1e-9 leaves room for exponents up to 1e6.
_RECIPROCITY_RTOL = 1e-9
# Warps consume u[..., 1:3]; the stratified sampler pairs dimensions (0, 1)
# and leaves the last one 1D, so that pair is moved to the warp's slots.
_WARP_PAIR_FIRST = [2, 0, 1]


def is_microfacet(brdf: BRDF) -> bool:
    """Whether ``brdf`` exposes the microfacet functions D(h) and G1(w, h)."""
    return callable(getattr(brdf, "D", None)) and callable(getattr(brdf, "G1", None))


# -- results ------------------------------------------------------------------

def _jsonable(x):
    """numpy scalars and arrays as Python floats and lists, recursively; NaN (a test not run) as None."""
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and x != x:
        return None
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, _Result):
        return x.to_dict()
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_jsonable(v) for v in x]
    return x


class _Result:
    def to_dict(self) -> dict:
        """The fields as a JSON-serializable dict."""
        return {k: _jsonable(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class AlbedoResult(_Result):
    """An albedo estimate.

    Attributes
    ----------
    albedo, stderr : float, (3,) float, (M,) float or (M, 3) float
        The estimate and its standard error (per RGB channel when the model
        is RGB; per direction when M directions were given).
    samples : int
        Samples drawn per direction (1 for delta models, whose single
        sample is exact).
    """

    albedo: float | np.ndarray
    stderr: float | np.ndarray
    samples: int


@dataclass(frozen=True)
class Violation(_Result):
    """One direction and parameter set where the reflectance exceeds 1 + zσ."""

    theta: float
    phi: float
    params: dict
    albedo: float
    stderr: float


@dataclass(frozen=True)
class EnergyResult(_Result):
    """Verdict of :func:`energy_conservation`.

    Attributes
    ----------
    max_albedo, stderr : float
        The largest reflectance estimate (largest channel) and its standard error.
    theta, phi : float
        Where it was found (degrees).
    params : dict
        The parameter set it was found for.
    violations : tuple of Violation
        Every (direction, parameters) with reflectance > 1 + z σ.
    z : float
        The threshold in standard errors.
    evaluated, skipped : int
        Parameter sets evaluated, and grid points skipped because the model
        rejects them (e.g. kd + ks > 1).
    conserving : bool
        No violation found.
    """

    max_albedo: float
    stderr: float
    theta: float
    phi: float
    params: dict
    violations: tuple
    z: float
    evaluated: int
    skipped: int
    conserving: bool


@dataclass(frozen=True)
class WeakFurnaceResult(_Result):
    """Heitz's weak white furnace at one outgoing direction.

    ``mc`` ± ``mc_stderr`` is the Monte Carlo estimate, ``quadrature`` the
    deterministic one; both should be 1, and the deviations are value − 1.
    """

    theta_o: float
    phi_o: float
    mc: float
    mc_stderr: float
    mc_deviation: float
    quadrature: float
    quadrature_deviation: float
    samples: int
    nodes: int


@dataclass(frozen=True)
class ReciprocityResult(_Result):
    """Largest relative asymmetry |f(wo, wi) − f(wi, wo)| / max(|f|, tiny) and its pair."""

    max_relative_error: float
    wo: tuple
    wi: tuple
    forward: float
    reverse: float
    pairs: int
    reciprocal: bool


@dataclass(frozen=True)
class NonNegativityResult(_Result):
    """Smallest f_r and pdf over the pairs, and their non-finite counts (both must be 0)."""

    min_value: float
    wo: tuple
    wi: tuple
    min_pdf: float
    nonfinite_value: int
    nonfinite_pdf: int
    pairs: int
    passed: bool


@dataclass(frozen=True)
class SamplerChi2Result(_Result):
    """Outcome of :func:`sampler_chi2` at one outgoing direction.

    ``passed`` is None when the test does not apply (delta models: no
    density) or cannot be run (cell integrals that do not converge);
    ``reason`` says why a test failed or did not run.
    """

    theta_o: float
    phi_o: float
    passed: bool | None
    p_value: float
    statistic: float
    dof: int
    significance: float
    reason: str
    figure: str | None


@dataclass(frozen=True)
class WeightResult(_Result):
    """Agreement of ``sample`` with ``eval`` and ``pdf`` at the sampled directions.

    Attributes
    ----------
    max_weight_error : float
        max relative |weight − value cos θi / pdf|.
    max_pdf_error : float
        max relative |pdf(wo, wi) − sample.pdf| (non-delta samples).
    max_value_error : float
        max relative |eval(wo, wi) − sample.value| (non-delta samples).
    nonfinite : int
        Samples with a NaN or inf value, pdf or weight.
    samples, valid : int
        Samples drawn, and those with pdf > 0.
    passed : bool
    """

    max_weight_error: float
    max_pdf_error: float
    max_value_error: float
    nonfinite: int
    samples: int
    valid: int
    passed: bool


@dataclass(frozen=True)
class CheckRow(_Result):
    """One line of :func:`check_all`.

    ``claimed`` is whether the model claims the property (None where it does
    not apply); ``verdict`` is "pass", "fail" (a claimed property does not
    hold), "violation found" (an unclaimed property does not hold, the
    expected finding) or "n/a".
    """

    property: str
    claimed: bool | None
    measured: str
    verdict: str


# -- input checks ---------------------------------------------------------------

def _check_choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")


def _check_count(name: str, value, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_angle(name: str, value, high: float = 90.0, *, high_open: bool = False) -> float:
    return float(check_range(f"{name} (degrees)", value, 0.0, high, high_open=high_open))


def _direction(theta_deg: float, phi_deg: float) -> np.ndarray:
    return spherical_direction(np.radians(theta_deg), np.radians(phi_deg))


# -- streaming mean and standard error -----------------------------------------

class _Moments:
    """Count, mean and root sum of squared deviations, merged group by group.

    The pairwise update of Chan, Golub & LeVeque (1983) never forms
    Σx² − n x̄², so it stays accurate for 10⁹ samples of any offset. It is
    kept as r = sqrt(Σ (x − x̄)²) and merged with ``hypot``, so values near
    the float64 limit (Dür's Ward at z = 1e-300 reflects ~1e297) give a
    finite standard error instead of an overflow.
    """

    def __init__(self) -> None:
        self.n = 0
        self.mean = None
        self.r = None

    def merge(self, n: int, mean: np.ndarray, r: np.ndarray) -> None:
        if self.n == 0:
            self.n, self.mean, self.r = n, mean.copy(), r.copy()
            return
        total = self.n + n
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.r = np.hypot(np.hypot(self.r, r), np.abs(delta) * np.sqrt(self.n * n / total))
        self.n = total

    def merge_blocks(self, x: np.ndarray) -> None:
        """Merge the rows of ``x`` (k, B, C) as k groups of B observations, in order."""
        # Each group contiguous in memory: numpy then reduces every group with
        # the same pairwise summation whatever k is, so bits do not depend on
        # how many blocks a chunk held.
        xt = np.ascontiguousarray(np.swapaxes(x, 1, 2))
        means = xt.mean(axis=2)
        dev = xt - means[..., None]
        big = np.max(np.abs(dev), axis=2)
        safe = np.where(big > 0, big, 1.0)
        r = safe * np.sqrt(((dev / safe[..., None]) ** 2).sum(axis=2))
        r = np.where(big > 0, r, 0.0)
        for mean_b, r_b in zip(means, r):
            self.merge(x.shape[1], mean_b, r_b)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.r / np.sqrt((self.n - 1) * self.n)


def _replicate_plan(samples: int, chunk: int, sampler: str) -> tuple[int, int]:
    """Replicate size m and count r (>= 8) with r m >= samples and m <= chunk.

    Sobol' sets are balanced only for powers of two, so their m is one.
    """
    m = max(1, min(chunk, samples // MIN_REPLICATES))
    if sampler == "sobol":
        m = 1 << (m.bit_length() - 1)
    return m, -(-samples // m)


def _stream(draw, samples: int, sampler: str, chunk: int, rng, progress) -> tuple[np.ndarray, np.ndarray, int]:
    """Mean and standard error of ``draw(m, rng) -> (m, C)`` over ``samples`` samples.

    Returns
    -------
    mean, stderr : (C,) float
    used : int
        Samples drawn (>= ``samples`` for replicated samplers, which round
        up to whole point sets).
    """
    acc = _Moments()
    if sampler == "independent":
        pending = None
        done = 0
        while done < samples:
            m = min(chunk, samples - done)
            x = draw(m, rng)
            if pending is not None and len(pending):
                x = np.concatenate([pending, x])
            full = len(x) // _BLOCK * _BLOCK
            if full:
                acc.merge_blocks(x[:full].reshape(-1, _BLOCK, x.shape[1]))
            pending = x[full:]
            done += m
            if progress is not None:
                progress(m)
        if len(pending):
            acc.merge_blocks(pending[None])
        mean, err = acc.result()
        return mean, err, samples
    m, reps = _replicate_plan(samples, chunk, sampler)
    for _ in range(reps):
        x = draw(m, rng)
        xt = np.ascontiguousarray(x.T)
        acc.merge(1, xt.mean(axis=1), np.zeros(x.shape[1]))
        if progress is not None:
            progress(m)
    mean, err = acc.result()
    return mean, err, m * reps


def _as_columns(x: np.ndarray) -> np.ndarray:
    """(m,) or (m, 3) per-sample values as (m, C)."""
    return x[:, None] if x.ndim == 1 else x


def _estimates(brdf: BRDF, w: np.ndarray, u: np.ndarray, estimator: str, incident: bool) -> np.ndarray:
    """One-sample estimates of ρ(w) (or R(w) when ``incident``) per row.

    Parameters
    ----------
    w : (m, 3) float
        The fixed direction: wo, or the incident direction when ``incident``.
    u : (m, 3) float for ``"brdf"``, (m, 2) otherwise
        Random numbers, already in the warp's order.

    Returns
    -------
    (m, C) float
    """
    if estimator == "brdf" or brdf.is_delta:
        s = brdf.sample(w, u)
        ok = s.pdf > 0
        # Delta lobes are reciprocal, so the weight is R(w) as well as ρ(w). That holds for
        # delta samples of a model that is not delta as well (Ward below α = 1e-10): eval at
        # their wi cannot see the lobe they come from.
        x = s.weight
        if incident and not brdf.is_delta:
            # R(w) = ∫ f(x, w) cos θx dx, importance sampled with the density
            # pdf(w, ·) of sample(w): the model's own lobe shape, any argument order.
            cos_x = s.wi[..., 2]
            scale = np.where(ok, np.maximum(cos_x, 0.0) / np.where(ok, s.pdf, 1.0), 0.0)
            f = brdf.eval(s.wi, w)
            f = f * (scale[:, None] if np.ndim(f) == 2 else scale)
            delta = np.asarray(s.delta, dtype=bool)
            x = np.where(delta[:, None] if np.ndim(f) == 2 else delta, x, f)
        ok = ok[:, None] if np.ndim(x) == 2 else ok
        return _as_columns(np.where(ok, x, 0.0))
    if estimator == "uniform":
        d = square_to_uniform_hemisphere(u)
        factor = 2.0 * np.pi * np.maximum(d[:, 2], 0.0)
    else:
        d = square_to_cosine_hemisphere(u)
        # f cos θ / (cos θ / π); the horizon (pdf 0) contributes nothing.
        factor = np.where(d[:, 2] > 0, np.pi, 0.0)
    f = brdf.eval(d, w) if incident else brdf.eval(w, d)
    return _as_columns(f * (factor[:, None] if np.ndim(f) == 2 else factor))


def _estimator_points(sampler: str, m: int, extra: int, estimator: str, brdf: BRDF, rng) -> tuple[np.ndarray, np.ndarray]:
    """``extra`` leading dimensions plus the estimator's own, in warp order."""
    k = 3 if (estimator == "brdf" or brdf.is_delta) else 2
    u = points(sampler, m, extra + k, rng)
    tail = u[:, extra:]
    if k == 3:
        tail = tail[:, _WARP_PAIR_FIRST]
    return u[:, :extra], tail


def _finish(mean: np.ndarray, err: np.ndarray):
    """(C,) arrays as floats when C == 1."""
    if mean.shape == (1,):
        return float(mean[0]), float(err[0])
    return mean, err


def _validate_estimation(estimator: str, sampler: str, samples, chunk) -> tuple[int, int]:
    _check_choice("estimator", estimator, ESTIMATORS)
    _check_choice("sampler", sampler, KINDS)
    return _check_count("samples", samples, 2), _check_count("chunk", chunk, 1)


def albedo(
    brdf: BRDF,
    wo,
    *,
    samples: int = 1 << 20,
    estimator: str = "brdf",
    sampler: str = "independent",
    seed=0,
    chunk: int = 1 << 16,
    incident: bool = False,
    progress=None,
) -> AlbedoResult:
    """Directional albedo ρ(wo) = ∫ f_r(wo, wi) cos θi dωi (the white furnace).

    With ``incident=True`` the direction is the light's and the result is
    the reflectance R(w) = ∫ f_r(wo, w) cos θo dωo, the fraction of the
    light arriving from w that is reflected — the quantity energy
    conservation bounds by 1. The two are equal for reciprocal models; for
    the classic Phong lobe they differ (R grows without bound toward
    grazing, ρ does not).

    Parameters
    ----------
    brdf : BRDF
    wo : (3,) or (M, 3) float
        Direction(s), local frame; normalized here.
    samples : int >= 2
        Samples per direction.
    estimator : {"brdf", "uniform", "cosine"}
        Importance sampling by the model's ``sample`` (weights
        value·cos/pdf), uniform hemisphere (X = 2π f cos θ) or cosine
        hemisphere (X = π f). Samples with pdf 0 contribute 0.
    sampler : {"independent", "stratified", "sobol"}
        Point sets (:func:`radiometry.samplers.points`). The standard
        error is per sample for independent points and from >= 8
        independent randomized replicates otherwise.
    seed : int, SeedSequence or numpy Generator
        With an int every direction uses the same stream (common random
        numbers), so row k equals ``albedo(brdf, wo[k])``. Same seed, same bits.
    chunk : int
        Largest number of samples in memory at once; the result of
        independent points does not depend on it.
    incident : bool
        Estimate R(w) instead of ρ(wo) (see above).
    progress : callable ``(n) -> None``, optional
        Called with the number of samples after each chunk.

    Returns
    -------
    AlbedoResult
        ``albedo`` and ``stderr`` of shape ``()``, ``(3,)`` (RGB),
        ``(M,)`` or ``(M, 3)``. Delta models take one exact sample
        (whatever the estimator: eval cannot see a delta lobe), stderr 0.

    Warns
    -----
    radiometry.coverage.UnseenLobeWarning
        When the uniform or cosine estimator is expected to put fewer than
        :data:`radiometry.coverage.MIN_LOBE_HITS` samples in the model's
        lobe at some direction: the estimate and its standard error are then
        not to be trusted.

    References
    ----------
    Pharr, Jakob, Humphreys, pbrt-v4 ``bsdfs_test.cpp`` (energy tests);
    Owen (1997) (replicated scrambled nets).
    """
    samples, chunk = _validate_estimation(estimator, sampler, samples, chunk)
    w = as_directions("wo", wo)
    if w.ndim not in (1, 2):
        raise ValueError(f"wo must have shape (3,) or (M, 3), got shape {w.shape}")
    rows = w.reshape(-1, 3)
    warn_unseen_lobe(brdf, rows, estimator, samples, what="reflectance R(w)" if incident else "albedo ρ(wo)")
    fresh = not isinstance(seed, np.random.Generator)
    shared = None if fresh else seed
    means, errs = [], []
    used = 1
    for row in rows:
        rng = as_generator(seed) if fresh else shared
        if brdf.is_delta:
            x = _estimates(brdf, row[None], np.full((1, 3), 0.5), "brdf", incident)
            means.append(x[0])
            errs.append(np.zeros_like(x[0]))
            continue

        def draw(m, rng, row=row):
            _, u = _estimator_points(sampler, m, 0, estimator, brdf, rng)
            return _estimates(brdf, np.broadcast_to(row, (m, 3)), u, estimator, incident)

        mean, err, used = _stream(draw, samples, sampler, chunk, rng, progress)
        means.append(mean)
        errs.append(err)
    mean, err = np.stack(means), np.stack(errs)
    if w.ndim == 1:
        a, e = _finish(mean[0], err[0])
    else:
        a, e = (mean[:, 0], err[:, 0]) if mean.shape[1] == 1 else (mean, err)
    return AlbedoResult(albedo=a, stderr=e, samples=used)


def hemispherical_albedo(
    brdf: BRDF,
    *,
    samples: int = 1 << 20,
    estimator: str = "brdf",
    sampler: str = "independent",
    seed=0,
    chunk: int = 1 << 16,
    progress=None,
) -> AlbedoResult:
    """White-sky albedo ρ_hh = (1/π) ∫ ρ(wo) cos θo dωo.

    Every sample draws wo cosine-weighted (density cos θo / π, so ρ_hh is
    the mean of ρ(wo)) and one wi by ``estimator``; the pair is one
    observation, so the standard error covers both integrals. ρ_hh is
    symmetric in wo and wi, so it is also the hemispherical reflectance
    under uniform sky light for non-reciprocal models.

    Parameters are those of :func:`albedo`.

    Returns
    -------
    AlbedoResult
        Scalar or ``(3,)`` albedo and stderr.

    Warns
    -----
    radiometry.coverage.UnseenLobeWarning
        As :func:`albedo`, with the lobe hits averaged over wo
        (:func:`radiometry.coverage.mean_lobe_hits`).
    """
    samples, chunk = _validate_estimation(estimator, sampler, samples, chunk)
    warn_unseen_lobe_mean(brdf, estimator, samples, what="hemispherical albedo")

    def draw(m, rng):
        u_wo, u = _estimator_points(sampler, m, 2, estimator, brdf, rng)
        return _estimates(brdf, square_to_cosine_hemisphere(u_wo), u, estimator, False)

    mean, err, used = _stream(draw, samples, sampler, chunk, as_generator(seed), progress)
    a, e = _finish(mean, err)
    return AlbedoResult(albedo=a, stderr=e, samples=used)


# -- energy conservation ------------------------------------------------------------

def _parameter_sets(model, grid) -> tuple[list[BRDF], int]:
    """Models for every point of ``grid``, and how many points the model rejected."""
    if isinstance(model, str):
        name, base = model, None
        if name not in MODELS:
            make_brdf(name)  # raises the standard unknown-model error
    elif isinstance(model, BRDF):
        name, base = type(model).name, model
    else:
        raise ValueError(f"model must be a BRDF or a model name, got {model!r}")
    if grid is None:
        return [base if base is not None else make_brdf(name)], 0
    if isinstance(grid, Mapping):
        keys = list(grid)
        combos = [dict(zip(keys, vals)) for vals in itertools.product(*(list(grid[k]) for k in keys))]
    else:
        combos = [dict(c) for c in grid]
    out, skipped = [], 0
    for combo in combos:
        try:
            out.append(base.replace(**combo) if base is not None else make_brdf(name, **combo))
        except ValueError:
            # Cross-parameter constraints (kd + ks <= 1) cut corners off a product grid.
            skipped += 1
    if not out:
        raise ValueError(f"{name}: no valid parameter set in the grid ({skipped} rejected)")
    return out, skipped


def _default_phis(brdf: BRDF) -> tuple[float, ...]:
    # The lab's anisotropic lobes are symmetric under x -> -x and y -> -y, so
    # a quarter turn of azimuths covers them.
    return (0.0, 22.5, 45.0, 67.5, 90.0) if brdf.flags & Flags.ANISOTROPIC else (0.0,)


def energy_conservation(
    model,
    grid=None,
    *,
    thetas=DEFAULT_THETAS,
    phis=None,
    samples: int = 1 << 16,
    estimator: str = "brdf",
    sampler: str = "independent",
    z: float = 3.0,
    seed=0,
) -> EnergyResult:
    """Largest reflectance R(w) = ∫ f_r(wo, w) cos θo dωo over angles and parameters.

    R is the bound energy conservation sets (≤ 1 for light from every
    direction w); it equals the white-furnace albedo ρ for reciprocal models.

    Parameters
    ----------
    model : BRDF or str
        A model, or a model name (its defaults are the base of ``grid``).
    grid : mapping name -> sequence, or sequence of dicts, optional
        Parameter values: the Cartesian product of a mapping, or the given
        sets; points the model rejects are skipped and counted. None: the
        model as given.
    thetas, phis : sequences of float, degrees
        Incident directions; ``phis`` defaults to 0 for isotropic models and
        a quarter turn for anisotropic ones.
    samples : int
        Samples per direction and parameter set.
    z : float
        A violation is R > 1 + z σ (plus 1e-12 of rounding). With many
        directions the family-wise false-alarm rate grows; the tests pass a
        Šidák-corrected z.

    Returns
    -------
    EnergyResult
    """
    models, skipped = _parameter_sets(model, grid)
    thetas = [_check_angle("theta", t) for t in thetas]
    if not thetas:
        raise ValueError("thetas must not be empty")
    best = None
    violations = []
    for brdf in models:
        phi_list = [float(p) for p in (phis if phis is not None else _default_phis(brdf))]
        dirs = [(t, p) for t in thetas for p in phi_list]
        wo = np.stack([_direction(t, p) for t, p in dirs])
        res = albedo(brdf, wo, samples=samples, estimator=estimator, sampler=sampler, seed=seed, incident=True)
        a = np.asarray(res.albedo).reshape(len(dirs), -1)
        e = np.asarray(res.stderr).reshape(len(dirs), -1)
        params = brdf.params()
        for (t, p), a_row, e_row in zip(dirs, a, e):
            c = int(np.argmax(a_row))
            if best is None or a_row[c] > best[0]:
                best = (float(a_row[c]), float(e_row[c]), t, p, params)
            bad = a_row > 1.0 + z * e_row + _ROUNDING
            if bad.any():
                c = int(np.argmax(np.where(bad, a_row, -np.inf)))
                violations.append(Violation(theta=t, phi=p, params=params, albedo=float(a_row[c]), stderr=float(e_row[c])))
    return EnergyResult(
        max_albedo=best[0], stderr=best[1], theta=best[2], phi=best[3], params=best[4],
        violations=tuple(violations), z=float(z), evaluated=len(models), skipped=skipped,
        conserving=not violations,
    )


# -- weak white furnace -------------------------------------------------------------

def _alphas(brdf: BRDF) -> tuple[float, float]:
    """Roughness scales for the slope-space substitution (1 when the model has none)."""
    return float(getattr(brdf, "alpha_x", 1.0)), float(getattr(brdf, "alpha_y", 1.0))


def _slope_normals(ax: float, ay: float, r: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Microfacet normals of stretched polar slopes (r, φ), and cos θm.

    The slope is (ax r cos φ, ay r sin φ) and m = (−sx, −sy, 1) / √(1 + s²).
    """
    sx = ax * r * np.cos(phi)
    sy = ay * r * np.sin(phi)
    inv = 1.0 / np.sqrt(1.0 + sx * sx + sy * sy)
    return np.stack([-sx * inv, -sy * inv, inv], axis=-1), inv


def _weak_furnace_integrand(brdf, wo, m) -> np.ndarray:
    """G1(wo, m) max(0, wo·m) D(m) / cos θo."""
    wo_b = np.broadcast_to(wo, m.shape)
    return brdf.G1(wo_b, m) * np.maximum(dot(wo_b, m), 0.0) * brdf.D(m) / wo[2]


def _weak_furnace_quadrature(brdf, wo: np.ndarray, order: int) -> tuple[float, int]:
    """∫ G1 (wo·m)⁺ D / cos θo dm by product Gauss-Legendre in stretched slope space.

    The substitution (cos θm, φm) -> stretched polar slopes (r, φ), r = tan ψ:
    dm = cos³ θm d²s and d²s = ax ay r dr dφ, dr = sec² ψ dψ. It maps a lobe
    of any width and anisotropy (α down to 1e-4, 100:1) onto r ~ 1 and
    the infinite slope range onto ψ in [0, π/2), where the GGX and Beckmann
    integrands are smooth. The kink of (wo·m)⁺ is the line s·b = cos θo
    with b = (ax wx, ay wy): every ψ integral stops at it, and φ is split
    where s·b changes sign (φ_b ± π/2). Within κ = cos θo / |b| of those
    azimuths the ψ range swings from ~κ to π/2, a boundary layer as thin as
    1e-4 rad at grazing angles, so the φ pieces are graded geometrically
    toward them. Each sub-rectangle is then smooth and Gauss-Legendre
    converges spectrally.
    """
    ax, ay = _alphas(brdf)
    x, wts = np.polynomial.legendre.leggauss(order)
    bx, by = ax * wo[0], ay * wo[1]
    bn = math.hypot(bx, by)
    if bn == 0.0:
        breaks = np.array([0.0, 2.0 * np.pi])
    else:
        phi_b = math.atan2(by, bx)
        grades = []
        e = wo[2] / bn / 4.0
        while e < np.pi / 4:
            grades.append(e)
            e *= 4.0
        rel = [-0.5 * np.pi, 0.5 * np.pi, 1.5 * np.pi]
        for g in grades:
            rel += [-0.5 * np.pi + g, 0.5 * np.pi - g, 0.5 * np.pi + g, 1.5 * np.pi - g]
        breaks = phi_b + np.unique(rel)
    lo, hi = breaks[:-1, None], breaks[1:, None]
    phi = (lo + 0.5 * (hi - lo) * (x[None, :] + 1.0)).ravel()
    w_phi = (0.5 * (hi - lo) * wts[None, :]).ravel()
    be = bx * np.cos(phi) + by * np.sin(phi)
    psi_max = np.where(be > 0, np.arctan(wo[2] / np.where(be > 0, be, 1.0)), 0.5 * np.pi)
    psi = 0.5 * psi_max[:, None] * (x[None, :] + 1.0)
    w_psi = 0.5 * psi_max[:, None] * wts[None, :]
    r = np.tan(psi)
    m, cos_m = _slope_normals(ax, ay, r, np.broadcast_to(phi[:, None], r.shape))
    jac = cos_m ** 3 * (ax * ay) * r / np.cos(psi) ** 2
    vals = _weak_furnace_integrand(brdf, wo, m.reshape(-1, 3)).reshape(r.shape)
    return float(np.sum(vals * jac * w_psi * w_phi[:, None])), r.size


def weak_furnace(
    brdf: BRDF,
    theta_o: float,
    phi_o: float = 0.0,
    *,
    samples: int = 1 << 16,
    proposal: str = "slope",
    sampler: str = "independent",
    seed=0,
    order: int = 64,
) -> WeakFurnaceResult:
    """Heitz's weak white furnace: ∫ G1(wo, m) max(0, wo·m) D(m) / cos θo dm = 1.

    The visible normals of a microsurface have unit projected area for any
    wo when D is normalized (∫ D cos θm dm = 1) and G1 is the Smith masking
    consistent with it; a deviation exposes an inconsistent D, Λ or G1.

    Parameters
    ----------
    brdf : BRDF
        A microfacet model (with ``D(h)`` and ``G1(w, h)``).
    theta_o : float in [0, 90), degrees
    phi_o : float, degrees
    samples : int
        Monte Carlo samples.
    proposal : {"slope", "uniform"}
        Monte Carlo density of m. "slope" draws stretched slopes
        s / (alpha_x, alpha_y) from the Cauchy-tailed density
        1 / (2π (1 + r²)^(3/2)). Sampling D cos θm itself (for GGX the
        slope density 1 / (π (1 + r²)²)) would give estimates that grow
        like the slope, (wo·m)⁺ / (cos θo cos θm), whose second moment
        diverges logarithmically — a mean with a meaningless standard
        error. With the heavier tail the weights are bounded by
        ~4 for GGX and by 2 (3/2)^(3/2) e^(−1/2) ≈ 2.2 times that for
        Beckmann at every θo, grazing included. "uniform" draws the
        hemisphere uniformly (unbiased for any D, but of huge variance for
        narrow lobes).
    order : int
        Gauss-Legendre nodes per axis and piece of the quadrature.

    Returns
    -------
    WeakFurnaceResult

    References
    ----------
    Heitz (2014), "Understanding the Masking-Shadowing Function in
    Microfacet-Based BRDFs", JCGT 3(2), sec. 4 and 5 (slope space,
    stretching).
    """
    if not is_microfacet(brdf):
        raise ValueError(f"{type(brdf).name or type(brdf).__name__}: the weak furnace needs a microfacet model with D(h) and G1(w, h)")
    theta_o = _check_angle("theta_o", theta_o, high_open=True)
    phi_o = float(phi_o)
    _check_choice("proposal", proposal, ("slope", "uniform"))
    _check_choice("sampler", sampler, KINDS)
    samples = _check_count("samples", samples, 2)
    order = _check_count("order", order, 2)
    wo = _direction(theta_o, phi_o)
    ax, ay = _alphas(brdf)

    def draw(m, rng):
        u = points(sampler, m, 2, rng)
        if proposal == "uniform":
            normals = square_to_uniform_hemisphere(u)
            pdf = np.full(m, 0.5 / np.pi)
        else:
            # Inverse of the radial CDF 1 − (1 + r²)^(−1/2).
            r = np.sqrt(u[:, 0] * (2.0 - u[:, 0])) / (1.0 - u[:, 0])
            normals, cos_m = _slope_normals(ax, ay, r, 2.0 * np.pi * u[:, 1])
            # Slope density 1 / (2π ax ay (1 + r²)^(3/2)), times d²s/dm = 1 / cos³ θm.
            pdf = 1.0 / (2.0 * np.pi * ax * ay * (1.0 + r * r) ** 1.5 * cos_m ** 3)
        return (_weak_furnace_integrand(brdf, wo, normals) / pdf)[:, None]

    mean, err, used = _stream(draw, samples, sampler, 1 << 16, as_generator(seed), None)
    quad, nodes = _weak_furnace_quadrature(brdf, wo, order)
    return WeakFurnaceResult(
        theta_o=theta_o, phi_o=phi_o, mc=float(mean[0]), mc_stderr=float(err[0]),
        mc_deviation=float(mean[0]) - 1.0, quadrature=quad, quadrature_deviation=quad - 1.0,
        samples=used, nodes=nodes,
    )


# -- reciprocity and non-negativity -------------------------------------------------

def _horizon_directions() -> np.ndarray:
    """Directions at and just around the horizon: z = 0, ±tiny, 1e-300."""
    out = []
    for phi in np.radians([0.0, 45.0, 90.0, 180.0, 300.0]):
        for z in (0.0, 1e-300, 1e-12, -1e-12, 1e-6):
            s = math.sqrt(1.0 - z * z)
            out.append((s * math.cos(phi), s * math.sin(phi), z))
    return np.array(out)


def direction_pairs(*, n_random: int = 4096, seed=0) -> tuple[np.ndarray, np.ndarray]:
    """Random and adversarial (wo, wi) pairs for reciprocity and non-negativity.

    The adversarial part is every pair of a grid of polar angles up to
    89.99° (plus directions exactly at, just above and just below the
    horizon) and azimuths — which contains wi = wo, exact mirror pairs and
    wi = −wo at the horizon — plus pairs a tiny angle (1e-8 to 1e-2 rad)
    away from the mirror direction, where glossy lobes peak.

    Returns
    -------
    wo, wi : (N, 3) float
    """
    n_random = _check_count("n_random", n_random, 0)
    rng = as_generator(seed)
    thetas = np.radians([0.0, 1e-6, 10.0, 30.0, 45.0, 60.0, 80.0, 85.0, 89.0, 89.9, 89.99])
    phis = np.radians([0.0, 30.0, 45.0, 90.0, 135.0, 180.0, 210.0, 270.0])
    grid = spherical_direction(thetas[:, None], phis[None, :]).reshape(-1, 3)
    grid = np.concatenate([grid, _horizon_directions()])
    a, b = np.meshgrid(np.arange(len(grid)), np.arange(len(grid)), indexing="ij")
    wo_parts, wi_parts = [grid[a.ravel()]], [grid[b.ravel()]]
    # Near-mirror pairs: wi a small angle off reflect(wo), in several azimuths.
    base = spherical_direction(thetas[:, None], phis[None, ::2]).reshape(-1, 3)
    r = reflect(base)
    frame = Frame.from_normal(r)
    for delta in (1e-8, 1e-6, 1e-4, 1e-2):
        for az in np.radians([0.0, 90.0, 200.0]):
            local = spherical_direction(delta, az)
            wo_parts.append(base)
            wi_parts.append(frame.to_world(np.broadcast_to(local, base.shape)))
    # Random pairs over the upper hemisphere.
    wo_parts.append(square_to_uniform_hemisphere(rng.random((n_random, 2))))
    wi_parts.append(square_to_uniform_hemisphere(rng.random((n_random, 2))))
    return np.concatenate(wo_parts), np.concatenate(wi_parts)


def _pairs(pairs, n_random, seed):
    if pairs is None:
        return direction_pairs(n_random=n_random, seed=seed)
    wo, wi = pairs
    wo = as_directions("wo", wo).reshape(-1, 3)
    wi = as_directions("wi", wi).reshape(-1, 3)
    if wo.shape != wi.shape:
        raise ValueError(f"wo and wi must have the same shape, got {wo.shape} and {wi.shape}")
    return wo, wi


def _channels_max(x: np.ndarray) -> np.ndarray:
    """(N,) or (N, 3) -> (N,), the largest channel."""
    return x.max(axis=1) if x.ndim == 2 else x


def reciprocity(brdf: BRDF, *, pairs=None, n_random: int = 4096, seed=0, rtol: float = _RECIPROCITY_RTOL) -> ReciprocityResult:
    """Largest relative asymmetry max |f(wo, wi) − f(wi, wo)| / max(|f(wo, wi)|, |f(wi, wo)|, 1e-300).

    Parameters
    ----------
    brdf : BRDF
    pairs : (wo (N, 3), wi (N, 3)), optional
        Default: :func:`direction_pairs` (``n_random``, ``seed``).
    rtol : float
        Largest asymmetry that is still rounding.

    Returns
    -------
    ReciprocityResult
        With the worst pair; ``reciprocal`` is max error <= ``rtol``. Equal
        values are symmetric even if infinite; NaN or an inf on one side only
        is asymmetric (:func:`non_negativity` counts non-finite values).
    """
    wo, wi = _pairs(pairs, n_random, seed)
    fwd = np.asarray(brdf.eval(wo, wi), dtype=np.float64)
    rev = np.asarray(brdf.eval(wi, wo), dtype=np.float64)
    with np.errstate(invalid="ignore"):
        rel = np.abs(fwd - rev) / np.maximum(np.maximum(np.abs(fwd), np.abs(rev)), _TINY)
    # Equal values are symmetric even when infinite (non_negativity reports
    # those); NaN or one-sided inf is asymmetric.
    rel = _channels_max(np.where(fwd == rev, 0.0, np.where(np.isfinite(rel), rel, np.inf)))
    k = int(np.argmax(rel)) if len(rel) else 0
    worst = float(rel[k]) if len(rel) else 0.0
    pick = (lambda f: float(_channels_max(f)[k])) if len(rel) else (lambda f: 0.0)
    return ReciprocityResult(
        max_relative_error=worst, wo=tuple(wo[k].tolist()) if len(rel) else (), wi=tuple(wi[k].tolist()) if len(rel) else (),
        forward=pick(fwd), reverse=pick(rev), pairs=len(wo), reciprocal=worst <= rtol,
    )


def non_negativity(brdf: BRDF, *, pairs=None, n_random: int = 4096, seed=0) -> NonNegativityResult:
    """Smallest f_r and pdf over direction pairs, and NaN/inf counts.

    Both orders of every pair are evaluated. Passes when f_r >= 0 and
    pdf >= 0 everywhere and nothing is NaN or inf.

    Returns
    -------
    NonNegativityResult
        With the pair of the smallest f_r.
    """
    wo, wi = _pairs(pairs, n_random, seed)
    wo2, wi2 = np.concatenate([wo, wi]), np.concatenate([wi, wo])
    f = np.asarray(brdf.eval(wo2, wi2), dtype=np.float64)
    p = np.asarray(brdf.pdf(wo2, wi2), dtype=np.float64)
    bad_f = int(np.count_nonzero(~np.isfinite(f)))
    bad_p = int(np.count_nonzero(~np.isfinite(p)))
    f_min = _channels_max(-np.where(np.isfinite(f), f, np.inf)) * -1.0
    k = int(np.argmin(f_min))
    min_pdf = float(np.min(np.where(np.isfinite(p), p, np.inf)))
    min_f = float(f_min[k])
    return NonNegativityResult(
        min_value=min_f, wo=tuple(wo2[k].tolist()), wi=tuple(wi2[k].tolist()), min_pdf=min_pdf,
        nonfinite_value=bad_f, nonfinite_pdf=bad_p, pairs=len(wo),
        passed=min_f >= 0.0 and min_pdf >= 0.0 and bad_f == 0 and bad_p == 0,
    )


# -- sampling -------------------------------------------------------------------------

class _QuadratureBudget(Exception):
    """Raised inside the chi-square pdf callback when its evaluation budget is spent."""


def _converged_order(pdf, n: int, n_cos: int, n_phi: int) -> int | None:
    """The base Gauss-Legendre order at which the cell integrals have converged.

    The higher order of the first pair in ``_CHI2_ORDERS`` whose expected
    counts E agree so well that the change could move the chi-square
    statistic by no more than ``_CHI2_ORDER_TOL`` of its standard deviation;
    None when no pair agrees.
    """
    tol = _CHI2_ORDER_TOL * math.sqrt(2.0 * (n_cos * n_phi - 1))
    prev = _cell_integrals(pdf, n_cos, n_phi, _CHI2_ORDERS[0]) * n
    for order in _CHI2_ORDERS[1:]:
        cur = _cell_integrals(pdf, n_cos, n_phi, order) * n
        if np.sum((cur - prev) ** 2 / np.maximum(cur, 1.0)) < tol:
            return order
        prev = cur
    return None


class _EquiprobableMap:
    """A bijection of the upper hemisphere onto the sphere with equiprobable cells.

    ``chi2_directions`` bins uniformly in (cos θ', φ'). This map takes
    cos θ in [0, 1] piecewise linearly onto cos θ' in [−1, 1], with knots at
    quantiles of a pilot sample, and within each of those rows φ onto φ'
    with knots at the quantiles of the pilot samples in that row (a
    discrete Rosenblatt transform). The cells become nearly equiprobable —
    the classic recommendation for a chi-square test (Mann & Wald 1942) —
    and small exactly where the lobe is narrow: at the peak and, for
    grazing wo, in the sliver of width ~2 cos θo α in azimuth that a lobe
    has at the horizon. Quantiles are taken of the mixture
    (1 − ε) F_pilot + ε F_uniform, so a share ε of the cells still covers
    the whole hemisphere evenly. The density picks up the
    piecewise-constant Jacobian ∂(cos θ, φ)/∂(cos θ', φ'), whose jumps lie
    on cell edges. Conditional on the pilot the partition is fixed, and the
    test keeps its level.
    """

    def __init__(self, pilot: np.ndarray, n_cos: int, n_phi: int) -> None:
        z = pilot[:, 2]
        phi = np.mod(np.arctan2(pilot[:, 1], pilot[:, 0]), 2.0 * np.pi)
        self.z = self._knots(z, 1.0, n_cos)
        rows = self._row(z)
        self.phi = np.stack([self._knots(phi[rows == i], 2.0 * np.pi, n_phi) for i in range(n_cos)])
        self.zp = np.linspace(-1.0, 1.0, n_cos + 1)
        self.phip = np.linspace(0.0, 2.0 * np.pi, n_phi + 1)
        self.dz = np.diff(self.z) / np.diff(self.zp)
        self.dphi = np.diff(self.phi, axis=1) / np.diff(self.phip)

    @staticmethod
    def _knots(x: np.ndarray, top: float, cells: int) -> np.ndarray:
        """Quantiles k / cells of (1 − ε) F_x + ε F_uniform on [0, top]."""
        xs = np.concatenate([[0.0], np.sort(np.clip(x, 0.0, top)), [top]])
        f_emp = np.arange(len(xs)) / (len(xs) - 1.0)
        f_mix = (1.0 - _UNIFORM_SHARE) * f_emp + _UNIFORM_SHARE * xs / top
        knots = np.interp(np.linspace(0.0, 1.0, cells + 1), f_mix, xs)
        # Tied pilot values (a point mass) would give a cell of width 0.
        return (1.0 - 1e-9) * knots + 1e-9 * np.linspace(0.0, top, cells + 1)

    def _row(self, z: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.z, z, side="right") - 1, 0, len(self.z) - 2)

    @staticmethod
    def _direction(z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        s = np.sqrt(np.maximum(1.0 - z * z, 0.0))
        return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)

    def forward(self, d: np.ndarray) -> np.ndarray:
        """Hemisphere directions (N, 3) -> sphere directions (N, 3)."""
        z = d[:, 2]
        phi = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2.0 * np.pi)
        rows = self._row(z)
        # Each row's knots lie in [0, 2π]; shifted by 4π per row they form one
        # increasing array, so a single search finds every sample's column.
        stride = self.phi.shape[1]
        shifted = (self.phi + 4.0 * np.pi * np.arange(len(self.phi))[:, None]).ravel()
        flat = np.searchsorted(shifted, phi + 4.0 * np.pi * rows, side="right") - 1
        cols = np.clip(flat - rows * stride, 0, stride - 2)
        zp = self.zp[rows] + (z - self.z[rows]) / self.dz[rows]
        phip = self.phip[cols] + (phi - self.phi[rows, cols]) / self.dphi[rows, cols]
        return self._direction(np.clip(zp, -1.0, 1.0), phip)

    def inverse(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sphere directions (..., 3) -> hemisphere directions and ∂(cos θ, φ)/∂(cos θ', φ')."""
        zp = np.clip(d[..., 2], -1.0, 1.0)
        phip = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2.0 * np.pi)
        n_cos, n_phi = self.dphi.shape
        # The primed knots are uniform: cells by arithmetic, not by search.
        rows = np.clip(((zp + 1.0) * (0.5 * n_cos)).astype(np.int64), 0, n_cos - 1)
        cols = np.clip((phip * (n_phi / (2.0 * np.pi))).astype(np.int64), 0, n_phi - 1)
        z = self.z[rows] + (zp - self.zp[rows]) * self.dz[rows]
        phi = self.phi[rows, cols] + (phip - self.phip[cols]) * self.dphi[rows, cols]
        return self._direction(z, phi), self.dz[rows] * self.dphi[rows, cols]


def _chi2_on_partition(brdf, w, *, n, n_cos, n_phi, alpha, n_tests, rng, figure_path, title, budget):
    """One chi-square test on a fresh pilot-fitted partition.

    Returns
    -------
    passed : bool or None
        None when the cell quadrature does not converge or exceeds ``budget``
        pdf evaluations.
    reason : str
    res : Chi2Result or None
    certain : bool
        Whether a failure is certain (samples where the pdf is 0 or below the
        horizon), not a p-value.
    """
    def draw(u):
        s = brdf.sample(np.broadcast_to(w, (len(u), 3)), u)
        delta = np.asarray(s.delta, dtype=bool)
        return s.wi, (s.pdf > 0) & ~delta, delta

    pilot, ok, delta = draw(points("independent", _CHI2_PILOT, SAMPLE_DIMS, rng))
    if np.any(delta):
        # A lobe drawn as a delta (Ward below α = 1e-10) has no density the cells could integrate.
        return None, "some samples are delta samples (a lobe narrower than float64 resolves): no density to test", \
            None, False
    pilot = pilot[ok & (pilot[:, 2] >= 0)]
    if not len(pilot):
        # Cells with no expected and no observed counts would pass a test that saw nothing.
        return None, f"no valid sample in {_CHI2_PILOT} pilot draws: nothing to test", None, False
    peak = float(np.max(brdf.pdf(np.broadcast_to(w, pilot.shape), pilot)))
    if peak > _CHI2_MAX_PEAK:
        return None, (f"lobe too sharp for the cell quadrature: pdf peak {peak:.2g}/sr > {_CHI2_MAX_PEAK:.0e}/sr"), None, False
    grid = _EquiprobableMap(pilot, n_cos, n_phi)
    below = 0
    spent = 0
    # The convergence check already evaluated the quadrature nodes of the
    # order chi2_directions then uses; identical node arrays are not evaluated twice.
    cache: dict[tuple, np.ndarray] = {}

    def sample(u):
        nonlocal below
        wi, valid, _ = draw(u)
        under = valid & (wi[:, 2] < 0)
        below += int(np.count_nonzero(under))
        return grid.forward(wi), valid & ~under

    def pdf(d):
        nonlocal spent
        # Node arrays differ in shape, column sums or spread-out rows; a cheap
        # key, since hashing every byte would cost as much as the pdf.
        key = (d.shape, d.sum(axis=0).tobytes(), d[:: 1 + len(d) // 64].tobytes())
        if key not in cache:
            spent += len(d)
            if spent > budget:
                raise _QuadratureBudget
            h, jac = grid.inverse(d)
            cache[key] = brdf.pdf(np.broadcast_to(w, h.shape), h) * jac
        return cache[key]

    try:
        order = _converged_order(pdf, n, n_cos, n_phi)
        if order is None:
            return None, f"cell integrals do not converge by Gauss-Legendre order {_CHI2_ORDERS[-1]}", None, False
        # The test continues the pilot's stream: independent of the partition.
        res = chi2_directions(sample, pdf, n=n, n_cos=n_cos, n_phi=n_phi, order=order, alpha=alpha,
                              n_tests=n_tests, seed=rng, figure_path=figure_path, title=title)
    except _QuadratureBudget:
        return None, f"cell quadrature exceeded {budget:.0e} pdf evaluations (lobe too sharp for the grid)", None, False
    if below:
        return False, f"{below} valid samples below the horizon", res, True
    return bool(res.passed), res.reason, res, res.zero_pdf > 0


def sampler_chi2(
    brdf: BRDF,
    wo,
    *,
    n: int = 200_000,
    alpha: float = 0.01,
    n_tests: int = 1,
    seed=0,
    figure_path=None,
    n_cos: int = 20,
    n_phi: int = 40,
    max_pdf_evals: int = 10_000_000,
) -> SamplerChi2Result:
    """Chi-square test that ``brdf.sample(wo, ·)`` draws directions with density ``brdf.pdf(wo, ·)``.

    Wraps :func:`radiometry.chi2.chi2_directions`: a sample is valid when
    its pdf is positive and it is not from a delta lobe. The uniform
    (cos θ, φ) cells of that test put a glossy lobe into a handful of
    cells — at θo = 89° a GGX lobe of roughness 0.05 is ~0.1° wide in
    azimuth at the horizon — where a wrong lobe shape goes unseen and the
    cell quadrature cannot follow the lobe. So the test runs on the image
    of the hemisphere under a pilot-fitted bijection
    (:class:`_EquiprobableMap`) whose uniform cells are nearly equiprobable
    on the hemisphere; the density carries the map's Jacobian. A valid
    sample below the horizon (which the protocol forbids) fails the test.

    The expected counts are only as good as the cell quadrature, which can
    be fooled by a lobe tail that all its nodes miss. Two guards: the base
    Gauss-Legendre order is raised (6, 12, 24) until the counts stop
    changing, and a failed p-value is confirmed on an independent partition
    (fresh pilot, twice as many cells per axis). A failure on one partition
    only is reported as not decided (``passed`` None): a real sampler bug
    fails on every partition. Requiring both failures keeps the level below
    ``alpha``. Lobes the quadrature cannot follow — a pdf peak above
    5e4/sr (roughness below ~3e-3, exponents above ~3e5), or more than
    ``max_pdf_evals`` evaluations (mirror lobes clipped with a jump, Phong
    exponent 0, at grazing angles) — come back undecided rather than
    tested against wrong counts.

    Parameters
    ----------
    brdf : BRDF
    wo : (3,) float
    n : int
        Samples.
    alpha : float
        Family-wise significance, Šidák-corrected for ``n_tests``.
    figure_path : path, optional
        Where the observed/expected/residual figure goes on failure (its
        axes are the mapped cos θ' and φ': equiprobable cells, so a correct
        sampler shows a flat histogram).
    n_cos, n_phi : int
        Cells of the first partition.
    max_pdf_evals : int
        Budget of pdf evaluations of the cell quadrature per partition
        (1e7: a few seconds; moderate lobes need a tenth of it).

    Returns
    -------
    SamplerChi2Result
        ``passed`` None for delta models and undecided tests.

    References
    ----------
    Jakob et al., Mitsuba 3 ``chi2.py``; pbrt-v4 ``bsdfs_test.cpp``;
    Mann & Wald (1942), "On the choice of the number of class intervals in
    the application of the chi square test", Ann. Math. Stat. 13(3).
    """
    w = as_directions("wo", wo)
    if w.shape != (3,):
        raise ValueError(f"wo must have shape (3,), got shape {w.shape}")
    n = _check_count("n", n, 2)
    theta = float(np.degrees(np.arctan2(math.hypot(w[0], w[1]), w[2])))
    phi = float(np.degrees(np.mod(np.arctan2(w[1], w[0]), 2.0 * np.pi)))
    significance = sidak(alpha, n_tests)

    def result(passed, reason, res=None) -> SamplerChi2Result:
        return SamplerChi2Result(
            theta_o=theta, phi_o=phi, passed=passed,
            p_value=float("nan") if res is None else res.p_value,
            statistic=float("nan") if res is None else res.statistic,
            dof=0 if res is None else res.dof, significance=significance, reason=reason,
            figure=None if res is None or res.figure is None else str(res.figure),
        )

    if brdf.is_delta:
        return result(None, "delta lobe: no density to test")
    rng = as_generator(seed)
    common = dict(n=n, alpha=alpha, n_tests=n_tests, rng=rng, figure_path=figure_path,
                  title=f"{brdf!r} θo={theta:g}°", budget=max_pdf_evals)
    passed, reason, res, certain = _chi2_on_partition(brdf, w, n_cos=n_cos, n_phi=n_phi, **common)
    if passed is not False or certain:
        return result(passed, reason, res)
    again, reason2, res2, certain2 = _chi2_on_partition(brdf, w, n_cos=2 * n_cos, n_phi=2 * n_phi, **common)
    if again is False:
        return result(False, f"{reason}; confirmed on a finer partition: {reason2}", res2 if certain2 else res)
    return result(None, f"{reason} on one partition, but {'passed' if again else reason2} on an independent "
                        "finer one: cell quadrature suspect", res)


def weight_consistency(brdf: BRDF, wo, *, n: int = 4096, seed=0, rtol: float = _CONSISTENCY_RTOL) -> WeightResult:
    """Whether ``sample`` agrees with ``eval`` and ``pdf`` at the directions it returns.

    The chi-square test checks the distribution of ``sample().wi`` against
    ``pdf()`` only; a sampler may still return a ``pdf``, ``value`` or
    ``weight`` that differs from what ``pdf()`` and ``eval()`` say, which
    biases every estimator that uses them. Checked at valid samples:
    weight = value cos θi / pdf (delta samples too), pdf = pdf(wo, wi) and
    value = eval(wo, wi) (non-delta samples).

    Returns
    -------
    WeightResult
        ``passed`` when all three relative errors are <= ``rtol`` and
        nothing is NaN or inf.
    """
    w = as_directions("wo", wo)
    if w.shape != (3,):
        raise ValueError(f"wo must have shape (3,), got shape {w.shape}")
    n = _check_count("n", n, 1)
    u = points("independent", n, 3, as_generator(seed))
    wo_b = np.broadcast_to(w, (n, 3))
    s = brdf.sample(wo_b, u)
    value, weight = np.asarray(s.value, dtype=np.float64), np.asarray(s.weight, dtype=np.float64)
    rgb = value.ndim == 2

    def per_row(x):
        return x.reshape(n, -1)

    finite = (np.all(np.isfinite(per_row(value)), axis=1) & np.all(np.isfinite(per_row(weight)), axis=1)
              & np.isfinite(s.pdf) & np.all(np.isfinite(s.wi), axis=1))
    valid = (s.pdf > 0) & finite
    delta = np.asarray(s.delta, dtype=bool)
    cos_i = np.maximum(s.wi[:, 2], 0.0)

    def rel(a, b):
        a, b = per_row(a), per_row(b)
        with np.errstate(invalid="ignore", over="ignore"):  # non-finite rows are counted, not compared
            return np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), _TINY), axis=1)

    scale = np.where(valid, cos_i / np.where(valid, s.pdf, 1.0), 0.0)
    expected = value * (scale[:, None] if rgb else scale)
    w_err = np.where(valid, rel(weight, expected), 0.0)
    smooth = valid & ~delta
    p_err = np.where(smooth, rel(brdf.pdf(wo_b, s.wi), s.pdf), 0.0)
    v_err = np.where(smooth, rel(brdf.eval(wo_b, s.wi), value), 0.0)
    # An invalid sample must carry no weight (it has no density to divide by).
    stray = ~valid & finite & (np.max(np.abs(per_row(weight)), axis=1) > 0)
    w_err = np.where(stray, np.inf, w_err)
    nonfinite = int(np.count_nonzero(~finite))
    errs = (float(w_err.max()), float(p_err.max()), float(v_err.max()))
    return WeightResult(
        max_weight_error=errs[0], max_pdf_error=errs[1], max_value_error=errs[2], nonfinite=nonfinite,
        samples=n, valid=int(np.count_nonzero(valid)), passed=max(errs) <= rtol and nonfinite == 0,
    )


# -- everything ----------------------------------------------------------------------

def _verdict(claimed: bool | None, holds: bool | None) -> str:
    if holds is None:
        return "n/a"
    if holds:
        return "pass"
    return "fail" if claimed else "violation found"


def _fmt_pm(value: float, err: float) -> str:
    return f"{value:.4g} ± {err:.2g}"


def check_all(brdf: BRDF, *, quick: bool = True, seed=0, figure_dir=None, alpha: float = 0.01) -> list[CheckRow]:
    """Run every check on one model and tabulate the verdicts.

    Parameters
    ----------
    brdf : BRDF
    quick : bool
        Sample counts for an interactive answer (< 1 min per model on two
        cores); ``False`` multiplies them by 16 and adds azimuths for
        anisotropic models.
    seed : int
    figure_dir : path, optional
        Where failed chi-square tests leave their figures.
    alpha : float
        Family-wise significance of the chi-square tests (Šidák-corrected
        over the outgoing directions); the albedo checks use 3σ.

    Returns
    -------
    list of CheckRow
        non-negativity, finite values, reciprocity, energy conservation,
        closed-form albedo, weak white furnace, sampler chi2, sample
        consistency. ``claimed`` comes from the model's Flags for
        reciprocity and energy conservation; the other properties are
        requirements of the protocol (claimed by every model they apply to).
    """
    scale = 1 if quick else 16
    flags = brdf.flags
    name = type(brdf).name or type(brdf).__name__
    rows: list[CheckRow] = []

    nn = non_negativity(brdf, seed=seed)
    rows.append(CheckRow("non-negativity", True,
                         f"min f_r = {nn.min_value:.3g}, min pdf = {nn.min_pdf:.3g} over {nn.pairs} pairs",
                         _verdict(True, nn.min_value >= 0 and nn.min_pdf >= 0)))
    rows.append(CheckRow("finite values", True,
                         f"{nn.nonfinite_value} non-finite f_r, {nn.nonfinite_pdf} non-finite pdf",
                         _verdict(True, nn.nonfinite_value == 0 and nn.nonfinite_pdf == 0)))

    claimed_rec = bool(flags & Flags.RECIPROCAL)
    rec = reciprocity(brdf, seed=seed)
    measured = f"max relative asymmetry {rec.max_relative_error:.2g} over {rec.pairs} pairs"
    if not rec.reciprocal:
        measured += (f": f(wo, wi) = {rec.forward:.3g} vs f(wi, wo) = {rec.reverse:.3g} "
                     f"at cos θo = {rec.wo[2]:.3g}, cos θi = {rec.wi[2]:.3g}")
    rows.append(CheckRow("reciprocity", claimed_rec, measured, _verdict(claimed_rec, rec.reciprocal)))

    claimed_energy = bool(flags & Flags.ENERGY_CONSERVING)
    # Isotropic models: φ is irrelevant; the thorough run adds azimuths for anisotropic ones.
    phis = tuple(np.linspace(0.0, 90.0, 7)) if not quick and flags & Flags.ANISOTROPIC else None
    en = energy_conservation(brdf, samples=(1 << 15) * scale, seed=seed, phis=phis)
    measured = f"max R = {_fmt_pm(en.max_albedo, en.stderr)} at θ={en.theta:g}°"
    if flags & Flags.ANISOTROPIC:
        measured += f", φ={en.phi:g}°"
    if en.violations:
        measured += f"; R > 1 + 3σ at {len(en.violations)} of {len(DEFAULT_THETAS) * len(phis or _default_phis(brdf))} directions"
    rows.append(CheckRow("energy conservation", claimed_energy, measured, _verdict(claimed_energy, en.conserving)))

    # Closed-form albedo (where the model has one) against the furnace.
    thetas = np.array(DEFAULT_THETAS)
    dirs = spherical_direction(np.radians(thetas), 0.0)
    closed = brdf.albedo(dirs)
    if closed is None:
        rows.append(CheckRow("closed-form albedo", None, "no closed form", "n/a"))
    else:
        mc = albedo(brdf, dirs, samples=(1 << 15) * scale, seed=seed)
        diff = np.abs(np.asarray(mc.albedo) - np.asarray(closed))
        err = np.asarray(mc.stderr)
        z_max = float(np.max(diff / np.maximum(err, 1e-300) * (diff > _ROUNDING)))
        rows.append(CheckRow("closed-form albedo", True,
                             f"max |MC − closed form| = {np.max(diff):.2g} ({z_max:.2g}σ) over θ = 0..89.9°",
                             _verdict(True, bool(np.all(diff <= 4.0 * err + _ROUNDING)))))

    if is_microfacet(brdf):
        worst = None
        ok = True
        for t in (0.0, 45.0, 80.0, 89.0, 89.9):
            wf = weak_furnace(brdf, t, samples=(1 << 14) * scale, seed=seed)
            ok &= abs(wf.quadrature_deviation) <= 1e-6 and abs(wf.mc_deviation) <= 4.0 * wf.mc_stderr + 1e-9
            if worst is None or abs(wf.quadrature_deviation) > abs(worst.quadrature_deviation):
                worst = wf
        rows.append(CheckRow("weak white furnace", True,
                             f"quadrature − 1 = {worst.quadrature_deviation:.2g} at θo={worst.theta_o:g}°; "
                             f"MC − 1 = {_fmt_pm(worst.mc_deviation, worst.mc_stderr)}",
                             _verdict(True, ok)))
    else:
        rows.append(CheckRow("weak white furnace", None, "not a microfacet model", "n/a"))

    if brdf.is_delta:
        rows.append(CheckRow("sampler chi2", None, "delta lobe: no density", "n/a"))
    else:
        results = []
        for k, t in enumerate(CHI2_THETAS):
            fig = None if figure_dir is None else Path(figure_dir) / f"{name}-chi2-theta{t:g}.png"
            # A stream per direction: a sampler that ignores wo (cosine) must
            # not be tested four times on the same points.
            results.append(sampler_chi2(brdf, _direction(t, 30.0), n=200_000 * scale, alpha=alpha,
                                        n_tests=len(CHI2_THETAS), seed=np.random.SeedSequence(seed, spawn_key=(k,)),
                                        figure_path=fig))
        tested = [r for r in results if r.passed is not None]
        failed = [r for r in tested if not r.passed]
        parts = []
        if tested:
            parts.append(f"p = {', '.join(f'{r.p_value:.2g}' for r in tested)} at θo = "
                         f"{', '.join(f'{r.theta_o:g}' for r in tested)}° (Šidák α = {alpha:g} over {len(CHI2_THETAS)})")
        parts += [f"failed at θo = {r.theta_o:g}°: {r.reason}" for r in failed]
        undecided = [r for r in results if r.passed is None]
        if undecided:
            parts.append(f"undecided at θo = {', '.join(f'{r.theta_o:g}' for r in undecided)}°: {undecided[-1].reason}")
        rows.append(CheckRow("sampler chi2", True, "; ".join(parts), _verdict(True, not failed if tested else None)))

    cons = [weight_consistency(brdf, _direction(t, 30.0), n=4096 * scale, seed=seed) for t in CHI2_THETAS]
    worst = max(max(c.max_weight_error, c.max_pdf_error, c.max_value_error) for c in cons)
    bad = sum(c.nonfinite for c in cons)
    rows.append(CheckRow("sample weight/pdf/value", True,
                         f"max relative error {worst:.2g}" + (f", {bad} non-finite samples" if bad else ""),
                         _verdict(True, all(c.passed for c in cons))))
    return rows
