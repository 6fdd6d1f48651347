"""Determinism: same seed and inputs, same bits.

* A render twice with one seed is bit-identical, for every point set and
  shading mode; so is a render whose tiles run on 1 thread and on 3
  (``render(threads=...)``, with a chunk small enough for many tiles) and
  whose ray casts run on 1 thread and on 2 (the scene's caster replaced by
  ``RayCaster(..., threads=n)`` with 512-ray chunks, so the 2-thread caster
  really splits every batch).
* A different seed gives a different image (the seed is used).
* A fast experiment run twice, once in-process and once in a subprocess with
  another PYTHONHASHSEED (set and dict order, hashing), writes byte-identical
  results.json.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radiometry.rays import RayCaster
from radiometry.render import render
from radiometry.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENT = "reciprocity"  # among the fastest quick experiments

SCENE = """\
[camera]
position = [0, 1, 4]
look_at = [0, 0, 0]
width = 40
height = 30

[materials.ball]
brdf = "ggx"
alpha_x = 0.1
alpha_y = 0.4
tangent = [1, 0, 0]

[materials.floor]
brdf = "phong-normalized"
kd = 0.4
ks = 0.3
n = 30

[[objects]]
mesh = "sphere"
subdivisions = 3
material = "ball"

[[objects]]
mesh = "plane"
scale = 4
rotate = [-90, 0, 0]
translate = [0, -1, 0]
material = "floor"

[[lights]]
type = "point"
position = [2, 3, 2]
intensity = 20

[[lights]]
type = "envmap"
builtin = "sun-sky"
up = [0, 1, 0]
sun_direction = [1, 1, 0.5]
resolution = [32, 64]
sun_angle = 10

[render]
spp = 8
estimator = "mis"
"""


def scene_with_threads(path: Path, threads: int):
    scene = load_scene(path)
    caster = RayCaster([(o.vertices, o.faces) for o in scene.objects], threads=threads, chunk=512)
    object.__setattr__(scene, "_caster", caster)  # Scene.caster() returns it from now on
    return scene


@pytest.fixture(scope="module")
def scene_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("determinism") / "scene.toml"
    path.write_text(SCENE)
    return path


@pytest.mark.parametrize("sampler", ["independent", "stratified", "sobol"])
def test_same_seed_same_bits_on_1_and_2_threads(scene_path, sampler):
    one = scene_with_threads(scene_path, 1)
    two = scene_with_threads(scene_path, 2)
    a = render(one, sampler=sampler, seed=11, progress=False, threads=1, chunk=256).image
    b = render(one, sampler=sampler, seed=11, progress=False, threads=1, chunk=256).image
    c = render(two, sampler=sampler, seed=11, progress=False, threads=3, chunk=256).image
    assert np.all(np.isfinite(a)) and a.max() > 0
    assert a.tobytes() == b.tobytes(), "two renders with one seed differ"
    assert a.tobytes() == c.tobytes(), "1 and 3 tile threads (1 and 2 ray threads) give different images"
    d = render(one, sampler=sampler, seed=12, progress=False, threads=1, chunk=256).image
    assert not np.array_equal(a, d), "the seed changes nothing"


@pytest.mark.parametrize("shading", ["flat", "gouraud", "exact"])
def test_every_shading_mode_is_deterministic_across_threads(scene_path, shading):
    a = render(scene_with_threads(scene_path, 1), shading=shading, spp=4, progress=False, threads=1, chunk=64).image
    b = render(scene_with_threads(scene_path, 2), shading=shading, spp=4, progress=False, threads=2, chunk=64).image
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_bad_thread_counts_are_refused(scene_path, threads):
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        render(load_scene(scene_path), spp=1, progress=False, threads=threads)


def test_render_rows_compose_the_full_image(scene_path):
    """Rendering the image in two row ranges gives the same bits (resumable renders).

    Tiles start where a row range starts, so this holds when the split is on
    a tile boundary: with chunk = width * spp a tile is one row.
    """
    scene = load_scene(scene_path)
    chunk = 40 * scene.render.spp
    full = render(scene, chunk=chunk, progress=False).image
    top = render(scene, rows=(0, 15), chunk=chunk, progress=False).image
    bottom = render(scene, rows=(15, 30), chunk=chunk, progress=False).image
    assert np.all(top[15:] == 0) and np.all(bottom[:15] == 0)
    assert np.concatenate([top[:15], bottom[15:]]).tobytes() == full.tobytes()


def test_experiment_results_are_byte_identical(tmp_path):
    from experiments.runner import run_experiment

    run_experiment(EXPERIMENT, quick=True, seed=3, out=tmp_path / "a", log=lambda m: None)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "12345"}
    proc = subprocess.run([sys.executable, "-m", "radiometry.cli", "run", EXPERIMENT, "--quick", "--seed", "3",
                           "--out", str(tmp_path / "b")], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    a = (tmp_path / "a" / EXPERIMENT / "results.json").read_bytes()
    b = (tmp_path / "b" / EXPERIMENT / "results.json").read_bytes()
    assert a == b
    figures = sorted(p.name for p in (tmp_path / "a" / EXPERIMENT).iterdir())
    assert figures == sorted(p.name for p in (tmp_path / "b" / EXPERIMENT).iterdir())
