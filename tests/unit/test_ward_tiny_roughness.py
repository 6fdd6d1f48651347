"""Ward over its whole declared roughness range (0, 1]: α = 1e-153, 1e-200, 1e-300 (issue 17, item 8).

On main α <= 1e-153 gave f = 0, pdf = 0, invalid samples and albedo 0
(log(4π α²) = −inf, α² and x² underflowing, every lobe value above
exp(700)). Checked here against independent values:

* eval and pdf against mpmath (:func:`radiometry.hardcases.reference_eval`)
  on pairs near the pole, where float64 resolves the lobe's shoulder
  (values 1e-300 .. 1e300), within 16 error floors; where the reference
  exceeds exp(700) both are 0 (the documented numerical delta);
* sample: every specular sample is a delta sample whose direction and
  weight match an mpmath evaluation at the sampled half vector, and tend to
  the α -> 0 limits ks cos θo ("ward") and ks ("duer", "gm");
* albedo: checks.albedo by BRDF sampling, ρ and R, against kd + ks × that
  limit (exact for kd = 0; within 5 standard errors for a mixture, seed 0,
  two-sided level 6e-7 per case).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radiometry import checks, hardcases
from radiometry.brdfs import MODELS
from radiometry.frames import spherical_direction

mpmath = pytest.importorskip("mpmath")

ALPHAS = (1e-153, 1e-200, 1e-300)
VARIANTS = ("ward", "duer", "gm")
LOG_DELTA = 700.0  # ward._LOG_MAX: above exp(700) the lobe is a numerical delta
EPS = 2.0 ** -53


def _limit(variant, wo_z):
    """The specular albedo of Ward as α -> 0: ks (wo·h) cos³ θh cos θi / N at h = n, wi = reflect(wo)."""
    return wo_z if variant == "ward" else 1.0


def _shoulder_pairs(alpha):
    """Pairs near the pole at half-angle offsets of 0 .. 45 α, in both orders, and a few ordinary ones."""
    wo, wi = [], []
    for k in (0.0, 0.5, 1.0, 2.0, 5.0, 12.0, 16.0, 20.0, 25.0, 30.0, 38.0, 45.0):
        for phi in (0.0, 1.0, 2.5):
            s = 2.0 * alpha * k  # wi's slope: h is tilted by ~s/2 from the normal
            for o, i in (((0.0, 0.0, 1.0), (s * math.cos(phi), s * math.sin(phi), 1.0)),
                         ((3.0 * alpha, 0.0, 1.0), (s * math.cos(phi) - 3.0 * alpha, s * math.sin(phi), 1.0))):
                wo += [o, i]
                wi += [i, o]
    for to, ti, dphi in ((45.0, 45.0, 180.0), (30.0, 60.0, 170.0), (80.0, 10.0, 0.0)):
        wo.append(spherical_direction(math.radians(to), 0.3))
        wi.append(spherical_direction(math.radians(ti), 0.3 + math.radians(dphi)))
    return np.array(wo, dtype=np.float64), np.array(wi, dtype=np.float64)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("part", ["eval", "pdf"])
def test_eval_and_pdf_against_mpmath(alpha, variant, part):
    brdf = MODELS["ward"](kd=0.0, ks=1.0, alpha_x=alpha, alpha_y=alpha, variant=variant)
    wo, wi = _shoulder_pairs(alpha)
    got = np.asarray(getattr(brdf, part)(wo, wi), dtype=np.float64)
    with mpmath.workdps(60):
        ref = hardcases.reference_eval(brdf, wo, wi, dps=60, part=part)
        cond = hardcases.reference_conditioning(brdf, wo, wi, dps=60, part=part)
        log_ref = np.array([float(mpmath.log(mpmath.mpf(x))) if x > 0 else -np.inf for x in ref])
    resolved = log_ref < LOG_DELTA - 1.0
    delta = log_ref > LOG_DELTA + 1.0
    # The shoulder carries representable, non-zero values at every α here.
    assert np.count_nonzero(resolved & (ref > 1e-300)) >= 12
    rel = hardcases.relative_error(got[resolved], ref[resolved])
    floor = hardcases.error_floor(ref[resolved], cond[resolved])
    assert np.all(rel <= 16.0 * floor), (rel / floor).max()
    assert np.all(got[delta] == 0.0)
    assert np.all(np.isfinite(got))


def _mp_sample(brdf, wo, u):
    """wi and weight of Ward's specular sample for u, at the exact half vector (mpmath, 50 digits)."""
    mp = mpmath.mp
    with mpmath.workdps(50):
        t = mp.sqrt(-mp.log(1 - mp.mpf(float(u[2]))))
        psi = 2 * mp.pi * mp.mpf(float(u[1]))
        h = [t * mp.mpf(brdf.alpha_x) * mp.cos(psi), t * mp.mpf(brdf.alpha_y) * mp.sin(psi), mp.mpf(1)]
        n = mp.sqrt(sum(c * c for c in h))
        h = [c / n for c in h]
        o = [mp.mpf(float(c)) for c in wo]
        oh = sum(a * b for a, b in zip(o, h))
        i = [2 * oh * hc - oc for hc, oc in zip(h, o)]
        norm = {"ward": mp.sqrt(o[2] * i[2]), "duer": o[2] * i[2], "gm": oh * oh * h[2] ** 4}[brdf.variant]
        weight = mp.mpf(brdf.ks) * oh * h[2] ** 3 / norm * i[2] / mp.mpf(brdf._p_specular)
        return np.array([float(c) for c in i]), float(weight)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_specular_samples_are_delta_samples_with_the_lobe_weight(alpha, variant):
    brdf = MODELS["ward"](kd=0.0, ks=0.9, alpha_x=alpha, alpha_y=alpha, variant=variant)
    rng = np.random.default_rng(0)
    thetas = np.radians([0.0, 20.0, 45.0, 70.0, 85.0])
    wo = np.array([spherical_direction(t, 0.4) for t in thetas])
    u = rng.random((len(wo), 3))
    s = brdf.sample(wo, u)
    assert np.all(s.delta) and np.all(s.pdf == 1.0)  # p = 1 without a diffuse lobe
    for k in range(len(wo)):
        wi, weight = _mp_sample(brdf, wo[k], u[k])
        np.testing.assert_allclose(s.wi[k], wi, rtol=0, atol=4 * EPS)
        assert abs(s.weight[k] - weight) <= 8 * EPS * weight
        assert abs(s.weight[k] - 0.9 * _limit(variant, wo[k][2])) <= 8 * EPS
        assert s.value[k] * s.wi[k][2] / s.pdf[k] == pytest.approx(s.weight[k], rel=4 * EPS)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("incident", [False, True])
def test_albedo_by_brdf_sampling(alpha, variant, incident):
    thetas = np.radians([0.0, 28.0, 60.0, 85.0])
    wo = np.array([spherical_direction(t, 1.1) for t in thetas])
    exact = MODELS["ward"](kd=0.0, ks=1.0, alpha_x=alpha, alpha_y=alpha, variant=variant)
    a = checks.albedo(exact, wo, samples=256, estimator="brdf", seed=0, incident=incident)
    truth = np.array([_limit(variant, z) for z in wo[:, 2]])
    np.testing.assert_allclose(a.albedo, truth, rtol=16 * EPS)
    mixed = MODELS["ward"](kd=0.3, ks=0.6, alpha_x=alpha, alpha_y=alpha, variant=variant)
    b = checks.albedo(mixed, wo, samples=4096, estimator="brdf", seed=0, incident=incident)
    expected = 0.3 + 0.6 * truth
    # At normal incidence every weight is 0.9 (kd / (1 − p) = ks / p): no variance, only rounding.
    err = np.abs(np.asarray(b.albedo) - expected)
    assert np.all(err <= 5.0 * np.asarray(b.stderr) + 16 * EPS * expected), (b.albedo, b.stderr)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_hard_case_grid_is_clean(alpha, variant):
    for kd, ks, ay in ((0.0, 1.0, alpha), (0.4, 0.4, alpha), (0.0, 1.0, 0.3)):
        brdf = MODELS["ward"](kd=kd, ks=ks, alpha_x=alpha, alpha_y=ay, variant=variant)
        counts = hardcases.run_grid(brdf, albedo_samples=16)
        assert counts.total == 0, counts.first


@pytest.mark.parametrize("alpha", ALPHAS)
def test_one_tiny_axis_matches_the_resolved_limit(alpha):
    """αx -> 0 with αy = 0.3: the albedo is continuous with αx = 1e-6 (sampled as a resolved lobe)."""
    wo = np.array([spherical_direction(t, p) for t in np.radians([0.0, 45.0, 70.0]) for p in (0.0, 0.7, 1.57)])
    tiny = MODELS["ward"](kd=0.0, ks=1.0, alpha_x=alpha, alpha_y=0.3, variant="gm")
    resolved = tiny.replace(alpha_x=1e-6)
    a = checks.albedo(tiny, wo, samples=4096, estimator="brdf", seed=0)
    b = checks.albedo(resolved, wo, samples=4096, estimator="brdf", seed=0)
    # The same points drive both samplers: the estimates differ by the O(1e-6) change of the lobe only.
    np.testing.assert_allclose(a.albedo, b.albedo, rtol=1e-4)
    assert np.all(np.asarray(a.albedo) > 0.8)


def test_sampler_chi2_does_not_pass_on_delta_samples():
    brdf = MODELS["ward"](kd=0.0, ks=1.0, alpha_x=1e-300, alpha_y=1e-300)
    res = checks.sampler_chi2(brdf, spherical_direction(math.radians(45.0), 0.0), n=2000)
    assert res.passed is None and "delta samples" in res.reason, res


def test_sampler_chi2_does_not_pass_without_samples(monkeypatch):
    brdf = MODELS["lambert"]()
    real = type(brdf).sample

    def invalid(self, wo, u):
        s = real(self, wo, u)
        return type(s)(wi=s.wi, value=0 * s.value, pdf=0 * s.pdf, weight=0 * s.weight, delta=s.delta)

    monkeypatch.setattr(type(brdf), "sample", invalid)
    res = checks.sampler_chi2(brdf, np.array([0.0, 0.0, 1.0]), n=2000)
    assert res.passed is None and "no valid sample" in res.reason, res
