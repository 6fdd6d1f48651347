"""``shade`` on a batch of mixed materials against each material's points shaded alone.

Every term is computed per point, so how points are batched together must
not change a single bit: the discrete lights run over the whole batch at
once (one shadow-ray batch per light), the hemisphere term over every
material that shares a strategy, and both must agree with a batch that
holds one material only.
"""

from pathlib import Path

import numpy as np
import pytest

from radiometry.estimators import HEMI_DIMS, shade
from radiometry.render import plans_for, render
from radiometry.scene import parse_scene
from radiometry.shading import Geometry

HERE = Path(__file__).parent


def _scene(hemispherical: bool):
    lights = [
        {"type": "point", "position": [1.5, 3.0, 2.0], "intensity": 20.0},
        {"type": "directional", "direction": [-1.0, 2.0, 1.0], "irradiance": [0.5, 0.4, 0.3]},
        {"type": "ambient", "intensity": 0.05},
    ]
    if hemispherical:
        lights.append({"type": "sky", "sky": 0.6, "ground": 0.1})
    doc = {
        "camera": {"position": [0.0, 2.0, 6.0], "look_at": [0.0, 0.0, 0.0], "width": 48, "height": 32},
        "materials": {
            "floor": {"brdf": "lambert", "kd": 0.5, "ka": 0.3},
            "metal": {"brdf": "ggx", "alpha_x": 0.3, "alpha_y": 0.1, "F0": [0.9, 0.6, 0.5]},
            "glass": {"brdf": "mirror"},
        },
        "objects": [
            {"mesh": "plane", "scale": 6, "rotate": [-90, 0, 0], "translate": [0, -1, 0], "material": "floor"},
            {"mesh": "sphere", "translate": [-1.0, 0.0, 0.0], "material": "metal"},
            {"mesh": "box", "extents": [0.8, 0.8, 0.8], "translate": [1.2, -0.4, 0.0], "material": "glass"},
        ],
        "lights": lights,
        "render": {"shadows": True, "shading": "phong"},
    }
    return parse_scene(doc, base_dir=HERE)


@pytest.mark.parametrize("estimator", ["mis", "auto"])
@pytest.mark.parametrize("hemispherical", [False, True], ids=["delta-lights", "with-sky"])
def test_a_mixed_batch_equals_each_material_alone(hemispherical, estimator):
    scene = _scene(hemispherical)
    cam = scene.camera
    py, px = np.divmod(np.arange(cam.width * cam.height), cam.width)
    origins, dirs = cam.generate_rays(np.stack([px + 0.5, py + 0.5], axis=1))
    hits = scene.caster().intersect(origins, dirs)
    surf = Geometry.from_scene(scene).hit_surface(hits, cam.position, "phong", np.flatnonzero(hits.hit))
    present = np.unique(surf.material)
    assert len(present) == 3, "the camera must see all three materials"
    plans = plans_for(scene, estimator)
    if hemispherical and estimator == "auto":
        # Materials of different strategies: the batch splits into families.
        assert len({p.strategy for p in plans.values()}) == 3
    u = np.random.default_rng(7).random((len(surf), HEMI_DIMS)) if hemispherical else None

    mixed = shade(scene, surf, u, plans=plans)
    alone = np.empty_like(mixed)
    for m in present:
        idx = np.flatnonzero(surf.material == m)
        alone[idx] = shade(scene, surf.subset(idx), None if u is None else u[idx], plans=plans)
    np.testing.assert_array_equal(mixed, alone)
    assert np.all(np.isfinite(mixed)) and np.all(mixed >= 0.0)
    # The mirror reflects no delta light and no ambient term (ka defaults to 0).
    glass = surf.material == [m.name for m in scene.materials].index("glass")
    if not hemispherical:
        assert np.all(mixed[glass] == 0.0)
    assert np.any(mixed[~glass] > 0.0)


def test_a_scene_lit_by_delta_lights_renders_the_same_for_any_thread_count():
    scene = _scene(False)
    a = render(scene, spp=3, estimator="mis", sampler="sobol", seed=5, progress=False, threads=1).image
    b = render(scene, spp=3, estimator="mis", sampler="sobol", seed=5, progress=False, threads=2).image
    np.testing.assert_array_equal(a, b)
    assert np.any(a > 0.0)
