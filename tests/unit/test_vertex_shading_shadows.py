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
SHADOW_RADIUS = 4.0 * np.tan(np.arcsin(0.3 / 3.1))  # the tangent cone's footprint: 0.389
FLOOR_AREA = 36.0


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
    # The share of the floor the note says is wrong is the shadow's: a disk of radius 0.389 on 36 m².
    # Its 91 lattice points per triangle are 0.25 apart, so about 10 of them mark the disk's edge:
    # a factor 1.5 either way.
    share = float(re.search(r"\(([\d.]+) % of its area\)", note).group(1)) / 100
    expected = np.pi * SHADOW_RADIUS**2 / FLOOR_AREA
    assert expected / 1.5 < share < 1.5 * expected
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
