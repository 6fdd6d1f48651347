"""The ideal mirror: a delta lobe in the direction of perfect reflection.

f_r(wo, wi) = k_s δ(wi − reflect(wo)) / cos θi, so the reflected radiance is
k_s L_i(reflect(wo)). ``eval`` and ``pdf`` are 0 for every pair of directions
(the delta has no density); ``sample`` returns the mirror direction with
``delta = True``, ``pdf = 1`` (the lobe's probability) and weight k_s.

References
----------
Pharr, Jakob, Humphreys (2023), PBRT 4th ed., 9.3 "Specular reflection".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import reflect
from .base import BRDF, Flags, Sample, colour_sum, make_sample, param


@dataclass(frozen=True, eq=False)
class Mirror(BRDF):
    """Ideal specular reflection with reflectance ``ks``.

    Parameters
    ----------
    ks : float or (3,) float in [0, 1]
        Specular reflectance (the fraction of radiance reflected).
    """

    name = "mirror"
    ks: float = param(1.0, 0.0, 1.0, rgb=True, doc="specular reflectance")

    @classmethod
    def examples(cls):
        return [{}, {"ks": 0.0}, {"ks": (0.95, 0.64, 0.54)}]

    @property
    def flags(self) -> Flags:
        return Flags.DELTA | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING

    def lobe_width(self) -> float:
        """0: a delta lobe (see :meth:`BRDF.lobe_width`)."""
        return 0.0

    def eval(self, wo, wi):
        return colour_sum(np.zeros(np.broadcast_shapes(wo.shape, wi.shape)[:-1]), self.ks)

    def pdf(self, wo, wi):
        return np.zeros(np.broadcast_shapes(wo.shape, wi.shape)[:-1])

    def sample(self, wo, u) -> Sample:
        shape = np.broadcast_shapes(wo.shape[:-1], u.shape[:-1])
        wi = np.broadcast_to(reflect(wo), shape + (3,))
        cos_i = wi[..., 2]
        up = cos_i >= 1e-307  # 1 / cos must stay finite
        value = colour_sum(np.where(up, 1.0 / np.where(up, cos_i, 1.0), 0.0), self.ks)
        return make_sample(wi, value, np.where(up, 1.0, 0.0), cos_i, delta=np.broadcast_to(up, shape))

    def albedo(self, wo):
        # The same horizon as `sample`: below cos 1e-307 the delta weight 1/cos is not representable.
        return colour_sum(np.where(wo[..., 2] >= 1e-307, 1.0, 0.0), self.ks)
