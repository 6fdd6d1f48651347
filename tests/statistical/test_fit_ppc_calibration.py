"""The posterior predictive check over many simulated data sets: false alarms and power.

When the fitted model is the one that made the data, the posterior
predictive p-value of the chi-square discrepancy (Gelman, Meng & Stern
1996) is close to uniform for a well-identified model (one parameter, 30
rows: its realized-discrepancy conservativeness is of order K/N), so the
fraction of data sets with p < 0.05 (and < 0.01, the warning's level)
must not exceed the nominal rate: each count is tested with a one-sided
exact binomial test, and the p-values against U(0, 1) with a
Kolmogorov-Smirnov test; the three tests share α = 0.01, Šidák-corrected.
When the model cannot follow the data (Lambert fitted to a Blinn-Phong
lobe), every data set must be flagged. Everything is seeded.
"""

import warnings

import numpy as np
from scipy import stats

from radiometry import gonio
from radiometry.brdfs import make_brdf
from radiometry.fit import MISFIT_P, ConvergenceWarning, FitModel, MisspecificationWarning, fit

ALPHA = 0.01
GRID = gonio.grid(theta_i=[10, 40, 70], phi_i=[0], theta_o=[0, 20, 40, 60, 80], phi_o=[0, 180])


def _p_values(brdf, datasets, seed):
    out = []
    for data_seed, fit_seed in (s.generate_state(2) for s in np.random.SeedSequence(seed).spawn(datasets)):
        table = gonio.measure(brdf, GRID, noise="gaussian", sigma_rel=0.05, seed=int(data_seed))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # short chains by design
            warnings.simplefilter("ignore", MisspecificationWarning)  # counted here instead
            r = fit(table, FitModel("lambert"), walkers=4, steps=300, seed=int(fit_seed), map_starts=1,
                    waic_draws=10, ppc_draws=200)
        out.append(r.goodness_of_fit["ppc_p_value"])
    return np.array(out)


def test_the_true_model_raises_no_more_false_alarms_than_nominal():
    """50 Lambert data sets fitted with Lambert; ~60 s."""
    p = _p_values(make_brdf("lambert", kd=0.5), 50, seed=11)
    alpha_each = 1.0 - (1.0 - ALPHA) ** (1.0 / 3)
    for level in (0.05, MISFIT_P):
        k = int(np.sum(p < level))
        tail = stats.binomtest(k, len(p), level, alternative="greater").pvalue
        assert tail > alpha_each, f"{k} of {len(p)} p-values below {level} (binomial p = {tail:.2g})"
    ks = stats.kstest(p, "uniform").pvalue
    assert ks > alpha_each, f"p-values are not uniform (KS p = {ks:.2g}): {np.sort(p)}"


def test_a_model_that_cannot_follow_the_data_is_always_flagged():
    """10 Blinn-Phong data sets (a specular lobe) fitted with Lambert; ~12 s."""
    p = _p_values(make_brdf("blinn-phong", kd=0.3, ks=0.5, n=40.0), 10, seed=12)
    assert np.all(p < MISFIT_P), p
