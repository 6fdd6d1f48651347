"""A fit says what it held, how well the model explains the data, and warns when it cannot.

Held parameters are checked against the defaults of a model built with no
arguments; the chi-square against one computed here with numpy from the
residuals at the reported optimum; the posterior predictive p-value
(Gelman, Meng & Stern 1996) against an independent Monte Carlo estimate
of it from the fit's samples. GGX data fitted with GGX must not be flagged,
GGX data fitted with isotropic Blinn-Phong must be.
"""

import json
import math
import warnings

import numpy as np
import pytest

from radiometry import gonio
from radiometry.brdfs import make_brdf
from radiometry.cli import main
from radiometry.fit import MISFIT_P, ConvergenceWarning, FitModel, MisspecificationWarning, fit
from radiometry.measurements import MeasurementTable

GRID = gonio.grid(theta_i=[20, 45, 70], phi_i=[0, 90], theta_o=np.linspace(0, 80, 9), phi_o=[0, 90, 180, 270])
GGX = make_brdf("ggx", alpha_x=0.1, alpha_y=0.3, F0=0.9)


def _quiet_fit(table, model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # short chains by design
        return fit(table, model, **kw)


# -- held parameters ------------------------------------------------------------------------

@pytest.mark.parametrize("model, fitted", [
    ("ggx", ["alpha_x"]),
    ("blinn-phong", ["n"]),
    ("ward", ["kd", "ks", "alpha_x", "alpha_y"]),
    ("lambert", ["kd"]),
])
def test_parameters_neither_fitted_nor_fixed_are_listed_with_their_values(model, fitted):
    m = FitModel(model, fit=fitted)
    defaults = make_brdf(model).params()  # a model built with no arguments: its defaults
    expected = {n: v for n, v in defaults.items() if n not in fitted}
    assert m.held == expected
    assert m.to_dict()["held"] == expected
    lines = m.held_notes()
    assert len(lines) == len(expected)
    for name, value in expected.items():
        assert any(f"{name} is neither fitted nor fixed: held at its default {value!r}" in line for line in lines)


def test_held_values_are_what_the_likelihood_uses():
    table = gonio.measure(GGX, GRID, noise="gaussian", sigma_rel=0.03, seed=1)
    held = FitModel("ggx", fit=["alpha_x"])
    assert held.held == {"alpha_y": 0.1, "F0": 1.0, "masking": "height-correlated"}
    explicit = FitModel("ggx", fit=["alpha_x"], fixed=held.held)
    assert explicit.held == {}
    x = np.log([[0.05], [0.1], [0.3]])
    np.testing.assert_array_equal(held.posterior(table)(x), explicit.posterior(table)(x))


def test_fixing_a_parameter_takes_it_off_the_held_list():
    m = FitModel("ggx", fit=["alpha_x", "alpha_y"], fixed={"F0": 0.9})
    assert m.held == {"masking": "height-correlated"}


def test_a_log_sigma_prior_for_a_table_with_known_noise_is_an_error():
    table = gonio.measure(GGX, GRID, noise="poisson", exposure=1e-6, seed=1)
    with pytest.raises(ValueError, match="prior for log_sigma was given, but the table's noise is known"):
        FitModel("ggx", priors={"log_sigma": ("uniform", -5.0, 0.0)}).posterior(table)


# -- goodness of fit ----------------------------------------------------------------------------

def _predictions(result, table, values):
    return table.scale() * make_brdf(result.model_name, **result.fit_model.fixed, **values).eval(table.wo, table.wi)


@pytest.mark.parametrize("noise", ["gaussian", "gaussian-relative", "poisson"])
def test_chi_square_at_the_optimum_matches_numpy(noise):
    if noise == "poisson":
        table = gonio.measure(GGX, GRID, noise="poisson", exposure=1e-6, seed=2)
    else:
        table = gonio.measure(GGX, GRID, noise="gaussian", sigma_rel=0.03, report_sigma=noise == "gaussian", seed=2)
    r = _quiet_fit(table, FitModel("ggx"), walkers=8, steps=150, seed=3, waic_draws=20, ppc_draws=100)
    g = r.goodness_of_fit
    best = {n: v for n, v in r.map.items() if n != "log_sigma"}
    m = _predictions(r, table, best)
    y = table.value
    if noise == "gaussian":
        var = table.sigma**2
    elif noise == "poisson":
        var = m
    else:
        var = (math.exp(r.map["log_sigma"]) * m) ** 2
    chi2 = float(np.sum((y - m) ** 2 / var))
    assert r.likelihood == noise
    assert g["chi2"] == pytest.approx(chi2, rel=1e-10)
    assert g["dof"] == len(table) - len(r.names)
    assert g["chi2_per_dof"] == pytest.approx(chi2 / (len(table) - len(r.names)), rel=1e-10)
    assert (g["note"] is not None) == (noise == "gaussian-relative")
    assert r.to_dict()["goodness_of_fit"]["chi2"] == g["chi2"]


def _independent_p_value(result, table, rng):
    """Pr(T(y_rep, θ) >= T(y, θ)) over all posterior samples, T the chi-square, Poisson noise."""
    above = []
    for sample in result.samples:
        m = _predictions(result, table, dict(zip(result.names, sample)))
        rep = rng.poisson(m)
        above.append(np.sum((rep - m) ** 2 / m) >= np.sum((table.value - m) ** 2 / m))
    return float(np.mean(above)), len(above)


@pytest.fixture(scope="module")
def ggx_and_blinn_phong():
    """Anisotropic GGX photon counts (seed 4) fitted with GGX and with isotropic Blinn-Phong."""
    table = gonio.measure(GGX, GRID, noise="poisson", exposure=1e-6, seed=4)
    ggx = _quiet_fit(table, FitModel("ggx"), walkers=12, steps=600, seed=5, waic_draws=50)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MisspecificationWarning)
        bp = _quiet_fit(table, FitModel("blinn-phong"), walkers=12, steps=600, seed=6, waic_draws=50)
    return table, ggx, bp, [w for w in caught if issubclass(w.category, MisspecificationWarning)]


def test_the_true_model_is_not_flagged(ggx_and_blinn_phong):
    table, ggx, _, _ = ggx_and_blinn_phong
    g = ggx.goodness_of_fit
    assert not g["misspecified"] and g["warning"] is None
    assert g["ppc_p_value"] > 0.05
    assert 0.7 < g["chi2_per_dof"] < 1.3  # sd of chi2/dof over 213 dof is ~0.1
    p, n = _independent_p_value(ggx, table, np.random.default_rng(7))
    # Two Monte Carlo estimates of one probability: within 4 combined standard errors.
    se = math.sqrt(p * (1 - p) / n + p * (1 - p) / g["ppc_draws"])
    assert abs(g["ppc_p_value"] - p) <= 4 * se + 1e-12


def test_blinn_phong_on_ggx_data_is_flagged_misspecified(ggx_and_blinn_phong):
    table, _, bp, caught = ggx_and_blinn_phong
    g = bp.goodness_of_fit
    assert g["misspecified"] and g["ppc_p_value"] < MISFIT_P
    assert g["chi2_per_dof"] > 10
    assert len(caught) == 1 and str(caught[0].message) == g["warning"]
    assert "does not explain the data" in g["warning"] and "Poisson" in g["warning"]
    p, _ = _independent_p_value(bp, table, np.random.default_rng(8))
    assert p < MISFIT_P
    assert bp.to_dict()["goodness_of_fit"]["misspecified"] is True


def test_too_few_predictive_draws_are_refused():
    table = gonio.measure(GGX, GRID, noise="poisson", exposure=1e-6, seed=4)
    with pytest.raises(ValueError, match="ppc_draws must be an integer >= 100"):
        fit(table, FitModel("ggx"), walkers=8, steps=20, ppc_draws=10)


# -- the CLI: notes and the warning on stderr, the same in fit.json ------------------------------

def test_cli_fit_reports_held_parameters_and_misspecification(tmp_path, capsys):
    data = tmp_path / "ggx.csv"
    gonio.measure(GGX, GRID, noise="poisson", exposure=1e-6, seed=4).write_csv(data)
    out = tmp_path / "fit"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        code = main(["fit", str(data), "--model", "blinn-phong", "--fit", "ks", "--fix", "n=60", "--walkers", "8",
                     "--steps", "200", "--out", str(out)])
    assert code == 0
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert "radiometry fit: note: blinn-phong: kd is neither fitted nor fixed: held at its default 0.5" in err[0]
    assert any("normalization is neither fitted nor fixed: held at its default 'exact'" in line for line in err)
    warning = [line for line in err if line.startswith("radiometry fit: warning: ")]
    assert len(warning) == 1 and "does not explain the data" in warning[0]
    assert "MISSPECIFIED" in captured.out
    summary = json.loads((out / "fit.json").read_text())
    assert summary["held"] == {"kd": 0.5, "normalization": "exact"}
    assert summary["goodness_of_fit"]["misspecified"] is True
    assert warning[0] == "radiometry fit: warning: " + summary["goodness_of_fit"]["warning"]


def test_a_table_with_no_degrees_of_freedom_says_so():
    table = MeasurementTable.from_vectors([[0.0, 0.0, 1.0]], [[0.0, 0.6, 0.8]], f_r=[0.15], sigma=[0.05])
    r = _quiet_fit(table, FitModel("lambert"), walkers=4, steps=100, seed=0, waic_draws=10, ppc_draws=100)
    g = r.goodness_of_fit
    assert g["dof"] == 0 and math.isnan(g["chi2_per_dof"])
    assert "no degrees of freedom" in g["note"]
    assert r.to_dict()["goodness_of_fit"]["chi2_per_dof"] is None
