"""Reflected radiance at surface points: exact sums and Monte Carlo estimators.

The physics is one bounce, light -> surface -> eye:

    L_o(x, wo) = k_a I_a
               + Σ_delta lights f_r(wo, wi) E_l cos θi V(x, wi)
               + ∫_H f_r(wo, wi) L_i(x, wi) V(x, wi) cos θi dωi.

The first two terms are exact sums (one shadow ray per delta light). The
integral exists only when the scene has hemispherical lights and is
estimated with one of the strategies of :data:`STRATEGIES`, each driven by
points of any kind from :mod:`radiometry.samplers`.

References
----------
Veach (1997), *Robust Monte Carlo Methods for Light Transport Simulation*,
ch. 9 (multiple importance sampling, balance and power heuristics).
Pharr, Jakob, Humphreys (2023), PBRT 4th ed., 13.4 (direct lighting).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .brdfs import BRDF, Flags, Lambert
from .frames import Frame, _dot3, _frame3, dot
from .jit import kernel
from .validation import as_directions, unit3
from .warps import (
    square_to_cosine_hemisphere,
    square_to_cosine_hemisphere_pdf,
    square_to_uniform_hemisphere,
)

__all__ = [
    "STRATEGIES",
    "make_surface",
    "ESTIMATORS",
    "EXACT_STRATEGIES",
    "HEMI_DIMS",
    "Surface",
    "HemisphereSum",
    "Plan",
    "plan",
    "shade",
    "needs_shadow_rays",
]

STRATEGIES = ("uniform", "cosine", "brdf", "light", "mis")
ESTIMATORS = STRATEGIES + ("auto",)
# Plans whose result has no variance: one sample is the answer.
EXACT_STRATEGIES = ("none", "closed-form", "delta")
# Random dimensions per hemisphere sample, laid out so that every 2D warp reads
# one stratified pair of the point set (samplers.stratified pairs dims 2k, 2k+1):
# [BRDF warp (2), light warp (2), BRDF lobe choice, light choice].
HEMI_DIMS = 6
_BRDF_U = [4, 0, 1]   # -> BRDF.sample's (lobe, warp, warp)
_LIGHT_U = [5, 2, 3]  # -> HemisphereSum.sample's (choice, warp, warp)
_INV_2PI = 0.5 / np.pi
_NORMAL_MIN = float(np.finfo(np.float64).tiny)


@dataclass(frozen=True, eq=False)
class Surface:
    """A batch of shading points.

    Attributes
    ----------
    p : (N, 3) float
        World positions.
    ng : (N, 3) float
        Unit geometric normals, turned toward ``wo`` (surfaces are two-sided).
    frame : Frame
        Shading frames ``(s, t, n)`` of shape (N, 3) each, ``n`` on the side of ``ng``.
    wo : (N, 3) float
        Unit directions toward the viewer, world space.
    material : (N,) int
        Index into the scene's materials.
    """

    p: np.ndarray
    ng: np.ndarray
    frame: Frame
    wo: np.ndarray
    material: np.ndarray

    def __len__(self) -> int:
        return len(self.p)

    def subset(self, idx) -> "Surface":
        f = self.frame
        return Surface(self.p[idx], self.ng[idx], Frame(f.s[idx], f.t[idx], f.n[idx]), self.wo[idx], self.material[idx])


def make_surface(p, ng, ns, tangent, wo, material, *, two_sided: bool = True) -> Surface:
    """Build a :class:`Surface`, orienting both normals toward ``wo``.

    With ``two_sided=False`` the normals keep their orientation, so points
    seen from behind reflect nothing.

    Parameters
    ----------
    p : (N, 3) float
        Positions.
    ng, ns, wo : (N, 3) or (3,) float
        Geometric normals, shading normals, view directions (one vector
        serves every point).
    tangent : (N, 3) or (3,) float
        Tangent hints (zero where unknown: an arbitrary frame is used).
    material : (N,) int

    Raises
    ------
    ValueError
        On any other shape.
    """
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p must have shape (N, 3), got shape {p.shape}")
    ng, ns, tangent, wo = (_rows3(name, a, len(p)) for name, a in
                           (("ng", ng), ("ns", ns), ("tangent", tangent), ("wo", wo)))
    m = len(p)
    ng_out, fs, ft, fn = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 3))
    if not _surface_rows(ng, ns, tangent, wo, two_sided, ng_out, fs, ft, fn):
        # A zero or non-finite geometric normal: the only way a row can fail.
        as_directions("normal", ng)
        raise ValueError("normal: no shading frame for some point (zero or non-finite normals)")
    return Surface(p, ng_out, Frame(fs, ft, fn), wo, np.asarray(material, dtype=np.int64))


@kernel
def _surface_rows(ng, ns, tangent, wo, two_sided, ng_out, s, t, n):
    """Normals turned toward ``wo`` and the shading frame about the shading normal, in one pass.

    Two-sided: both normals flip where ``ng . wo < 0``. A shading normal on
    the far side of the geometric one (bad mesh normals, also a zero or NaN
    one) is unusable and replaced by the geometric normal. The frame is
    :meth:`radiometry.frames.Frame.from_normal_tangent` of the unit shading
    normal and the tangent hint.

    Parameters
    ----------
    ng, ns, tangent, wo : (N, 3) float64
    two_sided : bool
    ng_out, s, t, n : (N, 3) float64
        Output: oriented geometric normals and the frames.

    Returns
    -------
    bool
        False if a row's normal is zero or not finite (outputs then incomplete).
    """
    for i in range(ng.shape[0]):
        gx, gy, gz = ng[i, 0], ng[i, 1], ng[i, 2]
        if two_sided and _dot3(gx, gy, gz, wo[i, 0], wo[i, 1], wo[i, 2]) < 0.0:
            gx, gy, gz = -gx, -gy, -gz
            nx, ny, nz = -ns[i, 0], -ns[i, 1], -ns[i, 2]
        else:
            nx, ny, nz = ns[i, 0], ns[i, 1], ns[i, 2]
        if not _dot3(nx, ny, nz, gx, gy, gz) > 0.0:
            nx, ny, nz = gx, gy, gz
        if not (math.isfinite(nx) and math.isfinite(ny) and math.isfinite(nz)) \
                or max(abs(nx), abs(ny), abs(nz)) <= 1e-300:
            return False
        nx, ny, nz = unit3(nx, ny, nz)
        ng_out[i, 0], ng_out[i, 1], ng_out[i, 2] = gx, gy, gz
        n[i, 0], n[i, 1], n[i, 2] = nx, ny, nz
        (s[i, 0], s[i, 1], s[i, 2]), (t[i, 0], t[i, 1], t[i, 2]) = _frame3(
            nx, ny, nz, tangent[i, 0], tangent[i, 1], tangent[i, 2])
    return True


def _rows3(name: str, a, n: int) -> np.ndarray:
    """``a`` as a C-contiguous (n, 3) float64 array: a single vector (3,) is repeated."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape not in ((n, 3), (3,)):
        raise ValueError(f"{name} must have shape ({n}, 3) or (3,), got shape {a.shape}")
    return np.ascontiguousarray(np.broadcast_to(a, (n, 3)))


class HemisphereSum:
    """The hemispherical lights of a scene as one radiance function.

    Sampling picks one light with probability proportional to its power
    (``u[..., 0]``; uniformly when all are black) and that light's direction
    with ``u[..., 1:3]``; the pdf is the mixture of the lights' pdfs with
    the same weights, so it is exact for the sum. Weighting by power makes
    the mixture follow the summed radiance as each light's own sampler
    follows its own: a dim dome beside a bright map takes its share of the
    samples, not half of them.

    Attributes
    ----------
    weights : (K,) float
        The probability of choosing each light.

    References
    ----------
    Pharr, Jakob, Humphreys (2023), PBRT 4th ed., 12.6 (light sampling by power).
    """

    def __init__(self, lights):
        self.lights = tuple(lights)
        power = np.array([light.power for light in self.lights], dtype=np.float64)
        total = float(power.sum())
        self.weights = power / total if total > 0 else np.full(len(power), 1.0 / max(len(power), 1))
        # Choice by the first cdf value above u; a black light's interval is empty.
        self._cdf = np.cumsum(self.weights)
        if len(power):
            self._cdf[-1] = 1.0

    def __bool__(self) -> bool:
        return bool(self.lights)

    def eval(self, dirs: np.ndarray) -> np.ndarray:
        """Radiance ``(N, 3)`` arriving from world directions ``dirs``."""
        return sum(_rgb(light.eval(dirs), len(dirs)) for light in self.lights)

    def eval_pdf(self, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Radiance ``(N, 3)`` and the mixture's density ``(N,)`` at ``dirs``, one lookup per light."""
        pairs = [light.eval_pdf(dirs) for light in self.lights]
        radiance = sum(_rgb(li, len(dirs)) for li, _ in pairs)
        if len(pairs) == 1:
            return radiance, pairs[0][1]
        return radiance, sum(w * pdf for w, (_, pdf) in zip(self.weights, pairs))

    def sample(self, points: np.ndarray, u: np.ndarray):
        """``(wi (N, 3), L (N, 3), pdf (N,))`` of the mixture."""
        k = len(self.lights)
        if k == 1:
            # A mixture of one: the light's own L and pdf at wi are the sum's, bit for bit.
            wi, li, pdf = self.lights[0].sample(points, u[:, 1:3])
            return wi, _rgb(li, len(wi)), pdf
        else:
            choice = np.minimum(np.searchsorted(self._cdf, u[:, 0], side="right"), k - 1)
            wi = np.empty_like(points)
            for j, light in enumerate(self.lights):
                sel = choice == j
                if sel.any():
                    wi[sel] = light.sample(points[sel], u[sel, 1:3])[0]
        return (wi, *self.eval_pdf(wi))


def _rgb(x, n: int) -> np.ndarray:
    """Per-point values, (N,) grey or (N, 3) RGB, as an (N, 3) array."""
    x = np.asarray(x, dtype=np.float64)
    return np.repeat(x[:, None], 3, axis=1) if x.ndim == 1 else x.reshape(n, 3)


def _rgb_rows(x) -> np.ndarray:
    """:func:`_rgb` of per-point values, their count taken from ``x``."""
    return _rgb(x, len(x))


def _colour(c, n: int) -> np.ndarray:
    """A constant colour, a float or (3,), broadcast to (N, 3)."""
    return np.broadcast_to(np.asarray(c, dtype=np.float64), (n, 3))


@lru_cache(maxsize=64)
def _object_is_convex(vertices_bytes: bytes, faces_bytes: bytes) -> bool:
    import trimesh

    v = np.frombuffer(vertices_bytes).reshape(-1, 3)
    f = np.frombuffer(faces_bytes, dtype=np.int64).reshape(-1, 3)
    return bool(trimesh.Trimesh(v, f, process=False).is_convex)


def needs_shadow_rays(scene, *, on_surface: bool = True) -> bool:
    """Whether anything in ``scene`` can occlude a light from the shading points.

    False when shadows are off, when there is no geometry, or when the
    points lie on the only object and it is convex: a convex surface cannot
    shadow itself along directions above its tangent plane, and directions
    below it are already excluded by the geometric-normal test. Points off
    the surfaces (``on_surface=False``, the probe's) can be shadowed by any
    object.

    Decided once per scene object (scenes are frozen; ``dataclasses.replace``
    makes a new one), since :func:`shade` asks for every batch.
    """
    try:
        memo = _SHADOW_MEMO.setdefault(scene, {})
    except TypeError:  # an object that cannot be weakly referenced: no memo
        memo = {}
    if on_surface not in memo:
        memo[on_surface] = _needs_shadow_rays(scene, on_surface)
    return memo[on_surface]


_SHADOW_MEMO: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _needs_shadow_rays(scene, on_surface: bool) -> bool:
    if not scene.render.shadows or not scene.objects:
        return False
    if len(scene.objects) > 1 or not on_surface:
        return True
    obj = scene.objects[0]
    if not _object_is_convex(
        np.ascontiguousarray(obj.vertices, dtype=np.float64).tobytes(),
        np.ascontiguousarray(obj.faces, dtype=np.int64).tobytes(),
    ):
        return True
    # Seen from inside, a convex object is concave: its faces shadow each other.
    return scene.camera is not None and _inside_convex(obj, np.asarray(scene.camera.position, dtype=np.float64))


def _inside_convex(obj, point: np.ndarray) -> bool:
    """Whether ``point`` lies inside (or on) the convex mesh ``obj``.

    Inside, the point is on the same side of every face plane, whichever way
    the faces are wound, so the test needs no orientation convention.
    """
    ok = np.any(obj.face_normals != 0.0, axis=1)
    v0 = obj.vertices[obj.faces[ok, 0]]
    side = np.einsum("ij,ij->i", obj.face_normals[ok], point - v0)
    return bool(np.all(side <= 0.0) or np.all(side >= 0.0))


@dataclass(frozen=True)
class Plan:
    """How one material is shaded in one scene, decided once per render.

    Attributes
    ----------
    strategy : str
        One of :data:`STRATEGIES`, ``"closed-form"`` or ``"none"`` (no
        hemispherical light), or ``"delta"`` (a delta lobe: exact).
    reason : str
        Why ``auto`` chose it (or "requested").
    """

    strategy: str
    reason: str


def plan(scene, brdf: BRDF, estimator: str, hemi: HemisphereSum, *, on_surface: bool = True) -> Plan:
    """Choose the strategy for ``brdf`` in ``scene`` (``auto``) or accept the requested one.

    ``auto`` models only what the scene needs: no hemisphere sampling
    without a hemispherical light; the closed form kd·L for a Lambert
    surface under an unoccluded uniform full dome; delta lobes exactly;
    cosine sampling for a diffuse surface under smooth light; BRDF sampling
    for a sharp lobe under smooth light; otherwise (a peaked light such as
    a sun, or neither dominating) MIS of light and BRDF samples.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if not hemi:
        return Plan("none", "no hemispherical light")
    if brdf.flags & Flags.DELTA:
        return Plan("delta", "delta lobe: the mirror direction is exact")
    if estimator != "auto":
        return Plan(estimator, "requested")
    uniform = all(getattr(light, "is_uniform", False) for light in hemi.lights)
    if isinstance(brdf, Lambert) and uniform and not needs_shadow_rays(scene, on_surface=on_surface):
        return Plan("closed-form", "Lambert under an unoccluded uniform dome: L_o = kd L exactly")
    if isinstance(brdf, Lambert) and all(getattr(light, "is_smooth", False) for light in hemi.lights):
        return Plan("cosine", "diffuse surface under smooth light: cosine sampling matches the integrand")
    width = brdf.lobe_width()
    peaked = any(getattr(light, "is_peaked", False) for light in hemi.lights)
    if width < 0.2 and not peaked:
        return Plan("brdf", f"sharp lobe (width {width:.2g} rad) under smooth light")
    if peaked:
        # Light sampling alone finds the sun but wastes samples on the sky; the
        # speed-vs-error benchmark measured MIS twice as efficient even on Lambert.
        return Plan("mis", f"peaked light: MIS of light and BRDF samples (lobe width {width:.2g} rad)")
    return Plan("mis", f"neither the lobe (width {width:.2g} rad) nor the light dominates")


@kernel
def _accumulate(out, value, radiance, scale, ok):
    """``out += value * radiance * scale`` where ``ok``, in one pass; (N, 3) in place.

    Parameters
    ----------
    out : (N, 3) float64
    value, radiance : (N, 3) float64
        BRDF factor (f, or the sampler's weight f cos / pdf) and incident
        radiance (or irradiance, for a delta light).
    scale : (N,) float64
        The rest of the estimator's factor: cos / pdf, an MIS weight.
    ok : (N,) bool
        Where the sample counts (valid and unoccluded).
    """
    for i in range(out.shape[0]):
        if ok[i]:
            for k in range(3):
                out[i, k] += value[i, k] * radiance[i, k] * scale[i]


@kernel
def _power_heuristic(pdf, other_pdf):
    """Veach's power heuristic (β = 2) of a strategy's ``pdf`` against the other's, (N,).

    p² / (p² + q²); 0 where both densities vanish. Where a square would
    overflow or underflow (densities beyond 1e154 or below 1e-154, e.g. a
    lobe too narrow to resolve, or an infinite density) the weight is taken
    from the ratio of the densities instead: 1 against a smaller finite one
    when p is infinite, 0 when q is, 1/2 when they are equal, so the two
    weights of a pair still sum to 1 and none is NaN.

    References
    ----------
    Veach (1997), eq. 9.13.
    """
    w = np.empty(pdf.shape[0])
    for i in range(pdf.shape[0]):
        p, q = pdf[i], other_pdf[i]
        a2 = p * p
        total = a2 + q * q
        if _NORMAL_MIN <= total < math.inf:
            w[i] = a2 / total
        elif p == q:
            w[i] = 0.5 if p > 0.0 else 0.0
        elif p > q:
            w[i] = 1.0 if math.isinf(p) else 1.0 / (1.0 + (q / p) ** 2)
        elif q > p:
            w[i] = 0.0 if math.isinf(q) else (p / q) ** 2 / (1.0 + (p / q) ** 2)
        else:  # NaN
            w[i] = 0.0
    return w


def _by_material(groups, n: int, fn):
    """``fn(brdf, rows)`` per material, scattered into arrays over all N points.

    Parameters
    ----------
    groups : list of (BRDF, rows)
        Each material's rows: an index array, a slice, or None when one
        material covers every point (``fn`` then gets None).
    fn : callable
        ``fn(brdf, rows) -> tuple of arrays`` over that material's points.

    Returns
    -------
    tuple of arrays with leading length N.
    """
    if groups[0][1] is None:
        return fn(groups[0][0], None)
    parts = [(rows, fn(brdf, rows)) for brdf, rows in groups]
    out = tuple(np.empty((n,) + a.shape[1:], dtype=a.dtype) for a in parts[0][1])
    for rows, arrays in parts:
        for full, a in zip(out, arrays):
            full[rows] = a
    return out


def _take(a, rows):
    """``a[rows]``; all of ``a`` for None."""
    return a if rows is None else a[rows]


def _eval_by_material(groups, wo_l, wi_l) -> np.ndarray:
    """f_r (N, 3) of local direction pairs, each point by its material's BRDF (groups as :func:`_by_material`)."""
    return _by_material(groups, len(wo_l), lambda b, r: (_rgb_rows(b.eval(_take(wo_l, r), _take(wi_l, r))),))[0]


def _hemisphere_term(surf, wo_l, groups, strategy, u, hemi, shadows, caster):
    """One-sample estimate of the hemispherical integral per point, (N, 3).

    All points share one strategy; only the BRDF calls split by material,
    so the lights are sampled and looked up, and the shadow rays traced,
    once for the whole batch.

    Parameters
    ----------
    surf : Surface
        N points.
    wo_l : (N, 3) float
        Local view directions.
    groups : list of (BRDF, rows)
        The materials and their rows of ``surf``, as :func:`_by_material`.
    strategy : str
        One of :data:`STRATEGIES` or ``"closed-form"``.
    u : (N, HEMI_DIMS) float
    """
    n = len(surf)
    if strategy == "closed-form":
        (rho,) = _by_material(groups, n, lambda b, r: (_rgb_rows(b.albedo(_take(wo_l, r))),))
        return rho * hemi.eval(surf.frame.n)
    out = np.zeros((n, 3))

    def visible(*batches):
        """``ok`` masks of ``(wi_w, mask)`` pairs: valid, above the geometric tangent plane, unshadowed."""
        # A direction below the geometric tangent plane enters the surface itself.
        masks = [mask & (dot(wi_w, surf.ng) > 0.0) for wi_w, mask in batches]
        if shadows:
            rows = [np.flatnonzero(mask) for mask in masks]
            if sum(len(r) for r in rows):
                # One call for all batches; unit directions and normals by construction:
                # the caster's unchecked query.
                every = np.concatenate(rows)
                clear = caster._visible_dirs(surf.p[every], surf.ng[every],
                                             np.concatenate([wi_w[r] for (wi_w, _), r in zip(batches, rows)]))
                start = 0
                for mask, r in zip(masks, rows):
                    mask[r] = clear[start:start + len(r)]
                    start += len(r)
        return masks

    if strategy in ("uniform", "cosine"):
        warp = square_to_uniform_hemisphere if strategy == "uniform" else square_to_cosine_hemisphere
        wi_l = warp(u[:, 0:2])
        pdf = np.full(n, _INV_2PI) if strategy == "uniform" else square_to_cosine_hemisphere_pdf(wi_l)
        wi_w = surf.frame.to_world(wi_l)
        (ok,) = visible((wi_w, (pdf > 0) & (wi_l[:, 2] > 0)))
        scale = wi_l[:, 2] / np.where(pdf > 0, pdf, 1.0)
        _accumulate(out, _eval_by_material(groups, wo_l, wi_l), hemi.eval(wi_w), scale, ok)
        return out

    batches = []
    if strategy in ("brdf", "mis"):
        s_wi, s_weight, s_pdf, s_delta = _by_material(
            groups, n, lambda b, r: _sample_arrays(b.sample(_take(wo_l, r), _take(u, r)[:, _BRDF_U])))
        s_wi_w = surf.frame.to_world(s_wi)
        batches.append((s_wi_w, s_pdf > 0))
    if strategy in ("light", "mis"):
        l_wi_w, l_li, l_pdf = hemi.sample(surf.p, u[:, _LIGHT_U])
        l_wi = surf.frame.to_local(l_wi_w)  # once: the MIS weight below needs it too
        cos_i = l_wi[:, 2]
        batches.append((l_wi_w, (l_pdf > 0) & (cos_i > 0)))
    oks = visible(*batches)

    if strategy in ("brdf", "mis"):
        # The lights are looked up at every row (cheaper than gathering the
        # visible ones); an invalid sample's direction need not be a unit vector.
        s_wi_w = np.where((s_pdf > 0)[:, None], s_wi_w, surf.ng)
        li, light_pdf = hemi.eval_pdf(s_wi_w)
        # A delta sample is one light sampling cannot produce: it keeps its full weight.
        scale = np.where(s_delta, 1.0, _power_heuristic(s_pdf, light_pdf)) if strategy == "mis" else np.ones(n)
        _accumulate(out, s_weight, li, scale, oks[0])

    if strategy in ("light", "mis"):
        scale = cos_i / np.where(l_pdf > 0, l_pdf, 1.0)
        if strategy == "mis":
            (brdf_pdf,) = _by_material(groups, n, lambda b, r: (b.pdf(_take(wo_l, r), _take(l_wi, r)),))
            scale = scale * _power_heuristic(l_pdf, brdf_pdf)
        _accumulate(out, _eval_by_material(groups, wo_l, l_wi), l_li, scale, oks[-1])
    return out


def _sample_arrays(s):
    """A :class:`~radiometry.brdfs.Sample` as ``(wi (N, 3), weight (N, 3), pdf (N,), delta (N,))``."""
    n = len(s.pdf)
    return s.wi, _rgb(s.weight, n), s.pdf, np.broadcast_to(s.delta, (n,))


def _discrete_term(scene, materials, surf, wo_l, groups, shadows, caster, out) -> None:
    """Add the exact sum over delta lights, with one shadow ray each, to ``out`` (N, 3).

    Every point is handled in one batch per light (incidence, frame
    transform, shadow rays), so only the BRDF evaluation is split by
    material.

    Parameters
    ----------
    materials : sequence of Material
    groups : list of (int, (M,) int or None)
        Material index and the rows of ``surf`` that carry it (None: all).
    """
    # A delta lobe reflects a delta light toward a set of measure zero.
    delta = [bool(materials[m].brdf.flags & Flags.DELTA) for m, _ in groups]
    if not scene.discrete_lights or all(delta):
        return
    n = len(surf)
    skip = None  # rows of delta materials (whose eval is 0): no shadow rays for them
    if any(delta):
        skip = np.zeros(n, dtype=bool)
        for (_, idx), d in zip(groups, delta):
            if d:
                skip[idx] = True
    brdfs = [(materials[m].brdf, idx) for m, idx in groups]
    for light in scene.discrete_lights:
        inc = light.incident(surf.p)
        e = _rgb(inc.irradiance, n)
        wi_l = surf.frame.to_local(inc.wi)
        cos_i = wi_l[:, 2]
        f = _eval_by_material(brdfs, wo_l, wi_l)
        reach = _lit(inc.wi, surf.ng, e, cos_i)
        if skip is not None:
            reach &= ~skip
        if shadows and reach.any():
            idx = np.flatnonzero(reach)
            if np.all(np.isinf(inc.distance[idx])):
                vis = caster._visible_dirs(surf.p[idx], surf.ng[idx], inc.wi[idx])
            else:
                target = np.repeat(np.asarray(light.position, dtype=np.float64)[None], len(idx), axis=0)
                vis = caster._visible(surf.p[idx], surf.ng[idx], target)
            reach[idx] = vis
        _accumulate(out, f, e, cos_i, reach)


@kernel
def _lit(wi, ng, irradiance, cos_i):
    """Where a delta light can reach a point: above both tangent planes, with irradiance, (N,) bool.

    Parameters
    ----------
    wi, ng : (N, 3) float64
        Unit directions toward the light and geometric normals (world).
    irradiance : (N, 3) float64
    cos_i : (N,) float64
        Cosine to the shading normal.
    """
    n = wi.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        above = _dot3(wi[i, 0], wi[i, 1], wi[i, 2], ng[i, 0], ng[i, 1], ng[i, 2]) > 0.0 and cos_i[i] > 0.0
        out[i] = above and (irradiance[i, 0] > 0.0 or irradiance[i, 1] > 0.0 or irradiance[i, 2] > 0.0)
    return out


def shade(scene, surf: Surface, u: np.ndarray | None, *, plans: dict, materials=None, caster=None,
          on_surface: bool = True):
    """Reflected radiance toward ``surf.wo`` at every point, (N, 3).

    Parameters
    ----------
    scene : Scene
    surf : Surface
        N shading points.
    u : (N, HEMI_DIMS) float or None
        One hemisphere sample per point (None when no plan draws one: no
        hemispherical light, or closed forms only).
    plans : dict int -> Plan
        The strategy per material index (see :func:`plan`).
    materials : sequence of Material, optional
        Overrides ``scene.materials`` (the probe's virtual white Lambert).
    caster : RayCaster, optional
        For shadow rays; defaults to ``scene.caster()`` when shadows are needed.
    on_surface : bool
        Whether the points lie on the scene's meshes (see :func:`needs_shadow_rays`).

    Returns
    -------
    (N, 3) float radiance, in the scene's radiance units.
    """
    materials = scene.materials if materials is None else materials
    shadows = needs_shadow_rays(scene, on_surface=on_surface)
    if shadows and caster is None:
        caster = scene.caster()
    hemi = HemisphereSum(scene.hemispherical_lights)
    n = len(surf)
    out = np.zeros((n, 3))
    if not n:
        return out
    # The materials present, in index order (a count is one pass; np.unique sorts).
    present = np.flatnonzero(np.bincount(surf.material))
    groups = [(int(m), None if len(present) == 1 else np.flatnonzero(surf.material == m)) for m in present]
    wo_l = surf.frame.to_local(surf.wo)
    _discrete_term(scene, materials, surf, wo_l, groups, shadows, caster, out)
    for m, idx in groups:
        rows = slice(None) if idx is None else idx
        k = n if idx is None else len(idx)
        for amb in scene.ambient_lights:
            out[rows] += _colour(materials[m].ka, k) * _colour(amb.intensity, k)
    # The materials that share a strategy are estimated together.
    families = {}
    for m, idx in groups:
        strategy = plans[m].strategy
        if strategy != "none":
            families.setdefault("brdf" if strategy == "delta" else strategy, []).append((m, idx))
    for strategy, members in families.items():
        if len(members) == len(groups):  # every point
            sub, sub_wo, sub_u, rows = surf, wo_l, u, slice(None)
            local = [(materials[m].brdf, idx) for m, idx in members]
        else:
            # The family's points, material after material: each is a slice of the subset.
            rows = np.concatenate([idx for _, idx in members])
            sub, sub_wo, sub_u = surf.subset(rows), wo_l[rows], None if u is None else u[rows]
            bounds = np.cumsum([0] + [len(idx) for _, idx in members])
            local = [(materials[m].brdf, slice(lo, hi) if len(members) > 1 else None)
                     for (m, _), lo, hi in zip(members, bounds, bounds[1:])]
        out[rows] += _hemisphere_term(sub, sub_wo, local, strategy, sub_u, hemi, shadows, caster)
    return out
