"""The sampling kernels' sine and cosine against 120-bit references (mpmath)."""

import math

import mpmath
import numba
import numpy as np
import pytest

from radiometry.trig import cis_turns, sincos_quarter

ULP1 = 2.0 ** -53  # half an ulp of 1: the rounding of a result in [0.5, 1]


def _rows_of(pair):
    """A compiled loop of the kernel ``pair(x) -> (a, b)`` over an array, (N, 2)."""
    @numba.njit
    def rows(x):
        out = np.empty((x.shape[0], 2))
        for i in range(x.shape[0]):
            out[i, 0], out[i, 1] = pair(x[i])
        return out

    return rows


_cis_rows = _rows_of(cis_turns)
_quarter_rows = _rows_of(sincos_quarter)


def _turn_cases():
    rng = np.random.default_rng(20261218)
    return np.concatenate([
        rng.random(400),                        # the warps' azimuths
        np.arange(0, 65) / 64.0,                # octant and quarter-turn boundaries, exactly
        np.nextafter(np.arange(1, 9) / 8.0, 0.0),
        -rng.random(100) * 7.0,                 # negative and several turns (rotated maps)
        rng.random(50) * 1e6,
        [0.0, -0.0, 5e-324, 1e-300, 1e-17, 1.0 - 2.0 ** -53],
    ])


def test_cis_turns_is_within_one_ulp_of_the_exact_values():
    mpmath.mp.prec = 120
    t = _turn_cases()
    got = _cis_rows(t)
    for ti, (c, s) in zip(t, got):
        phase = 2 * mpmath.pi * mpmath.mpf(float(ti))
        for value, exact in ((c, mpmath.cos(phase)), (s, mpmath.sin(phase))):
            # An absolute bound: directions are built from these, and near a
            # zero of sin or cos the relative error of any float64 angle is large.
            assert abs(mpmath.mpf(value) - exact) <= 2 * ULP1, (ti, value, float(exact))


def test_cis_turns_is_exact_at_quarter_turns_and_on_the_unit_circle():
    got = _cis_rows(np.array([0.0, 0.25, 0.5, 0.75, 1.0, -0.25, 3.0]))
    np.testing.assert_array_equal(np.abs(got), [[1, 0], [0, 1], [1, 0], [0, 1], [1, 0], [0, 1], [1, 0]])
    np.testing.assert_array_equal(np.sign(got[:4]), [[1, 0], [0, 1], [-1, 0], [0, -1]])
    c, s = _cis_rows(_turn_cases()).T
    assert np.max(np.abs(c * c + s * s - 1.0)) <= 4 * ULP1


@pytest.mark.parametrize("x", [0.0, 1e-300, 1e-8, 0.1, 0.5, math.pi / 8, math.pi / 4, -math.pi / 4])
def test_sincos_quarter_on_its_range(x):
    mpmath.mp.prec = 120
    s, c = _quarter_rows(np.array([x]))[0]
    assert abs(mpmath.mpf(s) - mpmath.sin(x)) <= ULP1 * max(abs(s), 2.0 ** -1022) * 2
    assert abs(mpmath.mpf(c) - mpmath.cos(x)) <= 2 * ULP1
