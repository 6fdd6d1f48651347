"""Warps from the unit square to sampling domains, each with its density.

Every warp comes as a pair: ``square_to_X(u)`` maps points ``u`` of shape
``(..., 2)`` in [0, 1)^2 to the domain, and ``square_to_X_pdf(v)`` is the
density of the result with respect to the domain's measure (solid angle for
directions, area for disks and triangles). The density is exact, so the
chi-square tests of the lab can compare histograms against it. A ``u``
outside [0, 1]², a third column of ``u`` or a NaN direction is a
``ValueError``, not a point off the domain or a density of 0.

The warps and densities the estimators call per sample run as compiled
kernels over rows ``(M, 2)`` or ``(M, 3)``.

References
----------
Shirley & Chiu (1997), "A Low Distortion Map Between Disk and Square",
J. Graphics Tools 2(3). Pharr, Jakob, Humphreys (2023), *PBRT* 4th ed., A.5.
Jakob et al., Mitsuba 3 ``warp.h``.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel
from .trig import cis_turns, sincos_quarter
from .validation import as_rows, as_vectors, check_range, check_unit

__all__ = [
    "split_unit",
    "square_to_uniform_disk_concentric",
    "square_to_uniform_disk_concentric_pdf",
    "square_to_uniform_sphere",
    "square_to_uniform_sphere_pdf",
    "square_to_uniform_hemisphere",
    "square_to_uniform_hemisphere_pdf",
    "square_to_cosine_hemisphere",
    "square_to_cosine_hemisphere_pdf",
    "square_to_uniform_cone",
    "square_to_uniform_cone_pdf",
    "square_to_uniform_triangle",
    "square_to_uniform_triangle_pdf",
]

_INV_PI = 1.0 / np.pi
_INV_2PI = 0.5 / np.pi
_INV_4PI = 0.25 / np.pi


def _square_points(u) -> np.ndarray:
    """Points ``u`` ``(..., 2)`` of the closed unit square [0, 1]², checked.

    A third component would be dropped unseen and a number outside [0, 1]
    maps off the domain (a "direction" of length 2), so both are errors.
    """
    u = check_unit("u", u)
    if u.ndim == 0 or u.shape[-1] != 2:
        raise ValueError(f"u must have shape (..., 2), got shape {u.shape}")
    return u


def _square_rows(u) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Checked points ``u`` ``(..., 2)`` (:func:`_square_points`) as kernel rows ``(M, 2)``."""
    return as_rows(_square_points(u))


@kernel(inline="always")
def _max0(x):
    """``np.maximum(x, 0.0)``: NaN propagates and -0.0 becomes 0.0."""
    return x if x > 0.0 or x != x else 0.0


def _direction_pdf(v, z_min, value, *, cosine: bool = False) -> np.ndarray:
    """Density ``value`` (times ``max(cos θ, 0)`` if ``cosine``) on unit ``v``, ``v_z >= z_min``.

    Parameters
    ----------
    v : (..., 3) float
        Directions; those not of unit length (to 1e-6) are outside every domain.
    z_min, value : float or (...) float
        Broadcast against the leading axes of ``v``.

    Returns
    -------
    (...) float, in 1/sr.
    """
    # NaN fails the unit-length test and would come out as density 0.
    v = as_vectors("v", v)
    z_min = np.asarray(z_min, dtype=np.float64)[..., None]
    value = np.asarray(value, dtype=np.float64)[..., None]
    lead, (v, z_min, value) = as_rows(v, z_min, value, dims=(3, 1, 1))
    out = np.empty(math.prod(lead))
    _direction_pdf_rows(v, z_min, value, cosine, out)
    return out.reshape(lead)


@kernel
def _direction_pdf_rows(v, z_min, value, cosine, out):
    """The kernel of :func:`_direction_pdf`; ``z_min``, ``value`` are (M, 1) or (1, 1)."""
    sz = 1 if z_min.shape[0] > 1 else 0
    sv = 1 if value.shape[0] > 1 else 0
    for i in range(out.shape[0]):
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        if not (_is_unit(x, y, z) and z >= z_min[i * sz, 0]):
            out[i] = 0.0
        elif cosine:
            out[i] = _max0(z) * value[i * sv, 0]
        else:
            out[i] = value[i * sv, 0]


@kernel(inline="always")
def _is_unit(x, y, z):
    """Whether ``(x, y, z)`` has unit length to 1e-6: the domain test of every direction pdf."""
    # |v|² summed in numpy einsum's order, as radiometry.frames.dot.
    return abs((x * x + z * z) + y * y - 1.0) < 1e-6


@kernel
def cosine_pdf(x, y, z):
    """The scalar form of :func:`square_to_cosine_hemisphere_pdf`: cos θ / π for unit directions, 1/sr."""
    return _max0(z) * _INV_PI if _is_unit(x, y, z) and z >= 0.0 else 0.0


def square_to_uniform_disk_concentric(u: np.ndarray) -> np.ndarray:
    """Shirley-Chiu concentric map of ``u`` ``(..., 2)`` to the unit disk ``(..., 2)``.

    Area preserving and continuous, so stratified points stay stratified.
    """
    lead, (u,) = _square_rows(u)
    out = np.empty((math.prod(lead), 2))
    _concentric_rows(u, out)
    return out.reshape(lead + (2,))


@kernel
def _concentric_rows(u, out):
    """Concentric disk points of ``u`` (M, 2) into ``out`` (M, 2), or onto the hemisphere (M, 3)."""
    for i in range(u.shape[0]):
        if out.shape[1] == 3:
            out[i, 0], out[i, 1], out[i, 2] = cosine_point(u[i, 0], u[i, 1])
        else:
            out[i, 0], out[i, 1] = concentric_point(u[i, 0], u[i, 1])


@kernel
def concentric_point(u0, u1):
    """The scalar form of :func:`square_to_uniform_disk_concentric`: one disk point ``(x, y)``."""
    a = 2.0 * u0 - 1.0
    b = 2.0 * u1 - 1.0
    # Wedges |a| > |b| at angle x = π/4 · b/a; the others at π/2 - x with
    # x = π/4 · a/b, whose cosine and sine are sin x and cos x. Selects,
    # not branches: random points would mispredict half of them.
    first = abs(a) > abs(b)
    r = a if first else b
    num = b if first else a
    s, c = sincos_quarter((np.pi / 4.0) * (num / (r if r != 0.0 else 1.0)))
    return r * (c if first else s), r * (s if first else c)


@kernel
def cosine_point(u0, u1):
    """The scalar form of :func:`square_to_cosine_hemisphere`: one direction ``(x, y, z)``.

    The lift ``z = sqrt(1 - x² - y²)`` of a concentric disk point is
    Malley's method: it turns the uniform disk density into the
    cosine-weighted hemisphere density.
    """
    dx, dy = concentric_point(u0, u1)
    return dx, dy, math.sqrt(_max0(1.0 - dx * dx - dy * dy))


def square_to_uniform_disk_concentric_pdf(p: np.ndarray) -> np.ndarray:
    """Area density 1/π inside the unit disk, 0 outside, at points ``p`` ``(..., 2)`` (finite)."""
    p = as_vectors("p", p, dim=2)
    r2 = p[..., 0] ** 2 + p[..., 1] ** 2
    return np.where(r2 <= 1.0 + 1e-12, _INV_PI, 0.0)


def _sphere_warp(u: np.ndarray, full: bool) -> np.ndarray:
    """Uniform directions ``(..., 3)`` on the sphere (``full``) or the upper hemisphere."""
    lead, (u,) = _square_rows(u)
    out = np.empty((math.prod(lead), 3))
    _sphere_rows(u, full, out)
    return out.reshape(lead + (3,))


@kernel
def _sphere_rows(u, full, out):
    """Archimedes' cylinder map of ``u`` (M, 2) to the sphere or the hemisphere z >= 0: (M, 3)."""
    for i in range(u.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = sphere_point(u[i, 0], u[i, 1], full)


@kernel
def sphere_point(u0, u1, full):
    """One uniform direction ``(x, y, z)`` on the sphere (``full``) or the hemisphere z >= 0.

    The scalar form of :func:`square_to_uniform_sphere` and
    :func:`square_to_uniform_hemisphere`, for kernels that warp per sample.
    """
    if full:
        z = 1.0 - 2.0 * u0
        # sin² θ from 4u(1-u) rather than 1 - z², exact near both poles.
        r2 = 4.0 * u0 * (1.0 - u0)
    else:
        z = u0
        r2 = (1.0 - z) * (1.0 + z)
    r = math.sqrt(_max0(r2))
    c, s = cis_turns(u1)
    return r * c, r * s, z


def square_to_uniform_sphere(u: np.ndarray) -> np.ndarray:
    """Uniform directions on the unit sphere (Archimedes' cylinder map)."""
    return _sphere_warp(u, True)


def square_to_uniform_sphere_pdf(v: np.ndarray) -> np.ndarray:
    """Solid-angle density 1/(4π) on the sphere."""
    return _direction_pdf(v, -np.inf, _INV_4PI)


def square_to_uniform_hemisphere(u: np.ndarray) -> np.ndarray:
    """Uniform directions on the upper hemisphere z >= 0."""
    return _sphere_warp(u, False)


def square_to_uniform_hemisphere_pdf(v: np.ndarray) -> np.ndarray:
    """Solid-angle density 1/(2π) on z >= 0, 0 below."""
    return _direction_pdf(v, 0.0, _INV_2PI)


def square_to_cosine_hemisphere(u: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions on z >= 0 (Malley's method).

    A concentric disk point lifted to the hemisphere has density cos θ / π.
    """
    lead, (u,) = _square_rows(u)
    out = np.empty((math.prod(lead), 3))
    _concentric_rows(u, out)
    return out.reshape(lead + (3,))


def square_to_cosine_hemisphere_pdf(v: np.ndarray) -> np.ndarray:
    """Solid-angle density cos θ / π on z >= 0, 0 below."""
    return _direction_pdf(v, -np.inf, _INV_PI, cosine=True)


def _cos_cutoff(value) -> np.ndarray:
    """The cone's ``cos_cutoff`` in [-1, 1): at 1 the cone is empty and its density infinite."""
    return check_range("cos_cutoff", value, -1.0, 1.0, high_open=True)


def square_to_uniform_cone(u: np.ndarray, cos_cutoff) -> np.ndarray:
    """Uniform directions in the cone about +z with cos of half-angle ``cos_cutoff``.

    Parameters
    ----------
    u : (..., 2) float
    cos_cutoff : float or (...) float in [-1, 1)
    """
    u = _square_points(u)
    cos_cutoff = _cos_cutoff(cos_cutoff)
    one_minus = 1.0 - cos_cutoff
    z = 1.0 - u[..., 0] * one_minus
    # sin² θ = (1 - z)(1 + z) with 1 - z = u (1 - cos_cutoff) computed without cancellation.
    r = np.sqrt(np.maximum(u[..., 0] * one_minus * (1.0 + z), 0.0))
    phi = 2.0 * np.pi * u[..., 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def square_to_uniform_cone_pdf(v: np.ndarray, cos_cutoff) -> np.ndarray:
    """Solid-angle density 1 / (2π (1 − cos_cutoff)) inside the cone, 0 outside."""
    cos_cutoff = _cos_cutoff(cos_cutoff)
    return _direction_pdf(v, cos_cutoff, _INV_2PI / (1.0 - cos_cutoff))


def square_to_uniform_triangle(u: np.ndarray) -> np.ndarray:
    """Uniform barycentric coordinates ``(b1, b2)`` on the triangle b1, b2 >= 0, b1 + b2 <= 1.

    Uses the fold-free map of Heitz (2019), "A Low-Distortion Map Between
    Triangle and Square", which keeps stratification.
    """
    u = _square_points(u)
    u0 = u[..., 0]
    u1 = u[..., 1]
    upper = u1 > u0
    b0 = np.where(upper, u0 / 2.0, u0 - u1 / 2.0)
    b1 = np.where(upper, u1 - u0 / 2.0, u1 / 2.0)
    return np.stack([b0, b1], axis=-1)


def square_to_uniform_triangle_pdf(b: np.ndarray) -> np.ndarray:
    """Area density 2 on the reference triangle of area 1/2, 0 outside, at ``b`` ``(..., 2)`` (finite)."""
    b = as_vectors("b", b, dim=2)
    inside = (b[..., 0] >= 0.0) & (b[..., 1] >= 0.0) & (b[..., 0] + b[..., 1] <= 1.0 + 1e-12)
    return np.where(inside, 2.0, 0.0)


def split_unit(u0: np.ndarray, p_first) -> tuple[np.ndarray, np.ndarray]:
    """Choose between two branches with probability ``p_first`` for the first.

    Returns the boolean choice and ``u0`` rescaled to [0, 1) within the
    chosen branch, so one uniform number both chooses (a BRDF lobe, a light's
    half) and still drives the warp that follows (pbrt's sample remapping).

    Parameters
    ----------
    u0 : (...) array_like of float in [0, 1]
    p_first : (...) array_like of float in [0, 1]
        Broadcast against ``u0``. A probability outside [0, 1] is an error,
        not clipped: it would choose with the wrong odds while every weight
        still divided by the stated ones.

    Returns
    -------
    first : (...) bool
    remapped : (...) float in [0, 1)
    """
    lead, (u0, p_first) = as_rows(
        check_unit("u0", u0)[..., None], check_range("p_first", p_first, 0.0, 1.0)[..., None]
    )
    m = math.prod(lead)
    first = np.empty(m, dtype=np.bool_)
    remapped = np.empty(m)
    _split_rows(u0, p_first, first, remapped)
    if not lead:
        return first[0], remapped[0]
    return first.reshape(lead), remapped.reshape(lead)


_BELOW_ONE = np.nextafter(1.0, 0.0)


@kernel
def _split_rows(u0, p_first, first, remapped):
    """The kernel of :func:`split_unit`; ``u0``, ``p_first`` are (M, 1) or (1, 1), outputs (M,)."""
    su = 1 if u0.shape[0] > 1 else 0
    sp = 1 if p_first.shape[0] > 1 else 0
    for i in range(first.shape[0]):
        first[i], remapped[i] = split_point(u0[i * su, 0], p_first[i * sp, 0])


@kernel
def split_point(u, p):
    """The scalar form of :func:`split_unit`: ``(u < p, u rescaled within its branch)``."""
    first = u < p
    # A subnormal p overflows u / p; the clamp below bounds it anyway.
    r = u / p if first else (u - p) / (1.0 - p)
    if r != r:
        r = 0.0
    if r < 0.0:
        r = 0.0
    if r > _BELOW_ONE:
        r = _BELOW_ONE
    return first, r