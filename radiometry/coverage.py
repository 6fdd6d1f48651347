"""Can a hemisphere estimator see the BRDF's lobe? The unseen-lobe check.

An estimator that samples directions by a density not adapted to the BRDF
(uniform or cosine hemisphere) misses a lobe narrower than its samples'
spacing. All its samples then land where f_r is smooth, their spread is
small, and the standard error claims an accuracy the estimate does not
have: Beckmann α = 1e-4 under cosine sampling returns 0 ± 1e-277 for an
albedo of about 1. No statistic of the samples can tell, because the
samples that would show it were never drawn (the effective sample size of
equal weights is N), so the check is made before sampling, from the
expected number of samples in the lobe:

    hits = N · P(lobe),   P(lobe) = ∫_cone p(ω) dω,

p the estimator's density and the cone of half-angle
:meth:`~radiometry.brdfs.base.BRDF.lobe_width` about the lobe's peak (the
mirror direction of wo for a glossy lobe, the normal for a diffuse one).
Below :data:`MIN_LOBE_HITS` the estimate and its error are not to be
trusted: the checks say so with an :class:`UnseenLobeWarning`, render and
probe with a note (:func:`unseen_lobe_notes`). Delta models are exact
and the ``brdf`` estimator samples the lobe itself, so neither is checked;
nor is a model without a glossy lobe: a blind estimator's weights
f cos θ / p are then bounded (2 kd for Lambert under uniform sampling), so
there is no rare sample to miss and the standard error means what it says
at any N.
"""

from __future__ import annotations

import warnings

import numpy as np

from .brdfs import BRDF, Flags
from .brdfs.base import DIFFUSE_LOBE_WIDTH
from .frames import coordinate_system, reflect

__all__ = ["MIN_LOBE_HITS", "UnseenLobeWarning", "lobe_cone", "cone_mass", "expected_lobe_hits", "mean_lobe_hits",
           "unseen_lobe_note", "unseen_lobe_notes", "warn_unseen_lobe", "warn_unseen_lobe_mean"]

#: Fewest expected samples in the lobe's cone for a trustworthy standard
#: error. The count is Poisson; at 10 expected hits it is 0 with probability
#: e^-10 ≈ 5e-5 and its relative spread is 1/sqrt(10) ≈ 0.3, the usual edge of
#: the normal approximation. Ordinary cases are orders of magnitude above it
#: (Lambert under cosine sampling: 0.71 N; GGX α = 0.3 under uniform sampling:
#: 0.045 N), the blind ones orders below (α = 1e-4: about 1e-8 N).
MIN_LOBE_HITS = 10.0

#: Estimators whose density ignores the BRDF, and so can miss its lobe.
BLIND_ESTIMATORS = ("uniform", "cosine")

# Gauss-Legendre nodes in the polar angle of the cone and midpoints in its
# azimuth: the integrand is a polynomial in cos/sin (exact to rounding) for
# a cone above the horizon, and its cut by the horizon costs at most ~1 %.
_POLAR_NODES = 32
_AZIMUTH_NODES = 64


class UnseenLobeWarning(UserWarning):
    """An estimator is expected to put too few samples in the BRDF's lobe for its error to mean anything."""


def lobe_cone(brdf: BRDF, wo: np.ndarray) -> tuple[np.ndarray, float]:
    """The cone about the lobe's peak that the check integrates over.

    Parameters
    ----------
    brdf : BRDF
    wo : (M, 3) float
        Unit directions, local frame.

    Returns
    -------
    peak : (M, 3) float
        The mirror direction of each wo for a glossy model, else the normal.
    width : float
        The cone's half-angle, radians: ``brdf.lobe_width()`` for a glossy
        model, the cosine lobe's width for a diffuse one.
    """
    if brdf.flags & Flags.GLOSSY:
        return reflect(wo), brdf.lobe_width()
    return np.broadcast_to(np.array([0.0, 0.0, 1.0]), wo.shape), DIFFUSE_LOBE_WIDTH


def cone_mass(peak: np.ndarray, width: float, estimator: str) -> np.ndarray:
    """Probability that one sample of ``estimator`` lands in a cone.

    Parameters
    ----------
    peak : (M, 3) float
        Unit cone axes, local frame (z = normal).
    width : float
        Half-angle, radians, in [0, π].
    estimator : {"uniform", "cosine"}
        Density 1 / (2π) or cos θ / π on the upper hemisphere.

    Returns
    -------
    (M,) float
        ∫_cone p(ω) dω, the part of the cone below the horizon counting 0.
        Closed forms for a cone above the horizon: 1 − cos w (uniform),
        peak_z sin² w (cosine).
    """
    if estimator not in BLIND_ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(BLIND_ESTIMATORS)}, got {estimator!r}")
    x, wx = np.polynomial.legendre.leggauss(_POLAR_NODES)
    theta = 0.5 * width * (x + 1.0)
    phi = (np.arange(_AZIMUTH_NODES) + 0.5) * (2.0 * np.pi / _AZIMUTH_NODES)
    s, t = coordinate_system(peak)
    # z of the direction at (theta, phi) about each peak: (M, polar, azimuth).
    ring = np.sin(theta)[:, None, None] * (np.cos(phi)[None, :, None] * s[None, None, :, 2]
                                           + np.sin(phi)[None, :, None] * t[None, None, :, 2])
    z = np.cos(theta)[:, None, None] * peak[None, None, :, 2] + ring
    density = np.where(z > 0, 1.0 / (2.0 * np.pi), 0.0) if estimator == "uniform" else np.maximum(z, 0.0) / np.pi
    weight = (0.5 * width * wx * np.sin(theta))[:, None, None] * (2.0 * np.pi / _AZIMUTH_NODES)
    return np.sum(density * weight, axis=(0, 1))


def expected_lobe_hits(brdf: BRDF, wo: np.ndarray, estimator: str, samples: int) -> np.ndarray:
    """Expected number of the ``samples`` samples of ``estimator`` in the lobe's cone, per direction.

    Parameters
    ----------
    wo : (M, 3) float
        Unit directions, local frame.

    Returns
    -------
    (M,) float
        ``samples · cone_mass(*lobe_cone(brdf, wo), estimator)``.
    """
    peak, width = lobe_cone(brdf, wo)
    return samples * cone_mass(peak, width, estimator)


def unseen_lobe_note(brdf: BRDF, wo: np.ndarray, estimator: str, samples: int, *, what: str) -> str | None:
    """Why ``estimator`` is expected to miss the lobe at some of ``wo``, or None.

    Directions below the horizon (where ρ = 0), delta models and models
    without a glossy lobe are not checked, nor any estimator outside
    :data:`BLIND_ESTIMATORS`.

    Parameters
    ----------
    wo : (M, 3) float
        Unit directions, local frame.
    what : str
        What is being estimated, for the message (e.g. "albedo").

    Returns
    -------
    str or None
        A message naming the model, its parameters, the estimator, the
        expected lobe hits and the remedy.
    """
    if not _checked(brdf, estimator):
        return None
    up = wo[:, 2] > 0
    if not np.any(up):
        return None
    hits = expected_lobe_hits(brdf, wo[up], estimator, samples)
    low = hits < MIN_LOBE_HITS
    if not np.any(low):
        return None
    worst = int(np.argmin(hits))
    theta = float(np.degrees(np.arccos(np.clip(wo[up][worst, 2], -1.0, 1.0))))
    where = f"at θ = {theta:.4g}°" if len(hits) == 1 else f"at {int(np.count_nonzero(low))} of {len(hits)} directions (fewest at θ = {theta:.4g}°)"
    return _message(brdf, estimator, samples, float(hits[worst]), where, what)


def _checked(brdf: BRDF, estimator: str) -> bool:
    """Whether ``estimator`` can miss a lobe of ``brdf``: a blind estimator and a glossy, non-delta model."""
    return estimator in BLIND_ESTIMATORS and not brdf.is_delta and bool(brdf.flags & Flags.GLOSSY)


def warn_unseen_lobe(brdf: BRDF, wo: np.ndarray, estimator: str, samples: int, *, what: str) -> str | None:
    """:func:`unseen_lobe_note`, issued as an :class:`UnseenLobeWarning` (for the checks, which have no notes)."""
    return _warn(unseen_lobe_note(brdf, wo, estimator, samples, what=what))


def mean_lobe_hits(brdf: BRDF, estimator: str, samples: int) -> float:
    """Expected samples in the lobe's cone when each sample also draws its wo cosine-weighted.

    The estimator of the hemispherical albedo: N ∫0^1 2c · P(lobe | cos θo = c) dc,
    by Gauss-Legendre in c (the cone depends on wo only through c).
    """
    x, wx = np.polynomial.legendre.leggauss(_POLAR_NODES)
    c = 0.5 * (x + 1.0)
    wo = np.stack([np.sqrt(1.0 - c * c), np.zeros_like(c), c], axis=-1)
    return float(samples * np.sum(0.5 * wx * 2.0 * c * cone_mass(*lobe_cone(brdf, wo), estimator)))


def warn_unseen_lobe_mean(brdf: BRDF, estimator: str, samples: int, *, what: str) -> str | None:
    """:func:`warn_unseen_lobe` for :func:`mean_lobe_hits` (wo drawn cosine-weighted)."""
    if not _checked(brdf, estimator):
        return None
    hits = mean_lobe_hits(brdf, estimator, samples)
    if hits >= MIN_LOBE_HITS:
        return None
    return _warn(_message(brdf, estimator, samples, hits, "over wo drawn cosine-weighted", what))


def _message(brdf: BRDF, estimator: str, samples: int, hits: float, where: str, what: str) -> str:
    _, width = lobe_cone(brdf, np.array([[0.0, 0.0, 1.0]]))
    return (f"{what}: {type(brdf).name} {brdf.params()} with the {estimator} estimator: "
            f"{samples} samples are expected to put {hits:.3g} in the lobe (width "
            f"{width:.3g} rad) {where}, fewer than {MIN_LOBE_HITS:g}; the estimate "
            "and its standard error cannot be trusted. Use the brdf estimator, or about "
            f"{_samples_needed(samples, hits):.3g} samples")


def _warn(message: str | None) -> str | None:
    if message is not None:
        # Through _warn and the public warn_* to the caller of albedo.
        warnings.warn(message, UnseenLobeWarning, stacklevel=4)
    return message


def unseen_lobe_notes(materials, plans: dict, cos_o: float, samples: int, *, what: str) -> list[str]:
    """The unseen-lobe message of every material a scene shades with a blind estimator.

    For render and probe, which issue their notes themselves (as
    :class:`~radiometry.scene.SceneWarning` and in their results); nothing
    is warned here.

    Parameters
    ----------
    materials : sequence of Material
        The scene's materials (``.name``, ``.brdf``).
    plans : dict
        Material index -> :class:`radiometry.estimators.Plan`.
    cos_o : float
        cos θ of the viewing direction to the shading normal. Both
        densities and the cone are symmetric about the normal, so this is
        all of wo the check needs.
    samples : int
        Hemisphere samples per estimate (per pixel for a render).
    what : str
        What is being estimated, for the message.

    Returns
    -------
    list of str
    """
    wo = np.array([[np.sqrt(max(0.0, 1.0 - cos_o * cos_o)), 0.0, cos_o]])
    notes = []
    for k, plan in plans.items():
        if plan.strategy in BLIND_ESTIMATORS:
            note = unseen_lobe_note(materials[k].brdf, wo, plan.strategy, samples,
                                    what=f"{what} of material {materials[k].name!r}")
            notes += [] if note is None else [note]
    return notes


def _samples_needed(samples: int, hits: float) -> float:
    """Samples that would put :data:`MIN_LOBE_HITS` in the cone (inf when it has no mass)."""
    return samples * MIN_LOBE_HITS / hits if hits > 0 else float("inf")
