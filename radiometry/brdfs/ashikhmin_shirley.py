"""The anisotropic Phong BRDF of Ashikhmin & Shirley (2000).

With h = (wo + wi)/|wo + wi|, k·h = wo·h = wi·h, and h = (hx, hy, hz) in
the local frame (x = tangent u, y = bitangent v):

    f_s = sqrt((nu + 1)(nv + 1)) / (8π) · cos^e θh / ((k·h) max(cos θi, cos θo)) · F(k·h),
    e   = (nu hx² + nv hy²) / (hx² + hy²)  (= nu cos² φh + nv sin² φh),
    F   = Rs + (1 − Rs)(1 − k·h)^5                                  (Schlick),
    f_d = 28 Rd / (23π) (1 − Rs) (1 − (1 − cos θi / 2)^5) (1 − (1 − cos θo / 2)^5).

Sampling draws h with density p_h(h) = sqrt((nu + 1)(nv + 1)) / (2π) cos^e θh:
φh from tan φh = sqrt((nu + 1)/(nv + 1)) tan(π u1 / 2) per quadrant, then
cos θh = u2^(1/(e + 1)); wi = reflect(wo, h) has density p_h / (4 k·h).

References
----------
Ashikhmin & Shirley (2000), "An Anisotropic Phong BRDF Model", J. Graphics
Tools 5(2), eq. (4), (5), (9), (10). Schlick (1994), "An Inexpensive BRDF
Model for Physically-based Rendering", Computer Graphics Forum 13(3).
Pharr, Jakob, Humphreys, PBRT 3rd ed., 8.5 ``FresnelBlend``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Flags, colour_sum, param
from .phong import TINY_DIVISOR, LobeMixture, half_vector_lobe, sample_half_vector_lobe

__all__ = ["AshikhminShirley"]

_DIFFUSE_SCALE = 28.0 / (23.0 * np.pi)


def _schlick_weight(c):
    """(1 − c)^5, with c clamped to 1 so rounding cannot make it negative."""
    m = 1.0 - np.minimum(c, 1.0)
    m2 = m * m
    return m2 * m2 * m


@dataclass(frozen=True, eq=False)
class AshikhminShirley(LobeMixture):
    """Ashikhmin-Shirley anisotropic Phong BRDF.

    Reciprocal (every factor is symmetric in wo and wi). The specular term
    is built so that f_s cos θi / p_s = F cos θi / max(cos θi, cos θo) <= 1,
    and the diffuse term's (1 − Rs) and 28/(23π) factors make it the part of
    the energy the specular layer leaves: its albedo is exactly
    Rd (1 − Rs)(1 − (1 − cos θo / 2)^5). The energy claim is checked
    numerically, not proved: a white furnace by importance sampling (2^18
    Sobol points) over nu, nv in {0, 1, 10, 100, 1e4, 1e6}, Rs in
    {0, 0.05, 0.3, 0.7, 1}, Rd = 1 and θo up to 89.5° gave a largest albedo
    of 0.999996 (Rs = 1, nu = nv = 1e6, normal incidence, where every
    sample's weight is <= 1) and 0.9906 for Rs < 1 (Rs = 0.7).

    Sampling: cosine-weighted for the diffuse term and the half-vector warp
    for the specular one, each with probability 1/2 (pbrt-v3
    ``FresnelBlend``; the specular lobe grows toward grazing even when
    Rs = 0, so it is never left out), all specular when the diffuse term is
    zero (Rd = 0 or Rs = 1). When nu == nv the isotropic path is taken:
    uniform azimuth and a constant exponent.

    Parameters
    ----------
    nu, nv : float in [0, 1e6]
        Phong-like exponents along the tangent (x) and bitangent (y).
    Rs : float or (3,) float in [0, 1]
        Specular reflectance at normal incidence.
    Rd : float or (3,) float in [0, 1]
        Diffuse reflectance of the substrate.

    References
    ----------
    Ashikhmin & Shirley (2000), J. Graphics Tools 5(2).
    """

    name = "ashikhmin-shirley"
    nu: float = param(100.0, 0.0, 1e6, log=True, doc="exponent along the tangent")
    nv: float = param(100.0, 0.0, 1e6, log=True, doc="exponent along the bitangent")
    Rs: float = param(0.05, 0.0, 1.0, rgb=True, doc="specular reflectance at normal incidence")
    Rd: float = param(0.5, 0.0, 1.0, rgb=True, doc="diffuse reflectance")

    @classmethod
    def examples(cls):
        return [
            {},
            {"nu": 0.0, "nv": 0.0}, {"nu": 1.0, "nv": 1.0}, {"nu": 10.0, "nv": 10.0},
            {"nu": 1e3, "nv": 1e3}, {"nu": 1e6, "nv": 1e6},
            {"nu": 100.0, "nv": 1.0}, {"nu": 1.0, "nv": 100.0},
            {"nu": 1e4, "nv": 100.0}, {"nu": 1e6, "nv": 1e4}, {"nu": 0.0, "nv": 1e3},
            {"Rs": 1.0, "Rd": 1.0}, {"Rs": 0.0, "Rd": 1.0}, {"Rs": 0.0, "Rd": 0.0},
            {"Rs": 1.0, "Rd": 0.0, "nu": 1e3, "nv": 10.0},
            {"Rs": (0.9, 0.6, 0.3), "Rd": (0.1, 0.4, 0.7), "nu": 300.0, "nv": 3.0},
        ]

    @property
    def isotropic(self) -> bool:
        return self.nu == self.nv

    @property
    def flags(self) -> Flags:
        flags = Flags.GLOSSY | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING
        if self._diffuse_colour_nonzero():
            flags |= Flags.DIFFUSE
        if not self.isotropic:
            flags |= Flags.ANISOTROPIC
        return flags

    def lobe_width(self) -> float:
        """sqrt(2 / (sqrt(nu nv) + 2)), as a cosine-power lobe of the mean exponent (see :meth:`BRDF.lobe_width`)."""
        return float(np.sqrt(2.0 / (np.sqrt(self.nu * self.nv) + 2.0)))

    def _diffuse_colour(self):
        """Rd (1 − Rs), the diffuse term's colour."""
        return np.asarray(self.Rd) * (1.0 - np.asarray(self.Rs))

    def _diffuse_colour_nonzero(self) -> bool:
        return bool(np.any(self._diffuse_colour() > 0))

    @property
    def _p_diffuse(self) -> float:
        return 0.5 if self._diffuse_colour_nonzero() else 0.0

    def _terms(self, wo, wi, up):
        ci = wi[..., 2]
        co = wo[..., 2]
        cos_e, lobe_pdf, k_dot_h, valid = half_vector_lobe(wo, wi, up, self.nu, self.nv)
        den = k_dot_h * np.maximum(ci, co)
        ok = valid & (den > TINY_DIVISOR)
        # f_s = p_h F / (4 (k·h) max(cos θi, cos θo)) before the Fresnel factor.
        norm = np.sqrt((self.nu + 1.0) * (self.nv + 1.0)) * (0.125 / np.pi)
        spec = np.where(ok, norm * cos_e / np.where(ok, den, 1.0), 0.0)
        # Product of the two factors first: reciprocal to the last bit.
        diffuse = np.where(up, _DIFFUSE_SCALE * (_substrate(ci) * _substrate(co)), 0.0)
        rs = np.asarray(self.Rs)
        value = colour_sum(  # f_s F = f_s Rs + f_s (1 − k·h)^5 (1 − Rs)
            diffuse, self._diffuse_colour(), spec, rs, spec * _schlick_weight(k_dot_h), 1.0 - rs,
        )
        return value, lobe_pdf

    def _sample_lobe(self, wo, u1, u2):
        return sample_half_vector_lobe(wo, u1, u2, self.nu, self.nv)


def _substrate(c):
    """1 − (1 − c/2)^5, the diffuse term's angular factor."""
    # Expanded in x = c/2 (Horner), so it does not cancel as c -> 0 at grazing angles.
    x = 0.5 * c
    return x * (5.0 + x * (-10.0 + x * (10.0 + x * (-5.0 + x))))
