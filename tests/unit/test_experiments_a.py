"""The shading, attenuation, ambient-vs-hemisphere and convergence experiments on tiny presets.

Each experiment runs twice through the runner with the same seed on a
configuration a few hundred times smaller than its quick preset: the
results file must have the runner's keys, carry no NaN or inf, name
figures that exist, keep the wall times out (in timings.json) and be
bit-identical between the two runs.
"""

import json
import math

import numpy as np
import pytest

import experiments.runner as runner
from experiments import ambient_vs_hemisphere, attenuation, convergence, shading
from records import RECORD_KEYS

TINY = {
    "shading": (shading, {"subdivisions": [1, 2], "size": 24, "spp": 1, "replicates": 2,
                          "bary_subdivisions": [1], "bary_size": 24, "bary_spp": 1}),
    "attenuation": (attenuation, {"width": 17, "height": 21, "spp": 1, "replicates": 4, "line_points": 24}),
    "ambient-vs-hemisphere": (ambient_vs_hemisphere, {"width": 24, "height": 16, "spp": 2, "probe_samples": 256,
                                                      "profile_samples": 256}),
    "convergence": (convergence, {"log2_min": 4, "log2_max": 7, "replicates": 3, "chunk": 16, "reference_sets": 3,
                                  "reference_factor": 2, "variance_samples": 64, "demo_replicates": 2,
                                  "configs": ["ggx-0.4-sunsky"]}),
}



def _walk_numbers(obj, path="results"):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk_numbers(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk_numbers(v, f"{path}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield path, obj


def _fast_figure(self, fig, name, caption):
    """Context.figure at a thumbnail resolution: the figure is still drawn, only cheaper."""
    import matplotlib.pyplot as plt

    path = self.out / f"{name}.png"
    fig.savefig(path, dpi=12, format="png")
    plt.close(fig)
    self.figures.append({"file": path.name, "caption": caption})
    return path.name


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setattr(runner.Context, "figure", _fast_figure)
    for mod, preset in TINY.values():
        monkeypatch.setitem(mod.PRESETS, "quick", preset)
    # The true-sphere reference of `shading` is a subdivision-7 mesh; subdivision 3 keeps the test fast.
    monkeypatch.setattr(shading, "REFERENCE_SUBDIVISIONS", 3)
    monkeypatch.setattr(runner, "MODULES", ("shading", "attenuation", "ambient_vs_hemisphere", "convergence"))


@pytest.mark.parametrize("name", list(TINY))
def test_tiny_run_is_complete_and_reproducible(tiny, tmp_path, name):
    texts = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        record = runner.run_experiment(name, quick=True, seed=3, out=out, log=lambda *a: None)
        folder = out / name
        text = (folder / "results.json").read_text()
        texts.append(text)
        data = json.loads(text)
        assert RECORD_KEYS <= set(data)
        assert data["name"] == name and data["seed"] == 3 and data["preset"] == "quick"
        assert isinstance(data["summary"], str) and len(data["summary"]) > 50
        assert isinstance(data["headline"], dict) and data["headline"]
        assert all(isinstance(v, (str, int, float)) for v in data["headline"].values())
        assert "seconds" in record and "seconds" not in data
        assert data["figures"], "no figures"
        for fig in data["figures"]:
            assert (folder / fig["file"]).is_file()
            assert fig["caption"]
        timings = json.loads((folder / "timings.json").read_text())
        assert timings["seconds"]["total"] > 0
        numbers = list(_walk_numbers(data["results"]))
        assert numbers
        bad = [p for p, v in numbers if not math.isfinite(v)]
        assert not bad, bad[:5]
    assert texts[0] == texts[1], "same seed, different results.json"
    CHECKS[name](json.loads(texts[0])["results"])


def _check_shading(res):
    s1 = res["by_subdivision"]["1"]
    # Radial vertex normals at subdivision 1: Phong with 3D barycentrics is the exact normal.
    assert s1["phong"]["rmse_vs_exact_same_mesh"] < 1e-12
    assert s1["flat"]["rmse_vs_exact_same_mesh"] > s1["gouraud"]["rmse_vs_exact_same_mesh"] > 1e-3
    # Against the true sphere (the primary measure) Phong's error is the facet-position error of exact normals.
    for row in res["by_subdivision"].values():
        assert row["phong"]["rmse_vs_true_sphere"] == pytest.approx(row["exact"]["rmse_vs_true_sphere"], abs=1e-12)
    assert res["ranking_by_subdivision"]["1"][0] == "phong"
    bary = res["barycentrics"][0]
    assert bary["rmse_2d_vs_exact"] > 1e3 * max(bary["rmse_3d_vs_exact"], 1e-15)


def _check_attenuation(res):
    assert res["heuristic_001_vs_inverse_square_max_abs"] == {"line": 0.0, "image": 0.0}
    for m in res["line"]["models"].values():
        assert m["shade_max_rel_error"] < 1e-12


def _check_ambient(res):
    by = res["image_stats"]["by_object"]
    assert set(by) == {"floor", "sphere", "bowl"}
    assert all(v["mean_error"] > 0 for v in by.values())        # the ambient term only overestimates
    top = res["probes"][0]
    assert top["name"] == "sphere top" and top["true"] == pytest.approx(top["closed_form"], abs=1e-9)


def _check_convergence(res):
    for c in res["configurations"].values():
        assert c["reference"]["stderr"] > 0
        for curve in c["curves"].values():
            assert len(curve["rmse"]) == len(c["grid"]) and min(curve["rmse"]) > 0
            assert math.isfinite(curve["fit"]["slope"]) and curve["fit"]["slope_stderr"] >= 0
        best = c["curves"][f"sobol/{c['reference']['strategy']}"]["rmse"]
        assert best[-1] < best[0]       # 3 replicates are noisy, but 8x the samples must help


CHECKS = {"shading": _check_shading, "attenuation": _check_attenuation,
          "ambient-vs-hemisphere": _check_ambient, "convergence": _check_convergence}


def test_screen_barycentrics_match_embree_for_a_fronto_parallel_triangle():
    # Parallel to the image plane, affine (2D) and perspective-correct (3D) barycentrics coincide.
    sc = shading.sphere_scene(1, 32)
    cam = sc.camera
    tri = np.array([[[-0.5, -0.4, 1.0], [0.6, -0.3, 1.0], [0.0, 0.5, 1.0]]])
    b = np.array([0.2, 0.5, 0.3])
    p = (b[:, None] * tri[0]).sum(axis=0)
    xy = cam.project(p[None])
    u, v = shading.screen_barycentrics(cam, tri, xy)
    np.testing.assert_allclose([u[0], v[0]], [0.5, 0.3], atol=1e-12)


def test_closed_forms_and_fits():
    f = attenuation.attenuation_object("inverse-square")
    d = np.array([1.0, 2.0, 4.0])
    np.testing.assert_allclose(attenuation.closed_form(f, d),
                               attenuation.KD / np.pi * attenuation.INTENSITY / d**2 * attenuation.HEIGHT / d)
    assert ambient_vs_hemisphere.sphere_form_factor(0.0) == pytest.approx(1.0)
    n = 2.0 ** np.arange(4, 12)
    fit = convergence.fit_slope(n, 3.0 * n**-0.5)
    assert fit["slope"] == pytest.approx(-0.5) and fit["slope_stderr"] < 1e-12
    assert convergence.samples_to_reach(n, 0.1 * (n / n[0]) ** -1.0) == pytest.approx(160.0)
