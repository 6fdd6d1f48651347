"""Schlick's Fresnel factor of every model that applies it, against the formula written here.

F(c) = F0 + (1 − F0)(1 − c)^5 with c = wo·h (Schlick 1994, eq. 15). A model
with F0 (or Rs) and the same model with F0 = 1 (F ≡ 1) differ exactly by
that factor, so their ratio pins F independently of the rest of the lobe:
a wrong exponent or a swapped F0 / 1 − F0 changes the ratio by far more
than rounding. Directions span normal incidence to 89°, where (1 − c)^5
matters.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radiometry.brdfs import MODELS
from radiometry.frames import spherical_direction


def _pairs():
    wo, wi = [], []
    for to in (0.0, 20.0, 45.0, 70.0, 85.0, 89.0):
        for ti, pi in ((10.0, 200.0), (40.0, 150.0), (60.0, 30.0), (80.0, 250.0), (89.0, 100.0)):
            wo.append(spherical_direction(math.radians(to), math.radians(15.0)))
            wi.append(spherical_direction(math.radians(ti), math.radians(pi)))
    return np.array(wo), np.array(wi)


def _schlick(f0, c):
    """F0 + (1 − F0)(1 − c)^5, per channel (c (N,), f0 scalar or (3,) -> (N,) or (N, 3))."""
    f0 = np.asarray(f0, dtype=np.float64)
    c = c.reshape((-1,) + (1,) * f0.ndim)
    return f0 + (1.0 - f0) * (1.0 - c) ** 5


def _cos_half(wo, wi):
    h = wo + wi
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    return np.einsum("ij,ij->i", wo, h)


CASES = [
    ("ggx", {"alpha_x": 0.3, "alpha_y": 0.3}, "F0"),
    ("ggx", {"alpha_x": 0.2, "alpha_y": 0.5}, "F0"),
    ("beckmann", {"alpha_x": 0.6, "alpha_y": 0.6}, "F0"),
    ("ashikhmin-shirley", {"nu": 10.0, "nv": 100.0, "Rd": 0.0}, "Rs"),
]


@pytest.mark.parametrize("name, params, key", CASES)
@pytest.mark.parametrize("f0", [0.0, 0.04, 0.5, (0.95, 0.64, 0.54)])
def test_fresnel_factor_is_schlick(name, params, key, f0):
    wo, wi = _pairs()
    cls = MODELS[name]
    with_f = np.asarray(cls(**params, **{key: f0}).eval(wo, wi))
    without = np.asarray(cls(**params, **{key: 1.0}).eval(wo, wi))
    # Pairs far off a narrow lobe underflow to 0, where the ratio says nothing.
    on = without > 1e-100
    assert np.count_nonzero(on) >= 20
    if with_f.ndim == 2:
        without = without[:, None]
    np.testing.assert_allclose(with_f[on] / without[on], _schlick(f0, _cos_half(wo, wi))[on], rtol=1e-12)


@pytest.mark.parametrize("name, params, key", CASES)
def test_fresnel_factor_against_mpmath(name, params, key):
    mpmath = pytest.importorskip("mpmath")
    f0 = 0.04
    wo, wi = _pairs()
    wo, wi = wo[::7], wi[::7]
    cls = MODELS[name]
    ratio = np.asarray(cls(**params, **{key: f0}).eval(wo, wi)) / np.asarray(cls(**params, **{key: 1.0}).eval(wo, wi))
    with mpmath.workdps(40):
        for k in range(len(wo)):
            o = [mpmath.mpf(float(x)) for x in wo[k]]
            i = [mpmath.mpf(float(x)) for x in wi[k]]
            h = [a + b for a, b in zip(o, i)]
            c = sum(a * b for a, b in zip(o, h)) / mpmath.sqrt(sum(x * x for x in h))
            exact = mpmath.mpf(f0) + (1 - mpmath.mpf(f0)) * (1 - c) ** 5
            assert abs(ratio[k] - exact) <= 1e-13 * exact, (k, ratio[k], exact)
