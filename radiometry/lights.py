"""Lights: discrete (delta) lights and the classic ambient term.

Every light is a small frozen dataclass validated in ``__post_init__``
and derives from :class:`Light`, whose class attribute ``is_delta`` tells
an estimator how the light can be integrated:

- delta lights (:class:`PointLight`, :class:`DirectionalLight`) illuminate
  a point from exactly one direction; they derive from :class:`DeltaLight`
  and answer :meth:`DeltaLight.incident`. They cannot be hit by sampling
  directions, only evaluated.
- :class:`AmbientLight` is the constant term ``I_a`` of the classic
  illumination model; it has no direction and no ``incident``.
- hemispherical lights (dome, sky/ground, environment map) have
  ``is_delta = False`` and are integrated over the hemisphere.

Colours (intensity, irradiance) are a float or a read-only float64
array of shape ``(3,)`` (RGB), non-negative and finite.

Light dataclasses compare by identity (``eq=False``): their array fields
have no single truth value, so field-wise ``==`` would be ill-defined.

References
----------
.. [PBR] M. Pharr, W. Jakob, G. Humphreys, *Physically Based Rendering*,
   4th ed., MIT Press, 2023, ch. 12 (Light Sources).
.. [FvD] J. D. Foley, A. van Dam, S. K. Feiner, J. F. Hughes, *Computer
   Graphics: Principles and Practice*, 2nd ed., Addison-Wesley, 1990, §16.1.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np

from .distributions import Distribution2D, invert_2d
from .frames import Frame, _dot3, _world3
from .io import load_image
from .jit import kernel
from .trig import cis_turns
from .validation import as_array, as_color, as_directions, as_rows, as_vectors, check_range, describe
from .warps import _max0, sphere_point, split_point

__all__ = [
    "Incident",
    "Attenuation",
    "InverseSquare",
    "Heuristic",
    "Light",
    "DeltaLight",
    "PointLight",
    "DirectionalLight",
    "AmbientLight",
    "luminance",
    "HemisphericalLight",
    "DomeLight",
    "SkyLight",
    "EnvMapLight",
    "PEAKED_RATIO",
    "SMOOTH_RATIO",
]

# Closer than this, d² is subnormal or zero and 1/d² overflows, so such a
# point is treated as lying on the light (about 1.5e-154 world units).
_ON_LIGHT = float(np.sqrt(np.finfo(np.float64).tiny))


class Incident(NamedTuple):
    """Light arriving at a batch of points from one delta light.

    Attributes
    ----------
    wi : (..., 3) float
        Unit world-space direction from each point toward the light.
    distance : (...) float
        Distance to the light in world units; ``np.inf`` for a directional
        light.
    irradiance : (...) or (..., 3) float
        Irradiance on a surface perpendicular to ``wi``, in W/m² (or the
        scene's radiometric unit). Multiply by ``max(0, n·wi)`` for the
        irradiance on a surface with normal ``n``.
    """

    wi: np.ndarray
    distance: np.ndarray
    irradiance: np.ndarray


def _frozen_vector3(name: str, value, *, unit: bool = False) -> np.ndarray:
    """A read-only finite float64 array of shape exactly ``(3,)``."""
    arr = as_array(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
    arr = as_directions(name, arr) if unit else arr.copy()
    arr.flags.writeable = False
    return arr


def _frozen_color(name: str, value):
    color = as_color(name, value)
    if isinstance(color, np.ndarray):
        color.flags.writeable = False
    return color


def _scale(factor: np.ndarray, color) -> np.ndarray:
    """``factor (...)`` times a scalar or RGB colour: ``(...)`` or ``(..., 3)``."""
    return factor * color if np.ndim(color) == 0 else factor[..., None] * color


# --------------------------------------------------------------------------
# Attenuation


class Attenuation(abc.ABC):
    """Distance attenuation ``f_att(d)`` of a point light's intensity."""

    @abc.abstractmethod
    def __call__(self, distance) -> np.ndarray:
        """Attenuation factor at ``distance``.

        Parameters
        ----------
        distance : array_like of float
            Distance d from the light, >= 0, world units.

        Returns
        -------
        ndarray of float64, shape of ``distance`` (a float64 scalar for scalar
        input); ``inf`` where the factor is unbounded (d = 0).
        """


@dataclass(frozen=True)
class InverseSquare(Attenuation):
    """Physical attenuation of an isotropic point source, ``f_att = 1 / d²``.

    Irradiance on a perpendicular surface is then ``I / d²`` (intensity in
    W/sr, d in m gives W/m²). Infinite at d = 0.

    References
    ----------
    Inverse-square law: [PBR] §4.1 and §12.2 (point lights).
    """

    def __call__(self, distance) -> np.ndarray:
        d = check_range("distance", distance, 0.0, np.inf, high_open=True)
        with np.errstate(divide="ignore", over="ignore"):
            return (1.0 / (d * d))[()]


@dataclass(frozen=True)
class Heuristic(Attenuation):
    """Classic attenuation ``f_att = 1 / (a + b d + c d²)``.

    The constant and linear terms soften the inverse square law, a
    heuristic for lights that are not points and for scenes lit without
    global illumination. ``Heuristic(0, 0, 1)`` equals :class:`InverseSquare`.
    Unlike Foley et al., who take ``min(f_att, 1)``, no clamp is applied,
    so that this family contains the physical law (as in the OpenGL
    fixed-function pipeline).

    Parameters
    ----------
    a, b, c : float
        Constant, linear (per world unit) and quadratic (per world unit²)
        coefficients, each >= 0 and not all zero; the default (0, 0, 1) is
        the inverse square law.

    References
    ----------
    [FvD] §16.1 (light-source attenuation); M. Segal, K. Akeley, *The
    OpenGL Graphics System: A Specification*, version 2.1, 2006, §2.14.1.
    """

    a: float = 0.0
    b: float = 0.0
    c: float = 1.0

    def __post_init__(self):
        for name in ("a", "b", "c"):
            value = check_range(name, getattr(self, name), 0.0, np.inf, high_open=True)
            if value.ndim:
                raise ValueError(f"{name} must be a scalar, got {describe(value)}")
            object.__setattr__(self, name, float(value))
        if self.a == self.b == self.c == 0.0:
            raise ValueError(
                "a, b, c must not all be zero (the attenuation would be infinite "
                "at every distance), got a=0, b=0, c=0"
            )

    def __call__(self, distance) -> np.ndarray:
        d = check_range("distance", distance, 0.0, np.inf, high_open=True)
        with np.errstate(divide="ignore", over="ignore"):
            return (1.0 / (self.a + d * (self.b + self.c * d)))[()]


# --------------------------------------------------------------------------
# Lights


class Light(abc.ABC):
    """Base of every light. ``is_delta`` says how it can be integrated."""

    is_delta: ClassVar[bool]


class DeltaLight(Light):
    """A light that reaches each point from a single direction."""

    is_delta: ClassVar[bool] = True

    @abc.abstractmethod
    def incident(self, points) -> Incident:
        """Direction, distance and irradiance of the light at ``points``.

        Parameters
        ----------
        points : (..., 3) array_like of float
            Receiving points in world coordinates.

        Returns
        -------
        Incident
            ``wi`` (..., 3), ``distance`` (...), ``irradiance`` (...) or
            (..., 3) for an RGB light.
        """

    @abc.abstractmethod
    def peak_irradiance(self, distance: float) -> float:
        """The largest channel of the irradiance on a surface facing the light at ``distance``.

        Parameters
        ----------
        distance : float
            World units, > 0 (ignored by a directional light).

        Returns
        -------
        float
            W/m²; ``inf`` where the attenuation is unbounded.
        """


@dataclass(frozen=True, eq=False)
class PointLight(DeltaLight):
    """Isotropic point light.

    Parameters
    ----------
    position : (3,) array_like of float
        World-space position.
    intensity : float or (3,) array_like of float
        Radiant intensity I in W/sr (grey or RGB), >= 0.
    attenuation : Attenuation
        Distance falloff ``f_att``; the physical :class:`InverseSquare` by
        default.

    References
    ----------
    [PBR] §12.2 (point lights).
    """

    position: np.ndarray
    intensity: float | np.ndarray = 1.0
    attenuation: Attenuation = field(default_factory=InverseSquare)

    def __post_init__(self):
        object.__setattr__(self, "position", _frozen_vector3("position", self.position))
        object.__setattr__(self, "intensity", _frozen_color("intensity", self.intensity))
        if not isinstance(self.attenuation, Attenuation):
            raise ValueError(
                "attenuation must be an Attenuation (InverseSquare() or "
                f"Heuristic(a, b, c)), got {self.attenuation!r}"
            )

    def incident(self, points) -> Incident:
        """Direction toward the light, distance and ``I f_att(d)``.

        A point on the light (d below about 1.5e-154, where 1/d² overflows)
        has no defined direction to it: there ``wi`` is the arbitrary unit
        vector +z and the irradiance is 0, so no inf or NaN reaches the image.

        Parameters
        ----------
        points : (..., 3) array_like of float
            Receiving points in world coordinates.

        Returns
        -------
        Incident
            ``wi`` (..., 3) unit; ``distance`` (...) >= 0 in world units;
            ``irradiance`` ``I f_att(d)`` of shape (...) or (..., 3).
        """
        p = as_vectors("points", points)
        wi, d = _toward(self.position, np.ascontiguousarray(p.reshape(-1, 3)))
        wi, d = wi.reshape(p.shape), d.reshape(p.shape[:-1])
        on_light = d <= _ON_LIGHT
        factor = np.where(on_light, 0.0, self.attenuation(np.where(on_light, 1.0, d)))
        return Incident(wi, d, _scale(factor, self.intensity))

    def peak_irradiance(self, distance: float) -> float:
        """``max(I) f_att(distance)``, W/m² (0 for a black light, whatever the attenuation)."""
        peak = float(np.max(self.intensity))
        return 0.0 if peak == 0.0 else peak * float(self.attenuation(distance))


@kernel
def _toward(position, p):
    """Unit directions (N, 3) from points ``p`` (N, 3) to ``position`` and the distances (N,).

    Within ``_ON_LIGHT`` of the light the direction is the arbitrary +z.
    """
    n = p.shape[0]
    wi = np.empty((n, 3))
    d = np.empty(n)
    for i in range(n):
        x, y, z = position[0] - p[i, 0], position[1] - p[i, 1], position[2] - p[i, 2]
        d[i] = math.sqrt(_dot3(x, y, z, x, y, z))
        if d[i] <= _ON_LIGHT:
            wi[i, 0], wi[i, 1], wi[i, 2] = 0.0, 0.0, 1.0
        else:
            wi[i, 0], wi[i, 1], wi[i, 2] = x / d[i], y / d[i], z / d[i]
    return wi, d


@dataclass(frozen=True, eq=False)
class DirectionalLight(DeltaLight):
    """Light from infinitely far away along one direction (the sun).

    Parameters
    ----------
    direction : (3,) array_like of float
        Direction **toward the light** (from the surface to the source), in
        world coordinates; any non-zero length, stored normalized. It is
        the ``wi`` of :meth:`incident`; the light travels along
        ``-direction``.
    irradiance : float or (3,) array_like of float
        Irradiance E in W/m² on a surface perpendicular to ``direction``
        (grey or RGB), >= 0. It does not fall off with distance.

    References
    ----------
    [PBR] §12.3 (distant lights).
    """

    direction: np.ndarray
    irradiance: float | np.ndarray = 1.0

    def __post_init__(self):
        object.__setattr__(
            self, "direction", _frozen_vector3("direction", self.direction, unit=True)
        )
        object.__setattr__(self, "irradiance", _frozen_color("irradiance", self.irradiance))

    def incident(self, points) -> Incident:
        """``direction``, infinite distance and ``E`` at every point.

        Parameters
        ----------
        points : (..., 3) array_like of float
            Receiving points in world coordinates (only their shape matters).

        Returns
        -------
        Incident
            ``wi`` (..., 3), ``distance`` (...) all ``inf``, ``irradiance``
            (...) or (..., 3).
        """
        p = as_vectors("points", points)
        lead = p.shape[:-1]
        wi = np.broadcast_to(self.direction, p.shape).copy()
        return Incident(wi, np.full(lead, np.inf), _scale(np.ones(lead), self.irradiance))

    def peak_irradiance(self, distance: float) -> float:
        """``max(E)``, W/m², at any distance."""
        return float(np.max(self.irradiance))


@dataclass(frozen=True, eq=False)
class AmbientLight(Light):
    """The ambient term ``I_a`` of the classic illumination model.

    Stands for light scattered by the whole scene, reaching every point
    equally from every direction; a material's ``k_a`` multiplies it.
    It is not a delta light (``is_delta = False``) and has no
    ``incident``: it has no direction. A physically based estimator
    should model it as a uniform dome among the hemispherical lights.

    Parameters
    ----------
    intensity : float or (3,) array_like of float
        Ambient intensity ``I_a`` (grey or RGB), >= 0.

    References
    ----------
    [FvD] §16.1 (ambient light).
    """

    is_delta: ClassVar[bool] = False

    intensity: float | np.ndarray = 1.0

    def __post_init__(self):
        object.__setattr__(self, "intensity", _frozen_color("intensity", self.intensity))


# --------------------------------------------------------------------------
# Hemispherical lights
#
# Distant lights that surround the scene: radiance depends on direction only.
# Each answers eval (radiance from a direction), pdf (the solid-angle density
# of its own sampler) and sample, and states in three flags what estimators
# may assume about it (see estimators.plan).
#
# Each operation is one compiled pass over the batch (radiometry.jit). The
# direction -> region lookup (a half about up, a texel) is one scalar kernel
# shared by the lookup and the sampling kernels, so a sampled direction gets
# bit for bit the radiance and density eval and pdf give it.
#
# References: [PBR] §12.5 (infinite area lights: uniform and image),
# §12.6 (light sampling); Veach (1997) §9 (multiple importance sampling).

# Rec. ITU-R BT.709 luminance weights of linear RGB (sRGB primaries).
_LUMA = np.array([0.2126, 0.7152, 0.0722])

# An environment map whose peak luminance exceeds its solid-angle mean by more
# than PEAKED_RATIO is "peaked" (a sun, a window): cosine or BRDF sampling alone
# then misses most of the energy. At or below SMOOTH_RATIO it is "smooth": the
# variance of a cosine-sampled Lambert estimate is bounded by that ratio.
PEAKED_RATIO = 16.0
SMOOTH_RATIO = 4.0


def luminance(color) -> np.ndarray:
    """Luminance Y of linear RGB ``(..., 3)`` (Rec. 709 weights); a grey value is its own Y.

    Parameters
    ----------
    color : float or (..., 3) array_like
        Linear radiance, grey or RGB.

    Returns
    -------
    float64 scalar or ``(...)`` array.

    References
    ----------
    ITU-R Recommendation BT.709-6 (2015), item 3.2 (derivation of luminance).
    """
    c = np.asarray(color, dtype=np.float64)
    return c if c.ndim == 0 else c @ _LUMA


def _up_frame(up: np.ndarray) -> Frame:
    """A frame with normal ``up`` whose s axis is world +x projected off ``up``.

    Where ``up`` is (nearly) parallel to +x, :meth:`Frame.from_normal_tangent`
    falls back to the branch-free basis of ``coordinate_system``.
    """
    return Frame.from_normal_tangent(up, np.array([1.0, 0.0, 0.0]))


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


def _basis(frame: Frame) -> np.ndarray:
    """The rows ``s, t, n`` of a single frame as a read-only (3, 3) array for the kernels."""
    return _frozen(np.stack([frame.s, frame.t, frame.n]))


def _directions(dirs) -> tuple[np.ndarray, tuple]:
    """World directions ``(..., 3)`` as kernel rows ``(M, 3)`` and their leading shape."""
    dirs = np.asarray(dirs, dtype=np.float64)
    if dirs.ndim == 0 or dirs.shape[-1] != 3:
        raise ValueError(f"dirs must have shape (..., 3), got shape {dirs.shape}")
    lead, (rows,) = as_rows(dirs, dims=3)
    return rows, lead


def _unit_pairs(u) -> np.ndarray:
    """Points ``u (N, 2)`` (extra columns ignored) as kernel rows ``(N, 2)``."""
    u = np.asarray(u, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] < 2:
        raise IndexError(f"u must have shape (N, 2), got shape {u.shape}")
    return as_rows(u[:, :2], dims=2)[1][0]


_TWO_PI = 2.0 * np.pi
_INV_TWO_PI = 0.5 / np.pi


@kernel(inline="always")
def _store(L, pdf, i, colour, density):
    """Row ``i`` of a lookup's radiance ``L`` (N, C) and density ``pdf`` (N,)."""
    for c in range(L.shape[1]):
        L[i, c] = colour[c]
    pdf[i] = density


@kernel
def _half(up, x, y, z):
    """1 where world direction ``(x, y, z)`` has ω·up >= 0 (the horizon included), else 0."""
    return 1 if x * up[0] + y * up[1] + z * up[2] >= 0.0 else 0


@kernel
def _two_sided_lookup(dirs, up, radiance, density):
    """Radiance ``(N, C)`` and density ``(N,)`` of a light constant on each half about ``up``.

    Parameters
    ----------
    dirs : (N, 3) float64
        World directions.
    up : (3,) float64
        Unit zenith.
    radiance : (2, C) float64
        Radiance below (row 0) and above (row 1, ω·up >= 0) the horizon;
        C = 1 (grey) or 3 (RGB).
    density : (2,) float64
        Solid-angle density (1/sr) below and above.

    Raises
    ------
    ValueError
        For a NaN direction, which lies on neither side of the horizon (as
        the environment map's lookup, :func:`_texel_of`).
    """
    n = dirs.shape[0]
    n_c = radiance.shape[1]
    L = np.empty((n, n_c))
    pdf = np.empty(n)
    for i in range(n):
        x, y, z = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        if x != x or y != y or z != z:
            raise ValueError("dirs has a NaN direction, which lies on neither side of the horizon")
        k = _half(up, x, y, z)
        _store(L, pdf, i, radiance[k], density[k])
    return L, pdf


# How a two-sided light draws directions (_Halves.warp).
_SPHERE = 0       # uniform on the sphere, in world coordinates
_HEMISPHERE = 1   # uniform on the upper hemisphere
_SPLIT = 2        # a half chosen with probability p_upper, then uniform in it


@kernel
def _two_sided_sample(u, warp, p_upper, basis, up, radiance, density):
    """Directions ``(N, 3)``, radiance ``(N, C)`` and density ``(N,)`` of a two-sided light.

    Parameters
    ----------
    u : (N, 2) float64 in [0, 1)
    warp : int
        ``_SPHERE``, ``_HEMISPHERE`` or ``_SPLIT``.
    p_upper : float
        Probability of the upper half (``_SPLIT``).
    basis : (3, 3) float64
        Rows ``s, t, n`` of the frame about ``up`` the hemisphere is built in.
    up, radiance, density
        As for :func:`_two_sided_lookup`, which gives the radiance and density
        at the drawn direction.

    References
    ----------
    The per-sample forms of :mod:`radiometry.warps` (``sphere_point``,
    ``split_point``): Archimedes' cylinder map; pbrt-v4's remapped
    ``SampleDiscrete``.
    """
    n = u.shape[0]
    n_c = radiance.shape[1]
    wi = np.empty((n, 3))
    L = np.empty((n, n_c))
    pdf = np.empty(n)
    for i in range(n):
        if warp == _SPHERE:
            x, y, z = sphere_point(u[i, 0], u[i, 1], True)
        else:
            upper, u0 = True, u[i, 0]
            if warp == _SPLIT:
                upper, u0 = split_point(u0, p_upper)
            lx, ly, lz = sphere_point(u0, u[i, 1], False)
            if not upper:
                lz = -lz
            x, y, z = _world3(lx, ly, lz, basis[0], basis[1], basis[2])
        wi[i, 0], wi[i, 1], wi[i, 2] = x, y, z
        k = _half(up, x, y, z)
        _store(L, pdf, i, radiance[k], density[k])
    return wi, L, pdf


@kernel
def _mod_2pi(a):
    """``np.mod(a, 2π)`` bit for bit, in [0, 2π] (2π itself when a tiny negative ``a`` rounds up).

    ``np.mod`` and Python's ``%`` take the exact ``fmod`` and add 2π to a
    negative remainder. On (−2π, 4π), where the angles here lie, that remainder
    is ``a``, ``a − 2π`` (exact by Sterbenz's lemma) or ``a + 2π``, so one
    addition replaces the slower ``fmod``; ``+ 0.0`` turns −0 into the +0 of ``%``.
    """
    if a < 0.0:
        if a > -_TWO_PI:
            return a + _TWO_PI
    elif a < _TWO_PI:
        return a + 0.0
    elif a < 2.0 * _TWO_PI:
        return a - _TWO_PI
    return a % _TWO_PI


@kernel
def _texel_of(basis, rot, h, w, x, y, z):
    """(row, column) of the texel of an H × W map that world direction ``(x, y, z)`` falls in.

    With ``(x', y', z')`` the direction in the map's frame (``basis`` rows
    ``s, t, up``), θ = atan2(sqrt(x'² + y'²), z') and φ = atan2(y', x') − rot
    (``rot`` in radians) reduced to [0, 2π]; each bin is found by truncation,
    the last row and column closed (θ = π, and φ = 2π by rounding).

    Raises
    ------
    ValueError
        For a NaN direction, which has no texel.
    """
    # As Frame.to_local, whose sums start at +0.0: a pole gets
    # φ = atan2(+0, +0) = 0, never atan2(±0, −0) = ±π.
    lx = _dot3(x, y, z, basis[0, 0], basis[0, 1], basis[0, 2])
    ly = _dot3(x, y, z, basis[1, 0], basis[1, 1], basis[1, 2])
    lz = _dot3(x, y, z, basis[2, 0], basis[2, 1], basis[2, 2])
    # atan2 stays accurate at both poles, where arccos(z) loses half of the digits.
    theta = math.atan2(math.sqrt(lx * lx + ly * ly), lz)
    phi = _mod_2pi(_mod_2pi(math.atan2(ly, lx)) - rot)
    fr = theta * (h / math.pi)
    fc = phi * (w / _TWO_PI)
    if not (fr >= 0.0 and fc >= 0.0):
        raise ValueError("dirs has a NaN direction, which falls in no texel")
    return min(int(fr), h - 1), min(int(fc), w - 1)


@kernel
def _envmap_lookup(dirs, basis, rot, image, density):
    """Radiance ``(N, 3)`` and density ``(N,)`` of an environment map at world directions.

    Parameters
    ----------
    dirs : (N, 3) float64
    basis : (3, 3) float64
        Rows ``s, t, up`` of the map's frame.
    rot : float
        The map's rotation about ``up``, radians.
    image : (H, W, 3) float64
        Radiance per texel.
    density : (H, W) float64
        Solid-angle density per texel, 1/sr.
    """
    n = dirs.shape[0]
    h, w = density.shape
    L = np.empty((n, 3))
    pdf = np.empty(n)
    for i in range(n):
        row, col = _texel_of(basis, rot, h, w, dirs[i, 0], dirs[i, 1], dirs[i, 2])
        _store(L, pdf, i, image[row, col], density[row, col])
    return L, pdf


@kernel
def _envmap_sample(u, basis, rot, marginal_cdf, cond_cdf, cos_edges, image, density):
    """Directions ``(N, 3)``, radiance ``(N, 3)`` and density ``(N,)`` drawn from an environment map.

    A texel is chosen by inverting the table's CDFs (:func:`invert_2d`), the
    direction is uniform in solid angle inside it (φ uniform, cos θ uniform
    between the row's edges ``cos_edges (H + 1,)``), and the radiance and
    density are looked up at that direction (:func:`_texel_of`). Other
    parameters as for :func:`_envmap_lookup`.
    """
    n = u.shape[0]
    h, w = density.shape
    wi = np.empty((n, 3))
    L = np.empty((n, 3))
    pdf = np.empty(n)
    for i in range(n):
        x, y, row, _ = invert_2d(marginal_cdf, cond_cdf, u[i, 0], u[i, 1])
        # Position inside the row, uniform in cos θ: uniform in solid angle within the texel.
        frac = y * h - row
        if frac < 0.0:
            frac = 0.0
        elif frac > 1.0:
            frac = 1.0
        c0, c1 = cos_edges[row], cos_edges[row + 1]
        cos_t = c0 + frac * (c1 - c0)
        s2 = (1.0 - cos_t) * (1.0 + cos_t)
        sin_t = math.sqrt(_max0(s2))
        cos_phi, sin_phi = cis_turns(x + rot * _INV_TWO_PI)
        lx, ly, lz = sin_t * cos_phi, sin_t * sin_phi, cos_t
        wx, wy, wz = _world3(lx, ly, lz, basis[0], basis[1], basis[2])
        wi[i, 0], wi[i, 1], wi[i, 2] = wx, wy, wz
        row, col = _texel_of(basis, rot, h, w, wx, wy, wz)
        _store(L, pdf, i, image[row, col], density[row, col])
    return wi, L, pdf


class HemisphericalLight(Light):
    """A distant light whose radiance depends on direction only.

    Methods take world-space unit directions and are the estimators' inner
    loop: they do not validate their arguments (the constructors and the
    scene loader do). Each is one compiled pass over the batch;
    :meth:`eval_pdf` gives the radiance and the density at the same
    directions from a single lookup.

    Attributes
    ----------
    is_uniform : bool
        True only for radiance constant over the whole sphere, the case where
        a Lambert surface that nothing occludes reflects exactly ``kd L``.
    is_smooth : bool
        Radiance varies slowly with direction: cosine or BRDF sampling has
        bounded variance.
    is_peaked : bool
        Radiance is concentrated in a small solid angle (a sun): light
        sampling (or MIS) is needed.
    """

    is_delta: ClassVar[bool] = False
    is_uniform: ClassVar[bool] = False
    is_smooth: ClassVar[bool] = False
    is_peaked: ClassVar[bool] = False

    def eval(self, dirs: np.ndarray) -> np.ndarray:
        """Radiance arriving from world directions ``dirs`` (N, 3): (N,) grey or (N, 3) RGB."""
        return self.eval_pdf(dirs)[0]

    def pdf(self, dirs: np.ndarray) -> np.ndarray:
        """Solid-angle density (1/sr) of :meth:`sample` at world directions ``dirs`` (N, 3): (N,)."""
        return self.eval_pdf(dirs)[1]

    @property
    @abc.abstractmethod
    def peak_radiance(self) -> float:
        """The largest radiance of any channel in any direction, W/(m² sr)."""

    @property
    @abc.abstractmethod
    def power(self) -> float:
        """∫ Y(L(ω)) dω over the sphere (luminance-weighted radiance times sr, W/m²).

        What a mixture of lights weights each one's sampler by
        (:class:`radiometry.estimators.HemisphereSum`).
        """

    @abc.abstractmethod
    def eval_pdf(self, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`eval` and :meth:`pdf` at world directions ``dirs`` (N, 3), from one lookup.

        Returns
        -------
        L : (N,) or (N, 3) float
            Radiance, as :meth:`eval`.
        pdf : (N,) float
            Solid-angle density, 1/sr, as :meth:`pdf`.
        """

    def sample(self, points: np.ndarray, u: np.ndarray):
        """Directions toward the light drawn with density :meth:`pdf`.

        Parameters
        ----------
        points : (N, 3) float
            Receiving points, world units. A distant light does not depend on
            them; they are part of the signature every light shares.
        u : (N, 2) float in [0, 1)
            Random points driving the warp.

        Returns
        -------
        wi : (N, 3) float
            Unit world directions from the points toward the light.
        L : (N,) or (N, 3) float
            Radiance along ``wi`` (:meth:`eval`).
        pdf : (N,) float
            Solid-angle density (:meth:`pdf`), 1/sr.

        Notes
        -----
        ``L`` and ``pdf`` are evaluated at the returned direction, not carried
        from the warp, so a direction that rounding moves across a boundary
        (the horizon, a texel edge) gets the value and density every other
        caller of :meth:`eval` and :meth:`pdf` sees.
        """
        return self._sample(_unit_pairs(u))

    @abc.abstractmethod
    def _sample(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(wi, L, pdf)`` of :meth:`sample` for kernel rows ``u`` (N, 2)."""


class _Halves(NamedTuple):
    """What the two-sided kernels need to know about a dome or sky/ground light.

    Attributes
    ----------
    up : (3,) float64
        Unit zenith; ω·up >= 0 is the upper half.
    basis : (3, 3) float64
        Rows ``s, t, n`` of the frame about ``up`` the hemisphere is drawn in.
    warp : int
        ``_SPHERE``, ``_HEMISPHERE`` or ``_SPLIT``.
    p_upper : float
        Probability that ``_SPLIT`` draws from the upper half.
    radiance : (2, C) float64
        Radiance below (row 0) and above (row 1) the horizon; C = 1 for a
        grey light, 3 for RGB.
    density : (2,) float64
        Solid-angle density below and above, 1/sr.
    colour_shape : tuple
        ``()`` (grey) or ``(3,)``: the trailing shape of ``eval``.
    """

    up: np.ndarray
    basis: np.ndarray
    warp: int
    p_upper: float
    radiance: np.ndarray
    density: np.ndarray
    colour_shape: tuple


def _make_halves(up, warp, p_upper, upper, lower, pdf_upper, pdf_lower) -> _Halves:
    """A :class:`_Halves` from radiances that are floats or (3,) (grey when both are floats)."""
    grey = np.ndim(upper) == 0 and np.ndim(lower) == 0
    width = 1 if grey else 3
    radiance = np.stack([np.broadcast_to(lower, (width,)), np.broadcast_to(upper, (width,))]).astype(np.float64)
    return _Halves(up, _basis(_up_frame(up)), warp, float(p_upper), _frozen(radiance),
                   _frozen(np.array([pdf_lower, pdf_upper], dtype=np.float64)), () if grey else (3,))


class _TwoSided(HemisphericalLight):
    """A light constant on each half of the sphere about ``up`` (dome, sky/ground).

    Subclasses set ``_halves`` in ``__post_init__``.
    """

    _halves: _Halves

    @property
    def peak_radiance(self) -> float:
        """The larger of the two halves' radiances, largest channel."""
        return float(self._halves.radiance.max())

    @property
    def power(self) -> float:
        """2π (Y(below) + Y(above)): each half is 2π sr."""
        return 2.0 * np.pi * sum(float(r[0]) if len(r) == 1 else float(luminance(r)) for r in self._halves.radiance)

    def eval_pdf(self, dirs):
        """Radiance and density of the half each direction lies in (the horizon counts as above).

        Raises
        ------
        ValueError
            For a NaN direction (raised by the kernel).
        """
        d, lead = _directions(dirs)
        h = self._halves
        L, pdf = _two_sided_lookup(d, h.up, h.radiance, h.density)
        return L.reshape(lead + h.colour_shape), pdf.reshape(lead)

    def _sample(self, u):
        h = self._halves
        wi, L, pdf = _two_sided_sample(u, h.warp, h.p_upper, h.basis, h.up, h.radiance, h.density)
        return wi, L.reshape((len(u),) + h.colour_shape), pdf


@dataclass(frozen=True, eq=False)
class DomeLight(_TwoSided):
    """Constant radiance over the whole sphere or over the hemisphere about ``up``.

    Parameters
    ----------
    radiance : float or (3,) array_like of float
        Radiance L in W/(m² sr) (grey or RGB), >= 0.
    up : (3,) array_like of float
        The zenith; any non-zero length, stored normalized.
    upper_only : bool
        If true, light arrives only from directions ω with ω·up >= 0 and the
        dome samples that hemisphere uniformly (pdf 1/(2π) there, 0 below);
        otherwise the whole sphere (pdf 1/(4π)).

    Notes
    -----
    The irradiance on an unoccluded surface whose normal makes angle β with
    ``up`` is π L for the full dome and π L (1 + cos β) / 2 for the upper
    hemisphere alone (the sky-view factor of a tilted plane).

    References
    ----------
    [PBR] §12.5.1 (uniform infinite lights).
    """

    is_smooth: ClassVar[bool] = True

    radiance: float | np.ndarray = 1.0
    up: np.ndarray = (0.0, 0.0, 1.0)
    upper_only: bool = False
    _halves: _Halves = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "radiance", _frozen_color("radiance", self.radiance))
        object.__setattr__(self, "up", _frozen_vector3("up", self.up, unit=True))
        if not isinstance(self.upper_only, (bool, np.bool_)):
            raise ValueError(f"upper_only must be true or false, got {self.upper_only!r}")
        object.__setattr__(self, "upper_only", bool(self.upper_only))
        if self.upper_only:
            halves = _make_halves(self.up, _HEMISPHERE, 1.0, self.radiance, 0.0 * self.radiance, 0.5 / np.pi, 0.0)
        else:
            # The same radiance and density on both halves, drawn on the whole sphere.
            halves = _make_halves(self.up, _SPHERE, 1.0, self.radiance, self.radiance, 0.25 / np.pi, 0.25 / np.pi)
        object.__setattr__(self, "_halves", halves)

    @property
    def is_uniform(self) -> bool:
        """True for the full-sphere dome, where ``L_o = albedo · L`` is exact."""
        return not self.upper_only


@dataclass(frozen=True, eq=False)
class SkyLight(_TwoSided):
    """Radiance ``sky`` from above the horizon about ``up``, ``ground`` from below.

    The horizon itself (ω·up = 0, a set of measure zero) belongs to the sky.

    Sampling picks the sky hemisphere with probability
    ``p = Y(sky) / (Y(sky) + Y(ground))`` (Y: luminance, :func:`luminance`),
    else the ground, and a uniform direction in the chosen hemisphere, so the
    density is ``p / (2π)`` above and ``(1 − p) / (2π)`` below: proportional to
    the luminance, and a black half is never sampled. A light black on both
    sides samples both halves with p = 1/2.

    Parameters
    ----------
    sky, ground : float or (3,) array_like of float
        Radiances in W/(m² sr) (grey or RGB), >= 0.
    up : (3,) array_like of float
        The zenith, stored normalized.

    Notes
    -----
    An unoccluded surface tilted by β from ``up`` receives
    E = π [sky (1 + cos β) + ground (1 − cos β)] / 2.

    References
    ----------
    [PBR] §12.5 (infinite lights); one uniform number both chooses the half
    and drives the warp, as pbrt-v4's ``SampleDiscrete`` returns it remapped.
    """

    is_smooth: ClassVar[bool] = True

    sky: float | np.ndarray = 1.0
    ground: float | np.ndarray = 0.0
    up: np.ndarray = (0.0, 0.0, 1.0)
    _p_sky: float = field(init=False, repr=False)
    _halves: _Halves = field(init=False, repr=False)

    def __post_init__(self):
        sky = _frozen_color("sky", self.sky)
        ground = _frozen_color("ground", self.ground)
        object.__setattr__(self, "sky", sky)
        object.__setattr__(self, "ground", ground)
        object.__setattr__(self, "up", _frozen_vector3("up", self.up, unit=True))
        y_sky, y_ground = float(luminance(sky)), float(luminance(ground))
        total = y_sky + y_ground
        p = y_sky / total if total > 0 else 0.5
        object.__setattr__(self, "_p_sky", p)
        halves = _make_halves(self.up, _SPLIT, p, sky, ground, p * (0.5 / np.pi), (1.0 - p) * (0.5 / np.pi))
        object.__setattr__(self, "_halves", halves)

    @property
    def is_uniform(self) -> bool:
        """True when sky and ground are the same radiance (a uniform full dome)."""
        return bool(np.array_equal(np.broadcast_to(self.sky, (3,)), np.broadcast_to(self.ground, (3,))))

    @property
    def sky_probability(self) -> float:
        """Probability that :meth:`sample` draws from the sky hemisphere."""
        return self._p_sky


@dataclass(frozen=True, eq=False)
class EnvMapLight(HemisphericalLight):
    """Radiance from a latitude-longitude image surrounding the scene.

    Convention. With the frame ``(s, t, up)`` (``s``: world +x projected off
    ``up``; ``t = up × s``), a direction ω has polar angle θ ∈ [0, π] from
    ``up`` and azimuth φ ∈ [0, 2π) counterclockwise about ``up`` from
    ``s`` rotated by ``rotation``:

        ω = cos θ up + sin θ (cos(φ + rot) s + sin(φ + rot) t).

    Texel (row k, column j) of an H × W image covers
    θ ∈ [kπ/H, (k+1)π/H) and φ ∈ [2πj/W, 2π(j+1)/W): row 0 is the zenith
    (θ = 0), the middle row boundary the horizon when H is even, column 0
    starts at φ = 0. The radiance is the texel's value, piecewise constant
    (nearest texel, no filtering), so the density below matches it exactly.
    (Seen from inside the sphere, φ increasing to the right of the image is
    a left-handed turn: a photographed panorama may need ``rotation`` or a
    horizontal flip.)

    Sampling chooses a texel with probability ∝ Y(texel) ΔΩ(texel)
    (luminance times the texel's solid angle ΔΩ = (2π/W)(cos θ_k −
    cos θ_{k+1})) by a marginal over rows and a conditional over columns
    (:class:`~radiometry.distributions.Distribution2D`), then a direction
    uniform in solid angle inside the texel (uniform in φ and in cos θ). The
    density is therefore piecewise constant on texels,

        pdf(ω) = Y(texel(ω)) / Σ_texels Y ΔΩ,

    proportional to the luminance itself, so a grey map is sampled with zero
    variance. This is the construction of [PBR] §12.5.2 (``ImageInfiniteLight``)
    and Mitsuba 3's ``envmap`` with ∫ sin θ dθ taken exactly over each row,
    instead of sin θ at the row centre with θ uniform inside the row; the
    latter gives pdf(ω) = p(u, v) / (2π² sin θ), which is infinite at the
    poles and not constant inside a texel.

    Parameters
    ----------
    image : (H, W, 3) array_like of float
        Linear RGB radiance in W/(m² sr), H, W >= 2, finite, >= 0, not all 0.
    up : (3,) array_like of float
        The map's zenith (row 0), stored normalized.
    rotation : float
        Rotation of the map about ``up``, degrees, counterclockwise; stored
        reduced exactly to (−360, 360) by ``math.fmod``, so that a huge angle
        keeps the map's azimuth instead of losing it to rounding.

    References
    ----------
    [PBR] §12.5.2 (image infinite lights), §A.5 (``PiecewiseConstant2D``);
    Jakob et al., Mitsuba 3 ``emitters/envmap.cpp``.
    """

    image: np.ndarray
    up: np.ndarray = (0.0, 0.0, 1.0)
    rotation: float = 0.0
    _frame: Frame = field(init=False, repr=False)
    _basis: np.ndarray = field(init=False, repr=False)
    _rot: float = field(init=False, repr=False)
    _luma: np.ndarray = field(init=False, repr=False)
    _density: np.ndarray = field(init=False, repr=False)
    _cos_edges: np.ndarray = field(init=False, repr=False)
    _dist: Distribution2D = field(init=False, repr=False)
    _power: float = field(init=False, repr=False)

    def __post_init__(self):
        img = as_array("image", self.image)
        if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 2 or img.shape[1] < 2:
            raise ValueError(f"image must have shape (H, W, 3) with H, W >= 2, got shape {img.shape}")
        if np.any(img < 0):
            raise ValueError(f"image must be non-negative, got {img[img < 0].flat[0]:g}")
        if not np.any(img > 0):
            raise ValueError("image must have at least one positive texel, got an all-black image")
        rot = check_range("rotation", self.rotation)
        if rot.ndim:
            raise ValueError(f"rotation must be a scalar (degrees), got {describe(rot)}")
        object.__setattr__(self, "image", _frozen(img.copy()))
        object.__setattr__(self, "up", _frozen_vector3("up", self.up, unit=True))
        object.__setattr__(self, "rotation", math.fmod(float(rot), 360.0))
        object.__setattr__(self, "_frame", _up_frame(self.up))
        object.__setattr__(self, "_basis", _basis(self._frame))
        object.__setattr__(self, "_rot", float(np.deg2rad(self.rotation)))
        h, w = img.shape[:2]
        luma = luminance(img)
        cos_edges = _cos_edges(h)
        texel_sr = _texel_solid_angles(h, w)
        power = float(np.sum(luma * texel_sr[:, None]))
        object.__setattr__(self, "_luma", _frozen(luma))
        object.__setattr__(self, "_density", _frozen(luma / power))
        object.__setattr__(self, "_cos_edges", _frozen(cos_edges))
        object.__setattr__(self, "_dist", Distribution2D(luma * texel_sr[:, None]))
        object.__setattr__(self, "_power", power)

    def __repr__(self) -> str:
        h, w = self.resolution
        return (f"EnvMapLight(image=<{h}x{w} RGB, peak/mean {self.peak_ratio:.3g}>, "
                f"up={self.up.tolist()}, rotation={self.rotation:g})")

    # -- properties the estimators plan with ----------------------------------
    @property
    def peak_radiance(self) -> float:
        """The brightest texel's largest channel."""
        return float(self.image.max())

    @property
    def power(self) -> float:
        """Σ Y(texel) ΔΩ(texel) over the map."""
        return self._power

    @property
    def peak_ratio(self) -> float:
        """Peak luminance over the solid-angle mean luminance (>= 1)."""
        return float(self._luma.max() / (self._power / (4.0 * np.pi)))

    @property
    def is_peaked(self) -> bool:
        """``peak_ratio > PEAKED_RATIO``: a sun or a window dominates."""
        return self.peak_ratio > PEAKED_RATIO

    @property
    def is_smooth(self) -> bool:
        """``peak_ratio <= SMOOTH_RATIO``: no direction is much brighter than the mean."""
        return self.peak_ratio <= SMOOTH_RATIO

    @property
    def is_uniform(self) -> bool:
        """True when every texel has the same RGB value."""
        return bool(np.all(self.image == self.image[0, 0]))

    @property
    def resolution(self) -> tuple[int, int]:
        """(H, W) of the image."""
        return self.image.shape[:2]

    # -- the light ------------------------------------------------------------
    def eval_pdf(self, dirs):
        """The radiance of the texel each direction falls in, (N, 3), and ``Y(texel) / Σ Y ΔΩ`` (1/sr), (N,).

        Raises
        ------
        ValueError
            For a NaN direction, which falls in no texel (raised by the kernel).
        """
        d, lead = _directions(dirs)
        L, pdf = _envmap_lookup(d, self._basis, self._rot, self.image, self._density)
        return L.reshape(lead + (3,)), pdf.reshape(lead)

    def _sample(self, u):
        return _envmap_sample(u, self._basis, self._rot, self._dist.marginal.cdf, self._dist.cond_cdf,
                              self._cos_edges, self.image, self._density)

    # -- construction -----------------------------------------------------------
    @classmethod
    def from_file(cls, path, *, up=(0.0, 0.0, 1.0), rotation: float = 0.0, scale: float = 1.0) -> "EnvMapLight":
        """Load a lat-long radiance map (``.npy``, ``.pfm``, ``.exr``, ``.hdr``).

        Parameters
        ----------
        path : str or Path
            The image; a grey (H, W) image is used for all three channels and
            an alpha channel (H, W, 4) is dropped if it is 1 everywhere (a
            radiance map has no transparency: any other alpha is refused).
        up, rotation
            As for :class:`EnvMapLight`.
        scale : float
            Multiplier of the radiance, > 0 (exposure or unit conversion).

        Raises
        ------
        ValueError
            For a missing or unreadable file, an unknown format, or an image
            that is not a valid radiance map.
        """
        s = check_range("scale", scale, 0.0, np.inf, low_open=True, high_open=True)
        img = np.asarray(load_image(path), dtype=np.float64)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        elif img.ndim == 3 and img.shape[2] == 4:
            alpha = img[:, :, 3]
            if np.any(alpha != 1.0):
                raise ValueError(f"{path}: the alpha channel must be 1 everywhere or absent (a radiance map has "
                                 f"no transparency), got values in [{np.nanmin(alpha):g}, {np.nanmax(alpha):g}]")
            img = img[:, :, :3]
        try:
            return cls(img * float(s), up=up, rotation=rotation)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    @classmethod
    def sun_sky(
        cls,
        resolution=(128, 256),
        *,
        sun_direction=(1.0, 0.0, 1.0),
        sun_angle: float = 2.5,
        sun_radiance=1000.0,
        sky_radiance=(0.25, 0.4, 0.8),
        ground_radiance=0.1,
        up=(0.0, 0.0, 1.0),
        rotation: float = 0.0,
    ) -> "EnvMapLight":
        """A procedural clear sky: a smooth gradient, a grey ground and a sun disk.

        The sky has radiance ``sky_radiance · (2 − cos θ)`` above the horizon
        (the zenith value, brightening linearly in 1 − cos θ to twice it at
        the horizon, a qualitative clear-sky gradient), ``ground_radiance``
        below. The sun is a disk of angular radius ``sun_angle`` about
        ``sun_direction`` with radiance ``sun_radiance`` added to the sky.
        Each texel holds its mean over an 8 × 8 grid of equal-solid-angle
        sub-texels (the horizon and the sun's edge are anti-aliased), and the
        sun is then rescaled so that its rasterized solid angle is exactly
        2π (1 − cos sun_angle): its power does not depend on the resolution.
        At the default resolution (1.4° texels) the default 2.5° sun covers
        about 10 texels.

        Parameters
        ----------
        resolution : (H, W) ints >= 2
        sun_direction : (3,) float
            Toward the sun, world coordinates, any non-zero length.
        sun_angle : float
            Angular radius of the sun, degrees, in (0, 90].
        sun_radiance, sky_radiance, ground_radiance : float or (3,) float
            Radiances in W/(m² sr), >= 0.
        up, rotation
            As for :class:`EnvMapLight`.

        Raises
        ------
        ValueError
            For a bad parameter, or a sun smaller than one texel at the
            sun's latitude (it would not be a disk any more: raise the
            resolution or the angle).
        """
        res = np.asarray(resolution)
        if res.shape != (2,) or res.dtype.kind not in "iu" or np.any(res < 2):
            raise ValueError(f"resolution must be two integers (H, W) >= 2, got {describe(resolution)}")
        h, w = int(res[0]), int(res[1])
        sun_dir = _frozen_vector3("sun_direction", sun_direction, unit=True)
        radius = check_range("sun_angle", sun_angle, 0.0, 90.0, low_open=True)
        if radius.ndim:
            raise ValueError(f"sun_angle must be a scalar (degrees), got {describe(radius)}")
        radius = np.deg2rad(float(radius))
        sun_l = np.broadcast_to(as_color("sun_radiance", sun_radiance), (3,))
        sky_l = np.broadcast_to(as_color("sky_radiance", sky_radiance), (3,))
        ground_l = np.broadcast_to(as_color("ground_radiance", ground_radiance), (3,))
        rot = check_range("rotation", rotation)
        if rot.ndim:
            raise ValueError(f"rotation must be a scalar (degrees), got {describe(rot)}")
        # Reduced exactly, as the light stores it: a huge angle would lose the sun's azimuth to rounding.
        rot = math.fmod(float(rot), 360.0)
        # The sun in the map's own coordinates, so it lands where eval looks.
        sun = _up_frame(_frozen_vector3("up", up, unit=True)).to_local(sun_dir)
        sun_theta = float(np.arctan2(np.hypot(sun[0], sun[1]), sun[2]))
        sun_phi = float(np.arctan2(sun[1], sun[0])) - np.deg2rad(rot)

        k = 8
        sub = (np.arange(k) + 0.5) / k
        edges = _cos_edges(h)
        cos_t = edges[:-1, None] + sub[None, :] * (edges[1:] - edges[:-1])[:, None]   # (H, k)
        above = cos_t >= 0.0
        gradient = np.where(above, 2.0 - cos_t, 0.0).mean(axis=1)
        sky = gradient[:, None] * sky_l + (~above).mean(axis=1)[:, None] * ground_l   # (H, 3)

        # Only the rows the disk can reach need the sub-texel test.
        lo = max(int((sun_theta - radius) * h / np.pi) - 1, 0)
        hi = min(int((sun_theta + radius) * h / np.pi) + 2, h)
        ct = cos_t[lo:hi]
        st = np.sqrt(np.maximum((1.0 - ct) * (1.0 + ct), 0.0))
        dphi = (np.arange(w)[:, None] + sub[None, :]) * (2.0 * np.pi / w) - sun_phi     # (W, k)
        # cos of the angle to the sun: cos θ cos θs + sin θ sin θs cos(φ − φs).
        cos_to_sun = (ct[:, None, :, None] * np.cos(sun_theta)
                      + st[:, None, :, None] * np.sin(sun_theta) * np.cos(dphi)[None, :, None, :])
        coverage = np.zeros((h, w))
        coverage[lo:hi] = (cos_to_sun >= np.cos(radius)).mean(axis=(2, 3))

        texel_sr = _texel_solid_angles(h, w)
        sun_sr = 2.0 * np.pi * (1.0 - np.cos(radius))
        covered = float(np.sum(coverage * texel_sr[:, None]))
        sun_row = min(int(sun_theta * h / np.pi), h - 1)
        if covered == 0.0 or sun_sr < texel_sr[sun_row]:
            raise ValueError(
                f"sun_angle must give a sun of at least one texel, got {np.rad2deg(radius):g} deg, which covers "
                f"{sun_sr / texel_sr[sun_row]:.2g} texels at resolution ({h}, {w}); raise the resolution or sun_angle"
            )
        image = sky[:, None, :] + (coverage * (sun_sr / covered))[:, :, None] * sun_l
        return cls(image, up=up, rotation=rot)


def _cos_edges(h: int) -> np.ndarray:
    """cos θ at the H + 1 row edges θ_k = kπ/H of a lat-long map, from +1 to −1."""
    return np.cos(np.arange(h + 1) * (np.pi / h))


def _texel_solid_angles(h: int, w: int) -> np.ndarray:
    """Solid angle (sr) of one texel of each row, (H,): (2π/W)(cos θ_k − cos θ_{k+1}).

    Written as 2 sin(θ_mid) sin(Δθ/2), which has no cancellation for the thin
    rows near the poles.
    """
    dtheta = np.pi / h
    mid = (np.arange(h) + 0.5) * dtheta
    return (2.0 * np.pi / w) * 2.0 * np.sin(mid) * np.sin(0.5 * dtheta)
