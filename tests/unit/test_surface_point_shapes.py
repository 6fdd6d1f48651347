"""``make_surface`` refuses positions that are not (N, 3), whatever their other dimensions.

Mutation testing found that ``p.ndim != 2 or p.shape[1] != 3`` turned into
``and`` survived: no test gave two-dimensional positions of the wrong width,
which the kernel would then read as three coordinates per row.
"""

import numpy as np
import pytest

from radiometry.estimators import make_surface


@pytest.mark.parametrize("shape", [(5, 2), (5, 4), (5,), (5, 3, 1)])
def test_make_surface_refuses_positions_not_n_by_3(shape):
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    with pytest.raises(ValueError, match=r"p must have shape \(N, 3\), got shape " + rf"\({shape[0]},"):
        make_surface(np.zeros(shape), n, n, np.zeros(3), [0.0, 0.0, 1.0], np.zeros(5, int))
