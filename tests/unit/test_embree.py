"""Unit tests of radiometry.embree and the packet kernels of radiometry.rays.

embreex's own ``run()`` on the same float32 unit scene is the oracle: the
kernels call the same library through its C API, so every hit must match
it bit for bit. That also checks the packet layout the kernels assume.
"""

import threading
import time

import numpy as np
import pytest
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from radiometry import embree, rays
from radiometry.rays import RayCaster


def _oracle(rc, meshes):
    """embreex's robust scene of the caster's float32 unit scene."""
    scene = rtcore_scene.EmbreeScene(robust=True)
    for vertices, faces in meshes:
        unit = ((np.asarray(vertices, dtype=float) - rc.origin) * rc._inv_scale).astype(np.float32)
        TriangleMesh(scene, unit, np.asarray(faces, dtype=np.int32))
    return scene


def _unit_rays(rc, o, d):
    """The float32 rays of the unit scene, computed as the kernels do."""
    o32 = ((o - rc.origin) * rc._inv_scale).astype(np.float32)
    norm = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    return o32, (d / norm[:, None]).astype(np.float32)


def _meshes():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    box = trimesh.creation.box(extents=[1.0, 0.5, 0.3])
    box.apply_translation([0.2, -0.1, 0.1])  # overlaps the sphere: nearest hits switch meshes
    return [(np.asarray(m.vertices), np.asarray(m.faces)) for m in (sphere, box)]


def _rays(rng, meshes, n):
    """Random rays, a third aimed exactly at vertices (where robust mode matters)."""
    o = rng.uniform(-2, 2, (n, 3))
    d = rng.normal(size=(n, 3))
    vertices = np.concatenate([v for v, _ in meshes])
    at = rng.integers(0, len(vertices), n // 3)
    d[: n // 3] = vertices[at] - o[: n // 3]
    return o, d


@pytest.mark.parametrize("n", [1, 7, 8, 9, 17, 10_001])
def test_intersect_matches_embreex_run_bit_for_bit(n):
    meshes = _meshes()
    rc = RayCaster(meshes, threads=2, chunk=4000)
    oracle = _oracle(rc, meshes)
    o, d = _rays(np.random.default_rng(n), meshes, n)
    tmax = np.random.default_rng(n + 1).uniform(0, 4, n)
    tmax[::5] = np.inf
    o32, d32 = _unit_rays(rc, o, d)
    tf = np.float32(tmax * rc._inv_scale)
    ref = oracle.run(o32, d32, dists=tf.copy(), query="INTERSECT", output=1)
    hits = rc.intersect(o, d, tmax=tmax)

    hit = ref["geomID"] >= 0
    assert n < 100 or 0.3 < hit.mean() < 0.9  # both hits and misses are compared
    np.testing.assert_array_equal(hits.hit, hit)
    np.testing.assert_array_equal(hits.t[hit], ref["tfar"][hit].astype(np.float64) * rc.scale)
    np.testing.assert_array_equal(hits.u[hit], ref["u"][hit])
    np.testing.assert_array_equal(hits.v[hit], ref["v"][hit])
    np.testing.assert_array_equal(hits.geom, np.where(hit, ref["geomID"], -1))
    np.testing.assert_array_equal(hits.prim, np.where(hit, ref["primID"], -1))
    # Misses carry the documented fill values, whatever was in the packet before.
    assert np.all(hits.t[~hit] == np.inf) and np.all(hits.u[~hit] == 0) and np.all(hits.v[~hit] == 0)


@pytest.mark.parametrize("n", [1, 9, 10_001])
def test_occluded_matches_embreex_run(n):
    meshes = _meshes()
    rc = RayCaster(meshes, threads=2, chunk=4000)
    oracle = _oracle(rc, meshes)
    o, d = _rays(np.random.default_rng(100 + n), meshes, n)
    tmax = np.random.default_rng(n).uniform(0, 4, n)
    o32, d32 = _unit_rays(rc, o, d)
    blocked = oracle.run(o32, d32, dists=np.float32(tmax * rc._inv_scale), query="OCCLUDED") != -1
    np.testing.assert_array_equal(rc.occluded(o, d, tmax), blocked)
    assert n < 100 or 0.2 < blocked.mean() < 0.8


def test_the_library_is_embree_4_with_8_wide_packets():
    scene = embree.Scene([(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]]))])
    assert scene.handle != 0
    rays_, ids, valid = embree.packet()
    assert rays_.ctypes.data % 32 == 0 and valid.ctypes.data % 32 == 0
    assert rays_.size == ids.size == embree.PACKET_ROWS * embree.LANES and valid.size == embree.LANES
    assert np.shares_memory(rays_, ids)
    # Fields no query changes: every mask bit set, tnear, time, id and flags 0.
    fields = ids.reshape(embree.PACKET_ROWS, embree.LANES)
    assert np.all(fields[embree.MASK] == embree.INVALID_ID)
    assert not fields[[embree.TNEAR, embree.TIME, embree.RAY_ID, embree.FLAGS]].any()


def test_a_missing_library_is_a_clear_import_error(tmp_path, monkeypatch):
    import embreex

    package = tmp_path / "embreex"
    package.mkdir()
    monkeypatch.setattr(embreex, "__file__", str(package / "__init__.py"))
    with pytest.raises(ImportError, match=r"embree4.*reinstall embreex"):
        embree._library_path()


# ----------------------------------------------------------------------
# the schedule of slices over threads


@pytest.mark.parametrize("n", [1, 4095, 4096, 65_536, 194_272, 1_000_003])
@pytest.mark.parametrize("chunk", [1000, 65_536])
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_chunks_cover_the_batch_in_shrinking_slices(n, chunk, threads):
    slices = rays._chunks(n, chunk, threads)
    assert slices[0].start == 0 and slices[-1].stop == n
    assert all(a.stop == b.start for a, b in zip(slices, slices[1:]))
    sizes = [s.stop - s.start for s in slices]
    assert max(sizes) <= chunk and min(sizes) > 0
    assert all(a >= b for a, b in zip(sizes, sizes[1:]))
    if threads == 1 or n <= chunk:
        assert sizes[:-1] == [chunk] * (len(sizes) - 1)  # a batch that fits one chunk stays whole
        return
    floor = min(chunk, rays._MIN_CHUNK)
    assert all(size >= floor for size in sizes[:-1])
    if n >= 2 * threads * floor:
        # Enough slices to share: the first takes no more than 1/(2 threads).
        assert sizes[0] <= -(-n // (2 * threads))


def test_the_earliest_failing_slice_names_the_error():
    rc = RayCaster(_meshes(), threads=2, chunk=1000)
    rng = np.random.default_rng(3)
    o, d = rng.uniform(-2, 2, (20_000, 3)), rng.normal(size=(20_000, 3))
    late_origin, early_direction = o.copy(), d.copy()
    late_origin[19_500] = np.nan
    early_direction[100] = 0.0
    for _ in range(5):  # the threads' timing varies from call to call; the error must not
        with pytest.raises(ValueError, match="directions"):
            rc.intersect(late_origin, early_direction)
        with pytest.raises(ValueError, match="directions"):
            rc.occluded(late_origin, early_direction)


@pytest.mark.parametrize("threads", [2, 3])
def test_the_caller_traces_slices_beside_threads_minus_one_workers(threads):
    # A caller blocked on its pool let one worker of two run 30 % slow in
    # some processes (rays.RayCaster._map); the caller must take slices too.
    rc = RayCaster(_meshes(), threads=threads, chunk=1000)
    seen, lock = set(), threading.Lock()

    def work(s):
        with lock:
            seen.add(threading.get_ident())
        time.sleep(0.002)  # long enough that every thread gets a slice

    rc._map(work, 50_000)
    assert threading.get_ident() in seen
    assert rc._pool._max_workers == threads - 1
    assert len(seen) == threads
