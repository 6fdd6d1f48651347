"""Camera rays -> images, in bounded chunks, reproducibly.

A render walks the image in tiles of whole pixels; each tile's random points
come from its own generator ``SeedSequence([seed, 2, first pixel])``, so the
image depends only on the seed (and the chunk size, which sets where tiles
start), never on the thread count or the order tiles finish in. Tiles run
on a pool of threads (the compiled kernels and Embree release the GIL); each
writes only its own pixels. Memory is bounded by the chunk size times the
thread count, whatever the sample count: a pixel whose samples exceed a
chunk is traced in several batches (each thread then also holds that
pixel's point set, at most ``MAX_POINT_BYTES``).

Per pixel, ``spp`` samples jitter the position inside the pixel (a box
filter) and, where some material samples the hemisphere, drive one
hemisphere sample each; every pixel gets its own point set of ``spp``
points (:func:`radiometry.samplers.point_sets`) with only the dimensions
the plans use.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
import weakref
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np

from .coverage import unseen_lobe_notes
from .estimators import ESTIMATORS, EXACT_STRATEGIES, HEMI_DIMS, HemisphereSum, Plan, needs_shadow_rays, plan, shade
from .jit import kernel
from .lights import _ON_LIGHT, AmbientLight, DeltaLight, HemisphericalLight
from .samplers import KINDS, point_sets
from .scene import SceneWarning
from .shading import SHADING_MODES, Geometry, exact_fallbacks, light_label, lost_shadows
from .validation import positive_int

__all__ = ["FLOAT32_MAX", "RenderResult", "render", "plans_for", "run_tiles", "check_representable",
           "estimator_notes", "show_notes"]

#: Images are stored as float32 (``.npy``, ``.pfm``, ``.exr``): the largest
#: radiance a render may produce.
FLOAT32_MAX = float(np.finfo(np.float32).max)

# Camera samples traced at once per thread: bounds the temporaries (about 2 KB each) to
# ~64 MB per thread, and makes tiles small enough to share out among threads.
DEFAULT_CHUNK = 1 << 15
# The random points of one pixel are drawn at once (a stratified or Sobol set
# must be whole); beyond this many bytes a request is refused up front.
MAX_POINT_BYTES = 1 << 30
# Plans that draw no hemisphere sample (a delta lobe still takes its u, unused).
_UNSAMPLED = ("none", "closed-form")


@dataclass
class RenderResult:
    """A rendered image and how it was made.

    Attributes
    ----------
    image : (H, W, 3) float64
        Mean radiance per pixel.
    spp : int
    seconds : float
        Wall time of the render.
    plans : dict
        Material name -> (strategy, reason) as chosen by the estimator.
    shading, estimator, sampler : str
    samples : int
        Camera samples traced (H * W * spp).
    notes : list of str
        What the render defaulted, left unused or cannot show (also issued
        as :class:`~radiometry.scene.SceneWarning`).
    """

    image: np.ndarray
    spp: int
    seconds: float
    plans: dict
    shading: str
    estimator: str
    sampler: str
    samples: int = 0
    stats: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def summary(self) -> dict:
        """JSON-ready description: sample count, time, mean radiance, plans, notes."""
        return {
            "samples": self.samples,
            "spp": self.spp,
            "seconds": self.seconds,
            "mean_radiance": self.image.reshape(-1, 3).mean(axis=0).tolist(),
            "shading": self.shading,
            "estimator": self.estimator,
            "sampler": self.sampler,
            "plans": self.plans,
            "notes": list(self.notes),
        }


def plans_for(scene, estimator: str, materials=None, *, on_surface: bool = True) -> dict[int, Plan]:
    """The strategy for every material of ``scene`` (index -> Plan)."""
    hemi = HemisphereSum(scene.hemispherical_lights)
    materials = scene.materials if materials is None else materials
    return {k: plan(scene, m.brdf, estimator, hemi, on_surface=on_surface) for k, m in enumerate(materials)}


def show_notes(notes, stacklevel: int = 3) -> None:
    """Issue each note as a :class:`~radiometry.scene.SceneWarning` (stderr, unless filtered)."""
    for note in notes:
        warnings.warn(note, SceneWarning, stacklevel=stacklevel)


def estimator_notes(scene, estimator: str, plans: dict, materials) -> list[str]:
    """Notes for an estimator asked for by name that some of ``materials`` (indices) do not use, and why."""
    if estimator == "auto":
        return []
    why = {}
    for k in sorted(materials):
        if plans[k].strategy != estimator:
            why.setdefault(plans[k].reason, []).append(repr(scene.materials[k].name))
    return [f"estimator {estimator!r} is not used for material(s) {', '.join(names)}: {reason}"
            for reason, names in why.items()]


def _nearest_distance(light, scene) -> tuple[float, str]:
    """Distance from a point light to the closest triangle that could carry it past float32, and its object.

    An object whose bounding box is far enough for ``peak_irradiance`` to
    fit is skipped (the attenuation falls with distance): the exact
    point-triangle distances are needed only near the light.
    Degenerate triangles, which no ray hits, are left out.

    Returns
    -------
    (float, str)
        ``(inf, "")`` when no object needs a closer look.
    """
    from trimesh.triangles import closest_point

    point = np.asarray(light.position, dtype=np.float64)
    best, name = np.inf, ""
    for obj in scene.objects:
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        if light.peak_irradiance(float(np.linalg.norm(np.maximum(np.maximum(lo - point, point - hi), 0.0)))) \
                <= FLOAT32_MAX:
            continue
        ok = np.any(obj.face_normals != 0.0, axis=1)
        if ok.any():
            tri = obj.vertices[obj.faces[ok]]
            d = float(np.min(np.linalg.norm(closest_point(tri, np.broadcast_to(point, (len(tri), 3))) - point, axis=1)))
            if d < best:
                best, name = d, obj.name
    return best, name


def check_representable(scene) -> None:
    """Refuse, before any ray is traced, a scene whose lights deliver more than float32 can hold.

    A light's own quantity is checked, the BRDFs left out: a hemispherical
    light's peak radiance (the camera sees it where it misses the
    surfaces), an ambient light's intensity times the largest ``ka``, a
    directional light's irradiance, and a point light's irradiance
    ``I f_att(d)`` at the surface point closest to it (a light on a surface,
    within the 1.5e-154 where the light gives 0, has no finite bound and is
    left to the check of each rendered tile).

    Raises
    ------
    ValueError
        Naming the light, its quantity and where it reaches it, when that
        exceeds :data:`FLOAT32_MAX`.
    """
    if scene in _REPRESENTABLE:
        return
    ka = max((float(np.max(m.ka)) for m in scene.materials), default=0.0)
    for light in scene.lights:
        where = ""
        if isinstance(light, HemisphericalLight):
            what, value, unit = "peak radiance", light.peak_radiance, "W/(m² sr)"
        elif isinstance(light, AmbientLight):
            what, value, unit = "intensity times the largest ka", float(np.max(light.intensity)) * ka, "W/(m² sr)"
        elif isinstance(light, DeltaLight):
            distance = np.inf
            if getattr(light, "position", None) is not None:
                distance, name = _nearest_distance(light, scene)
                if not name or distance <= _ON_LIGHT:  # every surface far enough, or one on the light
                    continue
                where = f" at the nearest surface point (object {name!r}, {distance:.3g} from the light)"
            what, value, unit = "irradiance", light.peak_irradiance(distance), "W/m²"
        else:
            continue
        if not value <= FLOAT32_MAX:
            raise ValueError(
                f"{light_label(scene, light)}: its {what} reaches {value:.3g} {unit}{where}, beyond {FLOAT32_MAX:.3g}, "
                "the largest float32 that images are stored in; scale the light down")
    _REPRESENTABLE.add(scene)


# Scenes already checked (frozen: a changed scene is a new object), so repeated renders pay once.
_REPRESENTABLE: "weakref.WeakSet" = weakref.WeakSet()


def _check_choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")


def _progress(total: int, desc: str, enabled):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="px", disable=(not sys.stderr.isatty()) if enabled is None else not enabled,
                leave=False)


def render(
    scene,
    *,
    spp: int | None = None,
    shading: str | None = None,
    estimator: str | None = None,
    sampler: str | None = None,
    seed: int | None = None,
    chunk: int = DEFAULT_CHUNK,
    progress: bool | None = None,
    rows: tuple[int, int] | None = None,
    threads: int | None = None,
) -> RenderResult:
    """Render ``scene`` from its camera.

    Parameters
    ----------
    scene : Scene
    spp, shading, estimator, sampler, seed
        Override the scene's ``[render]`` settings.
    chunk : int
        Camera samples traced at once: bounds memory whatever ``spp``. Tiles
        hold ``max(1, chunk // spp)`` whole pixels, each tile with its own
        random stream, so the image depends on ``chunk`` only through where
        tiles start (keep the default for reproducible images).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).
    rows : (start, stop), optional
        Render only these image rows (the rest stay 0), for resumable or
        split renders.
    threads : int, optional
        Tiles rendered at once (default: the CPU count). The image does not
        depend on it, bit for bit.

    Returns
    -------
    RenderResult
    """
    settings = scene.render
    spp = settings.spp if spp is None else int(spp)
    shading = settings.shading if shading is None else shading
    estimator = settings.estimator if estimator is None else estimator
    sampler = settings.sampler if sampler is None else sampler
    seed = settings.seed if seed is None else int(seed)
    if spp < 1:
        raise ValueError(f"spp must be a positive integer, got {spp}")
    threads = positive_int("threads", (os.cpu_count() or 1) if threads is None else threads)
    _check_choice("shading", shading, SHADING_MODES)
    _check_choice("estimator", estimator, ESTIMATORS)
    _check_choice("sampler", sampler, KINDS)
    if scene.camera is None:
        raise ValueError("the scene has no [camera] table: render needs one (probe does not)")
    cam = scene.camera
    width, height = cam.width, cam.height
    t0 = time.perf_counter()

    check_representable(scene)

    caster = scene.caster()
    geom = Geometry.from_scene(scene) if scene.objects else None
    hemi = HemisphereSum(scene.hemispherical_lights)
    plans = plans_for(scene, estimator)
    notes = [] if scene.lights else ["the scene has no lights: the image is black"]
    if geom is not None:
        notes += geom.notes
        if shading == "exact":
            notes += exact_fallbacks(scene)
        elif shading in ("flat", "gouraud") and scene.discrete_lights and needs_shadow_rays(scene):
            notes += lost_shadows(scene, geom, shading, caster)
    shown = {o.material for o in scene.objects}
    notes += estimator_notes(scene, estimator, plans, shown)
    # Seen along the normal, the most favourable view for either blind density: a lobe missed
    # there is missed at every pixel.
    notes += unseen_lobe_notes(scene.materials, {k: plans[k] for k in sorted(shown)}, 1.0, spp,
                               what=f"render at {spp} spp, viewed along the normal")
    show_notes(notes)
    # Pixel jitter, and a hemisphere sample only where some material draws one: a scene lit by
    # delta lights alone (or shaded in closed form) has nothing else random to draw.
    dims = 2 + (HEMI_DIMS if any(p.strategy not in _UNSAMPLED for p in plans.values()) else 0)
    eye = np.asarray(cam.position, dtype=np.float64)
    image = np.zeros((height, width, 3))

    vertex_colour = face_colour = None
    if geom is not None and shading == "gouraud":
        vertex_colour = _shade_at(scene, geom.vertex_surface(np.arange(len(geom.vertices)), eye),
                                  spp, sampler, seed, 0, chunk, plans, caster, threads)
    elif geom is not None and shading == "flat":
        # Zero-area faces have no normal to shade with, and no ray can hit them.
        shaded = np.flatnonzero(np.any(geom.face_normals != 0.0, axis=1))
        face_colour = np.zeros((len(geom.faces), 3))
        face_colour[shaded] = _shade_at(scene, geom.face_surface(shaded, eye),
                                        spp, sampler, seed, 1, chunk, plans, caster, threads)

    row_lo, row_hi = (0, height) if rows is None else rows
    if spp * dims * 8 > MAX_POINT_BYTES:
        raise ValueError(
            f"spp = {spp} needs {spp * dims * 8 / 2**30:.1f} GiB of random points for one pixel; "
            f"allowed: spp <= {MAX_POINT_BYTES // (dims * 8)} (render fewer spp several times with different seeds)"
        )
    # Whole pixels per tile; a tile's samples are traced in batches of at most `chunk`.
    pix_per_tile = max(1, chunk // spp)
    first, last = row_lo * width, row_hi * width
    flat = image.reshape(-1, 3)

    def tile(p0):
        p1 = min(p0 + pix_per_tile, last)
        n_pix = p1 - p0
        rng = np.random.default_rng(np.random.SeedSequence([seed, 2, p0]))
        u_all = point_sets(sampler, n_pix, spp, dims, rng).reshape(n_pix * spp, dims)
        total = np.zeros((n_pix, 3))
        for s0 in range(0, n_pix * spp, chunk):
            u = u_all[s0:s0 + chunk]
            pixel = _jittered_pixels(u, p0, s0, spp, width)
            radiance = _trace(scene, cam, pixel, u, geom, caster, hemi, shading, plans, eye,
                              vertex_colour, face_colour)
            _add_by_pixel(total, radiance, s0, spp)
        flat[p0:p1] = total / spp
        # A BRDF can carry a light that passed check_representable past float32: stop at the first such tile.
        bad = ~np.all(flat[p0:p1] <= FLOAT32_MAX, axis=1)  # NaN counts as bad too
        if bad.any():
            py, px = divmod(p0 + int(np.argmax(bad)), width)
            raise ValueError(f"pixel (x={px}, y={py}) has radiance {flat[py * width + px].tolist()}, beyond "
                             f"{FLOAT32_MAX:.3g}, the largest float32 that images are stored in; "
                             "scale the lights down")
        return n_pix

    with _progress(last - first, "render", progress) as bar:
        run_tiles(tile, range(first, last, pix_per_tile), threads, bar.update)
    names = [m.name for m in scene.materials]
    return RenderResult(
        image=image, spp=spp, seconds=time.perf_counter() - t0,
        plans={names[k]: {"strategy": p.strategy, "reason": p.reason} for k, p in plans.items()},
        shading=shading, estimator=estimator, sampler=sampler, samples=(row_hi - row_lo) * width * spp,
        notes=notes,
    )


@kernel
def _jittered_pixels(u, p0, s0, spp, width):
    """Continuous pixel positions (N, 2) of a tile's samples ``s0 ...``: the box filter.

    Sample ``j`` of the tile belongs to pixel ``p0 + j // spp`` (row-major,
    ``width`` pixels per row) and lands at ``u[:, 0:2]`` inside it.
    """
    pixel = np.empty((u.shape[0], 2))
    for i in range(u.shape[0]):
        py, px = divmod(p0 + (s0 + i) // spp, width)
        pixel[i, 0] = px + u[i, 0]
        pixel[i, 1] = py + u[i, 1]
    return pixel


@kernel
def _add_by_pixel(total, radiance, s0, spp):
    """Sum the samples' radiance (N, 3) into their pixels' rows of ``total``, in sample order."""
    for i in range(radiance.shape[0]):
        row = (s0 + i) // spp
        for k in range(3):
            total[row, k] += radiance[i, k]


def run_tiles(work, starts, threads: int, done=None) -> None:
    """Call ``work(start)`` for every start, on ``threads`` threads.

    At most two tiles per thread are queued at a time, so memory stays bounded
    and an interrupt (Ctrl-C) or a worker's exception stops the render after
    the tiles in flight instead of after all of them.

    Parameters
    ----------
    work : callable
        ``work(start) -> result``; tiles must write disjoint outputs.
    starts : iterable
    threads : int
    done : callable, optional
        Called in the calling thread with each result, in completion order
        (progress bars).
    """
    done = done or (lambda result: None)
    if threads == 1:
        for start in starts:
            done(work(start))
        return
    pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="tiles")
    pending = set()
    try:
        for start in starts:
            if len(pending) >= 2 * threads:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    done(f.result())
            pending.add(pool.submit(work, start))
        for f in pending:
            done(f.result())
        pending = set()
    finally:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True)


def _trace(scene, cam, pixel, u, geom, caster, hemi, shading, plans, eye, vertex_colour, face_colour):
    """Radiance (N, 3) of camera samples at continuous pixel positions ``pixel`` (N, 2)."""
    origins, dirs = cam.generate_rays(pixel)
    radiance = np.zeros((len(dirs), 3))
    if geom is None:
        if hemi:
            radiance[:] = hemi.eval(dirs)
        return radiance
    hits = caster.intersect(origins, dirs)
    hit = hits.hit
    if hemi:
        # The camera sees the environment where it sees no surface.
        radiance[~hit] = hemi.eval(dirs[~hit])
    idx = np.flatnonzero(hit)
    if len(idx):
        if shading == "gouraud":
            h = _take_hits(hits, idx)
            radiance[idx] = geom.interpolate(vertex_colour, geom.global_faces(h), h.u, h.v)
        elif shading == "flat":
            radiance[idx] = face_colour[geom.global_faces(_take_hits(hits, idx))]
        else:
            surf = geom.hit_surface(hits, eye, shading, idx)
            radiance[idx] = shade(scene, surf, u[idx, 2:] if u.shape[1] > 2 else None, plans=plans, caster=caster)
    return radiance


def _take_hits(hits, idx):
    from .rays import Hits

    return Hits(t=hits.t[idx], prim=hits.prim[idx], geom=hits.geom[idx], u=hits.u[idx], v=hits.v[idx], ng=hits.ng[idx])


def _shade_at(scene, surf, spp, sampler, seed, stream, chunk, plans, caster, threads) -> np.ndarray:
    """Mean radiance over ``spp`` samples at fixed shading points (vertices, centroids), (N, 3)."""
    n = len(surf)
    out = np.zeros((n, 3))
    if all(p.strategy in EXACT_STRATEGIES for p in plans.values()):
        spp = 1  # nothing random to average: the discrete sum and closed forms are exact
    per = max(1, chunk // spp)

    def block(start):
        stop = min(start + per, n)
        rng = np.random.default_rng(np.random.SeedSequence([seed, stream, start]))
        u = point_sets(sampler, stop - start, spp, HEMI_DIMS, rng)
        sub = surf.subset(np.repeat(np.arange(start, stop), spp))
        out[start:stop] = shade(scene, sub, u.reshape(-1, HEMI_DIMS), plans=plans, caster=caster).reshape(
            stop - start, spp, 3).mean(axis=1)

    run_tiles(block, range(0, n, per), threads)
    return out
