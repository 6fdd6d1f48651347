"""The mirror at its horizon: the sample and the closed-form albedo agree, and below it a sample is masked.

Pins the survivors of a seed-1 mutation run of ``brdfs/mirror.py``
(``python -m experiments.mutate --module radiometry/brdfs/mirror.py --seed 1
--max-mutants 12``): the sample's horizon test moved (``>=`` to ``>``, 1e-307
to 2e-307) and the value below the horizon set to 1 instead of 0 all passed
the suite before.
"""

import numpy as np
import pytest

from radiometry.brdfs import MODELS

MIRROR = MODELS["mirror"]


@pytest.mark.parametrize("cos_o", [5e-308, 1e-307, 1.5e-307, 3e-307, 1e-300, 0.5])
def test_the_sample_weight_is_the_albedo_down_to_the_horizon(cos_o):
    # A delta lobe's albedo is its one sample's weight (f cos / pdf): the two code paths must agree,
    # on both sides of the horizon where 1 / cos stops being representable.
    brdf = MIRROR(ks=0.7)
    wo = np.array([[np.sqrt(1.0 - cos_o * cos_o), 0.0, cos_o]])
    s = brdf.sample(wo, np.full((1, 2), 0.5))
    # weight = (ks / cos) cos / 1: two roundings, so within 2 ulp of ks (and exactly 0 where both are 0).
    albedo = brdf.albedo(wo)[0]
    assert abs(s.weight[0] - albedo) <= 2 * np.spacing(albedo), (s.weight, albedo)
    assert s.wi[0, 2] == cos_o


def test_below_the_horizon_a_sample_is_masked():
    # Invalid samples are masks (design card convention 3): value 0 and pdf 0, not an exception.
    wo = np.array([[0.6, 0.0, -0.8], [0.0, 0.0, -1.0]])
    s = MIRROR(ks=(0.9, 0.5, 0.2)).sample(wo, np.full((2, 2), 0.5))
    assert np.all(s.value == 0.0) and np.all(s.pdf == 0.0) and np.all(s.weight == 0.0)


def test_a_delta_lobe_has_zero_width():
    # The unseen-lobe check and the estimator planning read lobe_width(); a delta lobe is a point.
    assert MIRROR().lobe_width() == 0.0
