"""The speed-vs-error experiment on a tiny config: record shape, no NaN, bit-identical results.json.

``PRESETS["tiny"]`` (16 px wide, spp 1..4, three scenes, no Mitsuba) stands
in for the quick preset. Two runs with the same seed must write the same
``results.json`` (it holds only seed-determined numbers; the measured
times and everything derived from them go to ``timings.json``).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments import MODULES, bench, load, names
from experiments import runner
from experiments import speed_vs_error as sve
from experiments.runner import run_experiment
from radiometry.render import render
from records import RECORD_KEYS, record_only, reject_constant


def _run_tiny(monkeypatch, out, seed=5, draw=True, **overrides):
    with monkeypatch.context() as m:
        m.setitem(sve.PRESETS, "quick", dict(sve.PRESETS["tiny"], **overrides))
        if not draw:
            m.setattr(runner.Context, "figure", record_only)
        run_experiment("speed-vs-error", quick=True, seed=seed, out=out, log=lambda *a: None)
    return out / "speed-vs-error"


def test_registered_after_convergence():
    assert MODULES[MODULES.index("convergence") + 1] == "speed_vs_error"
    assert "speed-vs-error" in names()
    mod = load("speed_vs_error")
    assert mod.NAME == "speed-vs-error" and mod.DESCRIPTION
    assert {"quick", "full", "tiny"} <= set(mod.PRESETS)
    q = mod.PRESETS["quick"]
    assert 48 <= q["width"] <= 64 and q["spp_max"] == 32 and tuple(q["scenes"]) == bench.SCENES


def test_tiny_run_is_complete_and_deterministic(monkeypatch, tmp_path):
    first = _run_tiny(monkeypatch, tmp_path / "a")
    second = _run_tiny(monkeypatch, tmp_path / "b", draw=False)
    raw = (first / "results.json").read_bytes()
    assert raw == (second / "results.json").read_bytes(), "same seed must give a bit-identical results.json"
    record = json.loads(raw, parse_constant=reject_constant)
    assert RECORD_KEYS <= set(record)
    assert record["name"] == "speed-vs-error" and record["preset"] == "quick" and record["seed"] == 5
    assert "timings.json" in record["summary"] and record["headline"]
    assert {f["file"] for f in record["figures"]} == {"speed_vs_error.png", "speed_vs_error_efficiency.png"}
    for f in record["figures"]:
        assert (first / f["file"]).stat().st_size > 0 and f["caption"]
    res = record["results"]
    assert "seconds" not in json.dumps(res), "wall times belong in timings.json"
    assert set(res) >= {"config", "units", "mitsuba", "scenes"}
    assert set(res["scenes"]) == set(sve.PRESETS["tiny"]["scenes"])
    spps = [1, 2, 4]
    for name, s in res["scenes"].items():
        assert set(s) >= {"resolution", "interior_pixels", "auto_plans", "reference", "skipped", "curves", "mitsuba"}
        assert s["interior_pixels"] > 0 and s["curves"]
        w, h = s["resolution"]
        for key, c in s["curves"].items():
            assert key == f"{c['estimator']} × {c['sampler']}"
            assert c["spp"] == spps and c["samples"] == [w * h * n for n in spps]
            assert all(math.isfinite(x) and x >= 0 for x in c["rmse"] + c["rmse_corrected"])
            if c["estimator"] == "auto":
                assert set(c["plans"]) == set(s["auto_plans"])
    # What auto chose, and the combinations that would repeat an image.
    lam, env, pt = (res["scenes"][n] for n in ("lambert_dome", "envmap_sun", "ggx_point_occluder"))
    assert lam["auto_plans"]["white"]["strategy"] == "closed-form"
    assert all(c["rmse_corrected"] == [0.0] * 3 for k, c in lam["curves"].items() if k.startswith("auto"))
    assert {p["strategy"] for p in env["auto_plans"].values()} == {"mis"}  # a peaked sun: MIS for every material
    assert set(pt["skipped"]) == {"light", "mis"} and {c["estimator"] for c in pt["curves"].values()} == {"auto"}
    assert res["mitsuba"]["available"] is False and "skipped" in env["mitsuba"]
    # timings.json: the measured side.
    t = json.loads((first / "timings.json").read_text())
    assert t["seconds"]["total"] > 0 and t["headline"]
    for name, d in t["derived"].items():
        assert d["most_efficient"] in res["scenes"][name]["curves"]
        assert d["pareto_front"] and d["auto"]["rank"] >= 1
        for c in d["combinations"].values():
            assert len(c["seconds"]) == len(spps)
            assert c["exact"] or c["efficiency_at_max_spp"] > 0


@pytest.mark.parametrize("scene, estimator, same_as", [
    ("lambert_dome", "brdf", "cosine"),        # Lambert BRDF sampling is cosine sampling
    ("ggx_dome", "mis", "auto"),               # auto chooses MIS for every material there
    ("ggx_point_occluder", "light", "auto"),   # no hemispherical light: only the exact delta sum
])
def test_skipped_combinations_repeat_an_image(scene, estimator, same_as):
    sc, _ = bench.prepare(bench.SCENE_DIR / f"{scene}.toml", 12)
    combos, skipped = sve.combinations(sc, sve.PRESETS["quick"]["estimators"], ("independent",))
    assert skipped[estimator]["same_as"] == same_as
    assert (estimator, "independent") not in combos and (same_as, "independent") in combos
    for sampler in ("independent", "sobol"):
        a = render(sc, spp=3, estimator=estimator, sampler=sampler, seed=4, progress=False).image
        b = render(sc, spp=3, estimator=same_as, sampler=sampler, seed=4, progress=False).image
        np.testing.assert_array_equal(a, b)


def test_pareto_front_and_efficiency():
    pts = [{"seconds": 1.0, "rmse": 1.0}, {"seconds": 2.0, "rmse": 2.0}, {"seconds": 2.0, "rmse": 0.5},
           {"seconds": 3.0, "rmse": 0.5}, {"seconds": 4.0, "rmse": 0.1}, {"seconds": 0.5, "rmse": 3.0}]
    front = sve.pareto_front(pts)
    assert [(p["seconds"], p["rmse"]) for p in front] == [(0.5, 3.0), (1.0, 1.0), (2.0, 0.5), (4.0, 0.1)]
    assert sve.efficiency(0.1, 2.0) == pytest.approx(50.0)
    assert sve.efficiency(0.0, 2.0) is None  # exact: unbounded, not inf in JSON


@pytest.mark.skipif(not bench.mitsuba_status().get("available"), reason="mitsuba not importable")
def test_tiny_run_with_mitsuba(monkeypatch, tmp_path):
    out = _run_tiny(monkeypatch, tmp_path / "m", draw=False, mitsuba=None, scenes=("ggx_dome",),
                    estimators=("mis", "auto"), samplers=("independent",))
    res = json.loads((out / "results.json").read_text(), parse_constant=reject_constant)["results"]
    m = res["scenes"]["ggx_dome"]["mitsuba"]
    ran = [v for v in bench.VARIANTS if "rmse" in m.get(v, {})]
    assert ran, m
    for v in ran:
        assert m[v]["spp"] == [1, 2, 4] and all(x > 0 for x in m[v]["rmse"])
    t = json.loads((out / "timings.json").read_text())
    assert t["derived"]["ggx_dome"]["mitsuba"]["time_ratios"]
