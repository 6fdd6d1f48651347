"""Reflected radiance under hemispherical lights: every estimator against closed forms.

Each scene has a reference value derived here by hand and checked by an
independent 1D or 2D quadrature (scipy), never by the code under test. All
tests are seeded, so they are deterministic; the significance levels say
how often an unlucky seed could fail a correct estimator.

Significance. The estimator x sampler grid makes N_GRID comparisons; they
share a family-wise level ALPHA = 0.01 by Šidák's correction, so one
comparison fails at alpha' = 1 - (1 - ALPHA)^(1 / N_GRID) (about 8e-5, a
3.9-sigma two-sided threshold for independent points). Stratified and
Sobol standard errors come from REPLICATES randomized point sets, so their
threshold is Student's t with REPLICATES - 1 degrees of freedom (4.5 sigma).
"""

import math
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate, stats

from experiments.estimator_variance import measure
from radiometry.chi2 import sidak
from radiometry.estimators import STRATEGIES
from radiometry.probe import probe
from radiometry.samplers import KINDS
from radiometry.scene import parse_scene

ALPHA = 0.01
SAMPLES = 16384
CHUNK = 512
REPLICATES = SAMPLES // CHUNK
CASES = ("dome", "tilted-sky", "wall", "bowl")
N_GRID = len(CASES) * len(STRATEGIES) * len(KINDS) * 2  # radiance and irradiance

# Geometry of the cases (world units).
KD = 0.6
BETA = np.deg2rad(50.0)          # tilt of the plane under the sky
WALL_H, WALL_D, WALL_T, WALL_Y = 1.0, 1.0, 0.5, 10.0   # height, distance, thickness, half length
GROUND = 24.0                    # side of the ground square beside the wall
BOWL_SEGMENTS, BOWL_RINGS = 128, 32


def _doc(lights, objects=(), brdf=None):
    return {"materials": {"m": brdf or {"brdf": "lambert", "kd": KD}}, "lights": list(lights), "objects": list(objects)}


# --------------------------------------------------------------------------
# Reference values


def sky_view_quadrature(beta: float) -> float:
    """∫ over the sky hemisphere (about +z) of max(0, ω·n) dω, n tilted by ``beta``.

    For each azimuth φ the cosine to n, sin β sin θ cos φ + cos β cos θ,
    changes sign at most once in θ, so the θ integral stops there and the
    integrand is smooth (no kink for the quadrature to resolve).
    """
    sb, cb = math.sin(beta), math.cos(beta)

    def theta_hi(phi):
        if sb * math.cos(phi) >= 0.0:
            return 0.5 * math.pi
        return math.atan2(cb, -sb * math.cos(phi))

    value, _ = integrate.dblquad(
        lambda t, p: (sb * math.sin(t) * math.cos(p) + cb * math.cos(t)) * math.sin(t),
        0.0, 2.0 * math.pi, 0.0, theta_hi, epsabs=1e-12, epsrel=1e-12,
    )
    return value


def wall_occlusion(h: float, d: float, half_length: float) -> float:
    """Projected solid angle (sr) of the face x = d, |y| <= Y, 0 <= z <= h seen from the origin, normal +z.

    A ray (θ, φ) with cos φ > 0 meets the plane x = d at y = d tan φ and
    height z = d cot θ / cos φ, below h when tan θ > d / (h cos φ). So the
    face hides φ in (-atan(Y/d), atan(Y/d)) and θ from θ_min(φ) to π/2, and
    ∫ cos θ sin θ dθ over that range is cos² θ_min / 2 = h² cos² φ / (2 (h² cos² φ + d²)).
    The box's other faces are hidden behind the front one or seen edge-on
    (the origin is between the planes y = ±Y and at the height of the bottom face).
    """
    phi_max = math.pi / 2 if math.isinf(half_length) else math.atan(half_length / d)
    value, _ = integrate.quad(lambda p: 0.5 * (h * math.cos(p)) ** 2 / ((h * math.cos(p)) ** 2 + d * d),
                              -phi_max, phi_max, epsabs=1e-13, epsrel=1e-13)
    return value


def polygon_opening(n: int) -> float:
    """Projected solid angle (sr) of a regular n-gon of circumradius 1, 1 above the point, centred on its normal.

    Azimuth φ measured from an edge's midpoint: the edge is at distance
    a = cos(π/n) from the axis, the boundary at r = a / cos φ, the opening
    reaches tan θ_b = r, and ∫_0^θ_b cos θ sin θ dθ = sin² θ_b / 2 = a² / (2 (a² + cos² φ)).
    """
    a = math.cos(math.pi / n)
    value, _ = integrate.quad(lambda p: 0.5 * a * a / (a * a + math.cos(p) ** 2), -math.pi / n, math.pi / n,
                              epsabs=1e-14, epsrel=1e-14)
    return n * value


def test_tilted_plane_reference_by_quadrature():
    # A plane tilted by β sees the sky over (1 + cos β)/2 of its cosine-weighted hemisphere.
    for beta in (0.0, 0.3, BETA, 1.2, 0.5 * np.pi):
        assert sky_view_quadrature(beta) == pytest.approx(np.pi * (1 + np.cos(beta)) / 2, rel=1e-9)


def test_wall_reference_by_quadrature():
    # An infinitely long wall whose top is at elevation ψ = atan(h/d) hides
    # π (1 − cos ψ)/2 of the horizontal receiver's π: the unoccluded fraction is (1 + cos ψ)/2.
    for h, d in ((1.0, 1.0), (2.0, 0.5), (0.3, 3.0)):
        psi = math.atan(h / d)
        assert wall_occlusion(h, d, math.inf) == pytest.approx(np.pi * (1 - np.cos(psi)) / 2, rel=1e-10)
    # The finite length of the test's box lets through light the infinite wall hides:
    # 1.0e-4 of the irradiance here, computed rather than neglected.
    finite_effect = (wall_occlusion(WALL_H, WALL_D, math.inf) - wall_occlusion(WALL_H, WALL_D, WALL_Y)) / np.pi
    assert 0.5e-4 < finite_effect < 2e-4


def test_bowl_reference_by_quadrature():
    # From the bottom of a hemispherical bowl of radius R the rim (radius R,
    # height R) subtends a cone of half-angle 45 deg: E = π L sin² 45° = π L / 2.
    assert polygon_opening(1 << 16) == pytest.approx(np.pi / 2, rel=1e-8)
    # The mesh's rim is a 128-gon: 2.0e-4 less than the circle, kept in the reference.
    assert 1e-4 < 1 - polygon_opening(BOWL_SEGMENTS) / (np.pi / 2) < 3e-4


# --------------------------------------------------------------------------
# The cases: scene, probe point, normal, expected radiance and irradiance, bias bound


@lru_cache(maxsize=None)
def case(name: str):
    """``(scene, at, normal, L_o (3,), E (3,), bias (3,))``; ``bias`` bounds a known systematic error of L_o."""
    here = Path(".")
    z = np.array([0.0, 0.0, 1.0])
    if name == "dome":
        radiance = np.array([1.0, 2.0, 3.0])
        scene = parse_scene(_doc([{"type": "dome", "radiance": radiance.tolist()}]), base_dir=here)
        return scene, np.zeros(3), z, KD * radiance, np.pi * radiance, np.zeros(3)
    if name == "tilted-sky":
        sky = 1.5
        scene = parse_scene(_doc([{"type": "sky", "sky": sky, "ground": 0.0}]), base_dir=here)
        e = np.full(3, sky * np.pi * (1 + np.cos(BETA)) / 2)
        return scene, np.zeros(3), np.array([np.sin(BETA), 0.0, np.cos(BETA)]), KD * e / np.pi, e, np.zeros(3)
    if name == "wall":
        scene = parse_scene(_doc(
            [{"type": "dome", "radiance": 1.0, "upper_only": True}],
            [{"mesh": "plane", "size": GROUND, "material": "m", "name": "ground"},
             {"mesh": "box", "extents": [WALL_T, 2 * WALL_Y, WALL_H], "material": "m", "name": "wall",
              "translate": [WALL_D + WALL_T / 2, 0.0, WALL_H / 2]}]), base_dir=here)
        e = np.full(3, np.pi - wall_occlusion(WALL_H, WALL_D, WALL_Y))
        # A shadow ray starting ε above the ground lowers the wall's top as
        # seen from the point by ε and raises the visible fraction by
        # sin ψ cos² ψ ε / (2 d); 2e-4 bounds it up to ε ~ 1e-3. Here ε is
        # rays.py's least offset (~1e-18): the point is at the float32
        # frame's origin and every face is axis-aligned.
        return scene, np.zeros(3), z, KD * e / np.pi, e, np.full(3, KD * 2e-4)
    if name == "bowl":
        scene = parse_scene(_doc(
            [{"type": "dome", "radiance": 1.0}],
            [{"mesh": "bowl", "segments": BOWL_SEGMENTS, "rings": BOWL_RINGS, "material": "m"}]), base_dir=here)
        e = np.full(3, polygon_opening(BOWL_SEGMENTS))
        # The spawn offset (2^-15 of the point's coordinates, 3e-5) lowers the
        # rim by as much: ~1.5e-5 of E.
        return scene, np.array([0.0, 0.0, -1.0]), z, KD * e / np.pi, e, np.full(3, KD * 1e-4)
    raise KeyError(name)


def _threshold(sampler: str, n_tests: int) -> float:
    a = sidak(ALPHA, n_tests)
    if sampler == "independent":
        return float(stats.norm.isf(a / 2))
    return float(stats.t.isf(a / 2, REPLICATES - 1))


def _check(value, stderr, expected, bias, threshold, what):
    value, stderr = np.asarray(value), np.asarray(stderr)
    # The floor covers estimators whose spread is at rounding level: probe's
    # one-pass variance (sum x² / n − mean²) cannot resolve a relative spread
    # below ~1e-8 and may report 0 there.
    tol = threshold * stderr + bias + 1e-8 * np.abs(expected)
    err = np.abs(value - expected)
    assert np.all(err <= tol), f"{what}: {value} vs {expected}, |err| {err} > {tol} (stderr {stderr})"


@pytest.mark.parametrize("sampler", KINDS)
@pytest.mark.parametrize("estimator", STRATEGIES)
@pytest.mark.parametrize("name", CASES)
def test_estimators_converge_to_the_closed_form(name, estimator, sampler):
    scene, at, normal, radiance, irradiance, bias = case(name)
    r = probe(scene, at, normal, wo=normal, samples=SAMPLES, chunk=CHUNK, estimator=estimator,
              sampler=sampler, seed=1)
    assert r["estimator"]["strategy"] == estimator and r["samples"] == SAMPLES
    z = _threshold(sampler, N_GRID)
    _check(r["radiance"], r["radiance_stderr"], radiance, bias, z, f"{name} {estimator} {sampler} radiance")
    _check(r["irradiance"], r["irradiance_stderr"], irradiance, bias * np.pi / KD, z,
           f"{name} {estimator} {sampler} irradiance")


@pytest.mark.slow
@pytest.mark.parametrize("sampler", KINDS)
@pytest.mark.parametrize("estimator", STRATEGIES)
@pytest.mark.parametrize("name", CASES)
def test_estimators_converge_tightly(name, estimator, sampler):
    # 16 times the samples of the default grid: a 4x tighter test of any bias.
    scene, at, normal, radiance, irradiance, bias = case(name)
    r = probe(scene, at, normal, wo=normal, samples=16 * SAMPLES, chunk=16 * CHUNK, estimator=estimator,
              sampler=sampler, seed=2)
    z = _threshold(sampler, N_GRID)
    _check(r["radiance"], r["radiance_stderr"], radiance, bias, z, f"{name} {estimator} {sampler} radiance")


# --------------------------------------------------------------------------
# Exact cases


@pytest.mark.parametrize("sampler", KINDS)
def test_lambert_under_uniform_dome_is_exact(sampler):
    scene, at, normal, radiance, irradiance, _ = case("dome")
    r = probe(scene, at, normal, wo=normal, samples=SAMPLES, estimator="auto", sampler=sampler, seed=0)
    assert r["estimator"]["strategy"] == "closed-form"
    assert r["samples"] == 1
    np.testing.assert_allclose(r["radiance"], radiance, rtol=1e-15)
    np.testing.assert_allclose(r["irradiance"], irradiance, rtol=1e-15)
    # kd = 1 reflects the dome's radiance itself.
    white = parse_scene(_doc([{"type": "dome", "radiance": 2.5}], brdf={"brdf": "lambert", "kd": 1.0}),
                        base_dir=Path("."))
    assert probe(white, at, normal, wo=normal, estimator="auto")["radiance"] == [2.5, 2.5, 2.5]


@pytest.mark.parametrize("sampler", KINDS)
@pytest.mark.parametrize("estimator", ["cosine", "brdf"])
def test_cosine_sampling_of_lambert_under_dome_has_zero_variance(estimator, sampler):
    # f cos / pdf = (kd/π) L cos θ / (cos θ / π) = kd L for every sample.
    scene, at, normal, radiance, _, _ = case("dome")
    wo = np.array([0.3, -0.2, 0.9])
    r = probe(scene, at, normal, wo=wo, samples=4096, chunk=256, estimator=estimator, sampler=sampler, seed=3)
    np.testing.assert_allclose(r["radiance"], radiance, rtol=1e-14)
    # Zero up to the rounding of probe's one-pass variance (~sqrt(eps) relative).
    np.testing.assert_array_less(r["radiance_stderr"], 1e-7 * radiance)


# --------------------------------------------------------------------------
# MIS on a glossy anisotropic sphere under a sun


def ggx_sun_sky():
    """An anisotropic GGX (0.1, 0.4) unit sphere under the procedural sun sky, and 21 visible points on it."""
    doc = _doc([{"type": "envmap", "builtin": "sun-sky", "up": [0, 1, 0], "sun_direction": [1, 1.2, 0.8]}],
               [{"mesh": "sphere", "material": "m", "rotate": [-90, 0, 0]}],
               brdf={"brdf": "ggx", "alpha_x": 0.1, "alpha_y": 0.4, "F0": 0.9})
    scene = parse_scene(doc, base_dir=Path("."))
    g = np.linspace(-0.8, 0.8, 5)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    keep = x * x + y * y < 0.81
    x, y = x[keep], y[keep]
    p = np.stack([x, y, np.sqrt(1 - x * x - y * y)], -1)
    wo = np.array([0.0, 0.0, 4.0]) - p
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    # The sphere's axis is world y: tangents run along its lines of latitude.
    tangent = np.cross([0.0, 1.0, 0.0], p)
    return scene, p, wo, tangent


def test_mis_variance_on_anisotropic_ggx_under_sun_sky():
    scene, p, wo, tangent = ggx_sun_sky()
    res = measure(scene, p, p, wo=wo, tangent=tangent, strategies=("brdf", "light", "mis"),
                  samples=2048, replicates=4, seed=1)
    print("\nGGX (0.1, 0.4) sphere under the sun sky, 21 points, luminance:")
    for s in ("brdf", "light", "mis"):
        v = res[s]
        print(f"  {s:5s} mean {v['mean']:.4f} ± {v['stderr']:.4f}  variance/sample {v['variance']:10.4g}  "
              f"time/sample {v['seconds_per_sample'] * 1e6:6.3f} us  efficiency {v['efficiency']:10.4g}")
    best = min(res["brdf"]["variance"], res["light"]["variance"])
    assert res["mis"]["variance"] <= 1.05 * best
    # All three estimate the same radiance (3 pairs; family-wise 0.01).
    z = stats.norm.isf(sidak(ALPHA, 3) / 2)
    for a, b in (("brdf", "mis"), ("light", "mis"), ("brdf", "light")):
        diff = abs(res[a]["mean"] - res[b]["mean"])
        assert diff <= z * math.hypot(res[a]["stderr"], res[b]["stderr"]), (a, b, res[a], res[b])


@pytest.mark.slow
@pytest.mark.parametrize("sampler", KINDS)
def test_mis_efficiency_per_sampler(sampler):
    scene, p, wo, tangent = ggx_sun_sky()
    res = measure(scene, p, p, wo=wo, tangent=tangent, strategies=("brdf", "light", "mis"),
                  samples=4096, replicates=16, sampler=sampler, seed=4)
    print(f"\n{sampler}: " + ", ".join(f"{s} var {res[s]['variance']:.4g} eff {res[s]['efficiency']:.4g}"
                                      for s in ("brdf", "light", "mis")))
    assert res["mis"]["variance"] <= 1.05 * min(res["brdf"]["variance"], res["light"]["variance"])


# --------------------------------------------------------------------------
# Convergence rates


def _ggx_dome():
    """Isotropic GGX (0.5) under a uniform full dome, cosine sampling: a smooth 2D integrand."""
    scene = parse_scene(_doc([{"type": "dome", "radiance": 1.0}], brdf={"brdf": "ggx", "alpha_x": 0.5, "alpha_y": 0.5}),
                        base_dir=Path("."))
    wo = np.array([np.sin(0.6), 0.0, np.cos(0.6)])
    # Reference: ∫ f_r cos θ dω by a 400² Gauss-Legendre rule in (cos θ, φ).
    brdf = scene.materials[0].brdf
    x, w = np.polynomial.legendre.leggauss(400)
    c, wc, phi, wp = 0.5 * (x + 1), 0.5 * w, np.pi * (x + 1), np.pi * w
    C, P = np.meshgrid(c, phi, indexing="ij")
    S = np.sqrt(1 - C * C)
    wi = np.stack([S * np.cos(P), S * np.sin(P), C], -1)
    ref = float(np.sum(brdf.eval(np.broadcast_to(wo, wi.shape), wi) * C * np.outer(wc, wp)))
    return scene, wo, ref


def _rmse_slope(scene, wo, ref, sampler, estimator="cosine", replicates=48):
    ns = 2 ** np.arange(6, 13)
    rmse = []
    for n in ns:
        vals = [probe(scene, np.zeros(3), [0, 0, 1], wo=wo, samples=int(n), chunk=int(n), estimator=estimator,
                      sampler=sampler, seed=s)["radiance"][0] for s in range(replicates)]
        rmse.append(math.sqrt(np.mean((np.array(vals) - ref) ** 2)))
    return float(np.polyfit(np.log(ns), np.log(rmse), 1)[0]), rmse


def test_sobol_converges_faster_than_independent():
    # Owen-scrambled Sobol' on a smooth integrand: RMSE ~ N^-1.5 in theory,
    # plain Monte Carlo N^-0.5. The fitted log-log slopes over N = 64..4096
    # (48 replicates each) must differ by more than 0.5.
    scene, wo, ref = _ggx_dome()
    t0 = time.perf_counter()
    s_ind, r_ind = _rmse_slope(scene, wo, ref, "independent")
    s_sob, r_sob = _rmse_slope(scene, wo, ref, "sobol")
    print(f"\nRMSE slopes: independent {s_ind:.3f}, sobol {s_sob:.3f} ({time.perf_counter() - t0:.1f} s)")
    print("  independent RMSE", " ".join(f"{r:.2e}" for r in r_ind))
    print("  sobol RMSE      ", " ".join(f"{r:.2e}" for r in r_sob))
    assert -0.65 < s_ind < -0.35, "plain Monte Carlo must converge as N^-1/2"
    assert s_sob < s_ind - 0.5


def test_stratified_converges_faster_than_independent():
    # Jittered 2D strata on a smooth integrand: RMSE ~ N^-1 in theory.
    scene, wo, ref = _ggx_dome()
    s_ind, _ = _rmse_slope(scene, wo, ref, "independent", replicates=32)
    s_str, _ = _rmse_slope(scene, wo, ref, "stratified", replicates=32)
    print(f"\nRMSE slopes: independent {s_ind:.3f}, stratified {s_str:.3f}")
    assert s_str < s_ind - 0.25


# --------------------------------------------------------------------------
# Regressions of defects found in review (sampler dims, lone-object shadows, QMC replicates).


def test_probe_beside_a_lone_convex_box_is_shadowed():
    doc = _doc([{"type": "dome", "radiance": 1.0, "upper_only": True}],
               [{"mesh": "box", "extents": [WALL_T, 2 * WALL_Y, WALL_H], "material": "m",
                 "translate": [WALL_D + WALL_T / 2, 0.0, WALL_H / 2]}])
    scene = parse_scene(doc, base_dir=Path("."))
    r = probe(scene, np.zeros(3), [0, 0, 1], wo=[0, 0, 1], samples=4096, chunk=512, estimator="cosine",
              sampler="sobol", seed=0)
    expected = KD * (1 - wall_occlusion(WALL_H, WALL_D, WALL_Y) / np.pi)
    assert r["radiance"][0] == pytest.approx(expected, abs=2e-3)


def test_probe_stderr_of_a_single_chunk_is_not_zero():
    scene, at, normal, _, _, _ = case("tilted-sky")
    r = probe(scene, at, normal, wo=normal, samples=4096, estimator="uniform", sampler="stratified", seed=0)
    assert r["radiance_stderr"][0] > 0.0
