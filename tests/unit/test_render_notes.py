"""What ``render`` and ``probe`` default or leave unused is said, on stderr and in their JSON.

Each case was silent before: ``shading = "exact"`` shading a mesh without an
analytic surface with Phong normals, an estimator asked for by name that no
material uses, a scene with no lights, a probe that takes one sample when
asked for thousands, a probe's default material.
"""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from radiometry.probe import probe
from radiometry.render import render
from radiometry.scene import SceneWarning, load_scene, parse_scene

HERE = Path(__file__).parent
SCENES = Path(__file__).parents[2] / "experiments" / "scenes"


def _caught(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]


def _scene(objects, lights=({"type": "point", "position": [2, 3, 4]},), **render_settings):
    doc = {
        "camera": {"position": [0, 0.5, 5], "look_at": [0, 0, 0], "width": 6, "height": 6},
        "materials": {"grey": {"brdf": "lambert", "kd": 0.5}, "shiny": {"brdf": "ggx", "alpha_x": 0.2, "alpha_y": 0.2}},
        "objects": list(objects),
        "lights": list(lights),
        "render": {"spp": 1, **render_settings},
    }
    return parse_scene(doc, base_dir=HERE)


BOX = {"name": "crate", "mesh": "box", "material": "grey"}
BALL = {"name": "ball", "mesh": "sphere", "subdivisions": 2, "material": "shiny"}
EGG = {"name": "egg", "mesh": "sphere", "subdivisions": 2, "scale": [1, 1, 1.5], "material": "shiny"}
PLANE = {"name": "floor", "mesh": "plane", "rotate": [-90, 0, 0], "translate": [0, -1, 0], "material": "grey"}


def test_exact_shading_names_the_objects_it_shades_with_phong_normals():
    result, caught = _caught(lambda: render(_scene([BOX, BALL, EGG, PLANE], shadows=False, shading="exact"),
                                            threads=1, progress=False))
    # The box's and the stretched sphere's normals are interpolated; the ball is analytic, the plane flat.
    assert len(caught) == 2 and result.summary()["notes"] == caught
    assert "object 'crate' has no analytic surface" in caught[0] and "object 'egg'" in caught[1]


def test_the_shipped_exact_scenes_need_no_note():
    from radiometry.shading import exact_fallbacks

    # Their floors are flat (Phong normals are exact there), their spheres analytic.
    for name in ("envmap_sun", "ggx_dome", "lambert_dome"):
        assert exact_fallbacks(load_scene(SCENES / f"{name}.toml")) == [], name


def test_an_estimator_no_material_uses_is_named():
    scene = _scene([BOX], estimator="mis")
    result, caught = _caught(lambda: render(scene, threads=1, progress=False))
    assert caught == ["estimator 'mis' is not used for material(s) 'grey': no hemispherical light"]
    assert result.summary()["notes"] == caught
    # Under a dome the requested estimator is used, and nothing is said.
    _, caught = _caught(lambda: render(_scene([BOX], lights=[{"type": "dome"}], estimator="mis"),
                                       threads=1, progress=False))
    assert caught == []


def test_a_scene_without_lights_says_its_image_is_black():
    result, caught = _caught(lambda: render(_scene([BOX], lights=[]), threads=1, progress=False))
    assert caught == ["the scene has no lights: the image is black"]
    assert not np.any(result.image)


def test_probe_reports_its_material_and_a_sample_count_it_did_not_use():
    scene = _scene([BOX])
    result, caught = _caught(lambda: probe(scene, [0, 0, 1], [0, 0, 1], wo=[0, 0, 1], samples=4096))
    assert result["material"] == "grey" and result["samples"] == 1
    assert caught == result["notes"] == [
        "samples: 1, not 4096: the estimate is exact (no hemispherical light), one sample is the answer"]
    # The default sample count is not a request: nothing to say.
    result, caught = _caught(lambda: probe(scene, [0, 0, 1], [0, 0, 1], wo=[0, 0, 1]))
    assert caught == result["notes"] == []


def test_render_json_carries_the_notes(tmp_path):
    scene_file = SCENES / "ggx_point_occluder.toml"
    out = subprocess.run([sys.executable, "-m", "radiometry.cli", "render", str(scene_file), "--out",
                          str(tmp_path / "x.npy"), "--shading", "exact", "--estimator", "brdf", "--json", "--quiet",
                          "--threads", "1", "--spp", "1"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    notes = json.loads(out.stdout)["notes"]
    assert any("object 'occluder' has no analytic surface" in n for n in notes)
    assert any(n.startswith("estimator 'brdf' is not used for material(s) 'floor', 'copper', 'grey'") for n in notes)
    assert all(n in out.stderr for n in notes)
