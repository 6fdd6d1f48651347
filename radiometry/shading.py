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

from .brdfs import Flags
from .estimators import Surface, make_surface
from .frames import _dot3, normalize
from .jit import kernel

__all__ = ["SHADING_MODES", "DEFAULT_TANGENT", "Geometry", "tangent_hint", "exact_fallbacks", "lost_shadows",
           "light_label"]

SHADING_MODES = ("flat", "gouraud", "phong", "exact")

#: The tangent hint of an anisotropic material where neither the object (UVs,
#: built-in parameterization) nor the material (``tangent``) gives one: world
#: +x, projected onto each point's tangent plane (the convention the
#: hemispherical lights use for their azimuth). Using it is a visible note.
DEFAULT_TANGENT = (1.0, 0.0, 0.0)
# A hint within this sine of the normal has no tangent-plane direction to
# working precision (the bound of frames._frame3, sqrt(1e-12)).
_PARALLEL_SIN = 1e-6


def tangent_hint(material, where: str) -> tuple[np.ndarray | None, list[str]]:
    """The world-space tangent hint a point without tangents of its own gets, and the notes it calls for.

    The material's ``tangent`` when it has one (with a note if the BRDF is
    isotropic, which does not depend on it); else, for an anisotropic BRDF,
    :data:`DEFAULT_TANGENT` with a note naming the material and ``where``;
    else None (an isotropic BRDF does not depend on the frame).

    Parameters
    ----------
    material : Material
    where : str
        How notes name the points, e.g. ``"object 'ball'"``.

    Returns
    -------
    hint : (3,) float or None
    notes : list of str
    """
    anisotropic = bool(material.brdf.flags & Flags.ANISOTROPIC)
    if material.tangent is not None:
        return np.asarray(material.tangent, dtype=np.float64), [] if anisotropic else [
            f"material {material.name!r} is isotropic: its tangent hint has no effect"]
    if not anisotropic:
        return None, []
    return np.asarray(DEFAULT_TANGENT), [
        f"material {material.name!r} is anisotropic but neither it nor {where} gives a tangent: using the "
        f"default tangent {list(DEFAULT_TANGENT)} (world +x projected onto the tangent plane); set "
        f"materials.{material.name}.tangent to choose the direction"
    ]


def _object_tangents(obj, material) -> tuple[np.ndarray, list[str]]:
    """Per-vertex tangent table (V, 3) of one object (zero: arbitrary frame) and its notes."""
    if obj.tangents is not None:
        unused = [] if material.tangent is None else [
            f"material {material.name!r}: its tangent hint is not used on object {obj.name!r}, "
            "which has tangents of its own (from its UVs or its built-in parameterization)"]
        return obj.tangents, unused
    hint, notes = tangent_hint(material, f"object {obj.name!r} (no UVs)")
    if hint is None:
        return np.zeros_like(obj.vertices), notes
    if material.brdf.flags & Flags.ANISOTROPIC:
        # Where the hint is along the face normal it names no direction in the face: the frame is arbitrary.
        cos = np.abs(obj.face_normals @ (hint / np.linalg.norm(hint)))
        parallel = int(np.count_nonzero(cos >= np.sqrt(1.0 - _PARALLEL_SIN ** 2)))
        if parallel:
            notes.append(f"material {material.name!r}: its tangent {np.round(hint, 6).tolist()} is along the normal "
                         f"of {parallel} of the {len(obj.faces)} faces of object {obj.name!r}; the frame there is "
                         "arbitrary")
    # Unprojected: the shading frame projects the hint onto each point's own tangent plane, as probe does.
    return np.ascontiguousarray(np.broadcast_to(hint, obj.vertices.shape)), notes


def exact_fallbacks(scene) -> list[str]:
    """The notes of ``shading = "exact"``: objects without an analytic surface, shaded with Phong normals.

    Flat objects (every vertex normal equal to the normals of its faces) are
    left out: interpolation is exact on them.
    """
    out = []
    for obj in scene.objects:
        if obj.analytic is not None and obj.analytic.get("kind") in ("sphere", "sphere-inward"):
            continue
        ok = np.any(obj.face_normals != 0.0, axis=1)
        corner_cos = np.einsum("fkc,fc->fk", obj.vertex_normals[obj.faces[ok]], obj.face_normals[ok])
        if not np.all(np.abs(corner_cos) >= 1.0 - 1e-12):
            out.append(f"shading 'exact': object {obj.name!r} has no analytic surface (only built-in spheres and "
                       "bowls of uniform scale do); it is shaded with Phong-interpolated normals")
    return out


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
    spheres : tuple
        Per object, ``(centre (3,), sign)`` of its analytic sphere (sign -1:
        normals toward the centre), or None.
    notes : tuple of str
        What the tables default or leave unused (tangent sources), for the
        caller to show.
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
    notes: tuple = ()

    @classmethod
    def from_scene(cls, scene) -> "Geometry":
        """The tables of ``scene.objects``.

        An object without tangents of its own gets its material's tangent
        hint at every vertex (unprojected: the shading frame projects it
        onto each point's tangent plane, as :func:`radiometry.probe.probe`
        does), :data:`DEFAULT_TANGENT` for an anisotropic material without
        one, zero (an arbitrary frame) for an isotropic one.
        """
        verts, norms, tans, faces, fnorms, offsets, fobj, spheres = [], [], [], [], [], [], [], []
        notes = {}  # ordered, without repeats
        nv = nf = 0
        for k, obj in enumerate(scene.objects):
            verts.append(obj.vertices)
            norms.append(obj.vertex_normals)
            table, obj_notes = _object_tangents(obj, scene.materials[obj.material])
            tans.append(table)
            notes.update(dict.fromkeys(obj_notes))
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
            notes=tuple(notes),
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


# Test points per triangle of the lost-shadow check: a barycentric lattice of
# n + 1 points per edge ((n + 1)(n + 2) / 2 in all; n a multiple of 3 so that
# the centroid is one), the finest whose total stays within the budget.
_LATTICE_LEVELS = (9, 6, 3)
_LATTICE_BUDGET = 1 << 20
_LATTICE_CHUNK = 1 << 17  # test points traced at once


def light_label(scene, light) -> str:
    """How messages name a light: ``lights[i] (type)`` in file order."""
    i = next(k for k, other in enumerate(scene.lights) if other is light)
    kind = type(light).__name__.removesuffix("Light").lower()
    return f"lights[{i}] ({kind})"


def _lattice(n: int) -> np.ndarray:
    """Barycentric weights (K, 3) of the points ``(i, j, n - i - j) / n`` of a triangle."""
    return np.array([(i, j, n - i - j) for i in range(n + 1) for j in range(n + 1 - i)], dtype=np.float64) / n


def lost_shadows(scene, geom: Geometry, mode: str, caster) -> list[str]:
    """Where flat or Gouraud shading shows a triangle uniformly lit, or uniformly shadowed, and it is not.

    Vertex shading tests each delta light's visibility only at its shading
    points: Gouraud at the three vertices (the interpolated colour then
    carries no shadow edge when all three agree), flat at the centroid (one
    colour per triangle). The check traces shadow rays from a barycentric
    lattice of test points on every triangle (55 per triangle, 1/9 of an
    edge apart; 28 or 10 above about 19 000 or 37 000 triangles, so that a
    light's test points stay within 2^20 down to the 10-point lattice;
    traced in batches of 2^17) and counts, per light
    and object, the triangles the image shows uniform where some test point
    disagrees: a shadow (or light) smaller than the triangle that the image
    drops. Its area is the fraction of such test points, times the
    triangle's area. A shadow that falls between test points is missed.
    Only triangles with the light and the camera on the same side are
    tested: the others are black whatever the shadows.

    Parameters
    ----------
    scene : Scene
    geom : Geometry
        Its tables.
    mode : {'flat', 'gouraud'}
    caster : RayCaster
        The scene's, for the shadow rays.

    Returns
    -------
    list of str
        One note per light that loses detail, naming the objects.
    """
    faces = np.flatnonzero(np.any(geom.face_normals != 0.0, axis=1))
    if not len(faces):
        return []
    level = next((n for n in _LATTICE_LEVELS if len(faces) * (n + 1) * (n + 2) // 2 <= _LATTICE_BUDGET),
                 _LATTICE_LEVELS[-1])
    w = _lattice(level)
    shown = np.flatnonzero(w.max(axis=1) == 1.0) if mode == "gouraud" else \
        np.flatnonzero(np.all(w == w[:, :1], axis=1))
    tri = geom.vertices[geom.faces[faces]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    obj = geom.face_object[faces]
    obj_area = np.bincount(obj, weights=area, minlength=len(scene.objects))
    per_chunk = max(1, _LATTICE_CHUNK // len(w))  # faces per batch of shadow rays: bounded memory
    fn = geom.face_normals[faces]
    eye_side = np.einsum("fc,fc->f", fn, np.asarray(scene.camera.position, dtype=np.float64) - tri[:, 0])
    notes = []
    for light in scene.discrete_lights:
        position = getattr(light, "position", None)  # None: directional
        light_side = fn @ light.direction if position is None else \
            np.einsum("fc,fc->f", fn, np.asarray(position, dtype=np.float64) - tri[:, 0])
        # A face lit from the side the camera does not see is black there whatever the shadows: not tested.
        tested = np.flatnonzero(light_side * eye_side > 0.0)
        share = np.zeros(len(faces))  # of each face's test points that the image shows wrong
        for c0 in range(0, len(tested), per_chunk):
            rows = tested[c0:c0 + per_chunk]
            points = np.einsum("kc,fcd->fkd", w, tri[rows]).reshape(-1, 3)
            ng = np.repeat(fn[rows], len(w), axis=0)
            if position is None:
                vis = caster.visible_dirs(points, ng, np.broadcast_to(light.direction, points.shape))
            else:
                vis = caster.visible(points, ng, np.broadcast_to(np.asarray(position, dtype=np.float64),
                                                                 points.shape))
            vis = vis.reshape(len(rows), len(w))
            ref = vis[:, shown]
            uniform = np.all(ref == ref[:, :1], axis=1)
            share[rows] = (uniform[:, None] & (vis != ref[:, :1])).mean(axis=1)
        lost = share > 0
        if not lost.any():
            continue
        count = np.bincount(obj[lost], minlength=len(scene.objects))
        total = np.bincount(obj, minlength=len(scene.objects))
        lost_area = np.bincount(obj, weights=area * share, minlength=len(scene.objects))
        where = ", ".join(
            f"{count[k]} of the {total[k]} triangles of object {scene.objects[k].name!r} "
            f"({100 * lost_area[k] / obj_area[k]:.2g} % of its area)"
            for k in np.flatnonzero(count))
        shown_as = "their vertices" if mode == "gouraud" else "their centroids"
        notes.append(
            f"{mode} shading drops shadow detail smaller than the triangles: {where} are shaded as entirely "
            f"lit or entirely shadowed by {light_label(scene, light)}, as {shown_as} are, although part of each "
            f"is not ({len(w)} test points per triangle); render with shading 'phong' to see the shadows")
    return notes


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
