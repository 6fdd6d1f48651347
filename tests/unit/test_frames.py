"""Frames: orthonormality on every normal, stable angles, reflection, half vectors."""

import warnings

import numpy as np
import pytest

from radiometry.frames import (
    Frame,
    coordinate_system,
    dot,
    half_vector,
    reflect,
    spherical_angles,
    spherical_direction,
    tan2_theta,
)


def _orthonormality_error(s, t, n):
    errs = [
        np.abs(dot(s, s) - 1), np.abs(dot(t, t) - 1), np.abs(dot(n, n) - 1),
        np.abs(dot(s, t)), np.abs(dot(s, n)), np.abs(dot(t, n)),
        # right-handed: s x t = n
        np.linalg.norm(np.cross(s, t) - n, axis=-1),
    ]
    return max(float(e.max()) for e in errs)


def test_onb_orthonormal_on_a_million_random_normals():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(1_000_000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    s, t = coordinate_system(n)
    assert _orthonormality_error(s, t, n) < 1e-15 * 4  # a few ulps of 1


@pytest.mark.parametrize("eps", [0.0, 1e-8, 1e-12, 1e-16, 1e-300])
def test_onb_near_minus_z(eps):
    # Normals within eps of -z, where the naive 1 / (1 + z) construction breaks down.
    n = np.array([[eps, 0.0, -1.0], [0.0, eps, -1.0], [eps, eps, -1.0], [-eps, eps, -1.0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    s, t = coordinate_system(n)
    assert _orthonormality_error(s, t, n) < 4e-15
    assert np.all(np.isfinite(s)) and np.all(np.isfinite(t))


def test_frame_round_trip_and_tangent_hint():
    rng = np.random.default_rng(2)
    n = rng.normal(size=(1000, 3))
    tangent = rng.normal(size=(1000, 3))
    f = Frame.from_normal_tangent(n, tangent)
    assert _orthonormality_error(f.s, f.t, f.n) < 1e-14
    # s lies in the plane of n and the hint, on the hint's side.
    assert np.all(dot(f.s, tangent) > 0)
    v = rng.normal(size=(1000, 3))
    np.testing.assert_allclose(f.to_world(f.to_local(v)), v, atol=1e-14)


def test_tangent_parallel_to_normal_falls_back():
    n = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    f = Frame.from_normal_tangent(n, n * 3.0)
    assert _orthonormality_error(f.s, f.t, f.n) < 1e-15
    f0 = Frame.from_normal_tangent(n, np.zeros(3))
    assert _orthonormality_error(f0.s, f0.t, f0.n) < 1e-15


def test_zero_normal_is_rejected():
    with pytest.raises(ValueError, match="normal"):
        Frame.from_normal([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="normal.*finite"):
        Frame.from_normal([np.nan, 0.0, 1.0])


def test_spherical_angles_stable_at_poles():
    theta = np.array([0.0, 1e-9, 1e-4, np.pi / 2, np.pi - 1e-9, np.pi])
    w = spherical_direction(theta, 0.3)
    th, ph = spherical_angles(w)
    # arccos(cos 1e-9) would return 0: atan2 keeps the angle to full relative precision.
    np.testing.assert_allclose(th, theta, rtol=1e-12, atol=1e-300)


def test_tan2_theta_from_components():
    w = spherical_direction(np.array([1e-6, 0.5, np.pi / 2]), 0.0)
    t2 = tan2_theta(w)
    np.testing.assert_allclose(t2[:2], np.tan([1e-6, 0.5]) ** 2, rtol=1e-12)
    assert t2[2] > 1e30  # cos(pi/2) is 6e-17 in float64, not 0
    assert tan2_theta(np.array([1.0, 0.0, 0.0])) == np.inf


def test_reflect():
    w = np.array([0.3, -0.4, np.sqrt(1 - 0.25)])
    np.testing.assert_allclose(reflect(w), [-0.3, 0.4, w[2]])
    n = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(reflect(w, n), [-0.3, -0.4, -w[2]])


def test_half_vector_degenerate():
    wo = np.array([[0.0, 0.6, 0.8], [0.0, 0.0, 1.0]])
    wi = -wo
    h, valid = half_vector(wo, wi)
    assert not valid.any()
    assert np.all(np.isfinite(h))
    h, valid = half_vector(wo, wo)
    assert valid.all()
    np.testing.assert_allclose(h, wo)


def test_single_vectors_broadcast_against_batches():
    # Kernels reuse a single row for every output row instead of copying it; the results
    # must equal those of the explicitly broadcast inputs, also for read-only and
    # warn-on-write (np.broadcast_arrays) operands.
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    one = Frame.from_normal_tangent([0.2, -0.3, 0.9], [1.0, 0.0, 0.0])
    many = Frame(*(np.broadcast_to(x, v.shape).copy() for x in (one.s, one.t, one.n)))
    np.testing.assert_array_equal(one.to_world(v), many.to_world(v))
    np.testing.assert_array_equal(one.to_local(v), many.to_local(v))
    f = Frame.from_normal_tangent(v, 0.0)
    np.testing.assert_array_equal(f.s, Frame.from_normal(v).s)
    f1 = Frame.from_normal_tangent(v[0], v[1:])
    assert f1.n.shape == (49, 3)
    f49 = Frame.from_normal_tangent(np.broadcast_to(v[0], (49, 3)), v[1:])
    np.testing.assert_array_equal(f1.s, f49.s)
    ro = v.copy()
    ro.flags.writeable = False
    a, b = np.broadcast_arrays(v[:1], v[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(dot(ro, v[0]), dot(v, np.broadcast_to(v[0], v.shape).copy()))
        assert dot(a, b).shape == (1,)
        h, valid = half_vector(v[0], ro)
        assert h.shape == (50, 3) and valid.shape == (50,)
