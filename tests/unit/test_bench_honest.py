"""The benchmark's own logic (issue 19), on synthetic curves and images: no timing, no renders.

* time to error is measured on the spp ladder; a target not reached gets a
  time only within 2x of the last measured spp, else "not reached";
* Mitsuba's best configuration per target, by time or else by efficiency;
* the agreement gate: mean ratio, z of the mean and per-pixel excess over the
  combined noise (a mirrored or transposed image keeps the mean, not the pixels);
* the neutral reference is the inverse-variance weighted mean.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments import bench


def _ladder(err_of_spp, spp_max, sec_per_spp=1e-3, noise=None):
    """A doubling ladder with time proportional to spp and ``err_of_spp(spp)`` (times a noise factor)."""
    pts, s, k = [], 1, 0
    while s <= spp_max:
        e = err_of_spp(s) * (1.0 if noise is None else noise[k])
        pts.append({"spp": s, "seconds": sec_per_spp * s, "rmse_corrected": e})
        s, k = 2 * s, k + 1
    return pts


def test_monotone_curve_interpolates_on_log_log_axes():
    pts = _ladder(lambda s: 0.1 / math.sqrt(s), 64)
    # 0.1 / sqrt(s) = 3e-2 at s = 11.11: on a power law log-log interpolation is exact.
    t = bench.time_to_error(pts, 3e-2, cap=1.0)
    assert t["how"] == "interpolated"
    assert t["spp"] == pytest.approx((0.1 / 3e-2) ** 2, rel=1e-9)
    assert t["seconds"] == pytest.approx(1e-3 * (0.1 / 3e-2) ** 2, rel=1e-9)


def test_target_beyond_twice_the_last_spp_is_not_reached():
    pts = _ladder(lambda s: 0.1 / math.sqrt(s), 64)  # last: spp 64, error 0.0125
    # 1e-2 needs spp 100 (1.56x the last): extrapolated along the slope -1/2.
    t = bench.time_to_error(pts, 1e-2, cap=5.0)
    assert t["how"] == "extrapolated" and t["spp"] == pytest.approx(100.0, rel=1e-6)
    assert t["seconds"] == pytest.approx(0.1, rel=1e-6) and t["slope"] == pytest.approx(-0.5)
    # 3e-3 needs spp 1111 (17x): no time, only the cap and where the ladder stopped.
    t = bench.time_to_error(pts, 3e-3, cap=5.0)
    assert t["how"] == "not reached" and t["seconds"] is None and t["spp"] is None
    assert t["within_seconds"] == 5.0 and t["last_spp"] == 64 and t["last_rmse"] == pytest.approx(0.0125)
    assert bench.describe_time(t) == "not reached within 5 s"
    # Without a cap, the time the ladder spent is what "within" means.
    assert bench.time_to_error(pts, 3e-3)["within_seconds"] == pytest.approx(1e-3 * 127)


def test_noisy_curve_uses_the_first_measured_crossing():
    rng = np.random.default_rng(19)  # seed 19; the factors are bounded, no significance level needed
    noise = np.exp(rng.uniform(-0.15, 0.15, size=16))
    pts = _ladder(lambda s: 0.05 / math.sqrt(s), 1 << 12, noise=noise)
    e = np.array([p["rmse_corrected"] for p in pts])
    target = 3e-3
    i = int(np.flatnonzero(e <= target)[0])
    t = bench.time_to_error(pts, target)
    assert t["how"] == "interpolated"
    assert pts[i - 1]["spp"] <= t["spp"] <= pts[i]["spp"]
    f = math.log(target / e[i - 1]) / math.log(e[i] / e[i - 1])
    assert t["seconds"] == pytest.approx(pts[i - 1]["seconds"] * 2.0**f, rel=1e-9)


def test_flattening_slope_is_not_extrapolated_over_a_decade():
    # Issue 19's envmap scene: slope -0.82 from 64 to 1024 spp, then -0.57; the ladder stopped at 1024.
    e1024 = 0.1 * (1024 / 64) ** -0.82

    def err(s):
        return 0.1 * (s / 64) ** -0.82 if s <= 1024 else e1024 * (s / 1024) ** -0.57

    pts = [p for p in _ladder(err, 1024) if p["spp"] >= 64]
    true_spp = 1024 * (3e-3 / e1024) ** (-1 / 0.57)  # where the flattened curve really reaches 3e-3
    fitted_spp = 1024 * (3e-3 / e1024) ** (-1 / 0.82)
    assert true_spp > 2 * 1024 and fitted_spp < true_spp / 1.5  # the old extrapolation understated it
    t = bench.time_to_error(pts, 3e-3, cap=2.0)
    assert t["how"] == "not reached" and t["seconds"] is None
    assert t["slope"] == pytest.approx(-0.82, abs=1e-9)
    # Measured further (to 16384 spp), the same target is interpolated on the flattened part.
    longer = [p for p in _ladder(err, 1 << 14) if p["spp"] >= 64]
    t = bench.time_to_error(longer, 3e-3)
    assert t["how"] == "interpolated" and t["spp"] == pytest.approx(true_spp, rel=1e-9)


def test_plateau_first_point_and_reference_floor():
    flat = _ladder(lambda s: 0.02, 64)
    assert bench.time_to_error(flat, 1e-3)["how"] == "plateau"
    assert bench.time_to_error(flat, 0.05)["how"] == "first point"
    pts = _ladder(lambda s: 0.1 / math.sqrt(s), 16)
    # Below the reference's resolution a target is never "met": 0.03 < floor 0.04.
    t = bench.time_to_error(pts, 0.03, floor=0.04, cap=1.0)
    assert t["how"] == "not reached" and t["below_reference_resolution"]


def _curve(times, last_rmse, last_seconds):
    pts = [{"spp": 1, "seconds": last_seconds / 2, "rmse_corrected": 2 * last_rmse},
           {"spp": 2, "seconds": last_seconds, "rmse_corrected": last_rmse}]
    tte = {tg: {"seconds": t, "how": "interpolated" if t is not None else "not reached"}
           for tg, t in zip(("0.01", "0.003"), times)}
    return {"points": pts, "time_to_error": tte}


def test_best_of_by_time_then_by_efficiency():
    assert tuple(f"{t:g}" for t in bench.TARGETS) == ("0.01", "0.003")
    curves = {"a": _curve((0.5, None), 4e-3, 2.0),   # efficiency 1 / (16e-6 * 2) = 31250
              "b": _curve((0.3, None), 5e-3, 1.0),   # 1 / (25e-6 * 1) = 40000
              "c": _curve((None, None), 8e-3, 0.5)}  # 1 / (64e-6 * 0.5) = 31250
    best = bench.best_of(curves)
    assert best["0.01"] == {"label": "b", "seconds": 0.3, "how": "interpolated", "by": "time"}
    assert best["0.003"]["label"] == "b" and best["0.003"]["by"] == "efficiency"
    assert best["0.003"]["seconds"] is None and best["0.003"]["efficiency"] == pytest.approx(4e4)


# -- the agreement gate ------------------------------------------------------

N, K, SIGMA = 48, 8, 2e-3  # image side, batches, per-pixel noise of each image's mean


def _pair(truth_a, truth_b, seed=0):
    """Two noisy renders of ``truth_a`` and ``truth_b`` with known per-pixel variance (seeded)."""
    rng = np.random.default_rng(seed)
    var = np.full(truth_a.shape, SIGMA**2)
    a = truth_a + rng.normal(0.0, SIGMA, truth_a.shape)
    b = truth_b + rng.normal(0.0, SIGMA, truth_b.shape)
    return a, var, b, var


def _scene_image():
    """A lit surface whose brightness varies across x more than across y (like an envmap with a sun)."""
    y, x = np.mgrid[0:N, 0:N] / (N - 1.0)
    lum = 0.3 + 0.2 * x + 0.05 * y + 0.1 * np.exp(-((x - 0.8) ** 2 + (y - 0.3) ** 2) / 0.02)
    return np.repeat(lum[..., None], 3, axis=2)


MASK = np.ones((N, N), dtype=bool)


def test_agree_on_the_same_scene():
    # Significance: the mean test at |z| >= 3 (0.27 % two-sided) and the excess test at z >= 3; seed 0.
    a, va, b, vb = _pair(_scene_image(), _scene_image())
    r = bench.agreement(a, va, b, vb, MASK, K)
    assert r["agree"] and r["failures"] == []
    assert r["mean_ratio"] == pytest.approx(1.0, abs=1e-3) and abs(r["z_of_mean_difference"]) < 3


def test_biased_mean_disagrees():
    img = _scene_image()
    a, va, b, vb = _pair(img, img * 1.02)
    r = bench.agreement(a, va, b, vb, MASK, K)
    assert not r["agree"] and any(f.startswith("mean differs") for f in r["failures"])
    assert r["mean_ratio"] == pytest.approx(1.02, abs=2e-3)


@pytest.mark.parametrize("transform", [lambda im: im[:, ::-1], lambda im: im.transpose(1, 0, 2)],
                         ids=["mirrored", "swapped axes"])
def test_same_mean_other_pixels_disagrees(transform):
    img = _scene_image()
    other = transform(img)
    assert other.mean() == pytest.approx(img.mean(), rel=1e-12)  # the mean cannot tell them apart
    a, va, b, vb = _pair(img, other)
    r = bench.agreement(a, va, b, vb, MASK, K)
    assert abs(r["z_of_mean_difference"]) < 3 and r["mean_ratio"] == pytest.approx(1.0, abs=1e-3)
    assert not r["agree"] and any(f.startswith("pixels differ") for f in r["failures"])
    assert r["rms_difference"] > 10 * r["rms_noise"]


def test_a_significant_difference_below_the_tolerance_passes():
    # Far less noise than the difference, but the difference (3e-4) is below what matters at the targets.
    img = _scene_image()
    var = np.full(img.shape, 1e-10)
    r = bench.agreement(img, var, img + 3e-4, var, MASK, K)
    assert abs(r["z_of_mean_difference"]) > 100 and r["excess_z"] > 3
    assert 3e-4 < bench.AGREEMENT_TOLERANCE and r["agree"]


def test_neutral_reference_weights_by_inverse_variance():
    a, b = np.full((2, 2, 3), 1.0), np.full((2, 2, 3), 2.0)
    va, vb = np.full_like(a, 1.0), np.full_like(a, 3.0)
    vb[0, 0] = 0.0  # an exact pixel (closed form) is the reference there
    m, v = bench.neutral_reference(a, va, b, vb)
    assert m[1, 1, 0] == pytest.approx(1.25) and v[1, 1, 0] == pytest.approx(0.75)
    assert m[0, 0, 0] == 2.0 and v[0, 0, 0] == 0.0


def test_unknown_mitsuba_sampler_is_an_error():
    class _Export:
        camera = None
        spec = {}

    with pytest.raises(ValueError, match="expected one of independent, stratified"):
        bench.MitsubaExport.scene_dict(_Export(), None, sampler="sobol")


PLANE_SCENE = """
[camera]
position = [0, 0, 3]
look_at = [0, 0, 0]
width = 8
height = 8
fov = 30

[materials.floor]
brdf = "lambert"
kd = 0.5

[[objects]]
mesh = "plane"
scale = 4
material = "floor"

[[lights]]
type = "dome"
radiance = 1.0
"""


@pytest.mark.parametrize("sampler, requested, used", [("independent", 8, 8), ("stratified", 8, 9),
                                                      ("orthogonal", 16, 25), ("ldsampler", 8, 16)])
def test_mitsuba_reports_the_spp_its_sampler_used(tmp_path, sampler, requested, used):
    """Mitsuba rounds the count to what the sampler supports (a square; a prime squared; a power-of-two square)."""
    mi = pytest.importorskip("mitsuba")
    path = tmp_path / "plane.toml"
    path.write_text(PLANE_SCENE)
    scene, _ = bench.prepare(path, 8)
    export = bench.MitsubaExport(scene, tmp_path / "mi")
    r = bench.MitsubaRenderer(export, "scalar_rgb", sampler)
    assert export.scene_dict(mi, sampler=sampler)["sensor"]["sampler"]["type"] == sampler
    img, _, _ = r.render(requested, 1)
    assert r.spp_used == used and img.shape == (8, 8, 3) and np.all(np.isfinite(img))


def _res(closed):
    tte = {"lab_auto": _curve((0.2, 0.6), 2e-3, 0.5), "lab_mis_independent": _curve((0.4, None), 4e-3, 1.0),
           "mitsuba_llvm_ad_rgb_independent": _curve((0.5, None), 5e-3, 1.0),
           "mitsuba_llvm_ad_rgb_multijitter": _curve((0.1, 0.3), 2e-3, 1.0)}
    for c in tte.values():
        c["time_to_error"] = {tg: dict(tt, within_seconds=1.0) for tg, tt in c["time_to_error"].items()}
    mb = bench.best_of({k: c for k, c in tte.items() if k.startswith("mitsuba")})
    ratios = {f"lab_auto/mitsuba_best@{tg}": tte["lab_auto"]["time_to_error"][tg]["seconds"] / mb[tg]["seconds"]
              for tg in ("0.01", "0.003")}
    return {"verdict": "agree", "time_to_error": tte, "mitsuba_best": mb, "time_to_error_ratios": ratios,
            "closed_forms": {"exact": {"white": "closed-form"} if closed else {}, "monte_carlo": {}},
            "same_estimator": {"lab_over_mitsuba_llvm_ad_rgb": 0.5}}


def test_summary_keeps_closed_forms_out_of_the_headline():
    s = bench.scene_summary(_res(closed=False))
    assert s["headline_ratio"] == {"0.01": pytest.approx(2.0), "0.003": pytest.approx(2.0)}
    assert "closed_form_ratio" not in s
    assert s["mitsuba_best"]["0.003"] == {"config": "mitsuba_llvm_ad_rgb_multijitter", "by": "time",
                                          "time": "0.3 s"}
    assert s["lab_same_estimator"] == {"0.01": "0.4 s", "0.003": "not reached within 1 s"}
    # 1 / (MSE t): lab auto 1 / (4e-6 * 0.5) against multijitter's 1 / (4e-6 * 1); MIS 1 / 16e-6 vs 1 / 25e-6.
    assert s["efficiency_ratio"] == {"lab_auto/mitsuba_llvm_ad_rgb_multijitter": pytest.approx(2.0),
                                     "lab_mis_independent/mitsuba_llvm_ad_rgb_independent": pytest.approx(25 / 16)}
    closed = bench.scene_summary(_res(closed=True))
    assert "headline_ratio" not in closed and closed["closed_form_ratio"]["0.01"] == pytest.approx(2.0)
    assert closed["solved_exactly"] == {"white": "closed-form"}


def test_mitsuba_warnings_go_to_stderr_not_stdout(tmp_path, capfd):
    """``bench --json`` prints JSON on stdout: Mitsuba's rounding warning must not land there."""
    pytest.importorskip("mitsuba")
    path = tmp_path / "plane.toml"
    path.write_text(PLANE_SCENE)
    scene, _ = bench.prepare(path, 8)
    r = bench.MitsubaRenderer(bench.MitsubaExport(scene, tmp_path / "mi"), "scalar_rgb", "stratified")
    capfd.readouterr()
    r.render(8, 1)
    out, err = capfd.readouterr()
    assert out == "" and "rounding to 9" in err
