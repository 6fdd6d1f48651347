"""The Phong family: the classic Phong lobe, normalized Phong and Blinn-Phong.

Each model is a Lambertian term kd/π plus a cosine-power lobe, and each is
sampled as a mixture of cosine-weighted hemisphere sampling (probability
∝ mean kd) and the lobe's own warp (∝ mean ks). With α the angle between wi
and the mirror direction reflect(wo), and θh the polar angle of the half
vector h = (wo + wi) / |wo + wi|:

========================  ===================================================
``phong``                 f_r = kd/π + ks cos^n α / cos θi
``phong-normalized``      f_r = kd/π + ks (n + 2)/(2π) cos^n α
``blinn-phong``           f_r = kd/π + ks N(n) cos^n θh
========================  ===================================================

The module also holds the building blocks the Ashikhmin-Shirley model
shares: the cosine-power warp, the AS half-vector lobe (Blinn-Phong's is its
isotropic case) with its sampler, an accurate (1 − t)^e and the diffuse +
glossy mixture sampler (:class:`LobeMixture`).

Powers of cosines: a cosine near 1 rounded to float64 carries an absolute
error of ~1e-16, which exponents up to 1e6 turn into a relative error of
~1e-10. The lobes therefore never form the cosine: they compute 1 − cos
from components (|wi − reflect(wo)|² / 2, or sin² θh from the half vector's
tangential components) and raise it as exp(e log1p(−(1 − cos))).

References
----------
Phong (1975), "Illumination for Computer Generated Pictures", CACM 18(6).
Blinn (1977), "Models of Light Reflection for Computer Synthesized
Pictures", SIGGRAPH. Lewis (1994), "Making Shaders More Physically
Plausible", Computer Graphics Forum 13(2). Lafortune & Willems (1994),
"Using the Modified Phong Reflectance Model for Physically Based
Rendering", Tech. Rep. CW 197, KU Leuven. Giesen (2009), "The Blinn-Phong
normalization zoo" (blog post, fgiesen.wordpress.com).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import HALF_EPS2, Frame, reflect
from ..warps import square_to_cosine_hemisphere
from .base import BRDF, Flags, Sample, colour_sum, make_sample, mean_colour, param, split_lobe

__all__ = [
    "Phong",
    "NormalizedPhong",
    "BlinnPhong",
    "LobeMixture",
    "pow_one_minus",
    "cos_power_polar",
    "anisotropic_azimuth",
    "half_vector_lobe",
    "sample_half_vector_lobe",
]

_INV_PI = 1.0 / np.pi
_INV_2PI = 0.5 / np.pi
# Lobes with a 1/cos divisor are 0 where the divisor is at or below this, so
# f_r stays finite (the Mirror's rule); f_r cos θi is bounded anyway.
TINY_DIVISOR = 1e-300
# kd + ks may exceed 1 by rounding of the decimal inputs (0.7 + 0.3).
_SUM_SLACK = 4.0 * np.finfo(np.float64).eps


# -- building blocks shared with the Ashikhmin-Shirley model ----------------

def pow_one_minus(t, e):
    """(1 − t)^e for t < 1 and 0 for t >= 1, computed as exp(e log1p(−t)).

    With t = 1 − cos accurate to a few ulp, the result is accurate to ~1e-13
    relative wherever it exceeds 1e-300, for exponents up to 1e6; forming
    cos = 1 − t first would lose a factor e in relative accuracy.

    Parameters
    ----------
    t : (...) float
        1 − cos of the lobe angle, t >= 0.
    e : float or (...) float
        Exponent, >= 0 (e = 0 gives 1 for t < 1).
    """
    inside = t < 1.0
    return np.where(inside, np.exp(e * np.log1p(-np.where(inside, t, 0.0))), 0.0)


def cos_power_polar(u, e):
    """Polar angle with density (e + 1)/(2π) cos^e θ over the hemisphere about +z.

    Inverts the CDF 1 − cos^(e+1) θ: cos θ = u^(1/(e+1)), with 1 − cos θ =
    −expm1(log(u)/(e + 1)) so that huge exponents keep their resolution, and
    sin θ = sqrt((1 − cos)(1 + cos)) rather than sqrt(1 − cos²). e = 0 gives
    cos θ = u, uniform over the hemisphere.

    Parameters
    ----------
    u : (...) float in [0, 1)
    e : float or (...) float, >= 0

    Returns
    -------
    sin_theta, cos_theta : (...) float
    """
    with np.errstate(divide="ignore"):  # u = 0 -> log = -inf -> cos θ = 0, as the limit
        one_minus = -np.expm1(np.log(u) / (e + 1.0))
    cos_t = 1.0 - one_minus
    return np.sqrt(one_minus * (1.0 + cos_t)), cos_t


def _uniform_azimuth(u):
    """cos φ and sin φ of φ = 2π u."""
    phi = (2.0 * np.pi) * u
    return np.cos(phi), np.sin(phi)


def anisotropic_azimuth(u, ratio):
    """cos φ and sin φ of the Ashikhmin-Shirley half-vector azimuth.

    In the first quadrant tan φ = ratio · tan(π t/2), t in [0, 1); the
    other three quadrants reuse the formula mirrored, so φ is continuous
    and monotone in u and stratification survives. The direction
    (cos φ, sin φ) ∝ (cos(π t/2), ratio sin(π t/2)) avoids tan and atan.

    Parameters
    ----------
    u : (...) float in [0, 1)
    ratio : float
        sqrt((nu + 1)/(nv + 1)); 1 gives φ = 2π u.

    Returns
    -------
    cos_phi, sin_phi : (...) float

    References
    ----------
    Ashikhmin & Shirley (2000), "An Anisotropic Phong BRDF Model", eq. (9).
    """
    q = np.floor(4.0 * u)
    t = 4.0 * u - q
    odd = (q == 1.0) | (q == 3.0)
    # Quadrants 1 and 3 run from the far axis back: φ = π − φ0(1 − t), 2π − φ0(1 − t).
    a = (0.5 * np.pi) * np.where(odd, 1.0 - t, t)
    x = np.cos(a)
    y = ratio * np.sin(a)
    r = np.sqrt(x * x + y * y)
    cos_phi = np.where((q == 1.0) | (q == 2.0), -x, x) / r
    sin_phi = np.where(q >= 2.0, -y, y) / r
    return cos_phi, sin_phi


def half_vector_lobe(wo, wi, up, nu, nv):
    """The Ashikhmin-Shirley half-vector lobe at (wo, wi); Blinn-Phong's when nu == nv.

    p_h(h) = sqrt((nu + 1)(nv + 1))/(2π) cos^e θh with
    e = (nu hx² + nv hy²)/(hx² + hy²) (= nu cos² φh + nv sin² φh), and the
    density of wi = reflect(wo, h) is p_h / (4 wo·h) (Walter et al. 2007,
    eq. 14). For nu == nv the exponent is the constant nu.

    Parameters
    ----------
    wo, wi : (..., 3) float
        Unit directions.
    up : (...) bool
        Both directions above the horizon.
    nu, nv : float
        Exponents along x and y.

    Returns
    -------
    cos_e : (...) float
        cos^e θh, 0 where not ``valid``.
    pdf : (...) float
        p_h(h) / (4 wo·h), 0 where not ``valid``.
    k_dot_h : (...) float
        wo·h = |wo + wi| / 2 (for unit wo, wi; 4 wo·h = 2 |wo + wi|).
    valid : (...) bool
        ``up`` and the half vector defined.
    """
    # h = wo + wi unnormalized; sin² θh = s2 / n2 from the tangential
    # components, without the cancellation of 1 − cos² θh.
    hx = wo[..., 0] + wi[..., 0]
    hy = wo[..., 1] + wi[..., 1]
    hz = wo[..., 2] + wi[..., 2]
    s2 = hx * hx + hy * hy
    n2 = s2 + hz * hz
    valid = up & (n2 > HALF_EPS2)
    safe_n2 = np.where(valid, n2, 1.0)
    if nu == nv:
        e = nu
    else:
        # At the pole (s2 = 0) cos θh = 1 and any exponent gives 1.
        e = (nu * hx * hx + nv * hy * hy) / np.where(s2 == 0.0, 1.0, s2)
    # cos^e θh = (1 − sin² θh)^(e/2).
    cos_e = np.where(valid, pow_one_minus(s2 / safe_n2, 0.5 * e), 0.0)
    h_len = np.sqrt(safe_n2)
    pdf = (np.sqrt((nu + 1.0) * (nv + 1.0)) * _INV_2PI) * cos_e / (2.0 * h_len)
    return cos_e, pdf, 0.5 * h_len, valid


def sample_half_vector_lobe(wo, u1, u2, nu, nv):
    """wi = reflect(wo, h) for h drawn from :func:`half_vector_lobe`'s p_h.

    φh from :func:`anisotropic_azimuth` (uniform when nu == nv), then
    cos θh = u2^(1/(e(φh) + 1)) (:func:`cos_power_polar`).

    Parameters
    ----------
    wo : (..., 3) float
    u1, u2 : (...) float in [0, 1)
        Drive the azimuth and the polar angle.
    nu, nv : float

    Returns
    -------
    wi : (..., 3) float

    References
    ----------
    Ashikhmin & Shirley (2000), eq. (9), (10).
    """
    if nu == nv:
        cos_phi, sin_phi = _uniform_azimuth(u1)
        e = nu
    else:
        cos_phi, sin_phi = anisotropic_azimuth(u1, np.sqrt((nu + 1.0) / (nv + 1.0)))
        e = nu * cos_phi * cos_phi + nv * sin_phi * sin_phi
    sin_t, hz = cos_power_polar(u2, e)
    hx = sin_t * cos_phi
    hy = sin_t * sin_phi
    two_cos = 2.0 * (wo[..., 0] * hx + wo[..., 1] * hy + wo[..., 2] * hz)
    return np.stack(
        [two_cos * hx - wo[..., 0], two_cos * hy - wo[..., 1], two_cos * hz - wo[..., 2]], axis=-1
    )


class LobeMixture(BRDF):
    """Base of the models f_r = diffuse term + one glossy lobe.

    ``sample`` picks cosine-weighted hemisphere sampling with probability
    ``_p_diffuse`` and the lobe's warp otherwise (pbrt-v3 ``FresnelBlend``,
    Ashikhmin & Shirley 2000, sec. 3); the density of the mixture is
    p_d cos θi / π + (1 − p_d) p_lobe(wi), and value and density of a sample
    are both evaluated at the returned wi, so ``sample`` and ``pdf`` agree.

    Subclasses provide ``_p_diffuse`` (float in [0, 1]),
    ``_sample_lobe(wo, u1, u2) -> wi`` and ``_terms(wo, wi, up)``, which
    returns f_r (zero where ``up`` is false) and the lobe density p_lobe.
    """

    def _terms(self, wo, wi, up):
        raise NotImplementedError

    def _sample_lobe(self, wo, u1, u2):
        raise NotImplementedError

    def _eval_pdf(self, wo, wi):
        """f_r and the mixture density at (wo, wi), sharing the lobe's work."""
        ci = wi[..., 2]
        up = (wo[..., 2] > 0) & (ci > 0)
        value, lobe_pdf = self._terms(wo, wi, up)
        p = self._p_diffuse
        pdf = np.where(up, (p * _INV_PI) * ci + (1.0 - p) * lobe_pdf, 0.0)
        return value, pdf

    def eval(self, wo, wi):
        return self._eval_pdf(wo, wi)[0]

    def pdf(self, wo, wi):
        return self._eval_pdf(wo, wi)[1]

    def sample(self, wo, u) -> Sample:
        shape = np.broadcast_shapes(wo.shape[:-1], u.shape[:-1])
        flat_wo = np.broadcast_to(wo, shape + (3,)).reshape(-1, 3)
        flat_u = np.broadcast_to(u, shape + u.shape[-1:]).reshape(-1, u.shape[-1])
        diffuse, _ = split_lobe(flat_u[:, 0], self._p_diffuse)
        # Each warp runs only on the samples that chose it: gathering by index
        # (take) costs less than computing both warps and selecting.
        d = np.flatnonzero(diffuse)
        g = np.flatnonzero(~diffuse)
        ug = flat_u.take(g, axis=0)
        wi = np.empty(flat_wo.shape)
        wi[d] = square_to_cosine_hemisphere(flat_u.take(d, axis=0)[:, 1:3])
        wi[g] = self._sample_lobe(flat_wo.take(g, axis=0), ug[:, 1], ug[:, 2])
        wi = wi.reshape(shape + (3,))
        value, pdf = self._eval_pdf(wo, wi)
        return make_sample(wi, value, pdf, wi[..., 2])


# -- the models -----------------------------------------------------------

@dataclass(frozen=True, eq=False)
class _CosinePowerModel(LobeMixture):
    """kd/π + ks · (a cosine-power lobe of exponent n); parameters and sampling weights."""

    kd: float = param(0.5, 0.0, 1.0, rgb=True, doc="diffuse albedo")
    ks: float = param(0.5, 0.0, 1.0, rgb=True, doc="specular coefficient")
    n: float = param(10.0, 0.0, 1e6, log=True, doc="cosine exponent")

    @classmethod
    def examples(cls):
        # All with kd + ks <= 1, so every member of the family accepts them.
        rgb = {"kd": (0.6, 0.3, 0.1), "ks": (0.3, 0.5, 0.7)}
        return [
            {},
            {"n": 0.0}, {"n": 1.0}, {"n": 10.0}, {"n": 1e3}, {"n": 1e6},
            {"kd": 0.0, "ks": 1.0, "n": 1.0},
            {"kd": 0.0, "ks": 1.0, "n": 1e6},
            {"kd": 0.7, "ks": 0.3, "n": 50.0},
            {"kd": 1.0, "ks": 0.0},
            {"kd": 0.0, "ks": 0.0},
            {**rgb, "n": 100.0},
            {"kd": 0.2, "ks": (0.8, 0.5, 0.1), "n": 1e6},
        ]

    @property
    def _p_diffuse(self) -> float:
        # ∝ mean kd against mean ks; cosine sampling when both vanish (f_r = 0 anyway).
        wd, ws = mean_colour(self.kd), mean_colour(self.ks)
        return wd / (wd + ws) if wd + ws > 0 else 1.0

    def _sum_above_one(self) -> np.ndarray:
        """Per channel, whether kd + ks exceeds 1 (beyond the rounding of decimal inputs)."""
        return np.asarray(self.kd) + np.asarray(self.ks) > 1.0 + _SUM_SLACK

    def lobe_width(self) -> float:
        """sqrt(2 / (n + 2)), the RMS angle of the cosine-power lobe (see :meth:`BRDF.lobe_width`).

        The width of that lobe even when ks = 0 and the model is diffuse.
        """
        return float(np.sqrt(2.0 / (self.n + 2.0)))

    def _lobe_flags(self) -> Flags:
        diffuse = Flags.DIFFUSE if np.any(np.asarray(self.kd) > 0) else Flags.NONE
        glossy = Flags.GLOSSY if np.any(np.asarray(self.ks) > 0) else Flags.NONE
        return diffuse | glossy

    def _value(self, up, lobe):
        """kd/π + ks · lobe, zero where ``up`` is false (``lobe`` already is)."""
        return colour_sum(np.where(up, _INV_PI, 0.0), self.kd, lobe, self.ks)


@dataclass(frozen=True, eq=False)
class _MirrorLobeModel(_CosinePowerModel):
    """Models whose lobe is cos^n α about the mirror direction reflect(wo)."""

    def _lobe_scale(self, cos_n, wi):
        """The lobe's f_r per unit ks, given cos^n α (already zero where not up)."""
        raise NotImplementedError

    def _terms(self, wo, wi, up):
        # 1 − cos α = |wi − reflect(wo)|² / 2, exact for unit vectors and free of
        # the cancellation in 1 − wi·reflect(wo); the sum is symmetric in wo, wi.
        dx = wi[..., 0] + wo[..., 0]
        dy = wi[..., 1] + wo[..., 1]
        dz = wi[..., 2] - wo[..., 2]
        cos_n = np.where(up, pow_one_minus(0.5 * (dx * dx + dy * dy + dz * dz), self.n), 0.0)
        return self._value(up, self._lobe_scale(cos_n, wi)), ((self.n + 1.0) * _INV_2PI) * cos_n

    def _sample_lobe(self, wo, u1, u2):
        # cos^n α about reflect(wo), density (n + 1)/(2π) cos^n α.
        sin_a, cos_a = cos_power_polar(u2, self.n)
        cos_phi, sin_phi = _uniform_azimuth(u1)
        local = np.stack(np.broadcast_arrays(sin_a * cos_phi, sin_a * sin_phi, cos_a), axis=-1)
        return Frame.from_normal(reflect(wo)).to_world(local)


@dataclass(frozen=True, eq=False)
class Phong(_MirrorLobeModel):
    """The classic Phong model of the lecture notes, read as a BRDF.

    The notes' illumination model for a light of intensity I_l in direction
    l = wi, seen from v = wo, with r = reflect(l) about the normal,

        I = k_d (n·l) I_l + k_s (r·v)^n I_l,

    is reproduced by L_o = f_r E cos θi (E = I_l, the irradiance the light
    gives a surface facing it) with

        f_r(wo, wi) = kd/π + ks cos^n α / cos θi,    cos α = max(0, r·v).

    The diffuse coefficient is taken as kd/π, so kd is the diffuse albedo as
    everywhere in the lab (the notes' k_d is kd/π); the specular term is the
    notes' exactly, including its lack of a cosine. Because of the 1/cos θi
    the lobe is **not reciprocal** (f(wo, wi) / f(wi, wo) = cos θo / cos θi)
    and the reflectance for light arriving from wi,
    ∫ f_r cos θo dωo = ks/cos θi ∫ cos^n α cos θo dωo (+ kd), **grows
    without bound** as wi approaches grazing (the white-furnace albedo toward
    wo, ∫ f_r cos θi dωi = kd + ks ∫ cos^n α dωi, does not: the growth is
    seen only by integrating over wo); for small n even the normal-incidence
    albedo kd + ks 2π/(n + 1) exceeds 1. No property is claimed.

    Parameters
    ----------
    kd : float or (3,) float in [0, 1]
        Diffuse albedo.
    ks : float or (3,) float in [0, 1]
        Specular coefficient (the notes' k_s).
    n : float in [0, 1e6]
        Phong exponent.

    Notes
    -----
    Where cos θi <= 1e-300 the lobe is 0 (as the mirror's 1/cos θi), so
    f_r stays finite.

    References
    ----------
    Phong (1975), CACM 18(6), eq. for I. Lewis (1994), "Making Shaders More
    Physically Plausible", Computer Graphics Forum 13(2), sec. 3.
    """

    name = "phong"

    @classmethod
    def examples(cls):
        # Both coefficients at their maximum: the largest violations.
        return super().examples() + [{"kd": 1.0, "ks": 1.0, "n": 0.0}, {"kd": 1.0, "ks": 1.0, "n": 1e3}]

    @property
    def flags(self) -> Flags:
        return self._lobe_flags()

    def _lobe_scale(self, cos_n, wi):
        ci = wi[..., 2]
        ok = ci > TINY_DIVISOR
        return np.where(ok, cos_n / np.where(ok, ci, 1.0), 0.0)


@dataclass(frozen=True, eq=False)
class NormalizedPhong(_MirrorLobeModel):
    """The modified Phong BRDF with the energy normalization of Lafortune & Willems.

        f_r(wo, wi) = kd/π + ks (n + 2)/(2π) cos^n α,

    α the angle between wi and reflect(wo). Symmetric in wo and wi, hence
    reciprocal. The factor (n + 2)/(2π) makes the lobe's albedo exactly ks
    at normal incidence (∫ cos^n θ cos θ dω = 2π/(n + 2)); at other angles
    the horizon clips the lobe and the albedo is lower (the integral of two
    rotationally symmetric decreasing lobes, cos^n α and max(0, cos θi), is
    largest when they are aligned: Baernstein & Taylor 1976), so
    kd + ks <= 1, enforced in every channel, conserves energy.

    Parameters
    ----------
    kd : float or (3,) float in [0, 1]
        Diffuse albedo.
    ks : float or (3,) float in [0, 1]
        Specular albedo at normal incidence; kd + ks <= 1.
    n : float in [0, 1e6]
        Phong exponent.

    References
    ----------
    Lafortune & Willems (1994), Tech. Rep. CW 197, KU Leuven, eq. (4)-(6).
    Lewis (1994), Computer Graphics Forum 13(2). Baernstein & Taylor (1976),
    "Spherical rearrangements, subharmonic functions, and *-functions in
    n-space", Duke Math. J. 43(2).
    """

    name = "phong-normalized"

    @classmethod
    def examples(cls):
        return super().examples() + [
            {"kd": 0.1, "ks": 0.9, "n": 1e3},
            {"kd": (0.5, 0.2, 0.0), "ks": (0.5, 0.8, 1.0), "n": 5.0},
        ]

    def _check(self) -> None:
        above = self._sum_above_one()
        if np.any(above):
            total = np.asarray(self.kd) + np.asarray(self.ks)
            channel = f" in channel {int(np.argmax(above))}" if above.ndim else ""
            raise ValueError(
                f"{self.name}: kd + ks must be <= 1 for energy conservation, got kd + ks = "
                f"{float(np.max(total)):g}{channel} (kd={self.params()['kd']}, ks={self.params()['ks']})"
            )

    @property
    def flags(self) -> Flags:
        return self._lobe_flags() | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING

    def _lobe_scale(self, cos_n, wi):
        return ((self.n + 2.0) * _INV_2PI) * cos_n


@dataclass(frozen=True, eq=False)
class BlinnPhong(_CosinePowerModel):
    """Blinn-Phong: a cosine power of the half vector's polar angle.

        f_r(wo, wi) = kd/π + ks N(n) cos^n θh,    h = (wo + wi)/|wo + wi|.

    ``normalization``:

    * ``"exact"`` (default): N(n) = (n + 2)(n + 4) / (8π (2^(−n/2) + n)),
      the constant that makes the lobe's albedo exactly 1 at normal
      incidence. With wo = +z, θh = θi/2, and with c = cos(θi/2):
      ∫ cos^n θh cos θi dωi = 8π ∫_{1/√2}^1 c^(n+1) (2c² − 1) dc
      = 8π (n + 2^(−n/2)) / ((n + 2)(n + 4)).
      The albedo falls off away from normal incidence (checked numerically
      for n from 0 to 1e6 and θo up to 89.9°; for large n it tends to
      cos² θo), so with kd + ks <= 1 the model conserves energy (claimed
      only then).
    * ``"approx"``: N(n) = (n + 8)/(8π), the common approximation; it
      exceeds the exact constant for every n > 0 (by up to 7.5 % near n = 8.8),
      so its normal-incidence albedo exceeds ks and no energy claim is made.

    Both are symmetric in wo and wi, hence reciprocal. Sampling draws h with
    density (n + 1)/(2π) cos^n θh and reflects wo about it:
    p(wi) = p_h(h) / (4 wo·h).

    Parameters
    ----------
    kd : float or (3,) float in [0, 1]
        Diffuse albedo.
    ks : float or (3,) float in [0, 1]
        Specular albedo at normal incidence (``"exact"``).
    n : float in [0, 1e6]
        Blinn-Phong exponent.
    normalization : {"exact", "approx"}

    References
    ----------
    Blinn (1977), SIGGRAPH. Giesen (2009), "The Blinn-Phong normalization
    zoo". Akenine-Möller, Haines, Hoffman (2008), *Real-Time Rendering*
    3rd ed., eq. 7.49 ((n + 8)/(8π)). Walter, Marschner, Li, Torrance
    (2007), EGSR, eq. 14 (half-vector Jacobian).
    """

    name = "blinn-phong"
    normalization: str = param("exact", choices=("exact", "approx"), doc="lobe normalization")

    @classmethod
    def examples(cls):
        approx = [{"normalization": "approx", "n": n} for n in (1.0, 10.0, 1e6)]
        return super().examples() + approx + [
            {"normalization": "approx", "kd": 0.0, "ks": 1.0, "n": 10.0},
        ]

    @property
    def flags(self) -> Flags:
        flags = self._lobe_flags() | Flags.RECIPROCAL
        if self.normalization == "exact" and not np.any(self._sum_above_one()):
            flags |= Flags.ENERGY_CONSERVING
        return flags

    def normalization_constant(self) -> float:
        """N(n) of the chosen normalization, in 1/sr."""
        n = self.n
        if self.normalization == "approx":
            return (n + 8.0) / (8.0 * np.pi)
        return (n + 2.0) * (n + 4.0) / (8.0 * np.pi * (2.0 ** (-0.5 * n) + n))

    def _terms(self, wo, wi, up):
        # The sampled h density (n + 1)/(2π) cos^n θh is the isotropic AS lobe.
        cos_n, lobe_pdf, _, _ = half_vector_lobe(wo, wi, up, self.n, self.n)
        return self._value(up, self.normalization_constant() * cos_n), lobe_pdf

    def _sample_lobe(self, wo, u1, u2):
        return sample_half_vector_lobe(wo, u1, u2, self.n, self.n)
