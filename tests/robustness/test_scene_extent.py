"""Scene-extent invariance: a small feature near the origin sees nothing of what lies far away.

Shadow-ray offsets and Embree's float32 frame must come from each point's
own floating-point error, never from the extent of the whole scene
(design card, convention 6): a unit wall on a ground occludes the dome
exactly as it does alone, whether the ground is 10 or 10^6 long or a huge
object lies far below it, and an image of a small scene does not change
when a huge object is added outside everything its rays can reach.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from statistics import NormalDist

import numpy as np
import pytest

from radiometry.probe import probe
from radiometry.rays import RayCaster
from radiometry.render import render
from radiometry.scene import parse_scene

# The probe point on the ground beside the wall, its distance from the wall.
GAP = 0.05
# Extents of the scene: ground half-sizes (the ground alone sets them), and
# the same ground of half-size 10 with a cube of that edge 10 edges below
# it, which no ray from above the ground can reach.
EXTENTS = [10.0, 1e2, 1e3, 1e4, 1e5, 1e6]
# Half-lengths of the wall itself (the case: a wall 100 .. 10^5 long).
WALL_HALF_LENGTHS = [50.0, 500.0, 5e3, 5e4]
SAMPLES = 1 << 16
SEED = 17
ALPHA = 1e-3  # family-wise significance of the probe comparisons, Sidak-corrected below


def parse(text: str):
    return parse_scene(tomllib.loads(text), base_dir=Path("."))


def wall(half_length: float = 1.0) -> str:
    """The wall: the plane x = 0, |y| <= half_length, 0 <= z <= 1 (height 1), two-sided."""
    return (f'\n[[objects]]\nname = "wall"\nmesh = "plane"\nmaterial = "white"\nscale = [0.5, {half_length}, 1]\n'
            "rotate = [0, 90, 0]\ntranslate = [0, 0, 0.5]\n")


def wall_polygon(half_length: float = 1.0) -> np.ndarray:
    return np.array([[0.0, -half_length, 0], [0, half_length, 0], [0, half_length, 1], [0, -half_length, 1]])


def ground(half: float) -> str:
    return f'\n[[objects]]\nname = "ground"\nmesh = "plane"\nmaterial = "white"\nscale = {half}\n'


def far_cube(size: float) -> str:
    """A cube of edge ``size`` centred ``10 * size`` below the ground."""
    return (f'\n[[objects]]\nname = "far"\nmesh = "box"\nmaterial = "white"\nscale = {size / 2}\n'
            f"translate = [0, 0, {-10 * size}]\n")


def dome_scene(objects: str) -> str:
    return ('[materials.white]\nbrdf = "lambert"\nkd = 0.5\n\n' + objects
            + '\n[[lights]]\ntype = "dome"\nradiance = 1.0\n\n[render]\nshadows = true\n')


def polygon_form_factor(p, n, polygon) -> float:
    """Form factor from a differential area at ``p`` (normal ``n``) to a planar polygon.

    Lambert's closed form: ``F = |sum_i gamma_i n . u_i| / (2 pi)``, with
    ``gamma_i`` the angle that edge ``(V_i, V_i+1)`` subtends at ``p`` and
    ``u_i`` the unit normal of the plane through ``p`` and that edge. Valid
    for a polygon wholly above the tangent plane at ``p``.

    References
    ----------
    .. [1] D. R. Baum, H. E. Rushmeier, J. M. Winget, "Improving Radiosity
       Solutions Through the Use of Analytically Determined Form-Factors",
       SIGGRAPH 1989.
    """
    r = np.asarray(polygon, dtype=float) - p
    total = 0.0
    for a, b in zip(r, np.roll(r, -1, axis=0)):
        cross = np.cross(a, b)
        gamma = np.arctan2(np.linalg.norm(cross), a @ b)
        total += gamma * (n @ cross) / np.linalg.norm(cross)
    return abs(total) / (2 * np.pi)


def z_critical(tests: int) -> float:
    """Two-sided normal quantile at the Sidak-corrected level for ``tests`` comparisons."""
    per_test = 1.0 - (1.0 - ALPHA) ** (1.0 / tests)
    return NormalDist().inv_cdf(1.0 - per_test / 2)


@pytest.fixture(scope="module")
def dome_irradiance():
    """Irradiance beside the wall per scene, cosine-sampled: ``{key: (mean, stderr, closed form)}``."""
    at, normal = np.array([GAP, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    scenes = {("ground", e): (ground(e), 1.0) for e in EXTENTS}
    scenes.update({("far cube", e): (ground(10.0) + far_cube(e), 1.0) for e in EXTENTS[1:]})
    scenes.update({("wall half-length", h): (ground(10.0), h) for h in WALL_HALF_LENGTHS})
    out = {}
    for key, (objects, half_length) in scenes.items():
        result = probe(parse(dome_scene(objects + wall(half_length))), at, normal, samples=SAMPLES,
                       estimator="cosine", sampler="independent", seed=SEED)
        # Under a uniform dome of radiance 1: pi (1 - F), F the wall's form factor.
        expected = np.pi * (1.0 - polygon_form_factor(at, normal, wall_polygon(half_length)))
        out[key] = (result["irradiance"][0], result["irradiance_stderr"][0], expected)
    return out


def test_the_wall_occludes_the_dome_as_its_closed_form_says_at_every_scene_extent(dome_irradiance):
    # Seed 17, 2^16 samples per scene, family-wise significance 1e-3 (Sidak).
    z = z_critical(len(dome_irradiance))
    for key, (mean, stderr, expected) in dome_irradiance.items():
        # A deep contact shadow: the wall hides 45-50 % of the dome.
        assert 0.45 < 1 - expected / np.pi < 0.5
        assert stderr > 0
        assert abs(mean - expected) < z * stderr, (
            f"{key}: irradiance {mean:.5f} +- {stderr:.5f}, closed form {expected:.5f}")


def test_the_same_occlusion_whatever_lies_far_away(dome_irradiance):
    # The same seed draws the same directions in every scene, so the
    # estimates differ only where a ray grazing the wall's edge changes its
    # answer with the float32 rounding: far inside their standard error.
    alone, stderr, _ = dome_irradiance[("ground", 10.0)]
    for key, (mean, _, _) in dome_irradiance.items():
        if key[0] != "wall half-length":  # a longer wall hides more of the dome
            assert abs(mean - alone) < 0.1 * stderr, f"{key}: {mean} vs {alone} alone"


def test_offsets_are_the_points_own_whatever_the_extent():
    # The origin moved off a point of the wall's side is the same alone and
    # beside a ground 10^6 long: 2^-15 of the point's largest coordinate.
    wall = (wall_polygon(), np.array([[0, 1, 2], [0, 2, 3]]))
    big_ground = (np.array([[-1e6, -1e6, 0], [1e6, -1e6, 0], [1e6, 1e6, 0], [-1e6, 1e6, 0]]),
                  np.array([[0, 1, 2], [0, 2, 3]]))
    p, n, d = np.array([[0.0, 0.25, 0.5]]), np.array([[1.0, 0, 0]]), np.array([[1.0, 0, 1]])
    alone, beside = RayCaster([wall]).spawn(p, n, d), RayCaster([wall, big_ground]).spawn(p, n, d)
    np.testing.assert_array_equal(alone, beside)
    np.testing.assert_array_equal(alone, p + 0.5 * 2.0**-15 * n)


@pytest.mark.parametrize("tilt", [0.0, 1.0, 30.0, 45.0])
def test_no_acne_on_a_huge_tilted_plane_through_the_frame_origin(tilt):
    # Points near the world origin on a plane 2 * 10^4 across: their own
    # bound (2^-15 of coordinates ~1e-3 .. 1) is far below the float32 error
    # of the plane's vertices (~1e-3 along its normal at 45 degrees); the
    # caster's floor for large triangles covers it, tilted or not.
    a = np.radians(tilt)
    u, w = np.array([np.cos(a), 0, np.sin(a)]), np.array([0, 1.0, 0])
    corners = 1e4 * np.array([-u - w, u - w, u + w, -u + w])
    rc = RayCaster([(corners, np.array([[0, 1, 2], [0, 2, 3]]))])
    rng = np.random.default_rng(5)
    r = np.geomspace(1e-3, 1.0, 20_000)[:, None]
    phi = 2 * np.pi * rng.random((20_000, 1))
    p = r * (np.cos(phi) * u + np.sin(phi) * w)
    ng = np.tile(np.cross(u, w), (len(p), 1))
    for side in (1.0, -1.0):
        # Directions on the side of ``side * ng``, a tenth of them grazing (cos 1e-6 .. 1e-2).
        d = rng.normal(size=p.shape)
        d -= np.einsum("ij,ij->i", d, ng)[:, None] * ng
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cos = rng.random(len(p))
        cos[::10] = np.geomspace(1e-6, 1e-2, len(cos[::10]))
        d = np.sqrt(1 - cos**2)[:, None] * d + side * cos[:, None] * ng
        assert rc.visible_dirs(p, ng, d).all()
        # Targets a unit away, where they are not themselves within the
        # plane's float32 error of it (RayCaster.visible's grazing limit).
        steep = cos >= 1e-2
        assert rc.visible(p[steep], ng[steep], p[steep] + d[steep]).all()


def point_light_scene(objects: str) -> str:
    """A glossy ball on a ground, a point light and a dim dome, the camera above and in front."""
    return ("[camera]\nposition = [0, -3, 2]\nlook_at = [0, 0, 0.3]\nup = [0, 0, 1]\nfov = 40\n"
            "width = 24\nheight = 16\n\n"
            '[materials.white]\nbrdf = "lambert"\nkd = 0.5\n\n'
            '[materials.glossy]\nbrdf = "ggx"\nalpha_x = 0.2\nalpha_y = 0.2\n\n'
            '[[objects]]\nname = "ball"\nmesh = "sphere"\nsubdivisions = 3\nmaterial = "glossy"\n'
            "scale = 0.5\ntranslate = [0, 0, 0.5]\n" + ground(3.0) + objects
            + '\n[[lights]]\ntype = "point"\nposition = [1, -1, 3]\nintensity = 10\n'
            + '\n[[lights]]\ntype = "dome"\nradiance = 0.2\n'
            + "\n[render]\nspp = 4\nshadows = true\nsampler = \"independent\"\nseed = 3\n")


@pytest.mark.parametrize("shading", ["phong", "gouraud"])
def test_an_image_does_not_change_when_a_huge_object_is_added_far_below(shading):
    # The cube lies 10^6 below the ground, out of the camera's view, and no
    # shadow or dome ray from above the ground can reach it (a ray escaping
    # past the ground's edge runs ~10^6 sideways before it gets that low).
    # The ball and the ground keep their float32 frame origin (the world
    # origin) and their offsets, and only the frame's scale changes (the
    # diagonal grows 10^5-fold), which rounds their float32 copies
    # differently: the same pixels to float32 rounding of the hits (2^-24
    # of the coordinates, a few 1e-6 of the radiance here); on main every
    # shadow vanishes, the offset having grown to ~20 world units.
    alone = render(parse(point_light_scene("")), shading=shading, progress=False, threads=1).image
    beside = render(parse(point_light_scene(far_cube(1e5))), shading=shading, progress=False, threads=1).image
    assert alone.max() > 0
    np.testing.assert_allclose(beside, alone, rtol=1e-5, atol=0)
