"""Flat, Gouraud and Phong shading: where a surface is shaded and with which normal.

From Embree's hit (object, triangle, barycentrics ``(1 - u - v, u, v)``):

* ``flat``: one shading point per triangle, at its centroid, with the face
  normal; every pixel of the triangle gets that one colour.
* ``gouraud``: shade at the vertices with the vertex normals, then
  interpolate the colours across the triangle.
* ``phong``: interpolate the vertex normals, renormalize, shade per pixel.
* ``exact``: the analytic normal of a built-in sphere (the reference the
  three are measured against); Phong interpolation on other objects.

References
----------
Gouraud (1971), "Continuous Shading of Curved Surfaces", IEEE Trans.
Computers C-20(6). Phong (1975), "Illumination for Computer Generated
Pictures", CACM 18(6).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .estimators import Surface, make_surface
from .frames import _dot3, normalize
from .jit import kernel

__all__ = ["SHADING_MODES", "Geometry"]

SHADING_MODES = ("flat", "gouraud", "phong", "exact")


@dataclass(frozen=True, eq=False)
class Geometry:
    """The scene's meshes as global tables, so hits index them in one gather.

    Attributes
    ----------
    vertices, normals, tangents : (V, 3) float
        All objects' vertices, unit vertex normals and tangents (zero where
        unknown), concatenated.
    faces : (F, 3) int
        Faces indexing the global vertex table.
    face_normals : (F, 3) float
        Unit face normals (zero for degenerate faces).
    face_offset : (n_objects,) int
        First global face of each object.
    face_object : (F,) int
        Object of each face.
    material : (n_objects,) int
        Material index of each object.
    """

    vertices: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    faces: np.ndarray
    face_normals: np.ndarray
    face_offset: np.ndarray
    face_object: np.ndarray
    material: np.ndarray
    spheres: tuple

    @classmethod
    def from_scene(cls, scene) -> "Geometry":
        verts, norms, tans, faces, fnorms, offsets, fobj, spheres = [], [], [], [], [], [], [], []
        nv = nf = 0
        for k, obj in enumerate(scene.objects):
            verts.append(obj.vertices)
            norms.append(obj.vertex_normals)
            tans.append(obj.tangents if obj.tangents is not None else np.zeros_like(obj.vertices))
            faces.append(obj.faces + nv)
            fnorms.append(obj.face_normals)
            offsets.append(nf)
            fobj.append(np.full(len(obj.faces), k))
            a = obj.analytic
            kind = a.get("kind") if a else None
            # The bowl is the inside of a sphere: its outward normal points to the centre.
            sign = -1.0 if kind == "sphere-inward" else 1.0
            spheres.append((np.asarray(a["center"], float), sign) if kind in ("sphere", "sphere-inward") else None)
            nv += len(obj.vertices)
            nf += len(obj.faces)
        return cls(
            vertices=np.concatenate(verts), normals=np.concatenate(norms), tangents=np.concatenate(tans),
            faces=np.concatenate(faces).astype(np.int64), face_normals=np.concatenate(fnorms),
            face_offset=np.asarray(offsets, dtype=np.int64), face_object=np.concatenate(fobj).astype(np.int64),
            material=np.asarray([o.material for o in scene.objects], dtype=np.int64), spheres=tuple(spheres),
        )

    def global_faces(self, hits) -> np.ndarray:
        """Global face index of each hit, (N,)."""
        return self.face_offset[hits.geom] + hits.prim

    def interpolate(self, table: np.ndarray, face: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Barycentric interpolation of a per-vertex table at hits, (N, k)."""
        tri = self.faces[face]
        return (
            (1.0 - u - v)[:, None] * table[tri[:, 0]]
            + u[:, None] * table[tri[:, 1]]
            + v[:, None] * table[tri[:, 2]]
        )

    @cached_property
    def centroids(self) -> np.ndarray:
        """(F, 3) triangle centroids."""
        return self.vertices[self.faces].mean(axis=1)

    def hit_surface(self, hits, eye, mode: str, idx=None) -> Surface:
        """Per-pixel shading points for ``phong`` and ``exact`` modes, in one pass over the hits.

        Positions are recomputed in float64 from the barycentrics, exactly
        as :meth:`radiometry.rays.RayCaster.hit_points` does.

        Parameters
        ----------
        hits : Hits
            From ``scene.caster().intersect`` on the scene these tables were
            built from.
        eye : (3,) float
            The camera position: ``wo`` points from each hit toward it.
        mode : {'phong', 'exact'}
        idx : (M,) int, optional
            The rows of ``hits`` to shade, all of them hits (default: every row).

        Raises
        ------
        ValueError
            If ``idx`` leaves the hits, or a row is a miss or names no face
            of these tables.
        """
        idx = np.arange(len(hits.t)) if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
        m = len(idx)
        p, ng, ns, tangent, wo = (np.empty((m, 3)) for _ in range(5))
        face, material = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
        geom, prim = np.ascontiguousarray(hits.geom, dtype=np.int64), np.ascontiguousarray(hits.prim, dtype=np.int64)
        count = len(geom)
        if geom.shape != (count,) or any(np.shape(a) != (count,) for a in (prim, hits.u, hits.v)) \
                or np.shape(hits.ng) != (count, 3):
            raise ValueError("hits: geom, prim, u and v must have shape (N,) and ng (N, 3), with one N")
        if m and not (0 <= idx.min() and idx.max() < count):
            raise ValueError(f"idx must index the {count} hits, got values in [{idx.min()}, {idx.max()}]")
        if not _hit_rows(idx, geom, prim, np.ascontiguousarray(hits.u, dtype=np.float64),
                         np.ascontiguousarray(hits.v, dtype=np.float64), np.ascontiguousarray(hits.ng, dtype=np.float64),
                         self.face_offset, self.faces, self.vertices, self.normals, self.tangents, self.face_object,
                         self.material, np.asarray(eye, dtype=np.float64), p, ng, ns, tangent, wo, face, material):
            raise ValueError("hit_surface: some rows are misses or name no face of this scene's meshes "
                             "(pass the rows where hits.hit is True, from this scene's caster)")
        if mode == "exact":
            obj = self.face_object[face]
            for k, sph in enumerate(self.spheres):
                if sph is not None:
                    sel = np.flatnonzero(obj == k)
                    n = sph[1] * normalize(p[sel] - sph[0])
                    # A point at the centre has no radial direction: keep the face normal.
                    zero = ~np.any(n != 0.0, axis=1)
                    n[zero] = ng[sel[zero]]
                    ns[sel] = n
        return make_surface(p, ng, ns, tangent, wo, material)

    def face_surface(self, faces: np.ndarray, eye: np.ndarray) -> Surface:
        """One shading point per triangle at its centroid with the face normal (flat)."""
        p = self.centroids[faces]
        ng = self.face_normals[faces]
        tangent = self.tangents[self.faces[faces]].mean(axis=1)
        wo = normalize(eye - p)
        return make_surface(p, ng, ng, tangent, wo, self.material[self.face_object[faces]])

    def vertex_surface(self, vertices: np.ndarray, eye: np.ndarray) -> Surface:
        """Shading points at mesh vertices with their vertex normals (Gouraud).

        Not two-sided: a vertex whose normal faces away from the eye is
        shaded as seen from behind (black), which is what Gouraud shading
        interpolates near a silhouette.
        """
        p = self.vertices[vertices]
        n = self.normals[vertices]
        wo = normalize(eye - p)
        return make_surface(p, n, n, self.tangents[vertices], wo,
                            self.material[self._vertex_object[vertices]], two_sided=False)

    @cached_property
    def _vertex_object(self) -> np.ndarray:
        out = np.zeros(len(self.vertices), dtype=np.int64)
        out[self.faces.ravel()] = np.repeat(self.face_object, 3)
        return out


@kernel
def _hit_rows(idx, geom, prim, bu, bv, hit_ng, face_offset, faces, vertices, normals, tangents, face_object,
              object_material, eye, p, ng, ns, tangent, wo, face, material):
    """Everything a shading point needs from a hit, gathered and interpolated in one pass.

    Barycentric weights ``(1 - u - v, u, v)`` (Embree's convention) give the
    float64 position, the unit interpolated vertex normal and the
    interpolated tangent. Where the interpolated normals cancel (a crease),
    the face normal is the honest fallback.

    Parameters
    ----------
    idx : (M,) int64
        Rows of the hit arrays to use.
    geom, prim : (N,) int64
    bu, bv : (N,) float64
    hit_ng : (N, 3) float64
        The caster's hit record: object, face, barycentrics, unit face normal.
    face_offset, faces, vertices, normals, tangents, face_object, object_material
        The :class:`Geometry` tables.
    eye : (3,) float64
    p, ng, ns, tangent, wo : (M, 3) float64
        Out: position, geometric normal, shading normal, tangent, unit
        direction toward ``eye``.
    face, material : (M,) int64
        Out: global face and material index.

    Returns
    -------
    bool
        False (outputs unfinished) at the first row that is a miss or names
        no face of the tables.
    """
    objects = face_offset.shape[0]
    for j in range(idx.shape[0]):
        i = idx[j]
        g = geom[i]
        if g < 0 or g >= objects:
            return False
        f = face_offset[g] + prim[i]
        last = face_offset[g + 1] if g + 1 < objects else faces.shape[0]
        if prim[i] < 0 or f >= last:
            return False
        face[j] = f
        material[j] = object_material[face_object[f]]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        u, v = bu[i], bv[i]
        w = 1.0 - u - v
        for k in range(3):
            p[j, k] = w * vertices[a, k] + u * vertices[b, k] + v * vertices[c, k]
            ns[j, k] = w * normals[a, k] + u * normals[b, k] + v * normals[c, k]
            tangent[j, k] = w * tangents[a, k] + u * tangents[b, k] + v * tangents[c, k]
            ng[j, k] = hit_ng[i, k]
            wo[j, k] = eye[k] - p[j, k]
        length = np.sqrt(_dot3(ns[j, 0], ns[j, 1], ns[j, 2], ns[j, 0], ns[j, 1], ns[j, 2]))
        for k in range(3):
            ns[j, k] = ns[j, k] / length if length > 0.0 else ng[j, k]
        length = np.sqrt(_dot3(wo[j, 0], wo[j, 1], wo[j, 2], wo[j, 0], wo[j, 1], wo[j, 2]))
        length = length if length > 0.0 else 1.0
        for k in range(3):
            wo[j, k] = wo[j, k] / length
    return True
