"""The models that claim a closed-form albedo give it: Lambert ρ = kd, the mirror ρ = ks, above the horizon.

Mutation testing found ``Lambert.albedo`` returning None (no closed form)
surviving: the tests that use the closed form skip a model without one.
ρ(wo) = ∫ (kd / π) cos θi dωi = kd, and a perfect mirror reflects ks of
what arrives from the mirror direction.
"""

import numpy as np

from radiometry.brdfs import MODELS

WO = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, -0.28, 0.96], [0.999, 0.0, 0.0447]])


def test_lambert_albedo_is_kd():
    np.testing.assert_allclose(MODELS["lambert"](kd=0.35).albedo(WO), 0.35, rtol=1e-15)
    np.testing.assert_allclose(MODELS["lambert"](kd=(0.9, 0.5, 0.1)).albedo(WO), np.tile([0.9, 0.5, 0.1], (4, 1)),
                               rtol=1e-15)


def test_mirror_albedo_is_ks():
    np.testing.assert_allclose(MODELS["mirror"](ks=0.7).albedo(WO), 0.7, rtol=1e-15)
