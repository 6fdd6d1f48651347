"""Where the shading tangent of an anisotropic material comes from, in ``render`` and ``probe`` alike.

An object without tangents of its own (a box, a mesh without UVs) takes its
material's ``tangent`` hint; an anisotropic material without one takes the
documented default (world +x) with a SceneWarning naming material and
object; an isotropic one needs no tangent and gets no warning. Render and
probe must give the same radiance at the same point, normal and view.
"""

import warnings
from pathlib import Path

import numpy as np
import pytest

from radiometry.probe import probe
from radiometry.render import render
from radiometry.scene import SceneWarning, parse_scene

HERE = Path(__file__).parent
HINTS = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0])
EYE = [0.9, -1.1, 5.0]
LIGHT = [2.0, 1.0, 4.0]


def _scene(*, tangent=None, alpha=(0.1, 0.4), look_at=(0.55, -0.5, 1.0), fov=0.2, size=1, shading="phong"):
    """A GGX box (no UVs: no tangents of its own) under one point light; only its +z face is seen."""
    material = {"brdf": "ggx", "alpha_x": alpha[0], "alpha_y": alpha[1], "F0": 0.9}
    if tangent is not None:
        material["tangent"] = tangent
    doc = {
        "camera": {"position": EYE, "look_at": list(look_at), "fov": fov, "width": size, "height": size},
        "materials": {"brushed": material},
        "objects": [{"name": "crate", "mesh": "box", "material": "brushed"}],
        "lights": [{"type": "point", "position": LIGHT, "intensity": 10.0}],
        "render": {"spp": 1, "sampler": "independent", "shading": shading, "seed": 3},
    }
    return parse_scene(doc, base_dir=HERE)


def _scene_warnings(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]


def _probe_at(scene, p, n):
    wo = np.asarray(EYE) - p
    return np.asarray(probe(scene, p, n, wo=wo / np.linalg.norm(wo), material="brushed")["radiance"])


@pytest.mark.parametrize("hint", HINTS, ids=["x", "y", "xy"])
def test_flat_pixel_equals_probe_at_the_centroid(hint):
    # Flat shading gives every pixel of a triangle the radiance at its centroid, with the face normal.
    scene = _scene(tangent=hint, shading="flat")
    cam = scene.camera
    origins, dirs = cam.generate_rays(np.array([[0.5, 0.5], [0.01, 0.01], [0.99, 0.99], [0.01, 0.99]]))
    hits = scene.caster().intersect(origins, dirs)
    assert hits.hit.all() and len(set(hits.prim.tolist())) == 1, "the pixel must see one triangle"
    obj = scene.objects[0]
    face = obj.faces[hits.prim[0]]
    centroid = obj.vertices[face].mean(axis=0)
    pixel = render(scene, threads=1, progress=False).image[0, 0]
    np.testing.assert_allclose(pixel, _probe_at(scene, centroid, obj.face_normals[hits.prim[0]]), rtol=1e-12)


@pytest.mark.parametrize("hint", HINTS, ids=["x", "y", "xy"])
def test_phong_pixel_equals_probe_at_its_hit_point(hint):
    # One pixel, one independent sample: the render's jitter is the first draw of its tile's stream
    # (render module docstring), so the ray and its hit can be rebuilt here.
    scene = _scene(tangent=hint)
    cam = scene.camera
    u = np.random.default_rng(np.random.SeedSequence([scene.render.seed, 2, 0])).random((1, 1, 2))
    origins, dirs = cam.generate_rays(u.reshape(1, 2))
    hits = scene.caster().intersect(origins, dirs)
    assert hits.hit[0]
    obj = scene.objects[0]
    face = obj.faces[hits.prim[0]]
    bary = np.array([1.0 - hits.u[0] - hits.v[0], hits.u[0], hits.v[0]])
    p = bary @ obj.vertices[face]
    n = bary @ obj.vertex_normals[face]
    pixel = render(scene, threads=1, progress=False).image[0, 0]
    np.testing.assert_allclose(pixel, _probe_at(scene, p, n / np.linalg.norm(n)), rtol=1e-12)


def test_the_three_hints_give_three_images():
    images = [render(_scene(tangent=h, look_at=(0.0, 0.0, 1.0), fov=25, size=16), threads=1,
                     progress=False).image for h in HINTS]
    peak = max(float(np.max(im)) for im in images)
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.max(np.abs(images[i] - images[j])) > 1e-2 * peak, (HINTS[i], HINTS[j])


def test_anisotropic_without_tangents_warns_and_uses_world_x():
    kwargs = dict(look_at=(0.0, 0.0, 1.0), fov=25, size=8)
    result, caught = _scene_warnings(lambda: render(_scene(**kwargs), threads=1, progress=False))
    # The default names itself, and (being +x) the box's two x faces where it is along the normal.
    assert len(caught) == 2, caught
    assert "'brushed'" in caught[0] and "'crate'" in caught[0] and "default tangent [1.0, 0.0, 0.0]" in caught[0]
    assert "4 of the 12 faces of object 'crate'" in caught[1]
    assert result.summary()["notes"] == caught
    explicit = render(_scene(tangent=[1.0, 0.0, 0.0], **kwargs), threads=1, progress=False)
    assert np.array_equal(result.image, explicit.image)


def test_probe_of_an_anisotropic_material_without_a_hint_says_which_tangent():
    result, caught = _scene_warnings(lambda: probe(_scene(), [0.5, -0.5, 1.0], [0, 0, 1], wo=[0, 0, 1]))
    assert len(caught) == 1 and "'brushed'" in caught[0] and "the probe point" in caught[0]
    assert result["notes"] == caught
    hinted = probe(_scene(tangent=[1.0, 0.0, 0.0]), [0.5, -0.5, 1.0], [0, 0, 1], wo=[0, 0, 1])
    assert result["radiance"] == hinted["radiance"]


@pytest.mark.parametrize("material", [
    {"brdf": "ggx", "alpha_x": 0.3, "alpha_y": 0.3},
    {"brdf": "ward", "alpha_x": 0.2, "alpha_y": 0.2},
    {"brdf": "ashikhmin-shirley", "nu": 50, "nv": 50},
    {"brdf": "lambert"},
    {"brdf": "phong-normalized", "n": 20},
], ids=lambda m: m["brdf"])
def test_isotropic_materials_need_no_tangent_and_get_no_warning(material):
    doc = {
        "camera": {"position": EYE, "look_at": [0, 0, 1], "width": 4, "height": 4},
        "materials": {"m": material},
        "objects": [{"mesh": "box", "material": "m"}],
        "lights": [{"type": "point", "position": LIGHT}],
        "render": {"spp": 1},
    }
    result, caught = _scene_warnings(lambda: render(parse_scene(doc, base_dir=HERE), threads=1, progress=False))
    assert caught == [] and result.summary()["notes"] == []


def test_a_hint_along_a_face_normal_is_named():
    # Hint +x: the box's two x faces have no tangent direction from it.
    _, caught = _scene_warnings(lambda: render(_scene(tangent=[1.0, 0.0, 0.0]), threads=1, progress=False))
    assert len(caught) == 1 and "4 of the 12 faces of object 'crate'" in caught[0]
