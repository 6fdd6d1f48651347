"""The MIS power heuristic's weights for hand-computed densities (issue 17, item 18b).

w(p, q) = p² / (p² + q²) (Veach 1997, eq. 9.13), written out here for
each pair: equal densities share 1/2, a vanishing density gets 0 and leaves
the other 1, an infinite density (a lobe narrower than float64 resolves)
takes all the weight, and densities whose squares overflow or underflow
keep their ratio. The two weights of a pair always sum to 1 (or both are 0).
"""

from __future__ import annotations

import numpy as np
import pytest

from radiometry.estimators import _power_heuristic

INF = np.inf
CASES = [
    # p, q, p²/(p²+q²) by hand
    (1.0, 1.0, 0.5),
    (2.0, 1.0, 4.0 / 5.0),
    (1.0, 3.0, 1.0 / 10.0),
    (0.3, 0.4, 0.09 / 0.25),
    (5.0, 0.0, 1.0),
    (0.0, 5.0, 0.0),
    (0.0, 0.0, 0.0),
    (INF, 3.0, 1.0),
    (3.0, INF, 0.0),
    (INF, 0.0, 1.0),
    (INF, INF, 0.5),
    (1e200, 1e199, 100.0 / 101.0),   # p² overflows
    (1e199, 1e200, 1.0 / 101.0),
    (1e300, 1e300, 0.5),
    (1e-200, 1e-200, 0.5),           # p² underflows to 0
    (2e-200, 1e-200, 4.0 / 5.0),
    (1e-170, 0.0, 1.0),
]


@pytest.mark.parametrize("p, q, expected", CASES)
def test_power_heuristic_weights(p, q, expected):
    w = _power_heuristic(np.array([p]), np.array([q]))
    np.testing.assert_allclose(w, [expected], rtol=4e-16, atol=0.0)


def test_weights_of_a_pair_sum_to_one():
    p = np.array([c[0] for c in CASES])
    q = np.array([c[1] for c in CASES])
    w, v = _power_heuristic(p, q), _power_heuristic(q, p)
    both_zero = (p == 0) & (q == 0)
    np.testing.assert_allclose((w + v)[~both_zero], 1.0, rtol=4e-16)
    assert np.all(w[both_zero] == 0) and np.all(v[both_zero] == 0)
    assert np.all(np.isfinite(w)) and np.all((w >= 0) & (w <= 1))
