"""Point and directional lights on a Lambert plane: L = kd/π E cos θ, through the probe (item 18d).

A delta light's irradiance at a point is I / d² (point, inverse-square) or
E (directional) on a surface facing it; a plane tilted by θ to the light
receives that times cos θ, and a Lambert surface reflects kd/π of it toward
every viewer. The expected radiance is computed here from the light's
position or direction and the probe point, so a shading path that drops
(or squares) the cosine, or the 1/d², fails.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from radiometry.probe import probe
from radiometry.scene import parse_scene

KD = 0.6
POINTS = [(0.0, 0.0, 0.0), (0.7, -0.4, 0.0), (-0.9, 0.8, 0.0)]


def _plane_scene(light):
    doc = {
        "materials": {"m": {"brdf": "lambert", "kd": KD}},
        "objects": [{"mesh": "plane", "material": "m", "size": 2.0}],
        "lights": [light],
    }
    return parse_scene(doc, base_dir=Path("."))


@pytest.mark.parametrize("position", [(3.0, 0.0, 2.0), (-1.0, 2.5, 0.7), (0.0, 0.0, 1.5)])
@pytest.mark.parametrize("at", POINTS)
def test_point_light_on_a_lambert_plane(position, at):
    intensity = 7.0
    scene = _plane_scene({"type": "point", "position": list(position), "intensity": intensity})
    out = probe(scene, at, (0.0, 0.0, 1.0), wo=(0.3, 0.1, 1.0))
    to_light = np.subtract(position, at)
    d = math.sqrt(float(to_light @ to_light))
    cos_theta = to_light[2] / d
    expected = KD / math.pi * intensity * cos_theta / d**2
    np.testing.assert_allclose(out["radiance"], [expected] * 3, rtol=1e-12)
    np.testing.assert_allclose(out["irradiance"], [intensity * cos_theta / d**2] * 3, rtol=1e-12)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 1.0), (2.0, -1.0, 1.0), (0.0, 0.3, 5.0)])
def test_directional_light_on_a_lambert_plane(direction):
    e = 3.0
    scene = _plane_scene({"type": "directional", "direction": list(direction), "irradiance": e})
    cos_theta = direction[2] / math.sqrt(sum(c * c for c in direction))
    for at in POINTS:
        out = probe(scene, at, (0.0, 0.0, 1.0), wo=(0.0, -0.2, 1.0))
        np.testing.assert_allclose(out["radiance"], [KD / math.pi * e * cos_theta] * 3, rtol=1e-12)
