"""A fit's reported times add up and lie within the wall time measured around the call.

Mutation testing found ``total_seconds = t_end - t_start`` turned into a sum
surviving: no test compared the reported times with a clock.
"""

import time

import pytest

from radiometry import gonio
from radiometry.brdfs import make_brdf
from radiometry.fit import FitModel, fit


@pytest.mark.filterwarnings("ignore::radiometry.fit.ConvergenceWarning")  # a short chain by design
def test_fit_times_add_up_within_the_wall_time():
    grid = gonio.grid(theta_i=[10, 50], phi_i=[0], theta_o=[0, 30, 60], phi_o=[0])
    table = gonio.measure(make_brdf("lambert", kd=0.4), grid, noise="gaussian", sigma_rel=0.1,
                          report_sigma=True, seed=0)
    t0 = time.perf_counter()
    r = fit(table, FitModel("lambert"), walkers=8, steps=10, seed=5, waic_draws=20)
    wall = time.perf_counter() - t0
    t = r.timing
    assert 0 <= t["map_seconds"] and 0 <= t["mcmc_seconds"]
    assert t["map_seconds"] + t["mcmc_seconds"] <= t["total_seconds"] <= wall
