"""Scenes whose radiance cannot be stored in float32 are refused before the render, not at save time.

The scene format allows numbers up to 1e30, so a light can deliver far
more than float32's 3.4e38: a point light of intensity 1e30 with
attenuation c = 1e-30, an environment map texel of 3e38 times scale 1e30.
``render`` checks each light's own quantity before tracing a ray, and every
tile as it is rendered (a BRDF can raise what a light delivers), so the
error names the light or the pixel instead of arriving after the render.
"""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import radiometry.render as render_module
from radiometry.lights import AmbientLight, DirectionalLight
from radiometry.render import render
from radiometry.scene import parse_scene

HERE = Path(__file__).parent
FLOAT32_MAX = float(np.finfo(np.float32).max)


def _floor_scene(lights, *, material=None, camera=None, base_dir=HERE):
    """A 2 x 2 floor in the plane z = 0 seen from above."""
    doc = {
        "camera": camera or {"position": [0, -0.5, 3], "look_at": [0, 0, 0], "fov": 20, "width": 8, "height": 8},
        "materials": {"floor": material or {"brdf": "lambert", "kd": 0.5}},
        "objects": [{"name": "floor", "mesh": "plane", "material": "floor"}],
        "lights": lights,
        "render": {"spp": 1},
    }
    return parse_scene(doc, base_dir=base_dir)


@pytest.fixture
def no_tracing(monkeypatch):
    """Fail the test if the render traces any camera ray."""
    def trace(*args, **kwargs):
        raise AssertionError("the render traced rays before refusing the scene")

    monkeypatch.setattr(render_module, "_trace", trace)


def test_point_light_beyond_float32_is_refused_before_tracing(no_tracing):
    # I f_att(d) = 1e30 / (1e-30 d^2) at the nearest floor point, d = 2 straight below the light.
    scene = _floor_scene([{"type": "point", "position": [0.3, -0.2, 2.0], "intensity": 1e30,
                           "attenuation": {"a": 0, "b": 0, "c": 1e-30}}])
    with pytest.raises(ValueError) as info:
        render(scene, threads=1, progress=False)
    msg = str(info.value)
    assert msg.startswith("lights[0] (point): its irradiance reaches 2.5e+59 W/m²")
    assert "object 'floor', 2 from the light" in msg and "3.4e+38" in msg


def test_envmap_beyond_float32_is_refused_before_tracing(tmp_path, no_tracing):
    image = np.full((4, 8, 3), 0.5, dtype=np.float32)
    image[1, 2] = 3e38
    np.save(tmp_path / "sky.npy", image)
    scene = _floor_scene([{"type": "envmap", "file": "sky.npy", "scale": 1e30}], base_dir=tmp_path)
    with pytest.raises(ValueError, match=r"^lights\[0\] \(envmap\): its peak radiance reaches 3e\+68 W/\(m² sr\)"):
        render(scene, threads=1, progress=False)


@pytest.mark.parametrize("ka, refused", [(0.5, True), (0.1, False)])
def test_ambient_is_checked_against_the_largest_ka(ka, refused):
    # Built through the API (a scene file caps numbers at 1e30): the term is ka I_a = 5e38 or 1e38.
    scene = replace(_floor_scene([], material={"brdf": "lambert", "kd": 0.5, "ka": ka}),
                    lights=(AmbientLight(intensity=1e39),))
    if refused:
        with pytest.raises(ValueError, match=r"^lights\[0\] \(ambient\): its intensity times the largest ka "
                                             r"reaches 5e\+38"):
            render_module.check_representable(scene)
    else:
        render_module.check_representable(scene)
        np.testing.assert_allclose(render(scene, threads=1, progress=False).image, ka * 1e39, rtol=1e-15)


@pytest.mark.parametrize("light", [
    # 1e30 / 10^2 = 1e28 at the nearest point: far below float32's maximum.
    {"type": "point", "position": [0, 0, 10.0], "intensity": 1e30},
    {"type": "directional", "direction": [0, 0, 1], "irradiance": 1e30},
    {"type": "dome", "radiance": 1e30},
    {"type": "ambient", "intensity": 1e30},
], ids=lambda light: light["type"])
def test_bright_scenes_that_fit_are_rendered(light):
    image = render(_floor_scene([light]), threads=1, progress=False).image
    assert np.all(np.isfinite(image)) and 0 < image.max() <= FLOAT32_MAX


def test_a_brdf_that_lifts_a_light_past_float32_stops_the_render_at_the_tile():
    # E = 1e38 W/m² fits, but a sharp GGX seen in its mirror direction reflects f cos E >> 3.4e38.
    camera = {"position": [0, -1, 1], "look_at": [0, 0, 0], "fov": 5, "width": 4, "height": 4}
    scene = _floor_scene([{"type": "directional", "direction": [0, 1, 1], "irradiance": 1e30}],
                         material={"brdf": "ggx", "alpha_x": 0.01, "alpha_y": 0.01, "F0": 1.0}, camera=camera)
    # Radiance is linear in E: more than 10 E here means more than 1e39 under E = 1e38.
    assert render(scene, threads=1, progress=False).image.max() > 10 * 1e30
    bright = replace(scene, lights=(DirectionalLight(direction=[0, 1, 1], irradiance=1e38),))  # past the format's 1e30
    with pytest.raises(ValueError, match=r"^pixel \(x=\d, y=\d\) has radiance .* beyond 3.4e\+38"):
        render(bright, threads=1, progress=False)


def test_cli_refuses_the_scene_in_one_line_and_writes_nothing(tmp_path):
    scene = tmp_path / "hot.toml"
    scene.write_text("""
[camera]
position = [0, -0.5, 3]
look_at = [0, 0, 0]
[materials.floor]
brdf = "lambert"
[[objects]]
mesh = "plane"
material = "floor"
[[lights]]
type = "point"
position = [0, 0, 1]
intensity = 1e30
attenuation = { a = 0, b = 0, c = 1e-30 }
""")
    out = subprocess.run([sys.executable, "-m", "radiometry.cli", "render", str(scene), "--out",
                          str(tmp_path / "hot.exr"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2
    assert out.stderr.splitlines() == [
        "radiometry render: error: lights[0] (point): its irradiance reaches 1e+60 W/m² at the nearest surface "
        "point (object 'objects[0]', 1 from the light), beyond 3.4e+38, the largest float32 that images are "
        "stored in; scale the light down"]
    assert not (tmp_path / "hot.exr").exists()
