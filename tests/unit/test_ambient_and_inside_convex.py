"""Two estimator details mutation testing found unpinned: the ambient term's product, and the inside-a-convex-mesh test.

The ambient term is ``ka * I`` per channel; with the unit intensities every
test used, ``ka / I`` gave the same number. Whether the camera sits inside a
convex mesh (then its faces shadow each other and shadow rays are needed)
must not depend on which way the faces are wound; a box wound inward, seen
from its centre half a unit from every face, was never tried.
"""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from radiometry.estimators import _inside_convex
from radiometry.probe import probe
from radiometry.scene import parse_scene


def test_ambient_radiance_is_ka_times_the_intensity():
    doc = {"materials": {"m": {"brdf": "lambert", "kd": 0.5, "ka": 0.3}},
           "objects": [{"name": "floor", "mesh": "plane", "material": "m"}],
           "lights": [{"type": "ambient", "intensity": [2.0, 0.5, 4.0]}]}
    scene = parse_scene(doc, base_dir=Path("."))
    r = probe(scene, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], wo=[0.0, 0.0, 1.0], samples=16)
    np.testing.assert_allclose(r["radiance"], [0.3 * 2.0, 0.3 * 0.5, 0.3 * 4.0], rtol=1e-15)


@pytest.mark.parametrize("inward", [False, True])
def test_inside_a_convex_box_whichever_way_it_is_wound(inward):
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    if inward:
        box = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    assert _inside_convex(box, np.array([0.0, 0.0, 0.0]))
    assert _inside_convex(box, np.array([0.2, -0.3, 0.1]))
    assert _inside_convex(box, np.array([0.5, 0.0, 0.0]))  # on a face counts as inside
    assert not _inside_convex(box, np.array([2.0, 0.0, 0.0]))
