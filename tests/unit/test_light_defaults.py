"""Every light's defaults are the ones the README's ``[[lights]]`` table documents.

Mutation testing found a changed default (a point light's intensity 1 -> 0,
``EnvMapLight.from_file``'s ``up`` tilted) surviving the whole suite: the
tests always pass these values explicitly. A default-built light is compared
here with one built from the documented values, through what it emits.
"""

import numpy as np
import pytest

from radiometry.lights import (
    AmbientLight,
    DirectionalLight,
    DomeLight,
    EnvMapLight,
    Heuristic,
    InverseSquare,
    PointLight,
    SkyLight,
)

# Directions on both halves of the sphere and on the horizon (seed 3).
_rng = np.random.default_rng(3)
DIRS = np.concatenate([_rng.normal(size=(40, 3)), [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
DIRS /= np.linalg.norm(DIRS, axis=1, keepdims=True)
U = _rng.random((40, 2))


def _same_emission(a, b):
    for x, y in zip(a.eval_pdf(DIRS), b.eval_pdf(DIRS)):
        np.testing.assert_array_equal(x, y)
    assert a.power == b.power


def test_point_light_defaults_intensity_one_inverse_square():
    light = PointLight(position=(0.0, 0.0, 2.0))
    np.testing.assert_array_equal(light.intensity, 1.0)
    assert isinstance(light.attenuation, InverseSquare)


def test_heuristic_attenuation_defaults_to_the_inverse_square_law():
    h = Heuristic()
    assert (h.a, h.b, h.c) == (0.0, 0.0, 1.0)


def test_directional_and_ambient_default_to_one():
    np.testing.assert_array_equal(DirectionalLight(direction=(0.0, 0.0, 1.0)).irradiance, 1.0)
    np.testing.assert_array_equal(AmbientLight().intensity, 1.0)


def test_dome_defaults():
    _same_emission(DomeLight(), DomeLight(radiance=1.0, up=(0.0, 0.0, 1.0), upper_only=False))


def test_sky_defaults():
    _same_emission(SkyLight(), SkyLight(sky=1.0, ground=0.0, up=(0.0, 0.0, 1.0)))


@pytest.fixture
def image():
    """A 4 x 8 map bright near the zenith, so a tilted or turned map emits differently.

    Its values are exact in float32, the precision image files are read in.
    """
    img = np.full((4, 8, 3), 0.125)
    img[0, :3] = (5.0, 4.0, 3.0)
    return img


def test_envmap_defaults(image):
    _same_emission(EnvMapLight(image), EnvMapLight(image, up=(0.0, 0.0, 1.0), rotation=0.0))


def test_envmap_from_file_defaults(image, tmp_path):
    path = tmp_path / "map.npy"
    np.save(path, image)
    _same_emission(EnvMapLight.from_file(path), EnvMapLight(image, up=(0.0, 0.0, 1.0), rotation=0.0))
