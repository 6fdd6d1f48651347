"""The stability experiment's own references are right on its hard cases (issue 17, item 7).

A check that measures error must itself be right: the mirror's sample
weight is ks at every cos θ > 0 (the delta lobe's (ks / cos θ) cos θ / 1),
so its reported relative error at z = 1e-300 must be rounding, not the
1e+300 of a reference that called the weight 0 there. And one off-scale
error must not decide the size of the precision figure.
"""

from __future__ import annotations

from PIL import Image

from experiments import load
from experiments.runner import Context

stability = load("stability")
EPS = 2.0 ** -53


def test_mirror_closed_forms_have_rounding_error_only():
    rows = [r for r in stability._closed_forms(seed=0) if r["model"] == "mirror"]
    checks = {r["check"] for r in rows}
    assert {"sample().weight", "albedo() closed form", "checks.albedo (one exact sample)"} <= checks
    for r in rows:
        # (1 / cos) * cos rounds twice: within 2 ulp of ks.
        assert r["max_relative_error"] <= 2 * EPS, r


def _ref_row(model, err):
    return {"model": model, "part": "eval", "params": {"n": 10.0}, "max_relative_error": err,
            "floor_at_worst": 1e-16, "stable": err < 1e-12,
            "scatter": {"rel": [err, 1e-17], "cond": [1e-16, 1e-16]}}


def test_precision_figure_size_is_not_set_by_an_outlier(tmp_path):
    refs = [_ref_row("phong", 3e-16), _ref_row("ggx", 1e-9)]
    closed = [{"model": "mirror", "check": "sample().weight", "max_relative_error": 1e300, "at": "z=1e-300"},
              {"model": "mirror", "check": "albedo", "max_relative_error": float("inf"), "at": "z=0"},
              {"model": "lambert", "check": "albedo", "max_relative_error": 0.0, "at": "θ=0"}]
    ctx = Context(quick=True, seed=0, out=tmp_path)
    fig = stability._precision_figure(refs, closed)
    width_in, height_in = fig.get_size_inches()
    name = ctx.figure(fig, "precision", "test")
    w, h = Image.open(tmp_path / name).size
    # The runner saves at 110 dpi with a tight bounding box: at most the figure's own size
    # plus a margin for labels that overhang it, never 10 507 px.
    assert w <= 1.1 * width_in * 110 and h <= 1.1 * height_in * 110, (w, h)
