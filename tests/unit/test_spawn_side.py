"""``RayCaster.spawn`` moves each origin to the side its direction points into, for any normal.

The existing test uses normals along z only; mutation testing found that a
sign error in the x or y term of ``n . d`` (which side to offset to)
survived. Here normals and directions point every way (seed 11), and the
side is checked against ``n . d`` computed with numpy.
"""

import numpy as np

from radiometry.rays import RayCaster


def test_spawn_offsets_along_the_normal_on_the_side_of_the_direction():
    rng = np.random.default_rng(11)
    v = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0]])
    rc = RayCaster([(v, np.array([[0, 1, 2]]))])
    n = rng.normal(size=(500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = rng.normal(size=(500, 3))
    p = rng.uniform(-1.0, 1.0, size=(500, 3))
    moved = rc.spawn(p, n, d) - p
    along = np.sum(moved * n, axis=1)
    # The move is along the normal: nothing is left across it.
    np.testing.assert_allclose(moved - along[:, None] * n, 0.0, atol=1e-12)
    side = np.sum(n * d, axis=1)
    assert np.all(np.abs(side) > 1e-6)  # no tangent direction among these
    np.testing.assert_array_equal(np.sign(along), np.sign(side))
