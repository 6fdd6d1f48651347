"""Ray casting on triangle meshes: the lab's one wrapper of Embree (embreex).

The public API is float64 in world units; Embree works in float32 on a
copy of the scene in a frame of its own: shifted so that its origin is the
point of the scene's bounding box nearest the world origin (the world
origin itself when the box contains it) and scaled to unit diagonal, so a
scene modelled in millimetres or in kilometres traces alike. The shift
never costs precision: ``|p_c - origin_c| <= |p_c|`` and ``<= extent_c``
for every point of the box, so a point keeps the float32 precision of its
own coordinates, ``2^-24 |p_c - origin_c|`` world units, at least that of
float32 world coordinates, however large the scene around it (a frame
centred on the box would put a small object near the origin ``2^-25 D``
off, D the distance of a far-away object). Everything a caller gets back
that Embree computes only coarsely is redone in float64: geometric normals
come from the float64 vertices and hit points from the barycentrics
(:meth:`RayCaster.hit_points`), so a hit point lies on the float64
triangle to float64 rounding; only Embree's float32 copy of the triangle
and of the rays differ from it, each by its own coordinates' rounding.

Rays that start on a surface (shadow rays, visibility tests) must leave it
without hitting that copy again; :meth:`RayCaster.spawn` moves their
origins off the surface by a bound on the point's own float32 error, in the
style of Wächter and Binder (2019) and pbrt-v4's error bounds: 512
half-ulps of its largest coordinate in Embree's frame, ``2^-15 max_c |p_c -
origin_c|`` (rounding of the origin and of the vertices of triangles no
larger than the point's distance from the frame origin, and Embree's
float32 test on them, with a wide margin), plus one floor for the few
triangles much larger than their distance from the frame origin (a ground
plane through it), from each triangle's own coordinates along its normal
(:func:`_large_triangle_floor`). Neither depends on the extent of the
scene: a 1 m wall on a 2 km ground occludes as it does alone.
:meth:`RayCaster.visible` also stops a segment short of its target, by that
bound there plus a relative epsilon, so a target lying on a surface counts
as visible.

Embree is called through its C API (:mod:`radiometry.embree`, on the
library embreex ships): one compiled kernel (:mod:`radiometry.jit`) per
query validates each float64 ray, turns it into a float32 ray of the unit
scene, traces it in a packet of 8 and stores the float64 result, in one
pass with no temporaries. Batches are split into slices that the calling
thread and a pool's workers claim in turn (a guided schedule,
:func:`_chunks`); the kernels
release the GIL. Rays are independent, so results are bit-identical for
every thread count and chunk size.

On one thread the float64 API runs at 0.97-1.04x raw embreex ``run()``
for closest hits and 0.99-1.35x for occlusion, where packets pay most; on
two threads at 1.87-2.58x raw single-thread speed over 25 runs
(``experiments/bench_rays.py``, a 2-vCPU machine; the calling thread
traces too, see :meth:`RayCaster._map`). Before the kernels
called Embree themselves, embreex's ``run()`` traced one ray at a time
into arrays of its own, and the conversions around it held the wrapper to
0.87-0.96x on one thread and 1.6-1.8x on two.

References
----------
.. [1] C. Wächter and N. Binder, "A Fast and Robust Method for Avoiding
   Self-Intersection", in *Ray Tracing Gems*, ch. 6, Apress, 2019.
.. [2] I. Wald, S. Woop, C. Benthin, G. S. Johnson, M. Ernst, "Embree: A
   Kernel Framework for Efficient CPU Ray Tracing", ACM TOG 33(4), 2014.
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from . import embree
from .embree import (
    DIR_X, DIR_Y, DIR_Z, GEOM_ID, INST_ID, INVALID_ID, LANES, ORG_X, ORG_Y, ORG_Z, PRIM_ID, TFAR, U, V,
)
from .jit import kernel
from .validation import as_array, as_directions, as_vectors, describe, positive_int

__all__ = ["Hits", "RayCaster"]

# Origin offset, after Wächter & Binder (2019): 2^-15 max_c |p_c - origin_c|,
# 512 half-ulps of the point's largest coordinate in Embree's frame. It covers
# the rounding of the origin (one half-ulp per coordinate), of the vertices
# of every triangle no larger than its distance from the frame origin (the
# same, at most twice over) and the few roundings of Embree's float32
# ray-triangle test on those magnitudes, with a margin of ~10x that also
# covers thin triangles and normals (vertex, user) tilted from the face's.
_OFFSET_REL = 2.0**-15
# A triangle's own bound along its normal, 32 half-ulps of its coordinates
# there (:func:`_large_triangle_floor`): vertex and origin rounding and the
# test's arithmetic, each a few half-ulps of those magnitudes (pbrt-v4 bounds
# a triangle hit by gamma(7) of them).
_TRIANGLE_REL = 2.0**-19
# The least offset, in units of Embree's frame: an origin exactly at the frame
# origin on a plane through it (no float32 error at all) still leaves it.
_LEAST_OFFSET = 2.0**-64

# A segment to a target also stops this fraction of its length short, like
# pbrt's ShadowEpsilon (1e-4): the float32 ray's end is off by about 1e-7 of
# its length, which a surface met at a grazing angle a turns into 1e-7 / a
# along the ray, so targets on surfaces seen down to a ~ 1e-3 rad stay visible.
_SHADOW_EPS = 2.0**-13

# The smallest slice a thread claims, unless ``chunk`` is smaller: its
# ~0.7 ms of tracing dwarfs the ~30 us of Python a slice costs.
_MIN_CHUNK = 4096

_F32_MAX = float(np.finfo(np.float32).max)
_F64_MAX = float(np.finfo(np.float64).max)
_F64_TINY = float(np.finfo(np.float64).tiny)

# A triangle whose edges make an angle below ~1e-15 rad is zero-area to
# float64 precision: its normal would be rounding noise.
_DEGENERATE_SIN = 8 * np.finfo(np.float64).eps


@dataclass(frozen=True, eq=False)  # eq on arrays would be ambiguous
class Hits:
    """Closest hits of a batch of rays.

    Attributes
    ----------
    t : (N,) float64
        Distance along the unit ray direction, world units; ``inf`` on a miss.
    prim : (N,) int64
        Triangle index within its mesh (the caller's face index); -1 on a miss.
    geom : (N,) int64
        Mesh index, in the order the meshes were given to :class:`RayCaster`;
        -1 on a miss.
    u, v : (N,) float64
        Barycentric coordinates of the hit, ``p = (1-u-v) v0 + u v1 + v v2``
        with the face's vertices in the caller's order; 0 on a miss. They
        carry float32 precision (Embree's).
    ng : (N, 3) float64
        Unit geometric normal in world space, oriented as
        ``(v1 - v0) x (v2 - v0)``, computed in float64 from the float64
        vertices; zeros on a miss.
    """

    t: np.ndarray
    prim: np.ndarray
    geom: np.ndarray
    u: np.ndarray
    v: np.ndarray
    ng: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """``(N,) bool``: whether each ray hit a surface."""
        return self.geom >= 0


class RayCaster:
    """Closest-hit and occlusion queries on a set of triangle meshes.

    Parameters
    ----------
    meshes : sequence
        Each item is a ``(vertices, faces)`` pair, ``vertices (V, 3) float``
        in world units and ``faces (F, 3) int`` indexing into them, or a
        :class:`trimesh.Trimesh`. Degenerate (zero-area) triangles are kept
        out of Embree, since no ray can hit them, but ``Hits.prim`` still
        refers to the caller's face indices.
    threads : int, optional
        Threads tracing a batch larger than ``chunk``: the caller and
        ``threads - 1`` pool workers; default ``os.cpu_count()``. Results
        do not depend on it.
    chunk : int, optional
        Rays per chunk (default 65536): the unit of work of a thread and
        the bound on the size of temporaries. Results do not depend on it.

    Attributes
    ----------
    origin : (3,) float64
        Origin of Embree's float32 frame, world units: the point of the
        bounding box of the non-degenerate triangles nearest the world
        origin (zeros when the box contains it, or for an empty scene).
    scale : float
        World units per unit of that frame: the box's diagonal (1 for an
        empty scene), so that a scene scaled by any factor is traced alike.

    Raises
    ------
    ValueError
        If a mesh is malformed (shapes, non-finite vertices, non-integer or
        out-of-range face indices), or ``threads`` or ``chunk`` is not a
        positive integer.
    """

    def __init__(self, meshes, *, threads: int | None = None, chunk: int = 65536):
        self._threads = positive_int("threads", (os.cpu_count() or 1) if threads is None else threads)
        self._chunk = positive_int("chunk", chunk)
        self._pool = None
        self._pool_lock = threading.Lock()

        parts = [_mesh_arrays(i, mesh) for i, mesh in enumerate(meshes)]
        kept = [_nondegenerate(vertices, faces) for vertices, faces in parts]
        corners = np.concatenate(
            [v[f[keep]].reshape(-1, 3) for (v, f), keep in zip(parts, kept)] + [np.empty((0, 3))]
        )
        if len(corners):
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            # The box's point nearest the world origin, not its centre: a
            # far-away object then moves no point's float32 grid, and
            # |p - origin| <= |p| keeps every point at least as precise as
            # float32 world coordinates (and within the box's extent).
            self.origin = np.clip(0.0, lo, hi)
            self.scale = float(np.linalg.norm(hi - lo))
        else:
            self.origin = np.zeros(3)
            self.scale = 1.0
        self._inv_scale = 1.0 / self.scale
        self._least_offset = _LEAST_OFFSET * self.scale

        self._build_face_tables(parts)
        self._build_embree(parts, kept)

    # ------------------------------------------------------------------
    # construction

    def _build_face_tables(self, parts):
        """Caller-indexed faces and float64 vertices, for :meth:`hit_points`.

        A zero vertex and a face made of it are appended, and the face
        offsets are padded so that ``base[-1] + (-1)`` lands on that face:
        a miss (geom = prim = -1) then reads the zero face without a mask.
        """
        vertex_base = np.cumsum([0] + [len(v) for v, _ in parts])
        self._face_counts = np.array([len(f) for _, f in parts], dtype=np.int64)
        self._vertices = np.concatenate([v for v, _ in parts] + [np.zeros((1, 3))])
        sentinel = np.full((1, 3), vertex_base[-1], dtype=np.int64)
        self._faces = np.concatenate([f + vertex_base[i] for i, (_, f) in enumerate(parts)] + [sentinel])
        self._face_base = _padded_offsets(self._face_counts)

    def _build_embree(self, parts, kept):
        """The float32 unit scene and the tables that map Embree's ids back.

        Embree numbers the meshes it holds and the triangles within each;
        ``_tri_*`` hold, per Embree triangle, the caller's face index, mesh
        index and float64 unit normal, with one trailing sentinel row
        (-1, -1, 0) reached by a miss through the same padding trick as in
        :meth:`_build_face_tables`.
        """
        # Robust mode costs 15-25 % of the speed but lets ~5x fewer rays aimed
        # at shared edges and vertices slip between the triangles (12 vs 2
        # in 3900 such rays on an icosphere): no light leaks through seams.
        prims, geoms, normals, counts, unit_meshes = [], [], [], [], []
        floor = 0.0
        for index, ((vertices, faces), keep) in enumerate(zip(parts, kept)):
            if not keep.any():
                continue
            face_ids = np.flatnonzero(keep)
            tri = faces[face_ids]
            used, local = np.unique(tri, return_inverse=True)
            unit = np.empty((len(used), 3), dtype=np.float32)
            np.multiply(vertices[used] - self.origin, self._inv_scale, out=unit, casting="same_kind")
            unit_meshes.append((unit, local.reshape(-1, 3)))
            v0, v1, v2 = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
            cross = np.cross(v1 - v0, v2 - v0)
            normals.append(cross / np.linalg.norm(cross, axis=1)[:, None])
            floor = max(floor, _large_triangle_floor(v0 - self.origin, v1 - self.origin, v2 - self.origin,
                                                     normals[-1]))
            prims.append(face_ids)
            geoms.append(np.full(len(face_ids), index))
            counts.append(len(face_ids))
        self._embree = embree.Scene(unit_meshes)
        self._emb_base = _padded_offsets(counts)
        self._tri_prim = np.concatenate(prims + [[-1]]).astype(np.int64)
        self._tri_geom = np.concatenate(geoms + [[-1]]).astype(np.int64)
        self._tri_ng = np.concatenate(normals + [np.zeros((1, 3))])
        # What the offset kernels take after the points: frame origin, floor, least offset.
        self._offset_args = (self.origin, floor, self._least_offset)

    # ------------------------------------------------------------------
    # queries

    def intersect(self, origins, directions, tmax=None) -> Hits:
        """Closest hit of each ray.

        Parameters
        ----------
        origins : (N, 3) float
            Ray origins, world units.
        directions : (N, 3) float
            Ray directions, any non-zero length (normalized here in float64).
        tmax : float or (N,) float, optional
            Largest distance searched, world units, ``>= 0``; ``inf``
            allowed. Default: unbounded.

        Returns
        -------
        Hits
            ``t`` is measured along the unit direction.

        Raises
        ------
        ValueError
            On shapes other than ``(N, 3)``, mismatched ``N``, non-finite
            values, zero directions or negative ``tmax``.
        """
        o, d, tmax = self._check_rays(origins, directions, tmax)
        n = len(o)
        hits = _empty_hits(n)

        def work(s):
            status = _trace_hits(
                embree.INTERSECT8, self._embree.handle, *embree.packet(), o[s], d[s],
                tmax if len(tmax) == 1 else tmax[s], self.origin, self._inv_scale, self.scale, self._emb_base,
                self._tri_prim, self._tri_geom, self._tri_ng,
                hits.t[s], hits.prim[s], hits.geom[s], hits.u[s], hits.v[s], hits.ng[s],
            )
            self._ray_error(status, o[s], d[s])

        self._map(work, n)
        return hits

    def occluded(self, origins, directions, tmax=None) -> np.ndarray:
        """Whether any surface lies on each ray within ``tmax``.

        Parameters
        ----------
        origins : (N, 3) float
            Ray origins, world units.
        directions : (N, 3) float
            Ray directions, any non-zero length.
        tmax : float or (N,) float, optional
            Segment length, world units, ``>= 0``; ``inf`` allowed.
            Default: unbounded.

        Returns
        -------
        (N,) bool
            True where a surface is hit at a distance in ``[0, tmax]``
            (to float32 precision).

        Raises
        ------
        ValueError
            As :meth:`intersect`.
        """
        o, d, tmax = self._check_rays(origins, directions, tmax)
        out = np.empty(len(o), dtype=bool)

        def work(s):
            status = _trace_occluded(
                embree.OCCLUDED8, self._embree.handle, *embree.packet(), o[s], d[s],
                tmax if len(tmax) == 1 else tmax[s], self.origin, self._inv_scale, out[s],
            )
            self._ray_error(status, o[s], d[s])

        self._map(work, len(o))
        return out

    def hit_points(self, hits: Hits) -> np.ndarray:
        """Hit positions recomputed in float64 from the barycentrics.

        ``p = (1-u-v) v0 + u v1 + v v2`` with the float64 vertices lies on
        the float64 triangle to rounding, whereas ``o + t d`` carries the
        float32 error of ``t``.

        Parameters
        ----------
        hits : Hits
            From :meth:`intersect` on this caster (misses allowed).

        Returns
        -------
        (N, 3) float64
            Positions, world units; zeros on a miss.

        Raises
        ------
        ValueError
            If ``hits`` is not a :class:`Hits` or its indices do not refer to
            this caster's meshes.
        """
        if not isinstance(hits, Hits):
            raise ValueError(f"hits must be a Hits, got {type(hits).__name__}")
        geom = np.asarray(hits.geom)
        prim = np.asarray(hits.prim)
        if geom.ndim != 1 or geom.dtype.kind not in "iu" or prim.dtype.kind not in "iu":
            raise ValueError("hits.geom and hits.prim must be integer arrays of shape (N,)")
        n = len(geom)
        if prim.shape != (n,) or np.shape(hits.u) != (n,) or np.shape(hits.v) != (n,):
            raise ValueError("hits.geom, hits.prim, hits.u and hits.v must all have shape (N,)")
        geom, prim = _int64_indices(geom), _int64_indices(prim)
        u = np.ascontiguousarray(as_array("hits.u", hits.u, finite=False))
        v = np.ascontiguousarray(as_array("hits.v", hits.v, finite=False))
        out = np.empty((n, 3))
        status = []

        def work(s):
            status.append(
                _hit_points(geom[s], prim[s], u[s], v[s], self._face_counts, self._face_base, self._faces,
                            self._vertices, out[s])
            )

        self._map(work, n)
        # The index check comes first whichever chunk failed, as before u and v.
        if any(code & _BAD_INDEX for code in status):
            raise ValueError("hits.geom and hits.prim must index this caster's meshes (or be -1 together)")
        if any(status):  # _BAD_UV
            as_array("hits.u", u)
            as_array("hits.v", v)
        return out

    def spawn(self, points, ng, directions) -> np.ndarray:
        """Ray origins moved off the surface toward where the rays go.

        Each point moves along ``+ng`` or ``-ng``, whichever side
        ``directions`` points into (``+ng`` when tangent), by
        ``2^-15 max_c |p_c - origin_c| + floor``: a bound on the point's
        float32 error in the frame Embree traces, after Wächter and Binder,
        where ``floor`` covers triangles much larger than their distance
        from ``origin`` (zero unless one passes near it, and only along
        its normal: a flat ground through the origin adds nothing). Neither
        term depends on the scene's extent.

        Parameters
        ----------
        points : (N, 3) float
            Points on surfaces, world units, ideally from :meth:`hit_points`
            (``o + t d`` may be farther off the surface than the offset).
        ng : (N, 3) float
            Geometric normals at the points, non-zero (normalized here).
        directions : (N, 3) float
            Directions the spawned rays will take, non-zero.

        Returns
        -------
        (N, 3) float64
            Offset origins, world units.

        Raises
        ------
        ValueError
            On bad shapes, non-finite values or zero vectors.

        References
        ----------
        .. [1] Wächter and Binder (2019), Ray Tracing Gems ch. 6.
        """
        p = _points("points", points)
        n = _normals("ng", ng)
        d = _normals("directions", directions, normalize=False)
        _same_length(points=p, ng=n, directions=d)
        return self._spawn(p, n, d)

    def visible(self, points, ng, targets) -> np.ndarray:
        """Whether the segment from each surface point to its target is clear.

        The segment starts at the offset origin (:meth:`spawn`) and stops
        short of the target by the float32 error bound there (as
        :meth:`spawn`'s at the target), plus ``2^-13 |q - o|`` (pbrt's shadow
        epsilon), so a target on a surface (a light on a wall, a point seen
        by a camera) is visible as long as that surface is not seen at a
        grazing angle below about 1e-3 rad. The price is that an occluder
        within that distance of the target is missed. The point's own
        surface never occludes: whether the target is in front of it is the
        cosine term's business.

        Parameters
        ----------
        points : (N, 3) float
            Points on surfaces, world units.
        ng : (N, 3) float
            Geometric normals at the points, non-zero.
        targets : (N, 3) float
            Segment ends, world units.

        Returns
        -------
        (N,) bool
            True where nothing lies between point and target (also where
            they coincide).

        Raises
        ------
        ValueError
            On bad shapes, non-finite values or zero normals.
        """
        p = _points("points", points)
        n = _normals("ng", ng)
        q = _points("targets", targets)
        _same_length(points=p, ng=n, targets=q)
        return self._visible(p, n, q)

    def visible_dirs(self, points, ng, directions) -> np.ndarray:
        """Whether the ray from each surface point along its direction escapes.

        Parameters
        ----------
        points : (N, 3) float
            Points on surfaces, world units.
        ng : (N, 3) float
            Geometric normals at the points, non-zero.
        directions : (N, 3) float
            Ray directions, non-zero.

        Returns
        -------
        (N,) bool
            True where the ray from the offset origin (:meth:`spawn`) hits
            nothing out to infinity.

        Raises
        ------
        ValueError
            On bad shapes, non-finite values or zero vectors.
        """
        p = _points("points", points)
        n = _normals("ng", ng)
        d = _normals("directions", directions)
        _same_length(points=p, ng=n, directions=d)
        return self._visible_dirs(p, n, d)

    # ------------------------------------------------------------------
    # unvalidated queries, for callers inside the library

    def _visible(self, p, n, q) -> np.ndarray:
        """:meth:`visible` on arguments it would accept unchanged.

        ``p``, ``n``, ``q``: ``(N, 3) float64``, finite, ``n`` unit (as
        :meth:`visible` normalizes it). Only origins pushed out of float32
        range by the offset are still caught.
        """
        return self._shadow(p, n, q, True)

    def _visible_dirs(self, p, n, d) -> np.ndarray:
        """:meth:`visible_dirs` on arguments it would accept unchanged.

        ``p``, ``n``, ``d``: ``(N, 3) float64``, finite, ``n`` and ``d``
        unit (as :meth:`visible_dirs` normalizes them).
        """
        return self._shadow(p, n, d, False)

    # ------------------------------------------------------------------
    # internals

    def _check_rays(self, origins, directions, tmax):
        """Shapes and ``tmax`` up front; finiteness per chunk (see _ray_error).

        ``tmax`` comes back as ``(N,)``, or ``(1,)`` for a scalar or None
        (inf), so that one kernel signature serves all three.
        """
        o = _rows("origins", origins)
        d = _rows("directions", directions)
        _same_length(origins=o, directions=d)
        if tmax is None:
            return o, d, np.full(1, np.inf)
        t = as_array("tmax", tmax, finite=False)
        scalar = t.ndim == 0
        if scalar:
            t = np.broadcast_to(t, (len(o),))
        elif t.shape != (len(o),):
            raise ValueError(f"tmax must be a scalar or have shape ({len(o)},), got shape {t.shape}")
        bad = ~(t >= 0)  # catches NaN too
        if bad.any():
            raise ValueError(f"tmax must be in [0, inf], got {t[bad][0]} in {describe(t)}")
        return o, d, np.array(t[:1]) if scalar else np.ascontiguousarray(t)

    def _ray_error(self, status, o, d):
        """Raise for the first kind of bad ray a tracing kernel's ``status`` flags.

        Origins non-finite or beyond float32 range of the unit scene come
        first, then non-finite or zero directions; only a failure pays for
        finding the culprit.
        """
        if status & _BAD_ORIGIN:
            self._origin_error("origins", o)
        if status & _BAD_DIRECTION:
            as_vectors("directions", d)
            as_directions("directions", d[np.abs(d).max(axis=1) == 0])

    def _origin_error(self, name, o):
        """Raise for origins not finite or beyond float32 range of the unit scene."""
        as_vectors(name, o)
        raise ValueError(
            f"{name} must lie within float32 range of the scene, |p - origin| < "
            f"{_F32_MAX * self.scale:g}, got {describe(o)}"
        )

    def _spawn(self, p, n, d) -> np.ndarray:
        """:meth:`spawn` on validated ``(N, 3)`` arrays, ``n`` unit."""
        p, n, d = _c64(p), _c64(n), _c64(d)
        out = np.empty_like(p)

        def work(s):
            _offset_origins(p[s], n[s], d[s], *self._offset_args, out[s])

        self._map(work, len(p))
        return out

    def _shadow(self, p, n, w, segment) -> np.ndarray:
        """:meth:`_visible` (``segment``, ``w`` targets) or :meth:`_visible_dirs` (``w`` unit directions)."""
        p, n, w = _c64(p), _c64(n), _c64(w)
        out = np.empty(len(p), dtype=bool)

        def work(s):
            ps, ns, ws = p[s], n[s], w[s]
            if not _trace_shadow(embree.OCCLUDED8, self._embree.handle, *embree.packet(), ps, ns, ws, segment,
                                 *self._offset_args, self._inv_scale, out[s]):
                o = np.empty_like(ps)
                _offset_origins(ps, ns, ws - ps if segment else ws, *self._offset_args, o)
                self._origin_error("points", o)

        self._map(work, len(p))
        return out

    def _map(self, work, n):
        """Run ``work(slice)`` over ``[0, n)`` in chunks, on the pool if it pays.

        The calling thread and ``threads - 1`` pool workers claim chunks in
        order from one list until it runs out, and an exception of the
        earliest failing chunk is the one raised, so errors do not depend on
        the timing of the threads either. The caller works rather than
        waits: with it blocked on ``threads`` pool workers, in 7 of 22 runs
        of ``experiments/bench_rays.py --quick`` (2 vCPUs) one case's
        2-thread speed fell to 1.5-1.75x raw single-thread (in the dip
        timed per thread, one worker traced at 6.4 Mrays/s, the other at
        9.1); with the caller working, none of 22 runs fell below 1.87x.
        """
        if n == 0:
            return
        slices = _chunks(n, self._chunk, self._threads)
        if len(slices) == 1 or self._threads == 1:
            for s in slices:
                work(s)
            return
        with self._pool_lock:  # render tiles share one caster from several threads
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=self._threads - 1, thread_name_prefix="rays")
        claim, lock, failures = iter(enumerate(slices)), threading.Lock(), []

        def worker():
            while True:
                with lock:
                    index, s = next(claim, (None, None))
                if s is None:
                    return
                try:
                    work(s)
                except Exception as exc:  # noqa: BLE001 -- re-raised below, earliest chunk first
                    failures.append((index, exc))

        futures = [self._pool.submit(worker) for _ in range(min(self._threads, len(slices)) - 1)]
        worker()
        for future in futures:
            future.result()
        if failures:
            raise min(failures, key=lambda f: f[0])[1]


def _chunks(n, chunk, threads) -> list[slice]:
    """Guided schedule: slices of ``[0, n)`` shrinking from ``chunk`` rays.

    On one thread, or for a batch of at most ``chunk`` rays, slices of
    ``chunk``: a render's tiles already keep the threads busy, and handing
    their batches to the pool cost 5-15 % of a render. Otherwise each slice takes
    ``1 / (2 threads)`` of the rays still unclaimed, at most ``chunk`` and
    at least ``_MIN_CHUNK`` (or ``chunk`` if smaller), as OpenMP's guided
    schedule: few large slices first, small ones last, so that a thread
    that drew the slower rays (grazing ones, a dense part of the mesh) is
    not left finishing alone. Equal slices of 48568 shadow rays on a
    327680-triangle sphere took 9.7-12.2 ms each, which kept 2 threads
    at 1.75x one thread; halves ran at 1.93x (``experiments/bench_rays.py``).
    """
    out, start = [], 0
    while start < n:
        left = n - start
        size = chunk if threads == 1 or n <= chunk else min(chunk, max(_MIN_CHUNK, -(-left // (2 * threads))))
        out.append(slice(start, min(start + size, n)))
        start += size
    return out


def _empty_hits(n) -> Hits:
    """Uninitialised :class:`Hits` of ``n`` rays, its six fields views of one block.

    One allocation instead of six: a block of 4 MiB or more is one that
    numpy asks the kernel to back with huge pages, and one that glibc keeps
    for reuse once freed, where six 2 MiB arrays go back to the OS and
    fault in afresh, 4 KiB at a time, on every call (3000 faults, 4 ms of
    a 50 ms call at 512^2 rays, measured by ``experiments/bench_rays.py``).
    """
    block = np.empty(8 * n)
    return Hits(
        t=block[:n],
        prim=block[n : 2 * n].view(np.int64),
        geom=block[2 * n : 3 * n].view(np.int64),
        u=block[3 * n : 4 * n],
        v=block[4 * n : 5 * n],
        ng=block[5 * n :].reshape(n, 3),
    )


def _padded_offsets(counts) -> np.ndarray:
    """Start of each block in a concatenation, then ``total + 1``.

    Indexing with block -1 gives ``total + 1``; adding item -1 gives
    ``total``, the sentinel row appended after the blocks.
    """
    counts = np.asarray(counts, dtype=np.int64)
    return np.append(np.cumsum(counts) - counts, counts.sum() + 1)


def _rows(name, value) -> np.ndarray:
    """C-contiguous float64 ``(N, 3)``, shape checked only (finiteness is checked per chunk)."""
    arr = as_array(name, value, finite=False)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _int64_indices(arr) -> np.ndarray:
    """C-contiguous int64 indices; uint64 values beyond int64 clip (stay out of range) rather than wrap."""
    if arr.dtype == np.uint64:
        arr = np.minimum(arr, np.iinfo(np.int64).max)
    return np.ascontiguousarray(arr, dtype=np.int64)


def _c64(arr) -> np.ndarray:
    """The C-contiguous float64 array the kernels take (no copy if it is one)."""
    return np.ascontiguousarray(arr, dtype=np.float64)


def _points(name, value) -> np.ndarray:
    """Finite float64 ``(N, 3)``."""
    return _two_d(name, as_vectors(name, value))


def _normals(name, value, *, normalize=True) -> np.ndarray:
    """Finite, non-zero float64 ``(N, 3)``, unit length by default."""
    return _two_d(name, as_directions(name, value, normalize=normalize))


def _two_d(name, arr) -> np.ndarray:
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (N, 3), got shape {arr.shape}")
    return arr


def _same_length(**arrays):
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{k} {v}" for k, v in lengths.items())
        raise ValueError(f"arguments must have the same number of rows N, got {shown}")


def _mesh_arrays(index, mesh):
    """``(vertices (V, 3) float64, faces (F, 3) int64)`` of one input mesh, validated."""
    name = f"meshes[{index}]"
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        vertices, faces = mesh.vertices, mesh.faces
    else:
        try:
            vertices, faces = mesh
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be a (vertices, faces) pair or a trimesh.Trimesh, got {type(mesh).__name__}"
            ) from None
    vertices = as_vectors(f"{name} vertices", vertices)
    if vertices.ndim != 2:
        raise ValueError(f"{name} vertices must have shape (V, 3), got shape {vertices.shape}")
    faces = np.asarray(faces)
    if faces.size == 0:
        faces = np.empty((0, 3), dtype=np.int64)
    if faces.dtype.kind not in "iu":
        raise ValueError(f"{name} faces must be integers, got dtype {faces.dtype}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"{name} faces must have shape (F, 3), got shape {faces.shape}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        bad = faces[(faces < 0) | (faces >= len(vertices))][0]
        raise ValueError(f"{name} faces must index its {len(vertices)} vertices, got index {bad}")
    return vertices, faces.astype(np.int64)


def _nondegenerate(vertices, faces) -> np.ndarray:
    """``(F,) bool``: triangles of non-zero area to float64 precision."""
    v0 = vertices[faces[:, 0]]
    e1 = vertices[faces[:, 1]] - v0
    e2 = vertices[faces[:, 2]] - v0
    area2 = np.linalg.norm(np.cross(e1, e2), axis=1)
    return area2 > _DEGENERATE_SIN * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)


def _large_triangle_floor(a, b, c, normals) -> float:
    """Offset floor for triangles much larger than their distance from the frame origin, world units.

    A point ``p`` on a triangle needs ``2^-19 sum_c |n_c| max_i |v_ic|``
    (:data:`_TRIANGLE_REL`: the triangle's float32 error along its unit
    normal ``n``, from its vertices' coordinates ``v_ic`` in the frame),
    and the point's own bound already gives ``2^-15 max_c |p_c| >= 2^-15
    g``, with ``g`` the frame origin's max-norm distance from the
    triangle's bounding box. The floor is the largest shortfall over the
    triangles, so every point on every triangle is covered. It is zero
    unless a triangle passes within ~1/8 of its size of the frame origin:
    far-away objects add nothing, and a flat ground through the origin adds
    nothing either, its coordinates along its normal being ~0.

    Parameters
    ----------
    a, b, c : (T, 3) float64
        The triangles' vertices relative to the frame origin, world units.
    normals : (T, 3) float64
        Their unit normals.

    Returns
    -------
    float
        The floor, ``>= 0``, world units.
    """
    reach = np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(c))
    along = np.einsum("ij,ij->i", np.abs(normals), reach)
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    gap = np.maximum(np.maximum(lo, -hi), 0.0).max(axis=1)
    return float(np.max(_TRIANGLE_REL * along - _OFFSET_REL * gap, initial=0.0))


# ----------------------------------------------------------------------
# kernels: each builds float32 rays of the unit scene from the float64
# inputs, traces them in packets of LANES with Embree and stores float64
# results, one pass per chunk, inside the worker threads (they release the GIL)

# Status bits the kernels return (per kernel); the caller raises the matching error.
_BAD_ORIGIN = 1
_BAD_DIRECTION = 2
_BAD_INDEX = 1
_BAD_UV = 2


@kernel(inline="always")
def _unit_point(x, y, z, origin, inv_scale):
    """World point -> float32 point of the unit scene: ``(ok, x32, y32, z32)``.

    Each coordinate ``(x - origin) * inv_scale`` is computed in float64 and
    rounded once; ``ok`` is False if one is non-finite in float32 (the point
    was non-finite, or too far for float32).
    """
    x32 = np.float32((x - origin[0]) * inv_scale)
    y32 = np.float32((y - origin[1]) * inv_scale)
    z32 = np.float32((z - origin[2]) * inv_scale)
    return abs(x32) <= _F32_MAX and abs(y32) <= _F32_MAX and abs(z32) <= _F32_MAX, x32, y32, z32


@kernel(inline="always")
def _unit_ray(o, d, i, origin, inv_scale):
    """World ray ``i`` -> float32 ray of the unit scene, validated on the way.

    Parameters
    ----------
    o, d : (n, 3) float64
        Origins, world units, and directions of any non-zero length;
        not validated.
    i : int
        Row.
    origin : (3,) float64
        Origin of Embree's frame, world units.
    inv_scale : float
        1 / scene diagonal, 1 / world units.

    Returns
    -------
    status : int
        ``_BAD_ORIGIN`` if the origin is non-finite in float32 (non-finite,
        or too far for float32: the test on the float32 result catches
        both), plus ``_BAD_DIRECTION`` if the direction is non-finite or zero.
    ox, oy, oz, dx, dy, dz : float32
        ``(o - origin) * inv_scale`` and ``d / |d|``, each computed in
        float64 and rounded once.
    """
    ok, ox, oy, oz = _unit_point(o[i, 0], o[i, 1], o[i, 2], origin, inv_scale)
    status = 0 if ok else _BAD_ORIGIN
    x, y, z = d[i, 0], d[i, 1], d[i, 2]
    n2 = x * x + y * y + z * z
    # Non-finite and zero vectors have a squared norm outside the normal
    # float64 range, so one test flags them; the rows it flags that are
    # merely very long or very short are scaled by 2^-k (exactly) first.
    if not (n2 >= _F64_TINY and n2 <= _F64_MAX):
        big = max(abs(x), abs(y), abs(z))
        if x != x or y != y or z != z or not (0.0 < big <= _F64_MAX):
            status |= _BAD_DIRECTION
            x, y, z, n2 = 0.0, 0.0, 0.0, 1.0
        else:
            e = -math.frexp(big)[1]
            x, y, z = math.ldexp(x, e), math.ldexp(y, e), math.ldexp(z, e)
            n2 = x * x + y * y + z * z
    norm = math.sqrt(n2)
    return status, ox, oy, oz, np.float32(x / norm), np.float32(y / norm), np.float32(z / norm)


@kernel(inline="always")
def _set_ray(rays, ids, valid, j, ox, oy, oz, dx, dy, dz, tfar):
    """Lane ``j`` of a packet (:func:`radiometry.embree.packet`): the ray ``o + t d``, ``0 <= t <= tfar``."""
    rays[ORG_X * LANES + j] = ox
    rays[ORG_Y * LANES + j] = oy
    rays[ORG_Z * LANES + j] = oz
    rays[DIR_X * LANES + j] = dx
    rays[DIR_Y * LANES + j] = dy
    rays[DIR_Z * LANES + j] = dz
    rays[TFAR * LANES + j] = tfar
    # tnear, time, mask, id and flags keep the values packet() gave them.
    # No hit yet: Embree's API asks for geomID and instID[0] to be invalid.
    ids[GEOM_ID * LANES + j] = INVALID_ID
    ids[INST_ID * LANES + j] = INVALID_ID
    valid[j] = -1


@kernel(inline="always")
def _trace_packet(query8, scene, rays, ids, valid, o, d, tmax, b, origin, inv_scale):
    """Trace rays ``b .. b+m-1`` (:func:`_unit_ray`, limits ``tmax``) in a packet's first ``m`` lanes.

    ``query8`` is :data:`radiometry.embree.INTERSECT8` or
    :data:`radiometry.embree.OCCLUDED8`. Returns ``(status, m)``: the
    status bits and ``m = min(LANES, len(o) - b)``; a bad ray's lane and
    the lanes past ``m`` are left invalid, untraced.
    """
    status = 0
    m = min(LANES, len(o) - b)
    step = 1 if len(tmax) > 1 else 0
    for j in range(LANES):
        valid[j] = 0
        if j < m:
            bad, ox, oy, oz, dx, dy, dz = _unit_ray(o, d, b + j, origin, inv_scale)
            status |= bad
            if bad == 0:
                _set_ray(rays, ids, valid, j, ox, oy, oz, dx, dy, dz, np.float32(tmax[(b + j) * step] * inv_scale))
    query8(valid.ctypes.data, scene, rays.ctypes.data, 0)
    return status, m


@kernel
def _trace_hits(isect8, scene, rays, ids, valid, o, d, tmax, origin, inv_scale, scale,
                emb_base, tri_prim, tri_geom, tri_ng, t, prim, geom, u64, v64, ng):
    """Closest hits of world rays, as the float64 :class:`Hits` fields.

    Parameters
    ----------
    isect8, scene : :data:`radiometry.embree.INTERSECT8` and a scene handle
    rays, ids, valid
        A packet of :func:`radiometry.embree.packet`.
    o, d : (n, 3) float64
        Unvalidated origins, world units, and directions (see :func:`_unit_ray`).
    tmax : (n,) or (1,) float64
        Limits, world units, validated; a single value serves every ray.
        A finite limit beyond float32 range in the unit scene becomes inf.
    origin, inv_scale, scale
        Origin of Embree's frame, world units, and 1 / its scale and its scale.
    emb_base, tri_prim, tri_geom, tri_ng
        The tables of :meth:`RayCaster._build_embree`; a miss reaches their
        sentinel row through the padding of ``emb_base``.
    t, prim, geom, u64, v64 : (n,) float64 / int64
        Out: the :class:`Hits` fields; ``t`` inf and ``u``, ``v`` 0 on a miss.
    ng : (n, 3) float64
        Out: float64 unit normals, zeros on a miss.

    Returns
    -------
    int
        The status bits of :func:`_unit_ray` over all rays; rays with a bad
        status are not traced and their outputs are unspecified.
    """
    status = 0
    for b in range(0, len(o), LANES):
        bad, m = _trace_packet(isect8, scene, rays, ids, valid, o, d, tmax, b, origin, inv_scale)
        status |= bad
        for j in range(m):
            i = b + j
            hit = valid[j] != 0 and ids[GEOM_ID * LANES + j] != INVALID_ID
            g = np.int64(ids[GEOM_ID * LANES + j]) if hit else -1
            k = emb_base[g] + (np.int64(ids[PRIM_ID * LANES + j]) if hit else -1)
            prim[i] = tri_prim[k]
            geom[i] = tri_geom[k]
            t[i] = rays[TFAR * LANES + j] * scale if hit else np.inf
            u64[i] = rays[U * LANES + j] if hit else 0.0
            v64[i] = rays[V * LANES + j] if hit else 0.0
            for c in range(3):
                ng[i, c] = tri_ng[k, c]
    return status


@kernel
def _trace_occluded(occ8, scene, rays, ids, valid, o, d, tmax, origin, inv_scale, out):
    """Whether a surface lies on each world ray within its limit.

    Arguments as :func:`_trace_hits` (``occ8`` is
    :data:`radiometry.embree.OCCLUDED8`); ``out (n,) bool`` receives the
    answers. Returns the status bits; rays with a bad status are not traced.
    """
    status = 0
    for b in range(0, len(o), LANES):
        bad, m = _trace_packet(occ8, scene, rays, ids, valid, o, d, tmax, b, origin, inv_scale)
        status |= bad
        for j in range(m):
            out[b + j] = valid[j] != 0 and rays[TFAR * LANES + j] < 0  # Embree sets -inf when blocked
    return status


@kernel
def _hit_points(geom, prim, u, v, face_counts, face_base, faces, vertices, out):
    """``p = (1-u-v) v0 + u v1 + v v2`` in float64, indices checked.

    Parameters
    ----------
    geom, prim : (n,) int64
        Mesh and face indices, -1 together on a miss.
    u, v : (n,) float64
        Barycentrics.
    face_counts, face_base, faces, vertices
        The tables of :meth:`RayCaster._build_face_tables`; a miss reads
        the zero sentinel face.
    out : (n, 3) float64
        Out: the points, world units.

    Returns
    -------
    int
        ``_BAD_INDEX`` (at the first bad index, ``out`` unfinished) if an
        index pair does not name a face or a miss; else ``_BAD_UV`` if a
        barycentric is non-finite; else 0.
    """
    status = 0
    meshes = len(face_counts)
    for i in range(len(geom)):
        g, p = geom[i], prim[i]
        if g < -1 or g >= meshes or p < -1 or (p < 0) != (g < 0) or (g >= 0 and p >= face_counts[g]):
            return _BAD_INDEX
        a, b = u[i], v[i]
        if not (abs(a) <= _F64_MAX and abs(b) <= _F64_MAX):
            status = _BAD_UV
        f = face_base[g] + p
        w = 1.0 - a - b
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        for c in range(3):
            out[i, c] = w * vertices[i0, c] + a * vertices[i1, c] + b * vertices[i2, c]
    return status


@kernel(inline="always")
def _error_bound(x, y, z, origin, floor, least):
    """Bound on the float32 error at world point ``(x, y, z)`` in Embree's frame, world units.

    ``2^-15 max_c |x_c - origin_c| + floor``, at least ``least``: the
    point's own error (see :data:`_OFFSET_REL`) plus the caster's floor
    for large triangles (:func:`_large_triangle_floor`), after Wächter and
    Binder (2019). The least offset is a maximum, not a term, so it leaves
    every other bound's bits alone.
    """
    big = max(abs(x - origin[0]), abs(y - origin[1]), abs(z - origin[2]))
    return max(floor + _OFFSET_REL * big, least)


@kernel
def _offset_row(p, n, i, side, origin, floor, least):
    """Point ``p[i]`` moved off its surface along ``n[i]``, or ``-n[i]`` where ``side < 0``, by :func:`_error_bound`.

    Returns
    -------
    (float, float, float)
        The moved point, world units.
    """
    delta = _error_bound(p[i, 0], p[i, 1], p[i, 2], origin, floor, least)
    if side < 0:
        delta = -delta
    return p[i, 0] + delta * n[i, 0], p[i, 1] + delta * n[i, 1], p[i, 2] + delta * n[i, 2]


@kernel
def _offset_origins(p, n, d, origin, floor, least, out):
    """:meth:`RayCaster.spawn`: ``p``, ``n`` (unit), ``d`` (n, 3) float64 -> ``out`` (n, 3)."""
    for i in range(len(p)):
        side = n[i, 0] * d[i, 0] + n[i, 1] * d[i, 1] + n[i, 2] * d[i, 2]
        out[i, 0], out[i, 1], out[i, 2] = _offset_row(p, n, i, side, origin, floor, least)


@kernel(inline="always")
def _shadow_ray(p, n, w, i, segment, origin, floor, least, inv_scale):
    """Float32 shadow ray ``i`` of the unit scene from a surface point.

    Parameters
    ----------
    p, n, w : (n, 3) float64
        Surface points, world units, unit normals, and targets (world units)
        if ``segment`` else unit directions.
    i : int
        Row.
    segment : bool
        Ray to a target (:meth:`RayCaster.visible`) or along a direction
        (:meth:`RayCaster.visible_dirs`).
    origin, floor, least, inv_scale
        Origin of Embree's frame, the offset's floor and its least value
        (:func:`_error_bound`), world units, and 1 / the frame's scale.

    Returns
    -------
    ok : bool
        Whether the offset origin lies within float32 range of the scene.
    ox, oy, oz, dx, dy, dz : float32
        Offset origin and unit direction in the unit scene.
    tfar : float32
        The segment stopped short of its target by the float32 error bound
        there plus ``2^-13`` of its length; inf for a direction.
    empty : bool
        A segment too short to hold an occluder; False for a direction.
    """
    # Each mode returns from its own branch: with the modes' code merged
    # after a shared head, numba's loop over rows ran 5x slower.
    if not segment:
        sx, sy, sz = w[i, 0], w[i, 1], w[i, 2]
        ox, oy, oz = _offset_row(p, n, i, n[i, 0] * sx + n[i, 1] * sy + n[i, 2] * sz, origin, floor, least)
        ok, x32, y32, z32 = _unit_point(ox, oy, oz, origin, inv_scale)
        return ok, x32, y32, z32, np.float32(sx), np.float32(sy), np.float32(sz), np.float32(np.inf), False
    qx, qy, qz = w[i, 0], w[i, 1], w[i, 2]
    side = n[i, 0] * (qx - p[i, 0]) + n[i, 1] * (qy - p[i, 1]) + n[i, 2] * (qz - p[i, 2])
    ox, oy, oz = _offset_row(p, n, i, side, origin, floor, least)
    sx, sy, sz = qx - ox, qy - oy, qz - oz
    dist = math.sqrt(sx * sx + sy * sy + sz * sz)
    limit = max(dist - (_error_bound(qx, qy, qz, origin, floor, least) + _SHADOW_EPS * dist), 0.0)
    if dist == 0:
        # The target sits exactly at the offset origin: the segment is
        # empty and any unit direction serves.
        sx, sy, sz, dist = n[i, 0], n[i, 1], n[i, 2], 1.0
    ok, x32, y32, z32 = _unit_point(ox, oy, oz, origin, inv_scale)
    # A segment shorter than the error bound has nothing in it, even where
    # a surface passes through its origin.
    return (ok, x32, y32, z32, np.float32(sx / dist), np.float32(sy / dist), np.float32(sz / dist),
            np.float32(limit * inv_scale), limit == 0)


@kernel
def _trace_shadow(occ8, scene, rays, ids, valid, p, n, w, segment, origin, floor, least, inv_scale, clear):
    """Whether each shadow ray from a surface point is unblocked (see :func:`_shadow_ray`).

    ``occ8``, ``scene``, ``rays``, ``ids``, ``valid`` as in
    :func:`_trace_occluded`; ``clear (n,) bool`` receives the answers.
    Returns whether every offset origin lay within float32 range; rays
    whose origin did not are not traced.
    """
    ok = True
    vptr, rptr = valid.ctypes.data, rays.ctypes.data
    for b in range(0, len(p), LANES):
        m = min(LANES, len(p) - b)
        for j in range(LANES):
            valid[j] = 0
            if j < m:
                good, ox, oy, oz, dx, dy, dz, tfar, empty = _shadow_ray(
                    p, n, w, b + j, segment, origin, floor, least, inv_scale
                )
                ok = ok and good
                clear[b + j] = empty
                if good and not empty:
                    _set_ray(rays, ids, valid, j, ox, oy, oz, dx, dy, dz, tfar)
        occ8(vptr, scene, rptr, 0)
        for j in range(m):
            if valid[j] != 0:
                clear[b + j] = rays[TFAR * LANES + j] >= 0  # Embree sets -inf when blocked
    return ok
