"""Frame operations with vectors of the wrong length: errors, not stretched vectors.

The row kernels broadcast a trailing axis of length 1, so ``to_local([0.5])``
used to read the vector (0.5, 0.5, 0.5), and a NaN tangent hint quietly
gave the normal's default frame. Each case is now a ``ValueError`` naming
the argument; valid input keeps its values (pinned by hand below).
"""

from __future__ import annotations

import numpy as np
import pytest

from radiometry.frames import Frame, coordinate_system, dot, half_vector, reflect

FRAME = Frame.from_normal([0.0, 0.0, 1.0])


@pytest.mark.parametrize("call, name", [
    (lambda v: FRAME.to_local(v), "v"),
    (lambda v: FRAME.to_world(v), "v"),
    (lambda v: coordinate_system(v), "n"),
    (lambda v: half_vector(v, np.array([0.0, 0.0, 1.0])), "wo"),
    (lambda v: half_vector(np.array([0.0, 0.0, 1.0]), v), "wi"),
    (lambda v: reflect(v), "w"),
    (lambda v: reflect(np.array([0.0, 0.0, 1.0]), v), "n"),
])
@pytest.mark.parametrize("shape", [(1,), (2, 1), (2,), (4,)])
def test_vectors_must_have_three_components(call, name, shape):
    with pytest.raises(ValueError, match=rf"{name} must have shape \(\.\.\., 3\)"):
        call(np.full(shape, 0.5))


def test_dot_needs_vectors_of_one_length():
    with pytest.raises(ValueError, match=r"a and b must be vectors of one length"):
        dot(np.array([2.0]), np.array([1.0, 2.0, 3.0]))
    assert dot(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 11.0


def test_a_nan_tangent_is_an_error_not_the_default_frame():
    with pytest.raises(ValueError, match=r"tangent must be finite"):
        Frame.from_normal_tangent([0.0, 0.0, 1.0], [np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"tangent must have shape \(\.\.\., 3\)"):
        Frame.from_normal_tangent([0.0, 0.0, 1.0], [1.0, 0.0])


def test_valid_frames_keep_their_values():
    # Normal +z, hint +y: s = +y, t = n x s = -x.
    f = Frame.from_normal_tangent([0.0, 0.0, 2.0], [0.0, 3.0, 0.0])
    np.testing.assert_array_equal(f.s, [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(f.t, [-1.0, 0.0, 0.0])
    np.testing.assert_array_equal(f.to_local(np.array([1.0, 2.0, 3.0])), [2.0, -1.0, 3.0])
    np.testing.assert_array_equal(reflect(np.array([1.0, 2.0, 3.0])), [-1.0, -2.0, 3.0])
    # A scalar 0 still means "no tangent" for every point.
    np.testing.assert_array_equal(Frame.from_normal_tangent([0.0, 0.0, 1.0], 0.0).s, FRAME.s)
