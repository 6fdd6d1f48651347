"""Every model at both ends of every declared parameter range (issue 17, item 8).

A range a model declares is a promise: at its ends (an open end at 0: the
smallest positive double, 5e-324) the hard-case grid must be clean (no
NaN/inf, negative values, bad samples or floating-point warnings), and a
model that claims energy conservation must not reflect more than it
receives by BRDF sampling (2^14 points, seed 0, 5 standard errors).
Derived from the registry, so a new model or parameter is covered.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radiometry import checks, hardcases
from radiometry.brdfs import MODELS, Flags
from radiometry.frames import spherical_direction

SMALLEST = 5e-324
PAIRED = {"alpha_x": "alpha_y", "nu": "nv"}


def _ends():
    for name, cls in MODELS.items():
        specs = cls.param_specs()
        for spec in specs.values():
            if spec.choices is not None:
                continue
            low = spec.low
            if spec.low_open:
                low = SMALLEST if spec.low == 0.0 else math.nextafter(spec.low, math.inf)
            high = spec.high if not spec.high_open else math.nextafter(spec.high, -math.inf)
            for value in (low, high):
                params = {spec.name: value}
                if spec.name in PAIRED:  # the isotropic end too
                    yield name, params
                    params = {spec.name: value, PAIRED[spec.name]: value}
                elif spec.name in ("kd", "ks") and "kd" in specs and "ks" in specs:
                    other = "ks" if spec.name == "kd" else "kd"
                    params[other] = min(specs[other].default, 1.0 - value)  # kd + ks <= 1
                yield name, params


@pytest.mark.parametrize("name, params", list(_ends()), ids=lambda x: str(x))
def test_range_end_is_clean(name, params):
    brdf = MODELS[name](**params)
    counts = hardcases.run_grid(brdf, albedo_samples=16)
    assert counts.total == 0, counts.first
    if brdf.flags & Flags.ENERGY_CONSERVING:
        wo = np.array([spherical_direction(math.radians(t), 0.3) for t in (0.0, 45.0, 80.0)])
        a = checks.albedo(brdf, wo, samples=1 << 14, estimator="brdf", seed=0)
        albedo, err = np.asarray(a.albedo), np.asarray(a.stderr)
        assert np.all(albedo <= 1.0 + 5.0 * err + 1e-12), (albedo, err)
