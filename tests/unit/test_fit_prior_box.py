"""The fit's prior box, probed at both ends, and the log-likelihood pinned by hand.

The log-posterior is the log-likelihood inside the box of the priors (in
sampling coordinates: ln v for log-uniform parameters) and -inf outside.
Each bound of every fitted parameter of every model is probed one ulp
outside (-inf), on the bound and a hair inside (finite); the walkers'
start is refused outside the box; a chain whose posterior presses against
a bound never leaves it. The likelihood of a two-row table is computed
here with ``math`` from its formula, independently of the fit module.
"""

import math
import warnings

import numpy as np
import pytest

from radiometry import fit as fitmod
from radiometry.brdfs import MODELS
from radiometry.fit import ConvergenceWarning, FitModel, fit
from radiometry.measurements import MeasurementTable

# Two rows of f_r readings with known sigma: any finite reading gives a
# finite Gaussian log-likelihood, so -inf can only come from the box.
WO = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
WI = np.array([[0.0, 0.6, 0.8], [-0.6, 0.0, 0.8]])
TINY = MeasurementTable.from_vectors(WO, WI, f_r=[0.15, 0.2], sigma=[0.05, 0.02])
MODEL_PARAMS = [(m, n) for m in MODELS for n in FitModel(m).names]


def _post(model):
    return FitModel(model).posterior(TINY)


@pytest.mark.parametrize("model, name", MODEL_PARAMS)
def test_log_posterior_is_minus_inf_just_outside_each_bound_and_finite_inside(model, name):
    post = _post(model)
    j = post.names.index(name)
    # Every other coordinate at its lower bound: kd = ks = 0 there, so a
    # cross-parameter constraint (kd + ks <= 1) cannot be what refuses.
    base = post.lower.copy()
    hair = 1e-9 * (post.upper[j] - post.lower[j])
    for bound, outward in ((post.upper[j], np.inf), (post.lower[j], -np.inf)):
        x = np.tile(base, (3, 1))
        x[0, j] = np.nextafter(bound, outward)
        x[1, j] = bound
        x[2, j] = bound - hair if outward > 0 else bound + hair
        lp = post(x)
        assert lp[0] == -np.inf, f"{model} {name}: finite one ulp beyond the bound {bound!r}"
        assert np.all(np.isfinite(lp[1:])), f"{model} {name}: {lp[1:]} on / just inside the bound {bound!r}"


@pytest.mark.parametrize("model", list(MODELS))
def test_box_bounds_are_the_priors_in_sampling_coordinates(model):
    post = _post(model)
    for j, name in enumerate(post.names):
        prior = FitModel(model).priors[name]
        lo, hi = (math.log(prior.low), math.log(prior.high)) if prior.kind == "log-uniform" else (prior.low, prior.high)
        assert (post.lower[j], post.upper[j]) == (lo, hi)


def test_relative_noise_coordinate_is_boxed_too():
    table = MeasurementTable.from_vectors(WO, WI, f_r=[0.15, 0.2])
    post = FitModel("lambert").posterior(table)
    assert post.names == ["kd", "log_sigma"]
    lo, hi = math.log(1e-4), 0.0
    x = np.array([[0.5, np.nextafter(hi, np.inf)], [0.5, hi], [0.5, lo], [0.5, np.nextafter(lo, -np.inf)]])
    lp = post(x)
    assert lp[0] == -np.inf and lp[3] == -np.inf
    assert np.all(np.isfinite(lp[1:3]))


def test_walkers_started_outside_the_box_are_refused_by_name():
    post = _post("ggx")
    x0 = post.lower + 0.5 * (post.upper - post.lower)
    x0[2] = np.nextafter(post.upper[2], np.inf)  # F0 one ulp above 1
    with pytest.raises(ValueError, match=r"start F0 = 1 lies outside its prior \('uniform', 0.0, 1.0\)"):
        fitmod._ball(post, x0, 8, np.random.default_rng(0))
    x0[2] = post.upper[2]
    p = fitmod._ball(post, x0, 64, np.random.default_rng(0))  # on the bound: reflected inward
    assert np.all(post.inside(p)) and np.all(np.isfinite(post(p)))
    assert np.any(p[:, 2] < post.upper[2])


def test_a_chain_against_a_bound_never_leaves_the_box():
    # kd = 1 is the upper bound: half the posterior's proposals fall beyond it.
    rows = 40
    rng = np.random.default_rng(3)
    wo = np.column_stack([np.zeros(rows), np.zeros(rows), np.ones(rows)])
    wi = np.column_stack([rng.uniform(-0.5, 0.5, rows), np.zeros(rows), np.ones(rows)])
    sigma = np.full(rows, 0.01)
    table = MeasurementTable.from_vectors(wo, wi, f_r=1.0 / math.pi + sigma * rng.standard_normal(rows), sigma=sigma)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = fit(table, FitModel("lambert"), walkers=8, steps=400, seed=1, waic_draws=20, ppc_draws=100)
    kd = r.samples[:, 0]
    assert np.all((kd >= 0.0) & (kd <= 1.0))
    # The chain did press on the bound (else the test would show nothing).
    assert kd.max() > 0.995 and r.summary["kd"]["p97.5"] > 0.99


def test_log_likelihood_of_a_tiny_table_by_hand():
    kd = 0.45
    m = kd / math.pi  # Lambert: f_r = kd / pi for every pair of directions
    expected = sum(-0.5 * ((y - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2.0 * math.pi)
                   for y, s in ((0.15, 0.05), (0.2, 0.02)))
    post = FitModel("lambert").posterior(TINY)
    assert post(np.array([[kd]]))[0] == pytest.approx(expected, rel=1e-14)

    counts = MeasurementTable.from_vectors(WO, WI, counts=[3, 0], expected_per_unit=[20.0, 5.0])
    mu = [20.0 * m, 5.0 * m]
    expected = (3 * math.log(mu[0]) - mu[0] - math.log(math.factorial(3))) + (0 - mu[1] - math.log(1.0))
    assert FitModel("lambert").posterior(counts)(np.array([[kd]]))[0] == pytest.approx(expected, rel=1e-14)

    relative = MeasurementTable.from_vectors(WO, WI, radiance=[0.3, 0.1], irradiance=[2.0, 0.5])
    s_rel = 0.2
    expected = 0.0
    for y, e in ((0.3, 2.0), (0.1, 0.5)):
        mean, sd = e * m, s_rel * e * m
        expected += -0.5 * ((y - mean) / sd) ** 2 - math.log(sd) - 0.5 * math.log(2.0 * math.pi)
    got = FitModel("lambert").posterior(relative)(np.array([[kd, math.log(s_rel)]]))[0]
    assert got == pytest.approx(expected, rel=1e-14)
