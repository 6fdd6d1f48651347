"""A shadow ray that is not traced keeps its own answer, whatever the ray before it in its lane found.

Shadow rays go to Embree in packets; a lane left out of a packet (a target
at the point itself: nothing to trace, visible) must not read the result
the previous packet left in that lane. Mutation testing found that reading
every lane (``valid[j] != 0`` turned into ``!= 1``, Embree marking a valid
lane -1) survived: no test put an untraced ray after a blocked one. The
answers here follow from the geometry alone: a wall between a point and
its target blocks it, a target at the point itself is visible.
"""

import numpy as np

from radiometry.rays import RayCaster

WALL = (np.array([[-5.0, -5.0, 1.0], [5.0, -5.0, 1.0], [5.0, 5.0, 1.0], [-5.0, 5.0, 1.0]]),
        np.array([[0, 1, 2], [0, 2, 3]]))


def test_an_untraced_ray_after_a_blocked_packet_is_visible():
    rc = RayCaster([WALL])
    n = 64  # several packets of each kind, whatever the packet width
    p = np.column_stack([np.linspace(-1.0, 1.0, 2 * n), np.zeros(2 * n), np.zeros(2 * n)])
    up = np.tile([0.0, 0.0, 1.0], (2 * n, 1))
    # First half: the wall at z = 1 lies between each point and its target at z = 2.
    # Second half: the target is the point itself.
    targets = p.copy()
    targets[:n, 2] = 2.0
    expect = np.r_[np.zeros(n, bool), np.ones(n, bool)]
    np.testing.assert_array_equal(rc.visible(p, up, targets), expect)
