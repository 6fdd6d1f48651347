"""The reciprocity check flags an asymmetry of 1e-8, which a tolerance 100x looser would miss (item 18c).

The model is Lambert times (1 + δ (cos θo − cos θi)): f(wo, wi) − f(wi, wo)
= 2 δ kd/π (cos θo − cos θi), so its relative asymmetry |f − f'| / max(f, f')
is 2 δ |Δ| / (1 + δ |Δ|) with Δ = cos θo − cos θi. With δ = 5e-9 the
worst pair over the check's directions is ~1e-8: above the lab's tolerance
(rounding, 1e-9) and below 100 times it.
"""

from __future__ import annotations

import numpy as np

from radiometry import checks
from radiometry.brdfs import Lambert

DELTA = 5e-9


class SlightlyNonReciprocal:
    """Lambert (kd) times 1 + δ (cos θo − cos θi): not reciprocal by a relative 2 δ |cos θo − cos θi|."""

    def __init__(self, kd=0.5, delta=DELTA):
        self.base = Lambert(kd=kd)
        self.delta = delta

    def eval(self, wo, wi):
        return self.base.eval(wo, wi) * (1.0 + self.delta * (wo[..., 2] - wi[..., 2]))


def _asymmetry(wo, wi, delta=DELTA):
    a = 1.0 + delta * (wo[2] - wi[2])
    b = 1.0 + delta * (wi[2] - wo[2])
    return abs(a - b) / max(a, b)


def test_check_flags_a_small_asymmetry_at_its_tolerance():
    rec = checks.reciprocity(SlightlyNonReciprocal())
    assert not rec.reciprocal, rec
    # The measured worst asymmetry is the model's, at the pair the check names.
    expected = _asymmetry(np.array(rec.wo), np.array(rec.wi))
    assert abs(rec.max_relative_error - expected) <= 1e-6 * expected
    assert 1e-9 < rec.max_relative_error < 1e-7


def test_same_asymmetry_passes_a_100x_looser_tolerance():
    assert checks.reciprocity(SlightlyNonReciprocal(), rtol=100 * checks._RECIPROCITY_RTOL).reciprocal


def test_reciprocal_models_still_pass():
    assert checks.reciprocity(Lambert(kd=0.5)).reciprocal
    assert checks.reciprocity(SlightlyNonReciprocal(delta=0.0)).reciprocal
