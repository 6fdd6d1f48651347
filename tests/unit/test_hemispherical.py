"""Hemispherical lights: dome, sky/ground, environment map (radiometry.lights).

Reference values are derived here from the documented conventions (texel
layout, solid angles, luminance weights), never read back from the code
under test.
"""

import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from radiometry.brdfs import GGX, Lambert
from radiometry.chi2 import chi2_directions, sidak
from radiometry.estimators import HemisphereSum, plan
from radiometry.io import save_image
from radiometry.lights import (
    PEAKED_RATIO,
    DomeLight,
    EnvMapLight,
    HemisphericalLight,
    Light,
    SkyLight,
    luminance,
)
from radiometry.scene import SceneError, load_scene, parse_scene

SCENES = Path(__file__).resolve().parents[2] / "experiments" / "scenes"
# Eleven chi-square tests of light samplers below, family-wise significance 0.01.
N_CHI2 = 11
ALPHA = 0.01
Y709 = np.array([0.2126, 0.7152, 0.0722])


def _frame(up):
    """The documented env-map frame: s = world +x projected off up, t = up x s."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    s = np.array([1.0, 0.0, 0.0]) - up[0] * up
    s /= np.linalg.norm(s)
    return s, np.cross(up, s), up


def _direction(theta, phi, up=(0, 0, 1), rotation_deg=0.0):
    s, t, u = _frame(up)
    phi = np.asarray(phi) + np.deg2rad(rotation_deg)
    st = np.sin(theta)[..., None]
    return (np.cos(theta)[..., None] * u + st * np.cos(phi)[..., None] * s + st * np.sin(phi)[..., None] * t)


def _texel_sr(h, w):
    edges = np.cos(np.arange(h + 1) * np.pi / h)
    return (2 * np.pi / w) * (edges[:-1] - edges[1:])


def _sphere_grid(n_cos=200, n_phi=400):
    """Midpoints of an equal-solid-angle (cos θ, φ) grid and the cell solid angle."""
    c = 1.0 - (np.arange(n_cos) + 0.5) * 2.0 / n_cos
    p = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    C, P = np.meshgrid(c, p, indexing="ij")
    S = np.sqrt(1 - C * C)
    dirs = np.stack([S * np.cos(P), S * np.sin(P), C], -1).reshape(-1, 3)
    return dirs, 4 * np.pi / (n_cos * n_phi)


def _banded_map(rng, w=40):
    """A 12 x w map constant on bands θ in [0,60), [60,90), [90,120), [120,180] deg.

    The band edges are at cos θ = 0.5, 0, -0.5 and the columns are 360/w deg
    wide, so every discontinuity of the pdf lies on an edge of a 20 x w
    (cos θ, φ) chi-square grid and Gauss-Legendre integrates each cell exactly.
    """
    bands = np.repeat(np.arange(4), [4, 2, 2, 4])
    values = rng.random((4, w, 3)) * (rng.random((4, w, 1)) > 0.2)
    values[0, 0] = 1.0  # at least one positive texel
    return values[bands]


def _all_lights():
    rng = np.random.default_rng(7)
    return [
        DomeLight(2.0),
        DomeLight((1.0, 0.5, 0.25), up=(1, 1, 0), upper_only=True),
        SkyLight(1.0, 0.0),
        SkyLight((0.2, 0.4, 0.9), 0.3, up=(0, 1, 0)),
        EnvMapLight(_banded_map(rng), up=(0, -1, 1), rotation=27.0),
        EnvMapLight.sun_sky(),
    ]


# --------------------------------------------------------------------------
# Common contract


@pytest.mark.parametrize("light", _all_lights(), ids=lambda light: type(light).__name__)
def test_sample_contract(light):
    assert isinstance(light, HemisphericalLight) and isinstance(light, Light)
    assert not light.is_delta
    u = np.random.default_rng(0).random((5000, 2))
    wi, L, pdf = light.sample(np.zeros((5000, 3)), u)
    assert wi.shape == (5000, 3) and pdf.shape == (5000,)
    assert L.shape in ((5000,), (5000, 3))
    np.testing.assert_allclose(np.linalg.norm(wi, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(L, light.eval(wi))
    np.testing.assert_array_equal(pdf, light.pdf(wi))
    assert np.all(pdf > 0), "a sampler must never draw where its pdf is 0"
    assert np.all(np.isfinite(L)) and np.all(L >= 0)
    # Empty batches are fine.
    wi0, L0, pdf0 = light.sample(np.zeros((0, 3)), np.zeros((0, 2)))
    assert wi0.shape == (0, 3) and pdf0.shape == (0,) and len(L0) == 0


@pytest.mark.parametrize("light", _all_lights(), ids=lambda light: type(light).__name__)
def test_a_nan_direction_is_an_error_not_a_radiance(light):
    dirs = np.array([[0.0, 0.0, 1.0], [np.nan, 0.0, 1.0]])
    for query in (light.eval, light.pdf, light.eval_pdf):
        with pytest.raises(ValueError, match="NaN direction"):
            query(dirs)
    assert np.all(np.isfinite(light.eval(dirs[:1])))


@pytest.mark.parametrize("light", _all_lights()[:-1], ids=lambda light: type(light).__name__)
def test_pdf_integrates_to_one(light):
    # Midpoint rule on 0.3 deg cells: exact but for the cells cut by a tilted
    # horizon or a texel edge, whose errors average out to well below 1 %.
    # (Not for the sun sky: a grid aliases with its 20-texel sun by a few %;
    # test_envmap_pdf_is_luminance_over_power sums the density texel by texel.)
    dirs, d_omega = _sphere_grid(600, 1200)
    assert np.sum(light.pdf(dirs)) * d_omega == pytest.approx(1.0, abs=0.01)


def test_lights_are_frozen():
    light = DomeLight(1.0)
    with pytest.raises(AttributeError):
        light.radiance = 2.0
    with pytest.raises(ValueError):
        light.up[0] = 1.0  # read-only array


def test_luminance():
    assert luminance(0.7) == 0.7
    assert luminance([1.0, 1.0, 1.0]) == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_allclose(luminance(np.eye(3)), Y709)
    assert luminance(np.ones((4, 5, 3))).shape == (4, 5)


# --------------------------------------------------------------------------
# DomeLight


def test_dome_full_sphere():
    light = DomeLight((1.0, 2.0, 3.0))
    d = np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])
    np.testing.assert_array_equal(light.eval(d), [[1, 2, 3]] * 3)
    np.testing.assert_allclose(light.pdf(d), 1 / (4 * np.pi))
    assert light.is_uniform and light.is_smooth and not light.is_peaked


def test_dome_upper_hemisphere_about_a_tilted_up():
    up = np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    light = DomeLight(2.0, up=(0, 3, 3), upper_only=True)
    np.testing.assert_allclose(light.up, up)
    d = np.array([up, -up, [1.0, 0, 0], [0, 1.0, -0.5] / np.linalg.norm([0, 1, -0.5])])
    np.testing.assert_array_equal(light.eval(d), [2.0, 0.0, 2.0, 2.0])
    np.testing.assert_array_equal(light.pdf(d), [0.5 / np.pi, 0.0, 0.5 / np.pi, 0.5 / np.pi])
    wi, _, _ = light.sample(np.zeros((4000, 3)), np.random.default_rng(1).random((4000, 2)))
    assert np.all(wi @ up >= 0)
    assert not light.is_uniform and light.is_smooth


@pytest.mark.parametrize("kwargs, match", [
    ({"radiance": -1.0}, r"radiance must be in \[0, inf\)"),
    ({"radiance": [1.0, 2.0]}, r"radiance must be a scalar or have shape \(3,\)"),
    ({"radiance": np.nan}, "radiance must be finite"),
    ({"up": (0, 0, 0)}, "up must be non-zero"),
    ({"up": (0, 1)}, r"up must have shape \(3,\)"),
    ({"upper_only": 1}, "upper_only must be true or false"),
])
def test_dome_rejects_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DomeLight(**kwargs)


# --------------------------------------------------------------------------
# SkyLight


def test_sky_radiance_and_sampling_probability():
    sky, ground = np.array([0.2, 0.4, 0.9]), 0.3
    light = SkyLight(sky, ground)
    p = (sky @ Y709) / (sky @ Y709 + ground)
    assert light.sky_probability == pytest.approx(p, rel=1e-14)
    d = np.array([[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]])  # the horizon belongs to the sky
    np.testing.assert_allclose(light.eval(d), [sky, [ground] * 3, sky])
    np.testing.assert_allclose(light.pdf(d), [p / (2 * np.pi), (1 - p) / (2 * np.pi), p / (2 * np.pi)])
    assert not light.is_uniform and light.is_smooth and not light.is_peaked
    assert SkyLight(0.5, 0.5).is_uniform and SkyLight((1, 1, 1), 1.0).is_uniform


@pytest.mark.parametrize("sky, ground, above", [(1.0, 0.0, True), (0.0, 2.0, False)])
def test_sky_never_samples_a_black_half(sky, ground, above):
    light = SkyLight(sky, ground, up=(1, 0, 0))
    wi, L, pdf = light.sample(np.zeros((5000, 3)), np.random.default_rng(2).random((5000, 2)))
    assert np.all((wi[:, 0] >= 0) == above)
    assert np.all(L > 0) and np.all(pdf == pytest.approx(1 / (2 * np.pi)))


def test_black_sky_samples_both_halves():
    light = SkyLight(0.0, 0.0)
    assert light.sky_probability == 0.5
    wi, _, pdf = light.sample(np.zeros((2000, 3)), np.random.default_rng(3).random((2000, 2)))
    assert 0.4 < np.mean(wi[:, 2] > 0) < 0.6 and np.all(pdf == 0.25 / np.pi)


def test_sky_rejects_bad_parameters():
    with pytest.raises(ValueError, match="sky must be in"):
        SkyLight(-1.0)
    with pytest.raises(ValueError, match=r"ground must be a scalar or have shape \(3,\)"):
        SkyLight(1.0, [1, 2, 3, 4])
    with pytest.raises(ValueError, match="up must be non-zero"):
        SkyLight(up=(0, 0, 0))


# --------------------------------------------------------------------------
# EnvMapLight: convention, density, validation


@pytest.mark.parametrize("up, rotation", [((0, 0, 1), 0.0), ((0, 1, 0), 0.0), ((0, 0, -1), -30.0), ((1, -2, 3), 100.0)])
def test_envmap_texel_convention(up, rotation):
    h, w = 6, 10
    k, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    image = np.stack([k, j, np.ones_like(k)], -1).astype(float)
    light = EnvMapLight(image, up=up, rotation=rotation)
    theta = (k + 0.5) * np.pi / h
    phi = (j + 0.5) * 2 * np.pi / w
    dirs = _direction(theta, phi, up, rotation).reshape(-1, 3)
    np.testing.assert_array_equal(light.eval(dirs), image.reshape(-1, 3))


def test_envmap_orientation_for_z_up():
    h, w = 8, 16
    k, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    light = EnvMapLight(np.stack([k, j, np.ones_like(k)], -1).astype(float))
    eps = 1e-3
    d = np.array([[0, 0, 1.0], [0, 0, -1.0], [1, eps, 0], [0, 1, eps], [-1, -eps, 0]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # zenith -> row 0; nadir -> last row; +x at phi ~ 0 -> column 0; +y (phi = 90 deg) -> column w/4.
    rc = light.eval(d)[:, :2]
    np.testing.assert_array_equal(rc[:2, 0], [0, h - 1])
    np.testing.assert_array_equal(rc[2:, 1], [0, w // 4, w // 2])
    np.testing.assert_array_equal(rc[2:4, 0], [h // 2, h // 2 - 1])
    rotated = EnvMapLight(light.image, rotation=90.0)
    assert rotated.eval(np.array([[0, 1.0, 0.001]]) / np.hypot(1, 0.001))[0, 1] == 0


def test_envmap_pdf_is_luminance_over_power():
    rng = np.random.default_rng(4)
    image = rng.random((16, 32, 3)) * (rng.random((16, 32, 1)) > 0.3)
    image[0, 0] = 1.0
    light = EnvMapLight(image, rotation=10.0)
    lum = image @ Y709
    power = np.sum(lum * _texel_sr(16, 32)[:, None])
    k, j = np.meshgrid(np.arange(16), np.arange(32), indexing="ij")
    dirs = _direction((k + 0.5) * np.pi / 16, (j + 0.5) * 2 * np.pi / 32, rotation_deg=10.0).reshape(-1, 3)
    np.testing.assert_allclose(light.pdf(dirs), lum.ravel() / power, rtol=1e-12)
    assert np.sum(lum / power * _texel_sr(16, 32)[:, None]) == pytest.approx(1.0, rel=1e-12)


def test_grey_envmap_is_sampled_with_zero_variance():
    # pdf ∝ luminance = radiance, so every sample of ∫ L dω has the value Σ L ΔΩ.
    rng = np.random.default_rng(5)
    grey = rng.random((10, 20)) + 0.1
    light = EnvMapLight(np.repeat(grey[:, :, None], 3, axis=2))
    _, L, pdf = light.sample(np.zeros((3000, 3)), rng.random((3000, 2)))
    exact = np.sum(grey * _texel_sr(10, 20)[:, None])
    np.testing.assert_allclose(L[:, 0] / pdf, exact, rtol=1e-10)


def test_envmap_flags():
    assert EnvMapLight(np.ones((4, 8, 3))).is_uniform
    flat = EnvMapLight(np.ones((4, 8, 3)))
    assert flat.peak_ratio == pytest.approx(1.0) and flat.is_smooth and not flat.is_peaked
    sky_only = EnvMapLight.sun_sky(sun_radiance=0.0)
    assert sky_only.is_smooth and not sky_only.is_peaked and not sky_only.is_uniform
    sun = EnvMapLight.sun_sky()
    assert sun.is_peaked and not sun.is_smooth and sun.peak_ratio > PEAKED_RATIO
    assert sun.resolution == (128, 256)
    assert "128x256" in repr(sun)


@pytest.mark.parametrize("image, match", [
    (np.ones((4, 8)), r"shape \(H, W, 3\)"),
    (np.ones((1, 8, 3)), "H, W >= 2"),
    (np.ones((4, 8, 4)), r"shape \(H, W, 3\)"),
    (-np.ones((4, 8, 3)), "non-negative"),
    (np.full((4, 8, 3), np.inf), "finite"),
    (np.zeros((4, 8, 3)), "at least one positive texel"),
])
def test_envmap_rejects_bad_images(image, match):
    with pytest.raises(ValueError, match=match):
        EnvMapLight(image)


def test_envmap_rejects_bad_rotation_and_up():
    with pytest.raises(ValueError, match="rotation must be a scalar"):
        EnvMapLight(np.ones((2, 2, 3)), rotation=[1.0, 2.0])
    with pytest.raises(ValueError, match="up must be non-zero"):
        EnvMapLight(np.ones((2, 2, 3)), up=(0, 0, 0))


# --------------------------------------------------------------------------
# EnvMapLight: files and the procedural sun sky


def test_from_file_formats(tmp_path):
    rng = np.random.default_rng(6)
    image = rng.random((6, 12, 3)).astype(np.float32) + 0.01
    np.save(tmp_path / "map.npy", image)
    save_image(tmp_path / "map.pfm", image)
    for name in ("map.npy", "map.pfm"):
        light = EnvMapLight.from_file(tmp_path / name, scale=2.0, up=(0, 1, 0))
        np.testing.assert_allclose(light.image, 2.0 * image, rtol=1e-7)
        np.testing.assert_allclose(light.up, [0, 1, 0])
    np.save(tmp_path / "grey.npy", image[:, :, 0])
    np.testing.assert_allclose(EnvMapLight.from_file(tmp_path / "grey.npy").image[:, :, 2], image[:, :, 0])
    np.save(tmp_path / "rgba.npy", np.concatenate([image, np.ones((6, 12, 1), np.float32)], axis=2))
    np.testing.assert_allclose(EnvMapLight.from_file(tmp_path / "rgba.npy").image, image)


@pytest.mark.parametrize("ext", [".exr", ".hdr"])
def test_from_file_hdr_formats(tmp_path, ext):
    image = np.random.default_rng(8).random((4, 8, 3)).astype(np.float32) + 0.1
    save_image(tmp_path / f"map{ext}", image)
    # .hdr (RGBE) keeps 8 bits of mantissa relative to each texel's largest channel.
    err = np.abs(EnvMapLight.from_file(tmp_path / f"map{ext}").image - image)
    assert np.all(err <= image.max(axis=2, keepdims=True) / 128)


def test_from_file_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        EnvMapLight.from_file(tmp_path / "missing.npy")
    np.save(tmp_path / "black.npy", np.zeros((4, 8, 3)))
    with pytest.raises(ValueError, match=r"black\.npy: image must have at least one positive texel"):
        EnvMapLight.from_file(tmp_path / "black.npy")
    with pytest.raises(ValueError, match=r"scale must be in \(0, inf\)"):
        EnvMapLight.from_file(tmp_path / "black.npy", scale=0.0)


def test_sun_sky_layout():
    sun_dir = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    light = EnvMapLight.sun_sky(sun_direction=sun_dir, sun_radiance=500.0, sky_radiance=0.5,
                                ground_radiance=0.05, up=(0, 0, 1), rotation=40.0)
    assert light.eval(sun_dir[None])[0, 0] > 400.0
    # Away from the sun: the gradient 0.5 (2 - cos θ) of the texel row's mean, and the ground.
    far = np.array([[-0.3, 0.5, 0.8]]) / np.linalg.norm([0.3, 0.5, 0.8])
    h = 128
    row = int(np.arccos(far[0, 2]) * h / np.pi)
    c0, c1 = np.cos(row * np.pi / h), np.cos((row + 1) * np.pi / h)
    assert light.eval(far)[0, 0] == pytest.approx(0.5 * (2 - 0.5 * (c0 + c1)), rel=1e-12)
    np.testing.assert_allclose(light.eval(np.array([[0, 0, -1.0]])), 0.05)


@pytest.mark.parametrize("angle, resolution", [(2.5, (128, 256)), (1.0, (256, 512)), (5.0, (64, 128))])
def test_sun_power_and_footprint(angle, resolution):
    kw = dict(resolution=resolution, sun_direction=(1, 0.4, 0.7), sun_angle=angle, up=(0, 0, 1))
    with_sun = EnvMapLight.sun_sky(sun_radiance=1000.0, **kw)
    without = EnvMapLight.sun_sky(sun_radiance=0.0, **kw)
    excess = (with_sun.image - without.image)[:, :, 0]
    power = np.sum(excess * _texel_sr(*resolution)[:, None])
    exact = 1000.0 * 2 * np.pi * (1 - np.cos(np.deg2rad(angle)))
    assert power == pytest.approx(exact, rel=1e-10)
    # Importance sampling is not degenerate: the disk spans several texels.
    assert np.count_nonzero(excess > 0.05 * excess.max()) >= 8


def test_sun_sky_rejects_bad_options():
    with pytest.raises(ValueError, match="sun_angle must give a sun of at least one texel"):
        EnvMapLight.sun_sky(sun_angle=0.27)
    with pytest.raises(ValueError, match=r"sun_angle must be in \(0, 90\]"):
        EnvMapLight.sun_sky(sun_angle=0.0)
    with pytest.raises(ValueError, match="resolution must be two integers"):
        EnvMapLight.sun_sky(resolution=(1, 8))
    with pytest.raises(ValueError, match="resolution must be two integers"):
        EnvMapLight.sun_sky(resolution=(64.0, 128.0))
    with pytest.raises(ValueError, match="sun_direction must be non-zero"):
        EnvMapLight.sun_sky(sun_direction=(0, 0, 0))
    with pytest.raises(ValueError, match="sky_radiance must be in"):
        EnvMapLight.sun_sky(sky_radiance=-0.1)


# --------------------------------------------------------------------------
# Chi-square tests of every sampler against its pdf


def _chi2(light, tmp_path, name, up=None, **kwargs):
    """chi2_directions of ``light``, binned in the frame of ``up`` (default: world)."""
    s, t, u = _frame(up if up is not None else (0, 0, 1))

    def sample(x):
        wi, _, pdf = light.sample(np.zeros((len(x), 3)), x[:, :2])
        return np.stack([wi @ s, wi @ t, wi @ u], -1), pdf > 0

    def pdf(d):
        return light.pdf(d[:, :1] * s + d[:, 1:2] * t + d[:, 2:3] * u)

    res = chi2_directions(sample, pdf, dims=2, alpha=ALPHA, n_tests=N_CHI2, seed=zlib.crc32(name.encode()),
                          figure_path=tmp_path / f"{name}.png", title=name, **kwargs)
    assert res.passed, f"{name}: {res.reason} (figure: {res.figure})"
    assert res.mass == pytest.approx(1.0, abs=1e-9)


def test_chi2_dome(tmp_path):
    _chi2(DomeLight(1.0), tmp_path, "dome")
    # The horizon is a cell edge (cos θ = 0) in the frame of up.
    _chi2(DomeLight(1.0, upper_only=True), tmp_path, "dome-upper")
    _chi2(DomeLight(1.0, up=(1, 2, -2), upper_only=True), tmp_path, "dome-tilted", up=(1, 2, -2))


def test_chi2_sky(tmp_path):
    _chi2(SkyLight((0.3, 0.5, 1.0), 0.1), tmp_path, "sky")
    _chi2(SkyLight(0.2, 1.5, up=(0, -1, 1)), tmp_path, "sky-tilted", up=(0, -1, 1))
    _chi2(SkyLight(1.0, 0.0, up=(0, -1, 0)), tmp_path, "sky-one-sided", up=(0, -1, 0))


def test_chi2_envmap_on_a_texel_aligned_grid(tmp_path):
    # The pdf is piecewise constant on texels, and Gauss-Legendre assumes a
    # smooth pdf inside a cell. Texel rows are uniform in θ, the chi-square
    # cells in cos θ, so they cannot align in general; the test maps are
    # banded (_banded_map) so that every pdf discontinuity is a cell edge of
    # the 20 x 40 grid, and rotations are whole columns (9 deg each).
    rng = np.random.default_rng(11)
    _chi2(EnvMapLight(_banded_map(rng)), tmp_path, "envmap")
    _chi2(EnvMapLight(_banded_map(rng), rotation=27.0), tmp_path, "envmap-rotated")
    _chi2(EnvMapLight(_banded_map(rng), up=(0, 1, 1), rotation=-45.0), tmp_path, "envmap-tilted", up=(0, 1, 1))


def test_power_against_closed_forms():
    assert DomeLight(0.5).power == pytest.approx(0.5 * 4 * np.pi, rel=1e-15)
    assert DomeLight(0.5, upper_only=True).power == pytest.approx(0.5 * 2 * np.pi, rel=1e-15)
    sky, ground = np.array([0.3, 0.5, 1.0]), 0.1
    assert SkyLight(sky, ground).power == pytest.approx(2 * np.pi * (sky @ Y709 + ground), rel=1e-12)
    # A constant map: its texels' solid angles sum to 4π.
    assert EnvMapLight(np.full((8, 16, 3), [0.2, 0.4, 0.6])).power == pytest.approx(
        4 * np.pi * (np.array([0.2, 0.4, 0.6]) @ Y709), rel=1e-12)


def _mixture():
    return HemisphereSum([DomeLight(0.05), EnvMapLight(_banded_map(np.random.default_rng(5))),
                          SkyLight(0.0, 0.0), DomeLight(0.3, up=(0, 1, -1), upper_only=True)])


def test_mixture_weights_lights_by_power_and_never_draws_a_black_one():
    hemi = _mixture()
    power = np.array([light.power for light in hemi.lights])
    np.testing.assert_allclose(hemi.weights, power / power.sum(), rtol=1e-15)
    assert hemi.weights[2] == 0.0 and hemi.weights[1] > hemi.weights[0]
    u = np.random.default_rng(1).random((40_000, 3))
    wi, L, pdf = hemi.sample(np.zeros((len(u), 3)), u)
    assert np.all(pdf > 0) and np.all(np.isfinite(L))
    radiance, density = hemi.eval_pdf(wi)
    np.testing.assert_array_equal(L, radiance)
    np.testing.assert_array_equal(pdf, density)
    # All black: a uniform choice (any direction has radiance 0 then).
    np.testing.assert_array_equal(HemisphereSum([SkyLight(0.0, 0.0), DomeLight(0.0)]).weights, [0.5, 0.5])


def test_chi2_mixture_of_lights(tmp_path):
    hemi = _mixture()

    def sample(x):
        wi, _, pdf = hemi.sample(np.zeros((len(x), 3)), x)
        return wi, pdf > 0

    def pdf(d):
        return hemi.eval_pdf(d)[1]

    # The map's bands and the tilted dome's horizon are not cell edges here:
    # finer Gauss-Legendre rules keep the expected counts accurate.
    res = chi2_directions(sample, pdf, dims=3, alpha=ALPHA, n_tests=N_CHI2, seed=zlib.crc32(b"mixture"),
                          order=12, figure_path=tmp_path / "mixture.png", title="mixture")
    assert res.passed, f"mixture: {res.reason} (figure: {res.figure})"
    assert res.mass == pytest.approx(1.0, abs=1e-6)


def test_chi2_sun_sky_per_texel():
    # The sun sky cannot be banded, so its sampler is tested on the texels
    # themselves: the expected count of a texel is n Y ΔΩ / Σ Y ΔΩ exactly.
    h, w, n = 64, 128, 400_000
    light = EnvMapLight.sun_sky(resolution=(h, w), sun_angle=5.0, sun_direction=(0.2, 1.0, 0.6), rotation=15.0)
    wi, _, _ = light.sample(np.zeros((n, 3)), np.random.default_rng(12).random((n, 2)))
    theta = np.arccos(np.clip(wi[:, 2], -1, 1))
    phi = np.mod(np.arctan2(wi[:, 1], wi[:, 0]) - np.deg2rad(15.0), 2 * np.pi)
    row = np.minimum((theta * h / np.pi).astype(int), h - 1)
    col = np.minimum((phi * w / (2 * np.pi)).astype(int), w - 1)
    counts = np.bincount(row * w + col, minlength=h * w).astype(float)
    weight = (light.image @ Y709) * _texel_sr(h, w)[:, None]
    expected = n * weight.ravel() / weight.sum()
    low = expected < 5
    obs = np.append(counts[~low], counts[low].sum())
    exp = np.append(expected[~low], expected[low].sum())
    p = stats.chisquare(obs, exp).pvalue
    assert p > sidak(ALPHA, N_CHI2), p
    # About half of the samples go to the sun: that is what importance sampling is for.
    assert 0.3 < counts[(light.image[:, :, 0] > 50).ravel()].sum() / n < 0.9


# --------------------------------------------------------------------------
# What the estimators plan with, and the scene files


def _scene(lights, objects=()):
    doc = {"materials": {"m": {"brdf": "lambert", "kd": 0.5}}, "lights": list(lights), "objects": list(objects)}
    return parse_scene(doc, base_dir=Path("."))


def test_plan_uses_the_flags():
    dome = _scene([{"type": "dome"}])
    hemi = HemisphereSum(dome.hemispherical_lights)
    assert plan(dome, Lambert(kd=0.5), "auto", hemi).strategy == "closed-form"
    upper = _scene([{"type": "dome", "upper_only": True}])
    assert plan(upper, Lambert(kd=0.5), "auto", HemisphereSum(upper.hemispherical_lights)).strategy == "cosine"
    sun = _scene([{"type": "envmap", "builtin": "sun-sky"}])
    hemi = HemisphereSum(sun.hemispherical_lights)
    assert plan(sun, Lambert(kd=0.5), "auto", hemi).strategy == "mis"  # light sampling alone wastes the sky: MIS measured 2x as efficient
    assert plan(sun, GGX(alpha_x=0.1, alpha_y=0.4), "auto", hemi).strategy == "mis"
    assert plan(sun, GGX(alpha_x=0.01, alpha_y=0.01), "auto", hemi).strategy == "mis"
    sky = _scene([{"type": "sky", "sky": 1.0, "ground": 0.2}])
    assert plan(sky, GGX(alpha_x=0.01, alpha_y=0.01), "auto", HemisphereSum(sky.hemispherical_lights)).strategy == "brdf"


def test_example_scenes_load():
    kinds = {"lambert_dome": DomeLight, "ggx_dome": DomeLight, "envmap_sun": EnvMapLight}
    for name, cls in kinds.items():
        scene = load_scene(SCENES / f"{name}.toml")
        assert [type(light) for light in scene.hemispherical_lights] == [cls], name
    sun = load_scene(SCENES / "envmap_sun.toml").hemispherical_lights[0]
    sun_dir = np.array([1, 1.2, 0.8]) / np.linalg.norm([1, 1.2, 0.8])
    np.testing.assert_allclose(sun.up, [0, 1, 0])
    assert sun.eval(sun_dir[None])[0, 0] > 100 and sun.is_peaked


def test_scene_types(tmp_path):
    np.save(tmp_path / "probe.npy", np.full((4, 8, 3), 0.5))
    doc = {"lights": [
        {"type": "dome", "radiance": [1, 2, 3], "up": [0, 1, 0], "upper_only": True},
        {"type": "sky", "sky": 1.0, "ground": [0.1, 0.2, 0.3]},
        {"type": "envmap", "file": "probe.npy", "scale": 4.0, "up": [0, 1, 0], "rotation": 90},
        {"type": "envmap", "builtin": "sun-sky", "sun_angle": 3.0, "resolution": [64, 128],
         "sun_radiance": 10.0, "sky_radiance": [0.1, 0.2, 0.3], "ground_radiance": 0.0, "scale": 2.0},
    ]}
    dome, sky, env, sun = parse_scene(doc, base_dir=tmp_path).lights
    assert dome.upper_only and np.array_equal(dome.radiance, [1, 2, 3])
    assert np.array_equal(sky.ground, [0.1, 0.2, 0.3])
    assert np.all(env.image == 2.0) and env.rotation == 90.0
    ref = EnvMapLight.sun_sky((64, 128), sun_angle=3.0, sun_radiance=20.0, sky_radiance=(0.2, 0.4, 0.6),
                              ground_radiance=0.0)
    np.testing.assert_allclose(sun.image, ref.image, rtol=1e-12)


@pytest.mark.parametrize("light, match", [
    ({"type": "envmap"}, r"lights\[0\]: needs file"),
    ({"type": "envmap", "file": "a.npy", "builtin": "sun-sky"}, "either file or builtin, not both"),
    ({"type": "envmap", "file": "missing.npy"}, r"lights\[0\]\.file: file 'missing.npy' does not exist"),
    ({"type": "envmap", "file": "map.png"}, r"lights\[0\]\.file: .* allowed suffixes: \.npy, \.pfm, \.exr, \.hdr"),
    ({"type": "envmap", "file": "black.npy"}, r"lights\[0\]\.file: .*at least one positive texel"),
    ({"type": "envmap", "file": "black.npy", "sun_angle": 2}, r"lights\[0\]\.sun_angle: unknown key; allowed: file, up"),
    ({"type": "envmap", "builtin": "sunset"}, r"lights\[0\]\.builtin: unknown built-in environment map 'sunset'; allowed: sun-sky"),
    ({"type": "envmap", "builtin": "sun-sky", "sun_angle": 0.2}, r"lights\[0\]\.sun_angle: must give a sun"),
    ({"type": "envmap", "builtin": "sun-sky", "sun_angle": 120}, r"lights\[0\]\.sun_angle: must be in \(0, 90\]"),
    ({"type": "envmap", "builtin": "sun-sky", "resolution": [64]}, r"lights\[0\]\.resolution: must be an array of 2"),
    ({"type": "envmap", "builtin": "sun-sky", "resolution": [64, 1]}, r"lights\[0\]\.resolution\[1\]: must be an integer in \[2, 8192\]"),
    ({"type": "envmap", "builtin": "sun-sky", "scale": -1}, r"lights\[0\]\.scale: must be in \(0, inf"),
    ({"type": "envmap", "builtin": "sun-sky", "up": [0, 0, 0]}, r"lights\[0\]\.up: must be non-zero"),
    ({"type": "envmap", "builtin": "sun-sky", "file_name": "x"}, r"lights\[0\]\.file_name: unknown key"),
    ({"type": "dome", "radiance": -2}, r"lights\[0\]\.radiance: must be in \[0, inf\)"),
    ({"type": "dome", "upper_only": "yes"}, r"lights\[0\]\.upper_only: must be true or false"),
    ({"type": "sky", "sun": 1}, r"lights\[0\]\.sun: unknown key; allowed: sky, ground, up"),
    ({"type": "domelight"}, r"lights\[0\]\.type: unknown light type 'domelight'; allowed: .*dome, sky, envmap"),
])
def test_scene_errors_name_the_key(tmp_path, light, match):
    np.save(tmp_path / "black.npy", np.zeros((4, 8, 3)))
    with pytest.raises(SceneError, match=match):
        parse_scene({"lights": [light]}, base_dir=tmp_path)
