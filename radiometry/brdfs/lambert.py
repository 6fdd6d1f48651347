"""Lambert's ideal diffuse reflector.

f_r = k_d / π, independent of both directions; directional albedo k_d.

References
----------
Lambert (1760), *Photometria*. Pharr, Jakob, Humphreys (2023), PBRT 4th ed., 9.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..jit import kernel
from ..validation import as_rows
from ..warps import cosine_pdf, cosine_point, square_to_cosine_hemisphere_pdf
from .base import BRDF, Flags, Sample, colour_sum, finish_sample, param, sample_rows

_INV_PI = 1.0 / np.pi


@kernel(inline="always")
def _put_value(out, r, cos_o, cos_i, kd):
    """Row ``r`` of ``out`` (M, len(kd)): kd / π where both directions are above the horizon, else 0."""
    v = _INV_PI if cos_o > 0 and cos_i > 0 else 0.0
    for k in range(kd.shape[0]):
        out[r, k] = v * kd[k]


@kernel
def _eval_rows(wo, wi, kd, out):
    """f_r of rows ``wo``, ``wi`` ((M, 3) or one row (1, 3) reused) into ``out`` (M, len(kd)), 1/sr."""
    so = 1 if wo.shape[0] > 1 else 0
    si = 1 if wi.shape[0] > 1 else 0
    for r in range(out.shape[0]):
        _put_value(out, r, wo[r * so, 2], wi[r * si, 2], kd)


@kernel
def _sample_rows(wo, u, kd, wi, value, pdf, weight):
    """Cosine-weighted samples of rows ``wo`` (M or 1, 3) driven by ``u[:, 1:3]`` (M or 1, >= 3).

    Writes wi (M, 3), value and weight (M, len(kd)) and pdf (M,), with the
    semantics of :func:`radiometry.brdfs.base.make_sample`; a ``wo`` at or
    below the horizon gives an invalid sample (pdf 0).
    """
    so = 1 if wo.shape[0] > 1 else 0
    su = 1 if u.shape[0] > 1 else 0
    for r in range(pdf.shape[0]):
        x, y, z = cosine_point(u[r * su, 1], u[r * su, 2])
        wi[r, 0], wi[r, 1], wi[r, 2] = x, y, z
        cos_o = wo[r * so, 2]
        _put_value(value, r, cos_o, z, kd)
        finish_sample(value, weight, pdf, r, cosine_pdf(x, y, z) if cos_o > 0 else 0.0, z)


@dataclass(frozen=True, eq=False)
class Lambert(BRDF):
    """Ideal diffuse reflection, f_r = kd / π.

    Parameters
    ----------
    kd : float or (3,) float in [0, 1]
        Diffuse albedo (the fraction of irradiance reflected).
    """

    name = "lambert"
    kd: float = param(0.8, 0.0, 1.0, rgb=True, doc="diffuse albedo")

    @classmethod
    def examples(cls):
        return [{}, {"kd": 1.0}, {"kd": 0.0}, {"kd": (0.9, 0.5, 0.1)}]

    @property
    def flags(self) -> Flags:
        return Flags.DIFFUSE | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING

    def eval(self, wo, wi):
        lead, (wo, wi) = as_rows(wo, wi, dims=3)
        kd = np.array(self.kd, dtype=np.float64, ndmin=1)
        out = np.empty((math.prod(lead), len(kd)))
        _eval_rows(wo, wi, kd, out)
        return out.reshape(lead + (3,) if self.is_rgb else lead)

    def pdf(self, wo, wi):
        return np.where(wo[..., 2] > 0, square_to_cosine_hemisphere_pdf(wi), 0.0)

    def sample(self, wo, u) -> Sample:
        lead, wo, u = sample_rows(wo, u)
        kd = np.array(self.kd, dtype=np.float64, ndmin=1)
        m = math.prod(lead)
        wi, value, pdf, weight = np.empty((m, 3)), np.empty((m, len(kd))), np.empty(m), np.empty((m, len(kd)))
        _sample_rows(wo, u, kd, wi, value, pdf, weight)
        colour = lead + (3,) if self.is_rgb else lead
        return Sample(wi=wi.reshape(lead + (3,)), value=value.reshape(colour), pdf=pdf.reshape(lead),
                      weight=weight.reshape(colour), delta=np.zeros(lead, dtype=bool))

    def albedo(self, wo):
        return colour_sum(np.where(wo[..., 2] > 0, 1.0, 0.0), self.kd)
