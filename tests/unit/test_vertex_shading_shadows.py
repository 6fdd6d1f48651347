"""Flat and Gouraud shading drop shadows smaller than a triangle, and say so.

Vertex shading tests a light's visibility only at its shading points, so a
shadow that falls inside a triangle whose vertices are all lit is not in
the image. That is the point of Gouraud shading in the notes and is kept;
the render warns (SceneWarning, and a note in ``render --json``) when a
triangle's test points see a light differently from its shading points.
The shipped ``gouraud_shadow.toml`` shows the effect beside Phong shading.
"""

import json
import re
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from radiometry.render import render
from radiometry.scene import SceneWarning, load_scene

SCENES = Path(__file__).parents[2] / "experiments" / "scenes"
# gouraud_shadow.toml: ball of radius 0.3 centred 0.9 above the floor, point light 4 above the floor,
# both over (x, z) = (1.5, 0.5); the floor is 6 x 6.
SHADOW_CENTRE = np.array([1.5, -1.0, 0.5])
LIGHT = np.array([1.5, 3.0, 0.5])
BALL_CENTRE, BALL_RADIUS = np.array([1.5, -0.1, 0.5]), 0.3
SHADOW_RADIUS = 4.0 * np.tan(np.arcsin(0.3 / 3.1))  # the tangent cone's footprint: 0.389
FLOOR_AREA = 36.0


def _in_triangle(p, t):
    """Whether ``p`` (3,) lies inside the triangle ``t`` (3, 3) (same plane), by edge orientation."""
    n = np.cross(t[1] - t[0], t[2] - t[0])
    return all(np.dot(np.cross(t[(i + 1) % 3] - t[i], p - t[i]), n) > 0 for i in range(3))


def _segment_meets_ball(q, light, centre, radius):
    """Whether the segment q -> light passes within ``radius`` of ``centre``."""
    d = light - q
    s = np.clip(np.dot(centre - q, d) / np.dot(d, d), 0.0, 1.0)
    return np.linalg.norm(q + s * d - centre) < radius


def _render(scene, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = render(scene, threads=1, progress=False, **kwargs)
    return result, [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENES / "gouraud_shadow.toml")


@pytest.mark.parametrize("shading", ["gouraud", "flat"])
def test_a_shadow_inside_a_lit_triangle_is_missing_and_named(scene, shading):
    result, caught = _render(scene, shading=shading)
    assert len(caught) == 1, caught
    note = caught[0]
    assert note.startswith(f"{shading} shading drops shadow detail smaller than the triangles: "
                           "1 of the 8 triangles of object 'floor'")
    assert "lights[0] (point)" in note and "'ball'" not in note
    assert result.summary()["notes"] == caught
    # The share of the floor the note gives is that of the triangle's 55 lattice points (i, j, k) / 9
    # that the ball hides from the light, found here by the closed form: the segment from the point
    # to the light passes within the ball's radius of its centre.
    floor = scene.objects[0]
    tri = floor.vertices[floor.faces]
    inside = [k for k, t in enumerate(tri) if _in_triangle(SHADOW_CENTRE, t)]
    assert len(inside) == 1
    t = tri[inside[0]]
    lattice = np.array([(i, j, 9 - i - j) for i in range(10) for j in range(10 - i)]) / 9 @ t
    hidden = sum(_segment_meets_ball(q, LIGHT, BALL_CENTRE, BALL_RADIUS) for q in lattice)
    assert hidden >= 3  # the shadow spans several test points: the note measures something
    tri_area = 0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0]))
    share = float(re.search(r"\(([\d.]+) % of its area\)", note).group(1))
    assert share == float(f"{100 * hidden / len(lattice) * tri_area / FLOOR_AREA:.2g}")
    # ... which is the shadow disk's own share to within the lattice's resolution (1/9 of an edge).
    assert abs(share / 100 - np.pi * SHADOW_RADIUS**2 / FLOOR_AREA) < 0.5 / 100
    # The image indeed has light where the shadow is.
    px, py = scene.camera.project(SHADOW_CENTRE[None])[0].astype(int)
    assert result.image[py, px].min() > 0.05


def test_phong_shows_the_shadow_and_says_nothing(scene):
    result, caught = _render(scene, shading="phong")
    assert caught == [] and result.summary()["notes"] == []
    # The umbra's centre sees nothing else: exactly black.
    px, py = scene.camera.project(SHADOW_CENTRE[None])[0].astype(int)
    assert np.all(result.image[py, px] == 0.0)


def test_no_warning_without_shadows(scene):
    _, caught = _render(replace(scene, render=replace(scene.render, shadows=False)))
    assert caught == []


def test_the_shipped_three_lights_scene_says_its_shadows_are_missing(tmp_path):
    # Its Gouraud floor (two triangles) shows neither ball's shadow from either delta light.
    out = subprocess.run([sys.executable, "-m", "radiometry.cli", "render", str(SCENES / "three_lights.toml"),
                          "--out", str(tmp_path / "t.npy"), "--json", "--quiet", "--threads", "1"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    notes = json.loads(out.stdout)["notes"]
    assert [n.split("by ")[1].split(",")[0] for n in notes] == ["lights[0] (point)", "lights[1] (directional)"]
    assert all("of object 'floor'" in n for n in notes)
    assert all(n in out.stderr for n in notes)


def test_the_readme_point_shadow_gouraud_render_says_its_shadow_is_missing():
    # `radiometry render experiments/scenes/point_shadow.toml --shading gouraud`: the ball's shadow lies
    # inside the two floor triangles, whose four corners all see the light.
    result, caught = _render(load_scene(SCENES / "point_shadow.toml"), shading="gouraud", spp=1)
    assert len(caught) == 1 and "2 of the 2 triangles of object 'floor'" in caught[0]
    assert "lights[0] (point)" in caught[0] and result.summary()["notes"] == caught
