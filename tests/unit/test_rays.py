"""Unit tests of radiometry.rays: hits, occlusion, robust offsets, threads."""

import numpy as np
import pytest
import trimesh

from radiometry.rays import Hits, RayCaster

SCALES = [1e-3, 1.0, 1e4]


# ----------------------------------------------------------------------
# scenes and samplers


def icosphere(subdivisions=4):
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces)


def box(half, *, inward=False):
    """Closed axis-aligned box of half-size ``half`` at the origin, 12 triangles."""
    m = trimesh.creation.box(extents=2 * np.asarray(half, dtype=float) * np.ones(3))
    faces = np.asarray(m.faces)
    return np.asarray(m.vertices, dtype=float), faces[:, ::-1] if inward else faces


def quad(z=0.0, half=10.0):
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def sphere_dirs(rng, n):
    return unit(rng.normal(size=(n, 3)))


def hemisphere_dirs(rng, normals):
    """Directions with cos to ``normals`` uniform in (0, 1], a tenth grazing (1e-6 to 1e-2)."""
    n = len(normals)
    a = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    s = unit(np.cross(normals, a))
    t = np.cross(normals, s)
    cos = 1 - rng.random(n)
    cos[: n // 10] = np.geomspace(1e-6, 1e-2, n // 10)  # grazing
    sin = np.sqrt(1 - cos**2)
    phi = 2 * np.pi * rng.random(n)
    return (sin * np.cos(phi))[:, None] * s + (sin * np.sin(phi))[:, None] * t + cos[:, None] * normals


def surface_points(rc, rng, n, radius=3.0, scale=1.0):
    """Hit points, normals and Hits of rays cast from a sphere of ``radius`` inward."""
    o = radius * scale * sphere_dirs(rng, n)
    target = 0.5 * scale * rng.uniform(-1, 1, (n, 3))
    h = rc.intersect(o, target - o)
    assert h.hit.all()
    return rc.hit_points(h), h.ng, h


def outward(points, ng):
    """Normals flipped to point away from the origin (closed convex shapes)."""
    return np.where((np.einsum("ij,ij->i", points, ng) < 0)[:, None], -ng, ng)


# ----------------------------------------------------------------------
# hits


def test_plane_distances_are_analytic():
    rng = np.random.default_rng(1)
    rc = RayCaster([quad(half=100.0)])
    o = np.column_stack([rng.uniform(-1, 1, (1000, 2)), rng.uniform(0.5, 3, 1000)])
    d = np.column_stack([rng.uniform(-1, 1, (1000, 2)), -rng.uniform(0.2, 1, 1000)])
    h = rc.intersect(o, d)
    assert h.hit.all()
    expected = o[:, 2] / -unit(d)[:, 2]
    np.testing.assert_allclose(h.t, expected, rtol=1e-6, atol=1e-6 * rc.scale)
    np.testing.assert_allclose(np.abs(h.ng[:, 2]), 1.0, rtol=0, atol=1e-15)
    assert (h.ng[:, 2] == 1.0).all()  # (v1-v0) x (v2-v0) of the quad is +z


def test_sphere_distances_match_the_sphere_within_the_facet_sagitta():
    rng = np.random.default_rng(2)
    v, f = icosphere(5)
    rc = RayCaster([(v, f)])
    o = 3 * sphere_dirs(rng, 2000)
    d = -o + 0.3 * rng.normal(size=o.shape)
    h = rc.intersect(o, d)
    du = unit(d)
    b = np.einsum("ij,ij->i", o, du)
    disc = b**2 - (np.einsum("ij,ij->i", o, o) - 1)
    sure = disc > 0.05  # rays that clearly cross the sphere, not grazing it
    t_sphere = -b[sure] - np.sqrt(disc[sure])
    assert h.hit[sure].all()
    # The inscribed polyhedron lies within 1 - r_in ~ 1e-4 of the sphere.
    np.testing.assert_allclose(h.t[sure], t_sphere, atol=2e-3)
    p = rc.hit_points(h)[sure]
    r = np.linalg.norm(p, axis=1)
    assert (r <= 1 + 1e-12).all() and (r > 0.999).all()


def test_barycentric_reconstruction_and_normals():
    rng = np.random.default_rng(3)
    v, f = icosphere(3)
    rc = RayCaster([(v, f)])
    p, ng, h = surface_points(rc, rng, 5000)
    assert (h.u >= 0).all() and (h.v >= 0).all() and (h.u + h.v <= 1 + 1e-6).all()
    tri = v[f[h.prim]]
    expected = (1 - h.u - h.v)[:, None] * tri[:, 0] + h.u[:, None] * tri[:, 1] + h.v[:, None] * tri[:, 2]
    np.testing.assert_array_equal(p, expected)
    # On the float64 plane of its triangle, and consistent with o + t d.
    n = unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    np.testing.assert_allclose(ng, n, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(ng, axis=1), 1, atol=1e-15)
    assert np.abs(np.einsum("ij,ij->i", p - tri[:, 0], n)).max() < 1e-14
    # Rays come from the outside: they see the outward face.
    assert (np.einsum("ij,ij->i", ng, p) > 0).all()


def test_misses_give_inf_and_minus_one():
    rc = RayCaster([icosphere(2)])
    o = np.array([[0, 0, 3.0], [5, 5, 5], [0, 0, 3]])
    d = np.array([[0, 0, 1.0], [1, 0, 0], [0, 0, -1]])
    h = rc.intersect(o, d)
    np.testing.assert_array_equal(h.hit, [False, False, True])
    np.testing.assert_array_equal(h.t[:2], np.inf)
    np.testing.assert_array_equal(h.prim[:2], -1)
    np.testing.assert_array_equal(h.geom[:2], -1)
    np.testing.assert_array_equal(h.u[:2], 0)
    np.testing.assert_array_equal(h.v[:2], 0)
    np.testing.assert_array_equal(h.ng[:2], 0)
    np.testing.assert_array_equal(rc.hit_points(h)[:2], 0)
    assert h.t.dtype == np.float64 and h.prim.dtype == np.int64 and h.geom.dtype == np.int64
    # tmax short of the sphere: a miss too, with t = inf rather than tmax.
    h = rc.intersect(o[2:], d[2:], tmax=1.5)
    assert not h.hit[0] and h.t[0] == np.inf


def test_several_meshes_and_trimesh_input():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    moved = (np.asarray(sphere.vertices) + [5.0, 0, 0], np.asarray(sphere.faces))
    empty = (np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    rc = RayCaster([sphere, empty, moved])
    o = np.array([[0, 0, -3.0], [5, 0, -3], [10, 0, -3]])
    h = rc.intersect(o, np.tile([0, 0, 1.0], (3, 1)))
    np.testing.assert_array_equal(h.geom, [0, 2, -1])
    np.testing.assert_allclose(h.t[:2], 2, atol=1e-2)
    np.testing.assert_allclose(rc.hit_points(h)[1], [5, 0, -1], atol=1e-2)
    # The frame of both spheres' bounding box [-1, 6] x [-1, 1]^2: it holds the
    # world origin, which stays the frame's origin; the scale is its diagonal.
    np.testing.assert_array_equal(rc.origin, [0, 0, 0])
    np.testing.assert_allclose(rc.scale, np.linalg.norm([7, 2, 2]))
    far = RayCaster([moved])  # [4, 6] x [-1, 1]^2: its point nearest the world origin
    np.testing.assert_allclose(far.origin, [4, 0, 0])


def test_degenerate_triangles_are_ignored_but_indices_kept():
    v, f = icosphere(2)
    n = len(v)
    extra = np.vstack([v, [[0, 0, 0], [1, 0, 0], [2, 0, 0]]])  # collinear
    degenerate = np.array([[0, 0, 1], [n, n + 1, n + 2], [5, 5, 5]])
    faces = np.insert(f, [0, 10, 10], degenerate, axis=0)  # degenerate at 0, 11, 12
    real = np.setdiff1d(np.arange(len(faces)), [0, 11, 12])
    only_degenerate = (extra, degenerate)
    rc = RayCaster([only_degenerate, (extra, faces)])
    ref = RayCaster([(v, f)])
    rng = np.random.default_rng(4)
    o = 3 * sphere_dirs(rng, 3000)
    h, h_ref = rc.intersect(o, -o), ref.intersect(o, -o)
    np.testing.assert_array_equal(h.geom, 1)
    np.testing.assert_array_equal(real[h_ref.prim], h.prim)
    np.testing.assert_array_equal(h.t, h_ref.t)
    np.testing.assert_array_equal(rc.hit_points(h), ref.hit_points(h_ref))
    # A ray along the collinear "triangle" and through the repeated vertex hits nothing there.
    g = rc.intersect(np.array([[1.0, 0, 5], [1, 0, 0.5]]), np.array([[0, 0, -1.0], [0, 0, -1]]))
    assert not np.isin(g.prim[g.geom == 1], [0, 11, 12]).any() and (g.geom != 0).all()


def test_direction_length_does_not_matter():
    rng = np.random.default_rng(5)
    rc = RayCaster([icosphere(3)])
    o = 3 * sphere_dirs(rng, 500)
    d = unit(-o + 0.2 * rng.normal(size=o.shape))
    ref = rc.intersect(o, d)
    for length in (1e-200, 1e-3, 7.0, 1e200):
        h = rc.intersect(o, d * length)
        np.testing.assert_array_equal(h.prim, ref.prim)
        np.testing.assert_allclose(h.t, ref.t, rtol=1e-6)


# ----------------------------------------------------------------------
# occlusion and visibility


def test_occluded_and_tmax():
    rc = RayCaster([icosphere(3)])
    o = np.array([[0, 0, -3.0], [0, 0, -3], [0, 0, -3], [0, 3, -3]])
    d = np.tile([0, 0, 1.0], (4, 1))
    np.testing.assert_array_equal(rc.occluded(o, d), [True, True, True, False])
    tmax = [1.5, 2.5, np.inf, np.inf]
    np.testing.assert_array_equal(rc.occluded(o, d, tmax=tmax), [False, True, True, False])
    np.testing.assert_array_equal(rc.occluded(o, d, tmax=1.5), False)
    np.testing.assert_array_equal(rc.occluded(o, d, tmax=0.0), False)
    np.testing.assert_array_equal(rc.occluded(o, d, tmax=1e300), [True, True, True, False])


def test_point_behind_an_occluder_is_not_visible():
    rc = RayCaster([quad(z=0.0), quad(z=1.0, half=0.5)])
    p = np.array([[0.0, 0, 0], [0.9, 0, 0], [0.0, 0, 0]])
    ng = np.tile([0, 0, 1.0], (3, 1))
    light = np.array([[0, 0, 2.0], [0.9, 0, 2], [0, 0, 0.999]])
    np.testing.assert_array_equal(rc.visible(p, ng, light), [False, True, True])
    np.testing.assert_array_equal(rc.visible_dirs(p, ng, light - p), [False, True, False])


@pytest.mark.parametrize("scale", SCALES)
def test_no_self_intersection_on_an_icosphere(scale):
    rng = np.random.default_rng(6)
    v, f = icosphere(4)
    rc = RayCaster([(v * scale, f)])
    p, ng, _ = surface_points(rc, rng, 100_000, scale=scale)
    w = hemisphere_dirs(rng, ng)
    assert rc.visible_dirs(p, ng, w).all()
    light = p + scale * rng.uniform(0.01, 10, (len(p), 1)) * w
    assert rc.visible(p, ng, light).all()
    # The sphere's far side is behind every point.
    assert not rc.visible_dirs(p, ng, -ng).any()


def test_visibility_is_the_same_at_every_scale_and_place():
    results = []
    for scale, shift in [(1e-3, 0.0), (1.0, 0.0), (1e4, 0.0), (1.0, 1e6)]:
        rng = np.random.default_rng(7)
        v, f = box(3.0, inward=True)
        sphere_v, sphere_f = icosphere(3)
        meshes = [(v * scale + shift, f), (sphere_v * scale + shift, sphere_f)]
        rc = RayCaster(meshes)
        o, d = 2 * scale * sphere_dirs(rng, 20_000) + shift, sphere_dirs(rng, 20_000)
        h = rc.intersect(o, d)
        p, ng = rc.hit_points(h), h.ng
        lights = scale * rng.uniform(-2.9, 2.9, (len(p), 3)) + shift
        # float64 distance to the plane of the triangle hit, and the float32
        # error bound of t: 16 half-ulps of the coordinates in Embree's frame
        # (within the room's box, 6 * scale in max-norm), over the cosine.
        tri = np.stack([meshes[g][0][meshes[g][1][k]] for g, k in zip(h.geom, h.prim)])
        cos = np.abs(np.einsum("ij,ij->i", ng, d))
        exact = np.einsum("ij,ij->i", ng, tri[:, 0] - o) / np.einsum("ij,ij->i", ng, d)
        np.testing.assert_array_less(np.abs(h.t - exact), 2.0**-20 * 6 * scale / cos)
        results.append((h.prim, h.geom, rc.visible(p, ng, lights), h.t / scale))
    for prim, geom, vis, _ in results[1:]:
        np.testing.assert_array_equal(prim, results[0][0])
        np.testing.assert_array_equal(geom, results[0][1])
        np.testing.assert_array_equal(vis, results[0][2])
    # At the origin the room is traced in the same unit frame at every scale:
    # the same float32 t. The shifted room's frame starts at its corner.
    for _, _, _, t in results[1:3]:
        np.testing.assert_allclose(t, results[0][3], rtol=1e-6)
    assert 0.05 < results[0][2].mean() < 0.95  # the sphere shadows part of the room


@pytest.mark.parametrize("scale", SCALES)
def test_no_light_leaks_through_a_thin_closed_wall(scale):
    # A closed room with walls 1/1000 of its size thick: two closed boxes.
    rng = np.random.default_rng(8)
    inner, outer = box(1.0 * scale, inward=True), box(1.001 * scale)
    rc = RayCaster([inner, outer])
    p, ng, h = surface_points(rc, rng, 50_000, radius=0.0, scale=scale)
    assert (h.geom == 0).all()
    away = rng.normal(size=(len(p), 3))
    lights = scale * away / np.abs(away).max(axis=1, keepdims=True) * rng.uniform(1.01, 3, (len(p), 1))
    assert not rc.visible(p, ng, lights).any()
    # Toward the outside along grazing and other directions, too.
    w = hemisphere_dirs(rng, outward(p, ng))
    assert not rc.visible_dirs(p, ng, w).any()
    assert not rc.visible_dirs(p, ng, -w).any()


@pytest.mark.parametrize("scale", SCALES)
def test_a_target_on_a_surface_is_visible_from_a_point_facing_it(scale):
    # Inside a convex room every two points on different walls see each other.
    rng = np.random.default_rng(9)
    rc = RayCaster([box(scale, inward=True)])
    p, ng, h = surface_points(rc, rng, 40_000, radius=0.0, scale=scale)
    q, _, hq = surface_points(rc, rng, 40_000, radius=0.0, scale=scale)
    w = unit(q - p)
    # Facing: each sees the other's wall at more than a grazing angle (0.01 rad).
    facing = (np.einsum("ij,ij->i", ng, w) > 0.01) & (np.einsum("ij,ij->i", hq.ng, -w) > 0.01)
    assert facing.mean() > 0.7
    p, ng, q = p[facing], ng[facing], q[facing]
    assert rc.visible(p, ng, q).all()
    assert rc.visible(q, hq.ng[facing], p).all()
    assert rc.visible(p, -ng, q).all()  # the normal's sign is irrelevant
    # A light exactly on the wall and the point itself as target.
    assert rc.visible(p, ng, p).all()


def test_spawn_moves_toward_the_side_of_the_direction():
    rc = RayCaster([quad(z=0.0)])
    p = np.zeros((3, 3))
    ng = np.tile([0, 0, 2.0], (3, 1))  # not unit: normalized
    d = np.array([[1, 0, 1.0], [1, 0, -1], [1, 0, 0]])
    o = rc.spawn(p, ng, d)
    assert o[0, 2] > 0 and o[1, 2] < 0 and o[2, 2] > 0
    np.testing.assert_array_equal(o[:, :2], 0)
    # Away from the frame origin, 2^-15 of the point's largest coordinate,
    # on this quad as on one 10^4 times larger (the offset is the point's,
    # not the scene's).
    p[:, 0] = 3.0
    big = RayCaster([(quad()[0] * 1e4, quad()[1])])
    np.testing.assert_array_equal(big.spawn(p, ng, d), rc.spawn(p, ng, d))
    np.testing.assert_array_equal(rc.spawn(p, ng, d)[:, 2], [3 * 2.0**-15, -3 * 2.0**-15, 3 * 2.0**-15])


# ----------------------------------------------------------------------
# boundary


def test_empty_input_and_empty_scene():
    rc = RayCaster([icosphere(1)])
    e = np.zeros((0, 3))
    h = rc.intersect(e, e)
    assert isinstance(h, Hits) and h.t.shape == (0,) and h.ng.shape == (0, 3) and h.prim.dtype == np.int64
    assert rc.occluded(e, e).shape == (0,)
    assert rc.hit_points(h).shape == (0, 3)
    assert rc.spawn(e, e, e).shape == (0, 3)
    assert rc.visible(e, e, e).shape == (0,) and rc.visible_dirs(e, e, e).dtype == bool
    nothing = RayCaster([])
    o, d = np.zeros((2, 3)), np.array([[0, 0, 1.0], [1, 0, 0]])
    assert not nothing.intersect(o, d).hit.any()
    assert not nothing.occluded(o, d).any()
    assert nothing.visible(o, d, o + 1).all() and nothing.visible_dirs(o, d, d).all()


GOOD = np.array([[0, 0, -3.0], [0, 0, -3]])
UP = np.array([[0, 0, 1.0], [0, 0, 1]])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda rc: rc.intersect(GOOD[:, :2], UP), "origins must have shape"),
        (lambda rc: rc.intersect(GOOD, UP[0]), "directions must have shape"),
        (lambda rc: rc.intersect([[0, 0, np.nan], [0, 0, 0]], UP), "origins must be finite"),
        (lambda rc: rc.occluded([[0, 0, np.inf], [0, 0, 0]], UP), "origins must be finite"),
        (lambda rc: rc.intersect(GOOD, [[0, 0, np.nan], [0, 0, 1]]), "directions must be finite"),
        (lambda rc: rc.intersect(GOOD, [[0, 0, 0], [0, 0, 1]]), "directions must be non-zero"),
        (lambda rc: rc.occluded(GOOD, [[0, 0, 1], [0, 0, 0]]), "directions must be non-zero"),
        (lambda rc: rc.intersect(GOOD, UP[:1]), "same number of rows"),
        (lambda rc: rc.occluded(GOOD, UP, tmax=-1.0), r"tmax must be in \[0, inf\]"),
        (lambda rc: rc.occluded(GOOD, UP, tmax=[1.0, np.nan]), r"tmax must be in \[0, inf\]"),
        (lambda rc: rc.occluded(GOOD, UP, tmax=[1.0, 2.0, 3.0]), "tmax must be a scalar or have shape"),
        (lambda rc: rc.intersect(GOOD, "up"), "directions must be numeric"),
        (lambda rc: rc.intersect(GOOD * 1e39, UP), "origins must lie within float32 range"),
        (lambda rc: rc.spawn(GOOD, [[0, 0, 0], [0, 0, 1]], UP), "ng must be non-zero"),
        (lambda rc: rc.spawn(GOOD, UP, [[0, 0, 1], [0, 0, 0]]), "directions must be non-zero"),
        (lambda rc: rc.visible(GOOD, UP, [[0, 0, 1], [0, np.nan, 0]]), "targets must be finite"),
        (lambda rc: rc.visible([[np.inf, 0, 0], [0, 0, 0]], UP, GOOD), "points must be finite"),
        (lambda rc: rc.visible_dirs(GOOD, UP, UP[:1]), "same number of rows"),
        (lambda rc: rc.hit_points("hits"), "hits must be a Hits"),
        (
            lambda rc: rc.hit_points(
                Hits(np.zeros(1), np.zeros(1, int), np.array([5]), np.zeros(1), np.zeros(1), np.zeros((1, 3)))
            ),
            "must index this caster's meshes",
        ),
    ],
)
def test_bad_inputs_raise_value_error(call, match):
    rc = RayCaster([icosphere(1)])
    with pytest.raises(ValueError, match=match):
        call(rc)


@pytest.mark.parametrize(
    "meshes, kwargs, match",
    [
        ([(np.zeros((3, 3)), [[0, 1, 3]])], {}, r"meshes\[0\] faces must index its 3 vertices"),
        ([(np.zeros((3, 3)), [[0.0, 1, 2]])], {}, r"meshes\[0\] faces must be integers"),
        ([(np.zeros((3, 3)), [[0, 1]])], {}, r"meshes\[0\] faces must have shape"),
        ([(np.full((3, 3), np.nan), [[0, 1, 2]])], {}, r"meshes\[0\] vertices must be finite"),
        ([(np.zeros((3, 2)), [[0, 1, 2]])], {}, r"meshes\[0\] vertices must have shape"),
        ([icosphere(1), "mesh"], {}, r"meshes\[1\] must be a \(vertices, faces\) pair"),
        ([icosphere(1)], {"threads": 0}, "threads must be a positive integer"),
        ([icosphere(1)], {"chunk": 0}, "chunk must be a positive integer"),
    ],
)
def test_bad_meshes_raise_value_error(meshes, kwargs, match):
    with pytest.raises(ValueError, match=match):
        RayCaster(meshes, **kwargs)


# ----------------------------------------------------------------------
# threads and chunks


def test_results_are_bit_identical_for_any_threads_and_chunk():
    rng = np.random.default_rng(10)
    meshes = [icosphere(3), (box(2.0, inward=True)[0], box(2.0, inward=True)[1])]
    casters = [
        RayCaster(meshes, threads=1),
        RayCaster(meshes, threads=2, chunk=1000),
        RayCaster(meshes, threads=2, chunk=7777),
        RayCaster(meshes, threads=3, chunk=4096),
    ]
    n = 30_000
    o = rng.uniform(-1.9, 1.9, (n, 3))
    d = rng.normal(size=(n, 3)) * rng.uniform(0.1, 10, (n, 1))
    tmax = rng.uniform(0, 3, n)
    ref = None
    for rc in casters:
        h = rc.intersect(o, d, tmax=tmax)
        p = rc.hit_points(h)
        ok = h.hit
        out = (
            h.t, h.prim, h.geom, h.u, h.v, h.ng, p,
            rc.occluded(o, d), rc.occluded(o, d, tmax),
            rc.spawn(p[ok], h.ng[ok], d[ok]),
            rc.visible(p[ok], h.ng[ok], o[ok]),
            rc.visible_dirs(p[ok], h.ng[ok], d[ok]),
        )
        if ref is None:
            ref = out
            assert 0.2 < ok.mean() < 1 and 0.1 < out[8].mean() < 0.9
            continue
        for a, b in zip(out, ref):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a.view(np.uint8), b.view(np.uint8))
