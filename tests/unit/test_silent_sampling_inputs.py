"""Inputs of the sampling layer that used to be clipped, dropped or defaulted in silence.

Each case below returned a plausible number before (a probability of 1.5
clipped, a NaN density turned into 0, a third column of ``u`` dropped, a
``True`` seed taken as seed 1, a 4 GiB allocator setting wrapped to 0);
now each is a ``ValueError`` that names the argument. The valid-input
cases pin values derived by hand, so the checks cannot have changed them.
"""

from __future__ import annotations

import numpy as np
import pytest

from radiometry import samplers, warps
from radiometry.allocator import retain_freed_memory
from radiometry.distributions import Distribution1D, Distribution2D
from radiometry.validation import as_array


# -- split_unit: the lobe choice -------------------------------------------

@pytest.mark.parametrize("p", [1.5, -0.5, np.nan])
def test_split_unit_rejects_a_probability_outside_the_unit_interval(p):
    with pytest.raises(ValueError, match=r"p_first must be"):
        warps.split_unit(np.array([0.2, 0.9]), p)


@pytest.mark.parametrize("u", [1.7, -0.3, np.nan])
def test_split_unit_rejects_a_number_outside_the_unit_interval(u):
    with pytest.raises(ValueError, match=r"u0 must be"):
        warps.split_unit(np.array([0.5, u]), 0.5)


def test_split_unit_valid_input_is_the_remapping_formula():
    # u < p: u / p; else (u - p) / (1 - p), by hand for p = 0.25.
    first, r = warps.split_unit(np.array([0.0, 0.125, 0.25, 0.625]), 0.25)
    assert first.tolist() == [True, True, False, False]
    assert r.tolist() == [0.0, 0.5, 0.0, 0.5]


# -- warps -----------------------------------------------------------------

SQUARE_WARPS = [
    warps.square_to_uniform_disk_concentric,
    warps.square_to_uniform_sphere,
    warps.square_to_uniform_hemisphere,
    warps.square_to_cosine_hemisphere,
    warps.square_to_uniform_triangle,
    lambda u: warps.square_to_uniform_cone(u, 0.5),
]


@pytest.mark.parametrize("warp", SQUARE_WARPS)
def test_warps_reject_a_third_column(warp):
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 2\)"):
        warp(np.array([[0.5, 0.5, 0.9]]))


@pytest.mark.parametrize("warp", SQUARE_WARPS)
@pytest.mark.parametrize("bad", [1.5, -0.25, np.nan])
def test_warps_reject_points_off_the_unit_square(warp, bad):
    with pytest.raises(ValueError, match=r"u must be"):
        warp(np.array([[0.5, 0.5], [bad, 0.5]]))


def test_sphere_warp_keeps_its_values_on_valid_points():
    # u = (0.25, 0.25): z = 1 - 2u0 = 0.5, r = sqrt(4 u0 (1 - u0)) = sqrt(0.75), phi = pi/2.
    d = warps.square_to_uniform_sphere(np.array([0.25, 0.25]))
    np.testing.assert_allclose(d, [0.0, np.sqrt(0.75), 0.5], atol=1e-15)


@pytest.mark.parametrize("cos_cutoff", [1.0, 2.0, -1.5, np.nan])
def test_cone_rejects_a_cutoff_outside_its_range(cos_cutoff):
    with pytest.raises(ValueError, match=r"cos_cutoff must be"):
        warps.square_to_uniform_cone(np.array([0.5, 0.5]), cos_cutoff)
    with pytest.raises(ValueError, match=r"cos_cutoff must be"):
        warps.square_to_uniform_cone_pdf(np.array([0.0, 0.0, 1.0]), cos_cutoff)


@pytest.mark.parametrize("pdf, point", [
    (warps.square_to_uniform_sphere_pdf, [np.nan, 0.0, 1.0]),
    (warps.square_to_uniform_hemisphere_pdf, [0.0, np.nan, 1.0]),
    (warps.square_to_cosine_hemisphere_pdf, [0.0, 0.0, np.nan]),
    (lambda v: warps.square_to_uniform_cone_pdf(v, 0.5), [0.0, 0.0, np.nan]),
    (warps.square_to_uniform_disk_concentric_pdf, [np.nan, 0.0]),
    (warps.square_to_uniform_triangle_pdf, [0.25, np.nan]),
])
def test_densities_reject_nan_instead_of_returning_zero(pdf, point):
    with pytest.raises(ValueError, match=r"must be finite"):
        pdf(np.array(point))


def test_cosine_density_keeps_its_value():
    # cos(theta) / pi at theta = 60 degrees.
    v = np.array([np.sqrt(0.75), 0.0, 0.5])
    assert warps.square_to_cosine_hemisphere_pdf(v) == pytest.approx(0.5 / np.pi, rel=1e-15)


# -- piecewise-constant tables ---------------------------------------------

@pytest.mark.parametrize("u", [1.5, -1.0, np.nan])
def test_distribution_1d_rejects_u_outside_the_unit_interval(u):
    with pytest.raises(ValueError, match=r"u must be"):
        Distribution1D([1.0, 3.0]).sample_continuous([0.5, u])


def test_distribution_1d_inverts_its_cdf_on_valid_u():
    # f = (1, 3): cdf edges 0, 1/4, 1; u = 5/8 lies halfway through bin 1 -> x = 3/4, p = 3 / 2.
    x, pdf, j = Distribution1D([1.0, 3.0]).sample_continuous([0.625])
    assert (x[0], pdf[0], j[0]) == (0.75, 1.5, 1)


def test_distribution_2d_rejects_a_third_column():
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 2\)"):
        Distribution2D([[1.0, 2.0]]).sample_continuous([0.3, 0.3, 0.9])


def test_distribution_2d_rejects_u_off_the_square():
    with pytest.raises(ValueError, match=r"u must be"):
        Distribution2D([[1.0, 2.0]]).sample_continuous([[0.3, 1.25]])


def test_distribution_2d_wrong_shape_is_a_value_error():
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 2\)"):
        Distribution2D([[1.0, 2.0]]).sample_continuous([0.3])


@pytest.mark.parametrize("table, point", [
    (Distribution1D([1.0, 3.0]), [np.nan]),
    (Distribution2D([[1.0, 2.0]]), [np.nan, 0.5]),
])
def test_distribution_densities_reject_nan(table, point):
    with pytest.raises(ValueError, match=r"must be finite"):
        table.pdf(point)


# -- point sets ------------------------------------------------------------

@pytest.mark.parametrize("seed", [True, False, np.True_])
def test_a_bool_is_not_a_seed(seed):
    with pytest.raises(ValueError, match=r"seed must be"):
        samplers.as_generator(seed)


@pytest.mark.parametrize("kw, name", [
    (dict(n=True), "n"), (dict(d=True), "d"), (dict(n=2.0), "n"), (dict(d=0), "d"),
])
def test_points_reject_bools_and_floats_as_counts(kw, name):
    args = dict(kind="sobol", n=4, d=2, rng=0) | kw
    with pytest.raises(ValueError, match=rf"{name} must be a"):
        samplers.points(**args)


@pytest.mark.parametrize("kind", samplers.KINDS)
@pytest.mark.parametrize("kw, name", [
    (dict(sets=-1), "sets"), (dict(n=2.5), "n"), (dict(d=0), "d"), (dict(sets=True), "sets"),
])
def test_point_sets_check_their_counts(kind, kw, name):
    args = dict(kind=kind, sets=2, n=4, d=2, rng=0) | kw
    with pytest.raises(ValueError, match=rf"{name} must be a"):
        samplers.point_sets(**args)


@pytest.mark.parametrize("kind", samplers.KINDS)
def test_zero_point_sets_is_an_empty_array(kind):
    assert samplers.point_sets(kind, 0, 4, 3, 0).shape == (0, 4, 3)


@pytest.mark.parametrize("func", [samplers.independent, samplers.stratified, samplers.sobol])
def test_the_kind_functions_check_their_counts(func):
    with pytest.raises(ValueError, match=r"n must be a non-negative integer, got -1"):
        func(-1, 2, np.random.default_rng(0))


def test_points_keep_their_bits():
    # The checks sit in front of the same generator calls: the independent
    # kind is the Generator's own stream.
    assert np.array_equal(samplers.points("independent", 5, 3, 7), np.random.default_rng(7).random((5, 3)))


# -- validation ------------------------------------------------------------

def test_complex_input_is_rejected_not_truncated():
    with pytest.raises(ValueError, match=r"x must be real"):
        as_array("x", np.array([1.0 + 2.0j]))


def test_check_unit_accepts_both_ends_and_names_the_culprit():
    from radiometry.validation import check_unit  # new here: imported inside so the file runs on older trees

    assert check_unit("u", [0.0, 1.0]).tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match=r"u must be in \[0, 1\], got 1\.5"):
        check_unit("u", [0.0, 1.5])


# -- allocator -------------------------------------------------------------

@pytest.mark.parametrize("kw", [dict(top_pad=4 << 30), dict(trim=-1), dict(mmap_threshold=1.5),
                                dict(mmap_threshold=True)])
def test_allocator_settings_beyond_a_c_int_are_errors(kw):
    # ctypes would wrap 4 GiB to 0, which mallopt accepts and reports as success.
    with pytest.raises(ValueError, match=next(iter(kw))):
        retain_freed_memory(**kw)


def test_sobol_dimension_limit_names_the_argument():
    from scipy.stats import qmc

    with pytest.raises(ValueError, match=rf"d must be at most {qmc.Sobol.MAXDIM} for sobol points"):
        samplers.points("sobol", 4, qmc.Sobol.MAXDIM + 1, 0)
