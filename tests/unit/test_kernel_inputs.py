"""Compiled kernels have no bounds checks: their Python wrappers must refuse bad shapes.

Before the wrappers checked, ``GGX().sample(wo, u)`` with ``u`` of shape
(N, 2) read past the end of ``u`` and returned numbers; ``make_surface``
with fewer shading normals than points read garbage.
"""

from __future__ import annotations

import numpy as np
import pytest

from radiometry.brdfs import make_brdf
from radiometry.estimators import make_surface

KERNEL_MODELS = ["lambert", "ggx", "beckmann", "ward"]


@pytest.mark.parametrize("model", KERNEL_MODELS)
@pytest.mark.parametrize("shape", [(4, 2), (4, 1), (4, 0), ()])
def test_sample_refuses_too_few_random_numbers(model, shape):
    wo = np.tile([0.0, 0.0, 1.0], (4, 1))
    with pytest.raises(ValueError, match=r"u must have shape \(\.\.\., 3\)"):
        make_brdf(model).sample(wo, np.full(shape, 0.5))


@pytest.mark.parametrize("model", KERNEL_MODELS)
def test_sample_ignores_extra_random_numbers(model):
    rng = np.random.default_rng(5)
    wo = np.tile([0.3, 0.0, 0.954], (6, 1))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    u = rng.random((6, 5))
    b = make_brdf(model)
    a, c = b.sample(wo, u), b.sample(wo, u[:, :3])
    assert np.array_equal(a.wi, c.wi) and np.array_equal(a.pdf, c.pdf)


def test_make_surface_repeats_single_vectors():
    p = np.zeros((5, 3))
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    one = make_surface(p, n, n, np.zeros(3), [0.0, 0.0, 1.0], np.zeros(5, int))
    many = make_surface(p, n, n, np.zeros((5, 3)), n, np.zeros(5, int))
    assert np.array_equal(one.frame.s, many.frame.s) and np.array_equal(one.wo, many.wo)


@pytest.mark.parametrize("which", ["ng", "ns", "tangent", "wo"])
def test_make_surface_refuses_mismatched_rows(which):
    p = np.zeros((5, 3))
    args = {k: np.tile([0.0, 0.0, 1.0], (5, 1)) for k in ("ng", "ns", "tangent", "wo")}
    args[which] = args[which][:3]
    with pytest.raises(ValueError, match=rf"{which} must have shape \(5, 3\) or \(3,\)"):
        make_surface(p, args["ng"], args["ns"], args["tangent"], args["wo"], np.zeros(5, int))


def _sphere_hits():
    from pathlib import Path

    from radiometry.scene import parse_scene
    from radiometry.shading import Geometry

    scene = parse_scene({"materials": {"m": {"brdf": "lambert"}}, "objects": [{"mesh": "sphere", "material": "m"}]},
                        base_dir=Path(__file__).parent)
    o = np.tile([0.0, 0.0, 4.0], (3, 1))
    d = np.array([[0.0, 0.0, -1.0], [0.1, 0.0, -1.0], [0.0, 1.0, 0.0]])  # the last one misses
    return Geometry.from_scene(scene), scene.caster().intersect(o, d)


def test_hit_surface_takes_hit_rows():
    geom, hits = _sphere_hits()
    surf = geom.hit_surface(hits, [0.0, 0.0, 4.0], "phong", [0, 1])
    np.testing.assert_allclose(np.linalg.norm(surf.p, axis=1), 1.0, atol=0.02)  # on the icosphere
    np.testing.assert_allclose(np.linalg.norm(surf.wo, axis=1), 1.0, rtol=1e-15)


@pytest.mark.parametrize("idx, match", [([0, 2], "misses"), ([0, 3], "must index"), ([-1], "must index")])
def test_hit_surface_refuses_misses_and_foreign_rows(idx, match):
    geom, hits = _sphere_hits()
    with pytest.raises(ValueError, match=match):
        geom.hit_surface(hits, [0.0, 0.0, 4.0], "phong", idx)


def test_hit_surface_refuses_indices_of_another_scene():
    from dataclasses import replace

    geom, hits = _sphere_hits()
    with pytest.raises(ValueError, match="no face"):
        geom.hit_surface(replace(hits, prim=hits.prim + 10**6), [0.0, 0.0, 4.0], "phong", [0])
    with pytest.raises(ValueError, match="shape"):
        geom.hit_surface(replace(hits, u=hits.u[:2]), [0.0, 0.0, 4.0], "phong", [0])
