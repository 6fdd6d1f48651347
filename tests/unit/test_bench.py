"""The speed-against-error benchmark (experiments/bench.py): the lab side on a tiny scene, JSON shape.

The Mitsuba parts run only when mitsuba (the optional extra ``compare``) is importable.
"""

import json
import math

import numpy as np
import pytest

from experiments import bench

TINY_SCENE = """
[camera]
position = [0, 0.5, 4]
look_at = [0, 0, 0]
width = 16
height = 12
fov = 40

[materials.floor]
brdf = "lambert"
kd = 0.5

[materials.metal]
brdf = "ggx"
alpha_x = 0.3
alpha_y = 0.3
F0 = 0.9

[[objects]]
mesh = "plane"
scale = 3
rotate = [-90, 0, 0]
translate = [0, -1, 0]
material = "floor"

[[objects]]
mesh = "sphere"
subdivisions = 2
material = "metal"

[[lights]]
type = "dome"
radiance = 1.0

[render]
sampler = "stratified"
"""

TINY = bench.Preset("tiny", width=16, rate_spp=2, rate_repeats=1, screen_width=16, screen_spp=(2, 4),
                    ref_seconds=0.5, ref_batches=2, ref_max_spp=16, check_seconds=0.5, curve_seconds=0.5,
                    curve_max_spp=8, envmap_upsample=2, memory_width=16, memory_spp=(2, 4), profile_spp=1,
                    estimators=("mis", "auto"), samplers=("independent", "sobol"))


@pytest.fixture
def tiny_scene(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SCENE)
    return path


def test_lab_side_json_structure(tiny_scene, tmp_path):
    out = tmp_path / "out"
    result = bench.run(quick=True, out=out, log=None, scenes=[tiny_scene], mitsuba=False, ray_layer=False,
                       memory_check=False, profiling=True, cold=False, preset=TINY)
    # Written, and valid strict JSON.
    loaded = json.loads((out / "results.json").read_text())
    assert set(loaded) >= {"summary", "preset", "machine", "mitsuba", "scenes", "profile", "targets", "seconds"}
    assert loaded["mitsuba"]["available"] is False
    s = loaded["scenes"]["tiny"]
    assert s["resolution"] == [16, 12]
    assert s["hemispherical"] is True
    assert 0 < s["interior_pixels"] <= 16 * 12
    assert any("separable" in n for n in s["modifications"])  # GGX F0 0.9 -> 1, separable
    lab = s["same_estimator"]["lab"]
    assert lab["estimator"] == "mis" and lab["sampler"] == "independent"
    assert lab["samples_per_second"] > 0 and lab["samples_per_cpu_second"] > 0
    assert len(lab["seconds"]) == TINY.rate_repeats
    assert {c["estimator"] for c in s["screening"]["candidates"]} == {"mis", "auto"}
    ref = s["reference"]
    assert ref["batches"] == 2 and ref["spp_per_batch"] >= 1 and ref["noise_rmse"] >= 0
    for label in ("lab_auto", "lab_best", "lab_mis_independent"):
        c = s["time_to_error"][label]
        assert c["points"][0]["spp"] == 1
        spps = [p["spp"] for p in c["points"]]
        assert spps == [2**k for k in range(len(spps))]
        assert all(p["rmse"] >= p["rmse_corrected"] >= 0 for p in c["points"])
        assert set(c["time_to_error"]) == {"0.01", "0.003"} and c["cap_seconds"] == TINY.curve_seconds
        for tte in c["time_to_error"].values():
            assert tte["how"] in ("interpolated", "first point", "extrapolated", "plateau", "not reached")
    assert not any(k.startswith("mitsuba") for k in s["time_to_error"])
    # Without Mitsuba the lab's image is the reference, and the verdict says it was not checked.
    assert s["verdict"].startswith("unchecked") and s["reference"]["kind"] == "lab"
    summ = loaded["summary"]["tiny"]
    assert summ == s["summary"] and set(summ["lab_auto"]) == {"0.01", "0.003"}
    assert summ["solved_exactly"] == {} and summ["mitsuba_best"] == {}
    prof = loaded["profile"]["tiny"]
    assert prof["samples"] == 16 * 12 * TINY.profile_spp
    assert prof["seconds_profiled"] > 0
    assert "ray casting: Embree and its float64 glue (rays.py)" in prof["by_module_seconds"]
    total = prof["seconds_profiled"]
    assert abs(sum(prof["by_module_seconds"].values()) - total) < 0.05 * total + 1e-3
    assert isinstance(loaded["targets"], list)
    assert "Same estimator" in bench.format_summary(result)


def test_interior_mask_excludes_silhouettes(tiny_scene):
    scene, _ = bench.prepare(tiny_scene, 16)
    mask = bench.interior_mask(scene, grid=4)
    # The top rows see the dome only; the floor fills the bottom rows.
    assert not mask[0].any()
    assert mask[-1].all()


def test_time_to_error_interpolation_and_extrapolation():
    pts = [{"spp": s, "seconds": 0.1 * s, "rmse_corrected": 0.1 / math.sqrt(s)} for s in (1, 2, 4, 8, 16)]
    # 0.1 / sqrt(s) = 0.05 at s = 4 exactly
    t = bench.time_to_error(pts, 0.05)
    assert t["how"] == "interpolated" and t["spp"] == pytest.approx(4.0) and t["seconds"] == pytest.approx(0.4)
    t = bench.time_to_error(pts, 0.2)
    assert t["how"] == "first point" and t["seconds"] == pytest.approx(0.1)
    t = bench.time_to_error(pts, 0.02)  # needs spp 25, within 2x of the last (16): extrapolated
    assert t["how"] == "extrapolated" and t["spp"] == pytest.approx(25.0, rel=1e-6)
    assert t["seconds"] == pytest.approx(2.5, rel=1e-6) and t["slope"] == pytest.approx(-0.5)
    t = bench.time_to_error(pts, 1e-3)  # needs spp 1e4: not reached, no time
    assert t["how"] == "not reached" and t["seconds"] is None
    flat = [dict(p, rmse_corrected=0.02) for p in pts]
    assert bench.time_to_error(flat, 1e-3)["how"] == "plateau"
    # A reference that resolves errors only down to 0.04: spp 16 (0.025) counts as 0.04, so 0.05 is met
    # between spp 2 and 4 as before, while 0.01 is below what the reference resolves.
    t = bench.time_to_error(pts, 0.05, floor=0.04)
    assert t["how"] == "interpolated" and t["spp"] == pytest.approx(4.0)
    t = bench.time_to_error(pts, 0.01, floor=0.04)
    assert t["how"] == "not reached" and t["below_reference_resolution"]


def test_agreement_statistics():
    rng = np.random.default_rng(0)
    ref = np.ones((40, 40, 3))
    mask = np.ones((40, 40), dtype=bool)
    var = np.full_like(ref, 1e-4)
    same = ref + rng.normal(0.0, 1e-2 * math.sqrt(2), ref.shape)
    a = bench.agreement(ref, var, same, var, mask, k=1000)
    assert a["agree"] and a["bias_floor"] < 2e-3
    biased = same + 0.05
    b = bench.agreement(ref, var, biased, var, mask, k=1000)
    assert not b["agree"] and b["bias_floor"] == pytest.approx(0.05, rel=0.1)


def test_memory_child_reports(tiny_scene):
    r = bench._memory_child(str(tiny_scene), 16, 2)
    assert r["spp"] == 2 and r["peak_rss_mb"] > 0 and r["tracemalloc_peak_mb"] > 0


def test_mitsuba_export_matches_lab(tiny_scene, tmp_path):
    """Same scene in both renderers: camera orientation, envmap directions, converged images agree."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    scene, _ = bench.prepare(tiny_scene, 16)
    export = bench.MitsubaExport(scene, tmp_path / "mi", envmap_upsample=2)
    spec = export.scene_dict(mi)
    assert spec["object1"]["bsdf"]["bsdf"]["type"] == "roughconductor"
    assert spec["object1"]["bsdf"]["bsdf"]["material"] == "none"
    assert spec["light0"]["type"] == "constant"
    assert bench.camera_probe(scene, export)["ok"]
    assert bench.envmap_probe(upsample=2)["ok"]
    mask = bench.interior_mask(scene)
    r = bench.MitsubaRenderer(export, "scalar_rgb")
    m, vm, _ = bench.batches(r.render, 4, 64, 1)
    lab, vl, _ = bench.batches(lambda spp, seed: bench.lab_render(scene, spp, "mis", "independent", seed), 4, 64, 1)
    a = bench.agreement(lab, vl, m, vm, mask, 4)
    assert abs(a["z_of_mean_difference"]) < 4.0, a
