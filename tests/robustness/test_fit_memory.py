"""The fit's working memory does not grow with walkers × rows.

The log-posterior sums each walker over blocks of ``EVAL_ROWS`` rows, and
WAIC, the predictive check and the predictive bands work on blocks of at
most ``BLOCK_ELEMENTS`` draws × rows. Tiny blocks must give the values of
one block (to rounding of the sums) and a walker's value must not depend
on the walkers evaluated beside it; peak memory is measured with
tracemalloc, which sees numpy's allocations.
"""

import math
import tracemalloc
import warnings

import numpy as np
import pytest
from scipy import stats

from radiometry import fit as fitmod
from radiometry.fit import ConvergenceWarning, FitModel, fit
from radiometry.measurements import MeasurementTable


def _table(n, seed=0, sigma=True):
    rng = np.random.default_rng(seed)
    wo = rng.normal(size=(n, 3))
    wo[:, 2] = np.abs(wo[:, 2]) + 0.1
    wi = rng.normal(size=(n, 3))
    wi[:, 2] = np.abs(wi[:, 2]) + 0.1
    s = np.full(n, 0.02)
    f_r = 0.5 / math.pi + s * rng.standard_normal(n)
    return MeasurementTable.from_vectors(wo, wi, f_r=f_r, sigma=s if sigma else None)


def _peak(call):
    """Peak traced bytes of ``call()`` above what was allocated before it."""
    call()  # compile kernels and fill caches outside the measurement
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        call()
        return tracemalloc.get_traced_memory()[1] - before
    finally:
        tracemalloc.stop()


def test_small_blocks_give_the_same_values(monkeypatch):
    t = _table(50, sigma=False)
    model = FitModel("lambert")
    X = np.array([[0.45, math.log(0.05)], [0.5, math.log(0.04)], [0.55, math.log(0.06)], [1.5, -3.0]])
    whole = model.posterior(t)
    lp, rows = whole(X), whole.log_likelihood_rows(X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = fit(t, model, walkers=4, steps=60, seed=2, waic_draws=20, ppc_draws=100)
    pred = r.predict(t, draws=30, seed=1)
    monkeypatch.setattr(fitmod, "EVAL_ROWS", 7)
    monkeypatch.setattr(fitmod, "BLOCK_ELEMENTS", 16)
    post = model.posterior(t)
    assert len(list(post.blocks(post.models(X)))) == 13  # 4 walkers x 4 rows per block: 50 rows in 13
    # Independent formula: the Gaussian log density with sd = sigma_rel * kd / pi.
    m = X[:3, :1] / math.pi
    expected = stats.norm.logpdf(t.value, m, np.exp(X[:3, 1:]) * m).sum(axis=1)
    np.testing.assert_allclose(post(X)[:3], expected, rtol=1e-13)
    np.testing.assert_allclose(post(X)[:3], lp[:3], rtol=1e-14)
    assert post(X)[3] == -np.inf
    np.testing.assert_array_equal(post.log_likelihood_rows(X), rows)
    # A walker's value does not depend on the walkers beside it.
    np.testing.assert_array_equal(post(X), [post(X[w : w + 1])[0] for w in range(len(X))])
    # WAIC and the chi-square of the same draws, from the small blocks.
    x = np.clip(post.to_x(r.samples), post.lower, post.upper)
    x_map = post.to_x([r.map[n] for n in r.names])
    _, pointwise = fitmod._criteria(post, x, r.max_log_likelihood, 20)
    np.testing.assert_allclose(pointwise, r.pointwise_waic, rtol=1e-12)
    gof = fitmod._goodness_of_fit(post, x_map, x, 100, np.random.default_rng(0))
    assert gof["chi2"] == pytest.approx(r.goodness_of_fit["chi2"], rel=1e-12)
    small_pred = r.predict(t, draws=30, seed=1)
    # Noise-free summaries do not depend on the blocks; replicated ones are other draws.
    for key in ("data", "median", "lo68", "hi68"):
        np.testing.assert_allclose(small_pred[key], pred[key], rtol=1e-12)
    assert all(small_pred[k].shape == (50,) for k in pred)


def test_the_log_posterior_does_not_allocate_walkers_times_rows():
    n, walkers = 200_000, 32
    post = FitModel("lambert").posterior(_table(n))
    X = np.linspace(0.3, 0.7, walkers)[:, None]
    peak = _peak(lambda: post(X))
    # On main the (walkers, rows) predictions alone were 51 MB.
    assert peak < walkers * n * 8 / 8, f"peak {peak / 1e6:.1f} MB"
    assert peak < 8 * fitmod.EVAL_ROWS * 8 * 4, f"peak {peak / 1e6:.1f} MB"


def _fit_peak(n):
    t = _table(n)

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            fit(t, FitModel("lambert"), walkers=4, steps=10, seed=0, map_starts=1, waic_draws=10, ppc_draws=100)

    return _peak(run)


@pytest.mark.slow
def test_a_fit_of_a_million_rows_stays_within_bounded_memory():
    """10^4 and 10^6 rows: the peak above the table grows by a few per-row vectors only; ~2 min."""
    small, large = _fit_peak(10_000), _fit_peak(1_000_000)
    # Per-row vectors (log-likelihood constants, pointwise WAIC, its terms)
    # are at most ~10 floats a row; blocks add a fixed few tens of MB.
    assert large - small < 10 * 8 * 1_000_000, f"10^4 rows: {small / 1e6:.1f} MB, 10^6 rows: {large / 1e6:.1f} MB"
    assert large < 4 * 8 * 1_000_000 * 4, f"peak {large / 1e6:.1f} MB for 10^6 rows"
