"""Speed against error: the lab against Mitsuba 3 on the same scenes (issue 9).

What is measured, all in one run so that every ratio compares numbers taken
on the same machine under the same load:

1. **Ray layer.** :func:`experiments.bench_rays.run`: the float64 wrapper
   against raw embreex, on one thread and on all cores.
2. **Same estimator, same scene.** Camera samples per second of the lab's
   ``render(estimator="mis", sampler="independent")`` and of Mitsuba's
   ``direct`` integrator (one emitter and one BSDF sample per camera sample,
   combined by the power heuristic, independent sampler), both Mitsuba
   variants when available. The scene is exported, not re-modelled: the
   lab's world-space meshes are written as PLY files by trimesh *with their
   vertex normals* (Mitsuba's ``face_normals`` defaults to false and then
   interpolates the file's normals, as the lab's ``phong`` shading does),
   the camera becomes a ``perspective`` sensor with ``fov_axis = "y"`` and
   ``look_at``, the film a box-filtered ``hdrfilm``.
3. **A neutral reference and the agreement gate.** A high-spp image of the
   lab (its best estimator and point set, in batches) and one of Mitsuba
   (llvm when it runs, independent sampler) are compared on the pixels
   fully inside one object (every sub-pixel position hits the same
   object): mean ratio, z of the mean, per-pixel excess over the combined
   noise (:func:`agreement`). A scene where they disagree is reported as a
   failure and gets no speed figure; otherwise the reference is their
   inverse-variance weighted mean (:func:`neutral_reference`).
4. **Time to error, measured.** Each renderer runs an spp ladder 1, 2, 4,
   ... until it reaches RMSE 3e-3 or the preset's time cap; the times to
   1e-2 and 3e-3 are interpolated between measured points on log-log axes,
   extrapolated only within 2x of the last measured spp, and otherwise
   "not reached within N s" (:func:`time_to_error`). The lab runs ``auto``,
   its best estimator x point set and the same estimator as Mitsuba's;
   Mitsuba runs ``direct`` with each of its samplers (independent,
   stratified, multijitter, orthogonal, ldsampler; the spp reported is the
   one the sampler used) in both variants, and the lab's ``auto`` is
   compared with the best of them (:func:`best_of`). Materials ``auto``
   solves in closed form are listed, and such a scene's ratio is kept out
   of the headline (:func:`scene_summary`).
5. **Cold start.** The first render in a fresh process with an empty numba
   cache, with a filled one, and warm; the CLI's time to its first output
   (:func:`cold_start`).
6. **Memory.** Peak RSS (``VmHWM``) and the tracemalloc peak of a render
   in a fresh subprocess, at two sample counts.
7. **Profile.** Where the lab's render spends its time (cProfile, one ray
   thread so that every call is seen), by module and by phase.

Conventions found (and enforced here)
-------------------------------------
* Camera: Mitsuba's ``look_at`` maps camera +z to the view direction and
  camera +x to ``up x dir`` (the left); its film's pixel (0, 0) is the top
  left of the image as seen, like the lab's. No flip is needed.
* Materials: Lambert -> ``diffuse``; GGX -> ``roughconductor`` with
  ``distribution = "ggx"``, ``material = "none"`` (F = 1),
  ``sample_visible = true``, ``alpha_u = alpha_x`` along the shading
  frame's s axis. Mitsuba's G2 is separable, so the lab's model is rebuilt
  with ``masking = "separable"`` and ``F0 = 1`` (Mitsuba's conductor has no
  Schlick term). Both are wrapped in ``twosided`` (the lab is two-sided).
* Tangents: Mitsuba's s axis is dp/du of the mesh UVs, constant per
  triangle, Gram-Schmidt-projected onto the interpolated normal; without
  UVs it is ``coordinate_system(face normal)``. The lab interpolates vertex
  tangents. For an anisotropic sphere the exporter writes latitude-longitude
  UVs about the axis of the lab's azimuthal tangents (seam and poles split
  per face), so both frames follow the lines of latitude; what still
  differs (per-face vs interpolated) is measured per pixel and reported.
* Environment maps: Mitsuba's ``envmap`` has +y up, u = atan2(x, -z) / 2pi,
  v = acos(y) / pi, bilinear interpolation with column samples at texel
  centres and row samples at theta = k pi / (H - 1); the lab's map is
  piecewise constant with rows at their centres and phi counter-clockwise
  about ``up`` from +x (for ``up = +y`` this is phi_mitsuba = pi/2 -
  phi_lab: a mirror, not a rotation, so no ``to_world`` rotation can align
  the two). The exporter therefore resamples the lab's light into a finer
  map at Mitsuba's own sample directions, each sample the solid-angle
  weighted box average of the lab's radiance around it, so that Mitsuba's
  bilinear reconstruction integrates to the lab's power; a one-texel probe
  verifies that the same direction lights up in both.

Usage: ``radiometry bench [--quick] [--json] [--out DIR]`` or
``python -m experiments.bench [--quick]``.
"""

from __future__ import annotations

import cProfile
import glob
import json
import math
import os
import platform
import pstats
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

__all__ = ["Preset", "QUICK", "FULL", "SCENES", "run", "prepare", "interior_mask", "rmse", "time_to_error",
           "describe_time", "best_of", "agreement", "neutral_reference", "closed_forms", "scene_summary",
           "cold_start", "mitsuba_status", "MitsubaExport", "MITSUBA_SAMPLERS", "envmap_probe", "format_summary"]

SCENE_DIR = Path(__file__).resolve().parent / "scenes"
#: The shipped scenes of the benchmark (``experiments/scenes/<name>.toml``).
SCENES = ("lambert_dome", "ggx_dome", "envmap_sun", "ggx_point_occluder")
#: RMSE targets, in the scenes' radiance units.
TARGETS = (1e-2, 3e-3)
VARIANTS = ("scalar_rgb", "llvm_ad_rgb")
#: Mitsuba 3's samplers. Every one but ``independent`` rounds the sample count (stratified and ldsampler to a
#: square, ldsampler also to a power of two, orthogonal to the square of a prime, multijitter to a product of
#: two near-equal factors); the spp reported is the one Mitsuba's sampler used, read back after each render.
MITSUBA_SAMPLERS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")
# Seeds: the reference and the converged Mitsuba image never share a seed
# with a measured render.
_SEED_CURVE, _SEED_RATE, _SEED_REF, _SEED_CHECK, _SEED_SCREEN = 7, 11, 1000, 2000, 3000
# Mitsuba's LLVM wavefront holds every sample of a pass at once; passes of at
# most this many samples keep its memory bounded (~1 GB).
_LLVM_PASS_SAMPLES = 1 << 22


#: What had to be matched between the two renderers (see the module docstring); the probes verify them.
CONVENTIONS = {
    "camera": "perspective, fov_axis y = the lab's vertical fov, to_world look_at(position, look_at, up); "
              "Mitsuba's pixel (0, 0) is the top left as seen, as the lab's (camera probe: a small sphere "
              "lands on the same pixel); hdrfilm with a box rfilter = the lab's per-pixel jitter average",
    "mesh": "PLY from trimesh with the lab's vertex normals (float32); Mitsuba's face_normals defaults to false "
            "and interpolates them like the lab's phong shading (normals agree to 0.03 deg)",
    "lambert": "diffuse, reflectance = kd; both wrapped two-sided",
    "ggx": "roughconductor, distribution ggx, material none (F = 1), sample_visible true, alpha_u = alpha_x "
           "along sh_frame.s; the lab uses masking = separable (Mitsuba's G = G1(wi) G1(wo)) and F0 = 1",
    "tangents": "Mitsuba: s = dp/du of the mesh UVs per triangle, Gram-Schmidt onto the interpolated normal "
                "(coordinate_system(face normal) without UVs); lab: interpolated vertex tangents. Exported: "
                "lat-long UVs about the lab's tangent axis, seams and poles split per face",
    "envmap": "Mitsuba: +y up, u = atan2(x, -z)/2pi, v = acos(y)/pi, bilinear, columns at texel centres, rows "
              "at theta = k pi/(H-1); lab (up = +y): phi counter-clockwise from +x, phi_mitsuba = pi/2 - "
              "phi_lab (a mirror: to_world = [t, up, -s] with det -1), piecewise constant, rows at centres. "
              "Exported by resampling the lab's radiance at Mitsuba's sample directions (box-filtered)",
    "lights": "dome (full sphere) -> constant; point (1/d^2) -> point, intensity; directional -> directional "
              "with the direction negated (lab: toward the light)",
    "estimator": "lab render(estimator='mis', sampler='independent') = Mitsuba direct (emitter_samples 1, "
                 "bsdf_samples 1, power heuristic), independent sampler",
}


@dataclass(frozen=True)
class Preset:
    """How much work each part of the benchmark does.

    Attributes
    ----------
    name : str
    width : int
        Image width; the height follows the scene camera's aspect ratio.
    rate_spp, rate_repeats : int
        spp of the samples-per-second renders and how many are timed (median).
    screen_width : int
        Image width of the estimator screening renders.
    screen_spp : (int, int)
        The two spp of the screening (their error ratio gives the slope).
    ref_seconds : float
        Wall-time budget of the lab's reference (all batches).
    ref_batches : int
        Independent batches of the reference and of Mitsuba's converged image
        (their spread gives the per-pixel standard error).
    ref_max_spp : int
        Upper bound of the spp per reference batch.
    check_seconds : float
        Wall-time budget of Mitsuba's converged image.
    curve_seconds : float
        Budget of one time-to-error curve (the sum of its renders).
    curve_max_spp : int
    envmap_upsample : int
        Mitsuba map rows/columns per lab texel.
    memory_width : int
    memory_spp : (int, int[, int])
        Two spp whose tiles hold the same ``DEFAULT_CHUNK`` samples (width x
        spp <= chunk), and optionally a third whose single row exceeds it.
    profile_spp : int
    estimators, samplers : tuple of str
        The screening's candidates (every estimator and point set by default).
    """

    name: str
    width: int
    rate_spp: int
    rate_repeats: int
    screen_width: int
    screen_spp: tuple
    ref_seconds: float
    ref_batches: int
    ref_max_spp: int
    check_seconds: float
    curve_seconds: float
    curve_max_spp: int
    envmap_upsample: int
    memory_width: int
    memory_spp: tuple
    profile_spp: int
    estimators: tuple = ("uniform", "cosine", "brdf", "light", "mis", "auto")
    samplers: tuple = ("independent", "stratified", "sobol")


QUICK = Preset("quick", width=128, rate_spp=16, rate_repeats=7, screen_width=64, screen_spp=(4, 16),
               ref_seconds=45.0, ref_batches=8, ref_max_spp=4096, check_seconds=12.0, curve_seconds=5.0,
               curve_max_spp=4096, envmap_upsample=4, memory_width=64, memory_spp=(128, 512, 8192),
               profile_spp=8)
FULL = Preset("full", width=256, rate_spp=32, rate_repeats=9, screen_width=128, screen_spp=(8, 32),
              ref_seconds=600.0, ref_batches=8, ref_max_spp=1 << 13, check_seconds=240.0, curve_seconds=180.0,
              curve_max_spp=1 << 13, envmap_upsample=8, memory_width=128, memory_spp=(64, 256, 8192),
              profile_spp=16)


def _say(log, msg: str) -> None:
    if log is not None:
        log(msg)


# ---------------------------------------------------------------------------
# The lab side: scenes as both renderers see them


def prepare(path, width: int | None = None):
    """Load a scene and make it a model both renderers implement identically.

    * ``phong`` shading (Mitsuba interpolates the vertex normals; the lab's
      ``exact`` analytic sphere normals have no Mitsuba counterpart);
    * GGX rebuilt with ``masking = "separable"`` and ``F0 = 1`` (Mitsuba's
      ``roughconductor`` with ``material = "none"``);
    * the camera resized to ``width`` (height by the aspect ratio).

    Returns
    -------
    (Scene, list of str)
        The scene and a note per change.

    Raises
    ------
    ValueError
        For a material other than Lambert or GGX.
    """
    from radiometry.brdfs import GGX, Lambert
    from radiometry.scene import load_scene

    scene = load_scene(path)
    notes = []
    materials = []
    for m in scene.materials:
        b = m.brdf
        if isinstance(b, GGX):
            if b.masking != "separable" or np.any(np.asarray(b.F0) != 1.0):
                notes.append(f"material {m.name}: GGX with F0 {np.asarray(b.F0).tolist()} and {b.masking} masking "
                             f"-> F0 = 1, separable masking (Mitsuba roughconductor, material none)")
            materials.append(replace(m, brdf=GGX(alpha_x=b.alpha_x, alpha_y=b.alpha_y, F0=1.0, masking="separable")))
        elif isinstance(b, Lambert):
            materials.append(m)
        else:
            raise ValueError(f"{path}: material {m.name}: {b.name} has no Mitsuba counterpart here "
                             f"(the benchmark supports lambert and ggx)")
    settings = scene.render
    if settings.shading != "phong":
        notes.append(f"shading {settings.shading} -> phong (interpolated vertex normals, as Mitsuba)")
    cam = scene.camera
    if width is not None and width != cam.width:
        height = max(1, round(width * cam.height / cam.width))
        cam = replace(cam, width=int(width), height=int(height))
    scene = replace(scene, camera=cam, materials=tuple(materials), render=replace(settings, shading="phong"))
    return scene, notes


def interior_mask(scene, grid: int = 8) -> np.ndarray:
    """``(H, W) bool``: pixels whose every sub-pixel position hits one and the same object.

    A ``grid x grid`` lattice spanning the whole pixel, edges included,
    stands for "all camera samples": a pixel passes only if every lattice
    ray hits the same object, so no silhouette and no background reaches
    the error measure.
    """
    cam = scene.camera
    caster = scene.caster()
    w, h = cam.width, cam.height
    offs = np.linspace(0.0, 1.0 - 1e-9, grid)
    ox, oy = (a.ravel() for a in np.meshgrid(offs, offs))
    k = len(ox)
    mask = np.zeros((h, w), dtype=bool)
    rows = max(1, (1 << 20) // (w * k))
    for y0 in range(0, h, rows):
        y1 = min(h, y0 + rows)
        py, px = np.divmod(np.arange((y1 - y0) * w), w)
        x = (px[:, None] + ox[None, :]).ravel()
        y = (y0 + py[:, None] + oy[None, :]).ravel()
        o, d = cam.generate_rays(np.stack([x, y], axis=1))
        geom = caster.intersect(o, d).geom.reshape(-1, k)
        mask[y0:y1] = ((geom[:, 0] >= 0) & np.all(geom == geom[:, :1], axis=1)).reshape(y1 - y0, w)
    return mask


def rmse(image: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> float:
    """Root mean square difference over the masked pixels and the three channels."""
    d = image[mask] - reference[mask]
    return float(np.sqrt(np.mean(d * d))) if d.size else float("nan")


def _cpu() -> float:
    """CPU seconds of this process, all threads (Mitsuba's and Embree's included)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def settle(window: float = 0.02, limit: float = 1.0) -> None:
    """Wait until no other thread of this process is running, before a timed render.

    Dr.Jit's worker threads keep spinning for a while after a Mitsuba render
    returns; a render timed in that moment shares the cores with them (the
    lab's renders right after Mitsuba's ran about 30 % slower). Waits until
    the process uses under a quarter of a core over ``window`` seconds, at
    most ``limit`` seconds in all.
    """
    deadline = time.perf_counter() + limit
    while time.perf_counter() < deadline:
        c0 = _cpu()
        time.sleep(window)
        if _cpu() - c0 < 0.25 * window:
            return


def lab_render(scene, spp: int, estimator: str, sampler: str, seed: int, threads: int | None = None):
    """``(image, wall seconds, CPU seconds)`` of one lab render (all cores unless ``threads``)."""
    from radiometry.render import render

    settle()
    c0, t0 = _cpu(), time.perf_counter()
    r = render(scene, spp=spp, estimator=estimator, sampler=sampler, seed=seed, progress=False, threads=threads)
    return r.image, time.perf_counter() - t0, _cpu() - c0


# ---------------------------------------------------------------------------
# Mitsuba


def _find_libllvm() -> str | None:
    """The newest ``libLLVM`` >= 19 in the usual folders, for DRJIT_LIBLLVM_PATH."""
    best = None
    for path in glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*"):
        name = os.path.basename(path)
        digits = "".join(c if c.isdigit() else " " for c in name).split()
        if not digits:
            continue
        major = int(digits[0])
        if major >= 19 and (best is None or major > best[0]):
            best = (major, path)
    return None if best is None else best[1]


_STATUS = None
_MITSUBA_LOG = None


def _mitsuba_logs_to_stderr(mi) -> None:
    """Send Mitsuba's log (its samplers' rounding warnings among it) to stderr, not stdout.

    Mitsuba's default appender writes to stdout, which would break
    ``bench --json``; the rounding it warns about is recorded in the results
    (each ladder point's ``spp`` against its ``requested_spp``).
    """
    global _MITSUBA_LOG
    if _MITSUBA_LOG is not None:
        return

    class _Stderr(mi.Appender):
        def append(self, level, text):
            print(text, file=sys.stderr, flush=True)

        def log_progress(self, progress, name, formatted, eta, ptr=None):
            pass

    _MITSUBA_LOG = _Stderr()
    logger = mi.logger()
    logger.clear_appenders()
    logger.add_appender(_MITSUBA_LOG)


def mitsuba_status() -> dict:
    """Which Mitsuba variants can run here, and why not where they cannot.

    The LLVM variant is probed in a subprocess: Dr.Jit's JIT crashes (rather
    than raising) with libLLVM 14-16, which must not take the benchmark down.
    DRJIT_LIBLLVM_PATH is pointed at libLLVM >= 19 when one is installed
    and the variable is not set.
    """
    global _STATUS
    if _STATUS is not None:
        return _STATUS
    status = {"available": False, "version": None, "variants": {}}
    try:
        import mitsuba as mi
    except ImportError as exc:
        status["reason"] = (f"mitsuba is not importable ({exc}); "
                            f"install the optional extra: pip install radiometry[compare]")
        _STATUS = status
        return status
    _mitsuba_logs_to_stderr(mi)
    status["available"] = True
    status["version"] = mi.__version__
    have = set(mi.variants())
    for v in VARIANTS:
        status["variants"][v] = {"ok": v in have, "reason": None if v in have else "variant not compiled in this build"}
    if "llvm_ad_rgb" in have:
        if "DRJIT_LIBLLVM_PATH" not in os.environ:
            lib = _find_libllvm()
            if lib:
                os.environ["DRJIT_LIBLLVM_PATH"] = lib
        code = ("import mitsuba as mi, drjit as dr; mi.set_variant('llvm_ad_rgb'); "
                "s = mi.load_dict({'type': 'scene', 'integrator': {'type': 'direct'}, "
                "'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 4, 'height': 4}}, "
                "'e': {'type': 'constant'}}); mi.render(s, spp=1); "
                "print('.'.join(map(str, dr.detail.llvm_version())))")
        try:
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                               env=dict(os.environ))
            if p.returncode == 0:
                status["variants"]["llvm_ad_rgb"]["libllvm"] = p.stdout.strip().splitlines()[-1]
                status["variants"]["llvm_ad_rgb"]["libllvm_path"] = os.environ.get("DRJIT_LIBLLVM_PATH")
            else:
                tail = (p.stderr.strip().splitlines() or [f"exit status {p.returncode}"])[-1]
                status["variants"]["llvm_ad_rgb"] = {
                    "ok": False,
                    "reason": f"llvm_ad_rgb unusable here (needs libLLVM >= 19; libLLVM 14-16 crash in "
                              f"Dr.Jit's JIT): {tail}",
                }
        except subprocess.TimeoutExpired:
            status["variants"]["llvm_ad_rgb"] = {"ok": False, "reason": "llvm_ad_rgb probe timed out"}
    _STATUS = status
    return status


def _latlong_uvs(obj, axis_center):
    """Unwelded vertices, normals and lat-long UVs of ``obj`` (3 per face).

    ``u = phi / 2 pi`` about the axis of the object's azimuthal tangents, so
    dp/du runs along the lines of latitude, as the lab's tangents do;
    ``v = theta / pi``. Every face gets its own three vertices so that the
    seam (phi wrapping 2 pi -> 0) and the poles (phi undefined) can take per
    face values: a face across the seam has its phi unwrapped, a pole vertex
    takes the mean phi of the face's other vertices.
    """
    axis, center = axis_center
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(axis, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    r = obj.vertices - center
    x, y, z = r @ e1, r @ e2, r @ axis
    rho = np.hypot(x, y)
    phi = np.arctan2(y, x)
    theta = np.arctan2(rho, z)
    pole = rho < 1e-9 * np.linalg.norm(r, axis=1).max()
    f = obj.faces
    fphi = phi[f].copy()
    fpole = pole[f]
    # Reference angle per face: its first non-pole vertex.
    first = np.argmax(~fpole, axis=1)
    ref = fphi[np.arange(len(f)), first]
    fphi = ref[:, None] + np.remainder(fphi - ref[:, None] + np.pi, 2 * np.pi) - np.pi
    if fpole.any():
        others = np.where(fpole, 0.0, fphi).sum(axis=1) / np.maximum((~fpole).sum(axis=1), 1)
        fphi = np.where(fpole, others[:, None], fphi)
    uv = np.stack([fphi.ravel() / (2 * np.pi), theta[f].ravel() / np.pi], axis=1)
    return obj.vertices[f.ravel()], obj.vertex_normals[f.ravel()], np.arange(3 * len(f)).reshape(-1, 3), uv


def _tangent_axis(obj):
    """``(axis, centre)`` of an object whose tangents are azimuthal about an axis, else None."""
    if obj.tangents is None:
        return None
    t = obj.tangents[np.linalg.norm(obj.tangents, axis=1) > 0.5]
    if len(t) < 3:
        return None
    w, v = np.linalg.eigh(t.T @ t)
    axis = v[:, 0]
    center = np.asarray(obj.analytic["center"], float) if obj.analytic else obj.vertices.mean(axis=0)
    # Orient the axis so that axis x (p - c) agrees with the tangents.
    keep = np.linalg.norm(obj.tangents, axis=1) > 0.5
    az = np.cross(axis, obj.vertices[keep] - center)
    if np.sum(az * obj.tangents[keep]) < 0:
        axis, az = -axis, -az
    # Azimuthal indeed? (t ~ axis x r; the lab projects its tangents onto the
    # area-weighted vertex normals, so they are off the exact field by ~1e-3.)
    cosines = np.sum(az * obj.tangents[keep], axis=1) / np.maximum(np.linalg.norm(az, axis=1), 1e-300)
    if np.abs(t @ axis).max() > 1e-2 or np.median(cosines) < 0.999:
        return None
    return axis, center


def resample_envmap(light, upsample: int = 4, sub: int = 4) -> np.ndarray:
    """A hemispherical light as a Mitsuba ``envmap`` image, ``(H', W', 3) float32``.

    Mitsuba samples its map at ``theta_r = r pi / (H' - 1)`` and
    ``phi_c = 2 pi (c + 1/2) / W'`` with direction
    ``(sin phi sin theta, cos theta, -cos phi sin theta)`` and interpolates
    bilinearly. Each sample here is the sin(theta)-weighted mean of the
    lab's radiance over a ``sub x sub`` grid covering the sample's cell, so
    the trapezoid rule Mitsuba's bilinear reconstruction amounts to gives
    back the lab's integrals. ``H' = upsample H + 1``, ``W' = upsample W``
    (for a map; 64 x 128 times ``upsample`` for other lights).
    """
    h, w = light.resolution if hasattr(light, "resolution") else (64, 128)
    hm, wm = upsample * h + 1, upsample * w
    dth, dph = np.pi / (hm - 1), 2 * np.pi / wm
    out = np.empty((hm, wm, 3), dtype=np.float32)
    frac = (np.arange(sub) + 0.5) / sub
    phi = (2 * np.pi * (np.arange(wm) + 0.5) / wm)[:, None] + (frac - 0.5)[None, :] * dph  # (W', sub)
    sp, cp = np.sin(phi).ravel(), np.cos(phi).ravel()
    for r in range(hm):
        lo, hi = max(0.0, (r - 0.5) * dth), min(np.pi, (r + 0.5) * dth)
        th = lo + frac * (hi - lo)
        st, ct = np.sin(th), np.cos(th)
        d = np.stack([st[:, None] * sp[None, :], np.broadcast_to(ct[:, None], (sub, sp.size)),
                      -st[:, None] * cp[None, :]], axis=-1).reshape(-1, 3)
        val = np.asarray(light.eval(d), dtype=np.float64)
        val = np.repeat(val[:, None], 3, axis=1) if val.ndim == 1 else val
        val = val.reshape(sub, wm, sub, 3)
        wgt = st / st.sum() if st.sum() > 0 else np.full(sub, 1.0 / sub)
        out[r] = np.einsum("a,acbk->ck", wgt, val) / sub
    return out


class MitsubaExport:
    """The lab scene written for Mitsuba: PLY meshes, an envmap file, a scene dict.

    Parameters
    ----------
    scene : Scene
        As returned by :func:`prepare`.
    folder : Path
        Where the files go.
    envmap_upsample : int
        See :func:`resample_envmap`.
    """

    def __init__(self, scene, folder, envmap_upsample: int = 4):
        import trimesh

        from radiometry.brdfs import GGX, Lambert
        from radiometry.io import save_image, write_bytes
        from radiometry.lights import DirectionalLight, DomeLight, EnvMapLight, InverseSquare, PointLight

        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.notes = []
        self.camera = scene.camera
        self.spec = {}
        aniso = {k for k, m in enumerate(scene.materials)
                 if isinstance(m.brdf, GGX) and m.brdf.alpha_x != m.brdf.alpha_y}
        for k, obj in enumerate(scene.objects):
            m = scene.materials[obj.material]
            vertices, faces, normals, uv = obj.vertices, obj.faces, obj.vertex_normals, None
            if obj.material in aniso:
                axis = _tangent_axis(obj)
                if axis is None:
                    self.notes.append(f"object {obj.name}: anisotropic material without azimuthal tangents: "
                                      f"Mitsuba's tangent frame is arbitrary there")
                else:
                    vertices, normals, faces, uv = _latlong_uvs(obj, axis)
                    self.notes.append(f"object {obj.name}: lat-long UVs about axis "
                                      f"{np.round(axis[0], 6).tolist()} exported (dp/du along the lab's tangents)")
            mesh = trimesh.Trimesh(vertices=vertices, faces=faces, vertex_normals=normals, process=False,
                                   visual=trimesh.visual.TextureVisuals(uv=uv) if uv is not None else None)
            path = self.folder / f"object{k}.ply"
            write_bytes(path, trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=True))
            b = m.brdf
            if isinstance(b, Lambert):
                bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": _rgb3(b.kd)}}
            elif isinstance(b, GGX):
                bsdf = {"type": "roughconductor", "distribution": "ggx", "alpha_u": float(b.alpha_x),
                        "alpha_v": float(b.alpha_y), "material": "none", "sample_visible": True}
            else:
                raise ValueError(f"material {m.name}: {b.name} has no Mitsuba export")
            self.spec[f"object{k}"] = {"type": "ply", "filename": str(path), "face_normals": False,
                                       "bsdf": {"type": "twosided", "bsdf": bsdf}}
        for k, light in enumerate(scene.lights):
            key = f"light{k}"
            if isinstance(light, DomeLight) and not light.upper_only:
                self.spec[key] = {"type": "constant", "radiance": {"type": "rgb", "value": _rgb3(light.radiance)}}
            elif isinstance(light, PointLight):
                if not isinstance(light.attenuation, InverseSquare):
                    raise ValueError(f"light {k}: Mitsuba's point light falls off as 1/d^2 only")
                self.spec[key] = {"type": "point", "position": [float(x) for x in light.position],
                                  "intensity": {"type": "rgb", "value": _rgb3(light.intensity)}}
            elif isinstance(light, DirectionalLight):
                # The lab's direction points toward the light, Mitsuba's along the light's travel.
                self.spec[key] = {"type": "directional", "direction": [-float(x) for x in light.direction],
                                  "irradiance": {"type": "rgb", "value": _rgb3(light.irradiance)}}
            elif hasattr(light, "eval") and not getattr(light, "is_delta", True):
                img = resample_envmap(light, envmap_upsample)
                path = self.folder / f"envmap{k}.pfm"
                save_image(path, img)
                self.spec[key] = {"type": "envmap", "filename": str(path)}
                kind = type(light).__name__
                self.notes.append(f"light {k}: {kind} {getattr(light, 'resolution', '')} resampled to a "
                                  f"{img.shape[0]}x{img.shape[1]} Mitsuba envmap (box-filtered samples)")
                if isinstance(light, EnvMapLight):
                    self.notes.append("envmap: Mitsuba interpolates bilinearly, the lab is piecewise constant; "
                                      "the residual shows in the converged-image agreement")
            else:
                raise ValueError(f"light {k}: {type(light).__name__} has no Mitsuba export")
        if not scene.render.shadows and len(scene.objects) > 1:
            self.notes.append("the scene turns shadows off; Mitsuba always traces them")

    def scene_dict(self, mi, spp: int = 1, sampler: str = "independent") -> dict:
        """Mitsuba's scene dict, with one of :data:`MITSUBA_SAMPLERS` (Mitsuba may round ``spp``)."""
        if sampler not in MITSUBA_SAMPLERS:
            raise ValueError(f"Mitsuba sampler {sampler!r}: expected one of {', '.join(MITSUBA_SAMPLERS)}")
        cam = self.camera
        d = {
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 1},
            "sensor": {
                "type": "perspective", "fov": float(cam.fov), "fov_axis": "y",
                "to_world": mi.ScalarTransform4f().look_at(origin=[float(x) for x in cam.position],
                                                           target=[float(x) for x in cam.look_at],
                                                           up=[float(x) for x in cam.up]),
                "film": {"type": "hdrfilm", "width": int(cam.width), "height": int(cam.height),
                         "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                "sampler": {"type": sampler, "sample_count": int(spp)},
            },
        }
        d.update(self.spec)
        return d


def _rgb3(c):
    c = np.broadcast_to(np.asarray(c, dtype=np.float64), (3,))
    return [float(x) for x in c]


class MitsubaRenderer:
    """One Mitsuba variant and sampler with the exported scene loaded.

    ``spp_used`` is the sample count of the last :meth:`render` as Mitsuba's
    sampler rounded it (summed over the LLVM passes).
    """

    def __init__(self, export: MitsubaExport, variant: str, sampler: str = "independent"):
        import mitsuba as mi

        mi.set_variant(variant)
        _mitsuba_logs_to_stderr(mi)
        self.mi = mi
        self.variant = variant
        self.sampler = sampler
        self.pixels = export.camera.width * export.camera.height
        self.spp_used = None
        t0 = time.perf_counter()
        self.scene = mi.load_dict(export.scene_dict(mi, sampler=sampler))
        self.load_seconds = time.perf_counter() - t0

    def render(self, spp: int, seed: int):
        """``(image (H, W, 3) float64, wall seconds, CPU seconds)``; LLVM in passes of bounded size."""
        mi = self.mi
        mi.set_variant(self.variant)
        per = spp
        if self.variant.startswith("llvm"):
            per = max(1, min(spp, _LLVM_PASS_SAMPLES // self.pixels))
        sampler = self.scene.sensors()[0].sampler()
        settle()
        c0, t0 = _cpu(), time.perf_counter()
        acc, done, used, p = None, 0, 0, 0
        while done < spp:
            k = min(per, spp - done)
            img = np.array(mi.render(self.scene, spp=k, seed=(seed * 7919 + p) % (1 << 32)), dtype=np.float64)
            n = int(sampler.sample_count())  # what the sampler made of k
            acc = img * n if acc is None else acc + img * n
            done += k
            used += n
            p += 1
        self.spp_used = used
        return acc[..., :3] / used, time.perf_counter() - t0, _cpu() - c0


# ---------------------------------------------------------------------------
# Convention probes


def envmap_probe(upsample: int = 4) -> dict:
    """One bright texel: does the same world direction light up in the lab and in Mitsuba?

    An ``EnvMapLight`` (up = +y, like the shipped sun-sky scene, and a
    second one with up = +z, rotation = 30 deg) is black but for one texel.
    The lab's brightest direction (its texel centre) is compared with the
    mean of 4096 directions Mitsuba's emitter samples, for the resampled
    export and for the naive export (the lab's image written as is).
    """
    import mitsuba as mi

    from radiometry.io import save_image
    from radiometry.lights import EnvMapLight

    mi.set_variant("scalar_rgb")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for up, rot, (row, col) in (((0.0, 1.0, 0.0), 0.0, (9, 5)), ((0.0, 0.0, 1.0), 30.0, (20, 40))):
            h, w = 32, 64
            img = np.full((h, w, 3), 1e-4)
            img[row, col] = 1000.0
            light = EnvMapLight(img, up=up, rotation=rot)
            # The lab's texel centre, through its own frame: theta, phi at the centre of (row, col).
            th, ph = (row + 0.5) * np.pi / h, (col + 0.5) * 2 * np.pi / w + np.deg2rad(rot)
            local = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
            lab_dir = light._frame.to_world(local[None])[0]
            assert np.allclose(light.eval(lab_dir[None])[0], 1000.0), "texel-centre convention"
            case = {"up": list(up), "rotation": rot, "texel": [row, col], "lab_direction": lab_dir.round(5).tolist()}
            # The naive export with the best to_world there is: Mitsuba's local (x, y, z) = lab (t, up, -s),
            # a mirror (det -1), since phi_mitsuba = pi/2 - phi_lab.
            a = np.deg2rad(rot)
            s_ax = np.cos(a) * light._frame.s + np.sin(a) * light._frame.t
            t_ax = np.cross(light.up, s_ax)
            mirror = np.eye(4)
            mirror[:3, :3] = np.stack([t_ax, light.up, -s_ax], axis=1)
            for label, image, to_world in (("resampled", resample_envmap(light, upsample), None),
                                           ("naive", img, None), ("naive_mirror_to_world", img, mirror)):
                path = Path(tmp) / f"{label}.pfm"
                save_image(path, image)
                spec = {"type": "envmap", "filename": str(path)}
                if to_world is not None:
                    spec["to_world"] = mi.ScalarTransform4f(to_world)
                em = mi.load_dict(spec)
                it = mi.Interaction3f()
                it.p = mi.Point3f(0, 0, 0)
                rng = np.random.default_rng(0)
                dirs = []
                for u in rng.random((4096, 2)):
                    ds, _ = em.sample_direction(it, mi.Point2f(float(u[0]), float(u[1])))
                    dirs.append([ds.d[0], ds.d[1], ds.d[2]])
                m = np.mean(dirs, axis=0)
                m /= np.linalg.norm(m)
                angle = float(np.degrees(np.arccos(np.clip(m @ lab_dir, -1, 1))))
                si = mi.SurfaceInteraction3f()
                si.wi = mi.Vector3f(*(-lab_dir))
                val = float(em.eval(si)[0])
                case[label] = {"mitsuba_mean_direction": m.round(5).tolist(), "angle_deg": angle,
                               "mitsuba_radiance_at_lab_direction": val}
            case["texel_size_deg"] = 180.0 / h
            case["ok"] = case["resampled"]["angle_deg"] < 0.5 * case["texel_size_deg"]
            out.append(case)
    return {"cases": out, "ok": all(c["ok"] for c in out)}


def camera_probe(scene, export: MitsubaExport) -> dict:
    """Mitsuba's pixel (0, 0) is the lab's: a small sphere in one image corner lights the same pixels.

    Both renderers see a tiny white sphere placed where the lab's camera
    projects pixel (W/5, H/5) (upper left); the brightest pixel of each
    image is compared.
    """
    import mitsuba as mi
    import trimesh

    from radiometry.io import write_bytes

    mi.set_variant("scalar_rgb")
    cam = scene.camera
    target = np.array([cam.width / 5.0 + 0.5, cam.height / 5.0 + 0.5])
    o, d = cam.generate_rays(target[None])
    centre = o[0] + 3.0 * d[0]
    sph = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    path = export.folder / "probe_sphere.ply"
    mesh = trimesh.Trimesh(sph.vertices + centre, sph.faces, vertex_normals=sph.vertex_normals, process=False)
    write_bytes(path, trimesh.exchange.ply.export_ply(mesh, vertex_normal=True))
    d = export.scene_dict(mi)
    d = {k: v for k, v in d.items() if not k.startswith(("object", "light"))}
    d["probe"] = {"type": "ply", "filename": str(path), "bsdf": {"type": "diffuse"}}
    d["light"] = {"type": "constant"}
    img = np.array(mi.render(mi.load_dict(d), spp=64))[..., 0]
    # The background is 1, the sphere 0.5: its centroid, in continuous pixel coordinates.
    wgt = np.clip(1.0 - img, 0.0, None)
    ys, xs = np.mgrid[0:img.shape[0], 0:img.shape[1]] + 0.5
    x, y = float((wgt * xs).sum() / wgt.sum()), float((wgt * ys).sum() / wgt.sum())
    return {"expected_xy": target.tolist(), "mitsuba_xy": [x, y],
            "ok": bool(abs(x - target[0]) < 0.5 and abs(y - target[1]) < 0.5)}


def tangent_frames(scene, export: MitsubaExport, mask) -> dict | None:
    """Angle between the lab's and Mitsuba's shading tangents at the pixel centres of anisotropic objects.

    Both are traced along the same camera rays (Mitsuba's ``ray_intersect``
    returns its ``sh_frame``); statistics over the interior pixels that see
    an anisotropic material. None when the scene has none.
    """
    import mitsuba as mi

    from radiometry.brdfs import GGX
    from radiometry.shading import Geometry

    aniso = [k for k, o in enumerate(scene.objects)
             if isinstance(scene.materials[o.material].brdf, GGX)
             and scene.materials[o.material].brdf.alpha_x != scene.materials[o.material].brdf.alpha_y]
    if not aniso:
        return None
    cam = scene.camera
    py, px = np.divmod(np.arange(cam.width * cam.height), cam.width)
    o, d = cam.generate_rays(np.stack([px + 0.5, py + 0.5], axis=1))
    caster = scene.caster()
    hits = caster.intersect(o, d)
    sel = np.flatnonzero(mask.ravel() & np.isin(hits.geom, aniso))
    surf = Geometry.from_scene(scene).hit_surface(hits, cam.position, "phong", sel)
    variant = "llvm_ad_rgb" if mitsuba_status()["variants"].get("llvm_ad_rgb", {}).get("ok") else "scalar_rgb"
    mi.set_variant(variant)
    ms = mi.load_dict(export.scene_dict(mi))
    if variant.startswith("llvm"):
        ray = mi.Ray3f(mi.Point3f(*[o[sel, i].astype(np.float32) for i in range(3)]),
                       mi.Vector3f(*[d[sel, i].astype(np.float32) for i in range(3)]))
        si = ms.ray_intersect(ray)
        s_m = np.stack([np.array(si.sh_frame.s[i]) for i in range(3)], axis=1)
        n_m = np.stack([np.array(si.sh_frame.n[i]) for i in range(3)], axis=1)
    else:
        s_m, n_m = [], []
        for i in sel:
            si = ms.ray_intersect(mi.Ray3f(mi.Point3f(*o[i]), mi.Vector3f(*d[i])))
            s_m.append(list(si.sh_frame.s))
            n_m.append(list(si.sh_frame.n))
        s_m, n_m = np.array(s_m), np.array(n_m)
    # Both renderers are two-sided; compare directions up to the sign the side flip applies.
    cos_s = np.abs(np.sum(s_m * surf.frame.s, axis=1))
    cos_n = np.abs(np.sum(n_m * surf.frame.n, axis=1))
    ang = np.degrees(np.arccos(np.clip(cos_s, -1, 1)))
    angn = np.degrees(np.arccos(np.clip(cos_n, -1, 1)))
    return {
        "pixels": int(len(sel)),
        "tangent_angle_deg": {"median": float(np.median(ang)), "p95": float(np.percentile(ang, 95)),
                              "p99": float(np.percentile(ang, 99)), "max": float(ang.max())},
        "normal_angle_deg": {"median": float(np.median(angn)), "max": float(angn.max())},
        "fraction_above_1deg": float(np.mean(ang > 1.0)),
    }


# ---------------------------------------------------------------------------
# Time to error


def time_to_error(points: list, target: float, key: str = "rmse_corrected", floor: float = 0.0,
                  cap: float | None = None) -> dict:
    """Wall time to reach RMSE ``target`` on a measured spp ladder, interpolated on log-log axes.

    Measured, not extrapolated: a target the ladder reached is interpolated
    between the two measured points around it. A target it did not reach
    gets a time only when the fitted slope of the last resolved points puts
    it within 2x of the last measured spp (``"extrapolated"``); further out
    it is ``"not reached"`` (the slope of a Monte Carlo curve can flatten
    over a decade: -0.82 to -0.57 on the envmap scene of issue 19, which an
    extrapolation over that range understated 3.3x).

    Parameters
    ----------
    points : list of dict
        ``{"spp", "seconds", key}`` with increasing spp (the ladder as measured).
    target : float
        RMSE, in the scenes' radiance units.
    key : str
        The error to use.
    floor : float
        The smallest error the reference resolves (its own noise makes the
        corrected RMSE uncertain below it): errors below count as ``floor``,
        and a target below ``floor`` is never met by a measurement.
    cap : float, optional
        The ladder's time cap (s), reported with ``"not reached"``; default:
        the total time of the points.

    Returns
    -------
    dict
        ``seconds`` and ``spp`` (None when not reached), ``how``:
        ``"interpolated"``, ``"first point"`` (already met at the first,
        cheapest render: an upper bound), ``"extrapolated"`` (within 2x of
        the last measured spp, ``slope`` given), ``"not reached"`` (with
        ``within_seconds``, ``last_spp``, ``last_rmse`` and the fitted
        ``slope``) or ``"plateau"`` (the error stopped falling: a bias floor).
    """
    if not len(points):
        return {"seconds": None, "spp": None, "how": "no points"}
    spp = np.array([p["spp"] for p in points], float)
    t = np.array([p["seconds"] for p in points], float)
    raw = np.array([p[key] for p in points], float)
    e = np.maximum(raw, floor)
    hit = np.flatnonzero(e <= target) if target >= floor else np.array([], dtype=int)
    if len(hit):
        i = int(hit[0])
        if i == 0:
            return {"seconds": float(t[0]), "spp": float(spp[0]), "how": "first point"}
        if e[i] <= 0:
            return {"seconds": float(t[i]), "spp": float(spp[i]), "how": "interpolated"}
        f = (math.log(target) - math.log(e[i - 1])) / (math.log(e[i]) - math.log(e[i - 1]))
        s = math.exp(math.log(spp[i - 1]) + f * (math.log(spp[i]) - math.log(spp[i - 1])))
        sec = math.exp(math.log(t[i - 1]) + f * (math.log(t[i]) - math.log(t[i - 1])))
        return {"seconds": sec, "spp": s, "how": "interpolated"}
    last = len(points) - 1
    missed = {"seconds": None, "spp": None, "how": "not reached",
              "within_seconds": float(cap if cap is not None else t.sum()), "last_spp": float(spp[last]),
              "last_rmse": float(raw[last])}
    if target < floor:
        missed["below_reference_resolution"] = True
    ok = [k for k in range(len(points)) if raw[k] > max(floor, 0.0)]
    use = ([k for k in ok if spp[k] >= 2] or ok)[-4:]
    if len(use) < 2 or use[-1] != last:
        return missed
    b, a = np.polyfit(np.log(spp[use]), np.log(raw[use]), 1)
    if b > -0.2:
        return {"seconds": None, "spp": None, "how": "plateau", "slope": float(b)}
    s = math.exp((math.log(target) - a) / b)
    if s > 2.0 * spp[last]:
        return dict(missed, slope=float(b))
    return dict(missed, seconds=float(t[last] * s / spp[last]), spp=s, how="extrapolated", slope=float(b))


def describe_time(tt: dict) -> str:
    """One cell of a time-to-error table: ``"0.42 s"``, ``"0.9 s (extrapolated)"``, ``"not reached within 8 s"``."""
    if tt["how"] == "not reached":
        return f"not reached within {tt['within_seconds']:.3g} s"
    if tt["seconds"] is None:
        return tt["how"]
    return f"{tt['seconds']:.3g} s" + ("" if tt["how"] == "interpolated" else f" ({tt['how']})")


def curve(render_fn, reference, mask, ref_noise2: float, budget: float, max_spp: int, log=None, label="",
          floor: float = 0.0):
    """Render an spp ladder 1, 2, 4, ... and record the error against ``reference``.

    Stops when the smallest target is met (above the reference's resolution
    ``floor``), ``max_spp`` is reached, or the next render would overrun the
    time cap ``budget`` (it takes about twice the last). ``render_fn(spp)``
    returns ``(image, wall s, CPU s, spp used)``: Mitsuba's stratified,
    multijitter, orthogonal and ldsampler samplers round the count, and the
    point records the spp actually rendered (a rung whose count rounds to
    the previous one is dropped). ``rmse_corrected`` removes the reference's
    own noise, ``sqrt(max(rmse^2 - ref_noise^2, 0))``.
    """
    points, spent, spp = [], 0.0, 1
    while True:
        img, sec, cpu, used = render_fn(spp)
        e = rmse(img, reference, mask)
        spent += sec
        if not points or used > points[-1]["spp"]:
            points.append({"spp": int(used), "requested_spp": spp, "seconds": sec, "cpu_seconds": cpu, "rmse": e,
                           "rmse_corrected": math.sqrt(max(e * e - ref_noise2, 0.0))})
        if (max(points[-1]["rmse_corrected"], floor) <= min(TARGETS) or spp >= max_spp
                or spent + 2.2 * sec > budget):
            break
        spp *= 2
    _say(log, f"    {label}: {len(points)} renders up to spp {points[-1]['spp']}, rmse {points[-1]['rmse']:.3g}, "
              f"{spent:.1f} s")
    cpu_points = [dict(p, seconds=p["cpu_seconds"]) for p in points]
    return {"points": points, "reference_floor": floor, "cap_seconds": budget, "seconds_spent": spent,
            "time_to_error": {f"{tg:g}": time_to_error(points, tg, floor=floor, cap=budget) for tg in TARGETS},
            "cpu_time_to_error": {f"{tg:g}": time_to_error(cpu_points, tg, floor=floor, cap=budget)
                                  for tg in TARGETS}}


def efficiency(points: list) -> float | None:
    """``1 / (MSE x seconds)`` at the last point of a ladder (None when the error is 0 there)."""
    p = points[-1]
    mse = p["rmse_corrected"] ** 2
    return 1.0 / (mse * p["seconds"]) if mse > 0 and p["seconds"] > 0 else None


def best_of(curves: dict) -> dict:
    """The fastest of several renderer configurations, per target.

    Parameters
    ----------
    curves : dict
        label -> a :func:`curve` result.

    Returns
    -------
    dict
        target -> ``{"label", "seconds", "how", "by"}``: the smallest time
        among the curves that reached the target (``by = "time"``, measured
        or extrapolated within 2x); when none did, the curve of the highest
        efficiency ``1 / (MSE t)`` at its last point (``by = "efficiency"``,
        ``seconds`` None).
    """
    out = {}
    for tg in (f"{t:g}" for t in TARGETS):
        timed = [(c["time_to_error"][tg]["seconds"], k) for k, c in curves.items()
                 if c["time_to_error"][tg]["seconds"] is not None]
        if timed:
            sec, k = min(timed)
            out[tg] = {"label": k, "seconds": sec, "how": curves[k]["time_to_error"][tg]["how"], "by": "time"}
            continue
        eff = [(efficiency(c["points"]), k) for k, c in curves.items() if efficiency(c["points"]) is not None]
        if eff:
            v, k = max(eff)
            out[tg] = {"label": k, "seconds": None, "how": "not reached", "by": "efficiency", "efficiency": v}
        else:
            out[tg] = {"label": None, "seconds": None, "how": "not reached", "by": None}
    return out


# ---------------------------------------------------------------------------
# Estimator screening and the reference


def _pair_error(a, b, mask) -> float:
    """RMSE of one render estimated from two independent ones: sqrt(mean (a - b)^2 / 2)."""
    return rmse(a, b, mask) / math.sqrt(2.0)


def screen(scene, preset: Preset, log=None) -> dict:
    """Rank estimator x point set by the predicted time to RMSE 1e-3 at the preset's resolution.

    Two independent renders per candidate at each of two spp give the error
    without a reference and its slope; the prediction scales the measured
    time to the needed spp (slope clamped to [-1, -0.5]).
    """
    from radiometry.estimators import EXACT_STRATEGIES
    from radiometry.render import plans_for

    small, _ = _resized(scene, preset.screen_width)
    mask = interior_mask(small)
    scale = (scene.camera.width * scene.camera.height) / (small.camera.width * small.camera.height)
    hemi = bool(scene.hemispherical_lights)
    estimators = preset.estimators if hemi else ("auto",)
    s1, s2 = preset.screen_spp
    rows = []
    for est in estimators:
        for smp in preset.samplers:
            exact = all(p.strategy in EXACT_STRATEGIES for p in plans_for(small, est).values())
            errs, secs = [], []
            for spp in (s1, s2):
                a, ta, _ = lab_render(small, spp, est, smp, _SEED_SCREEN)
                b, tb, _ = lab_render(small, spp, est, smp, _SEED_SCREEN + 1)
                errs.append(_pair_error(a, b, mask))
                secs.append(0.5 * (ta + tb))
            e1, e2 = errs
            if e2 <= 1e-12:
                slope, pred = None, secs[0] * scale / s1
            else:
                slope = math.log(e2 / e1) / math.log(s2 / s1) if e1 > 0 else -0.5
                b_ = min(max(slope, -1.0), -0.5)
                need = s2 * (1e-3 / e2) ** (1.0 / b_)
                pred = secs[1] * scale * max(need, 1.0) / s2
            rows.append({"estimator": est, "sampler": smp, "rmse": dict(zip((str(s1), str(s2)), errs)),
                         "seconds": dict(zip((str(s1), str(s2)), secs)), "slope": slope, "exact": exact,
                         "predicted_seconds_1e-3": pred})
    rows.sort(key=lambda r: r["predicted_seconds_1e-3"])
    best = rows[0]
    _say(log, f"    screening: best {best['estimator']} x {best['sampler']} "
              f"(predicted {best['predicted_seconds_1e-3']:.3g} s to 1e-3)")
    return {"width": small.camera.width, "candidates": rows, "best": {"estimator": best["estimator"],
                                                                      "sampler": best["sampler"]}}


def _resized(scene, width):
    cam = scene.camera
    height = max(1, round(width * cam.height / cam.width))
    return replace(scene, camera=replace(cam, width=int(width), height=int(height))), None


def _pow2_floor(x: float) -> int:
    return 1 << max(0, int(math.floor(math.log2(max(x, 1.0)))))


def batches(render_fn, k: int, spp: int, seed0: int):
    """``k`` independent renders: their mean, the per-pixel variance of the mean, total seconds."""
    imgs, total = [], 0.0
    for j in range(k):
        img, sec, _ = render_fn(spp, seed0 + j)
        imgs.append(img)
        total += sec
    stack = np.stack(imgs)
    mean = stack.mean(axis=0)
    var = stack.var(axis=0, ddof=1) / k if k > 1 else np.zeros_like(mean)
    return mean, var, total


#: Differences between the two converged images below this (radiance units) do not matter at the targets:
#: a systematic per-pixel difference of min(TARGETS) / 3 moves an RMSE at the smallest target by 5 %.
AGREEMENT_TOLERANCE = min(TARGETS) / 3.0


def agreement(ref, var_ref, other, var_other, mask, k: int, tolerance: float = AGREEMENT_TOLERANCE) -> dict:
    """Do two converged images show the same scene? Mean and per-pixel tests, in units of their noise.

    Parameters
    ----------
    ref, other : ndarray (H, W, 3)
        The two images (radiance).
    var_ref, var_other : ndarray (H, W, 3)
        Per-pixel variance of each image's mean, estimated from ``k`` batches.
    mask : ndarray (H, W) bool
        The pixels compared.
    k : int
        Batches behind each variance.
    tolerance : float
        Radiance difference that does not matter at the targets (see
        :data:`AGREEMENT_TOLERANCE`).

    Returns
    -------
    dict
        ``mean_ratio`` (other / ref over all masked values), the z of the
        mean difference, the per-pixel z statistics (the fraction with
        |z| > 3 against what a Student t with ``k - 1`` degrees of freedom
        gives), ``rms_difference`` against ``rms_noise`` (the combined
        noise), the RMS systematic difference ``bias_floor = sqrt(max(mean
        d^2 - mean var, 0))`` with its 95 % upper bound and the z of the
        excess; ``agree`` and ``failures`` (why not). The mean test fails
        when ``|z(mean)| >= 3`` and the mean difference exceeds
        ``tolerance``; the per-pixel test when the excess of the squared
        differences over the noise is significant (z >= 3) or |z| > 3 is
        too frequent, and the bias floor's upper bound exceeds
        ``tolerance``. A mirrored environment map or swapped anisotropy
        axes keep the mean but fail the per-pixel test.
    """
    from scipy.stats import t as student

    d = (other - ref)[mask]
    v = (var_ref + var_other)[mask]
    z = d / np.sqrt(np.where(v > 0, v, np.inf))
    z = np.where(v > 0, z, np.where(d == 0, 0.0, np.inf))
    expected = float(2 * student.sf(3.0, max(k - 1, 1)))
    frac = float(np.mean(np.abs(z) > 3))
    mean_z = float(d.mean() / math.sqrt(v.sum()) * len(d)) if v.sum() > 0 else (0.0 if not d.any() else float("inf"))
    # Mean difference per channel over the interior, relative to the reference level.
    per_channel = (other - ref)[mask].mean(axis=0) / np.maximum(np.abs(ref[mask].mean(axis=0)), 1e-300)
    excess = d * d - v  # per value: the squared difference beyond the noise
    b2, b2_se = float(excess.mean()), float(excess.std() / math.sqrt(max(excess.size, 1)))
    excess_z = b2 / b2_se if b2_se > 0 else (0.0 if b2 <= 0 else float("inf"))
    bias, bias_95 = math.sqrt(max(b2, 0.0)), math.sqrt(max(b2 + 2.0 * b2_se, 0.0))
    ref_mean = float(ref[mask].mean())
    failures = []
    if abs(mean_z) >= 3.0 and abs(float(d.mean())) > tolerance:
        failures.append(f"mean differs: ratio {float(other[mask].mean()) / ref_mean:.4g}, z {mean_z:.3g}")
    if (excess_z >= 3.0 or frac > 2.0 * expected + 0.005) and bias_95 > tolerance:
        failures.append(f"pixels differ beyond the noise: rms difference {float(np.sqrt(np.mean(d * d))):.3g} "
                        f"vs noise {float(np.sqrt(np.mean(v))):.3g} (systematic {bias:.3g} > {tolerance:.2g})")
    return {
        "pixels": int(mask.sum()),
        "mean_ratio": float(other[mask].mean()) / ref_mean if ref_mean else float("nan"),
        "fraction_abs_z_gt_3": frac,
        "expected_fraction": expected,
        "z_of_mean_difference": mean_z,
        "relative_mean_difference_rgb": per_channel.tolist(),
        "rms_difference": float(np.sqrt(np.mean(d * d))),
        "rms_noise": float(np.sqrt(np.mean(v))),
        "excess_z": excess_z,
        "bias_floor": bias,
        "bias_floor_upper_95": bias_95,
        "tolerance": tolerance,
        "agree": not failures,
        "failures": failures,
    }


def neutral_reference(ref, var_ref, other, var_other):
    """The inverse-variance weighted mean of two converged images and its per-pixel variance.

    Neither renderer is the reference: both high-spp images (once they
    agree) enter with the weight of their own noise.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        both = (var_ref * other + var_other * ref) / (var_ref + var_other)
        var = var_ref * var_other / (var_ref + var_other)
    # A zero-variance image is exact there (a closed form): it is the reference where it is.
    mean = np.where(var_ref == 0, np.where(var_other == 0, 0.5 * (ref + other), ref),
                    np.where(var_other == 0, other, both))
    return mean, np.where((var_ref == 0) | (var_other == 0), 0.0, var)


# ---------------------------------------------------------------------------
# Memory and profile


def _peak_rss_mb() -> float:
    """Peak resident memory of this process image, MB.

    ``VmHWM`` from /proc (per address space, so it starts afresh at exec);
    ``ru_maxrss`` elsewhere, which on Linux can carry the parent's peak into
    a freshly spawned child and is therefore only a fallback.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _memory_child(path: str, width: int, spp: int, band: int = 8) -> dict:
    """Run in a fresh process: load, render once, report peak RSS and tracemalloc peak.

    Only the bottom ``band`` rows are rendered (``render(rows=...)``): they
    see the scene's floor or object everywhere, so every tile is full of
    shading points at any spp and the peak compares like with like.
    """
    import tracemalloc

    from radiometry.render import DEFAULT_CHUNK, render

    scene, _ = prepare(path, width)
    h = scene.camera.height
    rows = (max(0, h - band), h)
    render(scene, spp=1, estimator="mis", sampler="independent", progress=False, rows=rows)  # warm caches, pools
    base = _peak_rss_mb()
    tracemalloc.start()
    render(scene, spp=spp, estimator="mis", sampler="independent", progress=False, rows=rows)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    row = scene.camera.width * spp
    return {"spp": spp, "rows": list(rows), "samples": row * (rows[1] - rows[0]), "chunk": DEFAULT_CHUNK,
            "samples_per_tile": max(row, (DEFAULT_CHUNK // row) * row) if row <= DEFAULT_CHUNK else row,
            "peak_rss_mb": _peak_rss_mb(), "peak_rss_before_mb": base, "tracemalloc_peak_mb": peak / 2**20}


def memory(path, width: int, spps, log=None) -> dict:
    """Peak memory of a lab render at each spp of ``spps``, each in a fresh subprocess.

    The first two spp keep a tile within ``DEFAULT_CHUNK`` samples (the
    claim under test: same peak); a third, if given, makes one image row
    exceed the chunk (a tile is never less than a row, so there the peak
    grows with spp).
    """
    runs = []
    root = str(Path(__file__).resolve().parent.parent)
    for spp in spps:
        code = (f"import json, sys; sys.path.insert(0, {root!r}); from experiments.bench import _memory_child; "
                f"print(json.dumps(_memory_child({str(path)!r}, {int(width)}, {int(spp)})))")
        env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=1800)
        if p.returncode != 0:
            raise RuntimeError(f"memory subprocess failed: {p.stderr.strip()[-500:]}")
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    a, b = runs[0], runs[1]
    out = {"scene": Path(path).stem, "width": width, "runs": runs,
           "rss_ratio": b["peak_rss_mb"] / a["peak_rss_mb"],
           "rss_increment_ratio": (b["peak_rss_mb"] - b["peak_rss_before_mb"])
           / max(a["peak_rss_mb"] - a["peak_rss_before_mb"], 1e-9),
           "tracemalloc_ratio": b["tracemalloc_peak_mb"] / max(a["tracemalloc_peak_mb"], 1e-9),
           "samples_ratio": b["spp"] / a["spp"]}
    _say(log, "  memory: " + ", ".join(f"spp {r['spp']} ({r['samples_per_tile']} samples/tile): peak RSS "
                                       f"{r['peak_rss_mb']:.0f} MB, tracemalloc {r['tracemalloc_peak_mb']:.0f} MB"
                                       for r in runs))
    return out


def _cold_child(path: str, width: int) -> dict:
    """Run in a fresh process: wall time of the import, the first render (numba compile included) and a second.

    Both renders are ``auto`` at 1 spp; the second is the warm figure.
    """
    t0 = time.perf_counter()
    from radiometry.render import render

    t_import = time.perf_counter() - t0
    scene, _ = prepare(path, width)
    times = []
    for _ in range(2):
        t1 = time.perf_counter()
        render(scene, spp=1, estimator="auto", progress=False)
        times.append(time.perf_counter() - t1)
    return {"import_seconds": t_import, "first_render_seconds": times[0], "warm_render_seconds": times[1]}


_CLI_PROBES = {"radiometry --help": ["--help"],
               "radiometry albedo lambert --theta 30 --samples 1000": ["albedo", "lambert", "--theta", "30",
                                                                       "--samples", "1000"]}


def _first_output_seconds(argv: list, env: dict) -> dict:
    """Wall time from the start of ``argv`` to its first line of stdout, and to its exit."""
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    p.stdout.readline()
    first = time.perf_counter() - t0
    p.stdout.read()
    rc = p.wait(timeout=600)
    return {"first_output_seconds": first, "exit_seconds": time.perf_counter() - t0, "exit_status": rc}


def cold_start(path, width: int, log=None) -> dict:
    """The cost of the first run: a render in a fresh process with an empty numba cache, and CLI start-up.

    ``NUMBA_CACHE_DIR`` points at an empty temporary folder (:mod:`radiometry.jit`
    keeps its own source-keyed cache only when the variable is unset), so
    every kernel the render needs compiles; a second fresh process with the
    same, now filled, cache gives the warm-cache start; the second render of
    each process is the warm figure. The CLI probes run with the worktree's
    usual cache (compiled kernels), timed to their first line of stdout.
    """
    root = str(Path(__file__).resolve().parent.parent)
    code = (f"import json, sys; sys.path.insert(0, {root!r}); from experiments.bench import _cold_child; "
            f"print(json.dumps(_cold_child({str(path)!r}, {int(width)})))")
    out = {"scene": Path(path).stem, "width": width}
    with tempfile.TemporaryDirectory(prefix="radiometry-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache,
                   PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
        for key in ("empty_numba_cache", "filled_numba_cache"):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=1800)
            if p.returncode != 0:
                raise RuntimeError(f"cold-start subprocess failed: {p.stderr.strip()[-500:]}")
            out[key] = dict(json.loads(p.stdout.strip().splitlines()[-1]), process_seconds=time.perf_counter() - t0)
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # What the console script runs (its three lines), with this interpreter.
    script = [sys.executable, "-c", "import sys; from radiometry.cli import main; sys.exit(main())"]
    out["cli"] = {name: _first_output_seconds(script + argv, env)
                  for name, argv in _CLI_PROBES.items()}
    _say(log, f"  cold start ({out['scene']}, {width} px, auto, 1 spp): first render "
              f"{out['empty_numba_cache']['first_render_seconds']:.1f} s with an empty numba cache, "
              f"{out['filled_numba_cache']['first_render_seconds']:.2f} s with a filled one, warm "
              f"{out['filled_numba_cache']['warm_render_seconds']:.3f} s; "
              + ", ".join(f"{k}: first output {v['first_output_seconds']:.2f} s" for k, v in out["cli"].items()))
    return out


def _category(filename: str, name: str) -> str | None:
    """Lab module of a profiled function (None for code outside the lab)."""
    f = filename.replace("\\", "/")
    if "/radiometry/" not in f:
        return None
    mod = f.split("/radiometry/", 1)[1]
    if mod.startswith("brdfs/"):
        return "BRDF (brdfs/)"
    return {
        "rays.py": "ray casting: Embree and its float64 glue (rays.py)",
        "embree.py": "ray casting: Embree and its float64 glue (rays.py)",
        "frames.py": "frames (frames.py)",
        "lights.py": "lights (lights.py)",
        "distributions.py": "lights (lights.py)",
        "warps.py": "warps (warps.py)",
        "samplers.py": "point sets (samplers.py)",
        "shading.py": "shading normals (shading.py)",
        "estimators.py": "estimator glue (estimators.py)",
        "render.py": "render glue (render.py)",
        "scene.py": "camera rays (scene.py)",
        "validation.py": "input validation (validation.py)",
    }.get(mod, f"other ({mod})")


_PHASES = {
    # (path inside radiometry/, function) -> phase; cumulative times, so nested phases overlap
    # (the two estimator terms contain the BRDF, light, frame and shadow-ray phases below them).
    ("scene.py", "generate_rays"): "camera ray generation",
    ("rays.py", "intersect"): "camera rays: closest hit (Embree + glue)",
    ("rays.py", "hit_points"): "hit points (float64)",
    ("shading.py", "hit_surface"): "shading frames at hits",
    ("render.py", "_tile_points"): "random points",
    ("estimators.py", "_discrete_term"): "delta lights term (all of it)",
    ("estimators.py", "_hemisphere_term"): "hemisphere term (all of it)",
    ("brdfs/", "sample"): "  BRDF sample",
    ("brdfs/", "eval"): "  BRDF eval",
    ("brdfs/", "pdf"): "  BRDF pdf",
    ("estimators.py", "sample"): "  light sample",
    ("estimators.py", "eval"): "  light eval",
    ("estimators.py", "pdf"): "  light pdf",
    ("frames.py", "to_local"): "  frame transforms (to_local/to_world)",
    ("frames.py", "to_world"): "  frame transforms (to_local/to_world)",
    ("rays.py", "visible_dirs"): "  shadow rays (directions)",
    ("rays.py", "visible"): "  shadow rays (segments)",
}


def profile(scene, spp: int) -> dict:
    """cProfile of one lab render (MIS, independent) on one thread (tiles and rays).

    cProfile sees only the calling thread, so tiles must not run on a pool.

    Time is attributed to the lab module whose code runs it: a function
    outside the lab (numpy's Python wrappers, scipy) passes its own time up
    to its lab callers in proportion to their calls' cumulative time.
    Embree traces inside the compiled kernels of :mod:`radiometry.rays`, so
    its time is that module's. Also returns the cumulative time
    of the main phases and the top functions by own time.
    """
    from radiometry.rays import RayCaster
    from radiometry.render import render

    fresh = replace(scene)
    caster = RayCaster([(o.vertices, o.faces) for o in fresh.objects], threads=1)
    object.__setattr__(fresh, "_caster", caster)
    lab_render(fresh, 1, "mis", "independent", 0, threads=1)  # warm-up (lazy imports, caches)
    _, plain, _ = lab_render(fresh, spp, "mis", "independent", 0, threads=1)
    settle()  # outside the profile: its sleep is not the render's time
    pr = cProfile.Profile()
    pr.enable()
    render(fresh, spp=spp, estimator="mis", sampler="independent", seed=0, progress=False, threads=1)
    pr.disable()
    st = pstats.Stats(pr)
    stats = st.stats
    memo = {}

    def owner(func, depth=0):
        if func in memo:
            return memo[func]
        filename, _, name = func
        cat = _category(filename, name)
        if cat is not None:
            res = {cat: 1.0}
        elif depth > 30:
            res = {"outside the lab": 1.0}
        else:
            callers = stats[func][4] if func in stats else {}
            total = sum(c[3] for c in callers.values())
            res = {}
            if not callers or total <= 0:
                res = {"outside the lab": 1.0}
            else:
                memo[func] = {"outside the lab": 1.0}  # cycle guard
                for c, vals in callers.items():
                    for k, v in owner(c, depth + 1).items():
                        res[k] = res.get(k, 0.0) + v * vals[3] / total
        memo[func] = res
        return res

    by_module, numpy_time = {}, 0.0
    top = []
    for func, (cc, nc, tt, ct, callers) in stats.items():
        filename, line, name = func
        own = owner(func)
        for k, v in own.items():
            by_module[k] = by_module.get(k, 0.0) + tt * v
        if _category(filename, name) is None and not filename.endswith("bench.py"):
            numpy_time += tt
        top.append((tt, f"{Path(filename).name}:{line}({name})" if filename != "~" else name, nc))
    total = sum(v[2] for v in stats.values())
    phases = {}
    for func, (cc, nc, tt, ct, callers) in stats.items():
        filename, _, name = func
        f = filename.replace("\\", "/")
        for (where, fname), phase in _PHASES.items():
            inside = f.split("/radiometry/", 1)[1] if "/radiometry/" in f else None
            if inside is not None and name == fname and (inside.startswith(where) if where.endswith("/")
                                                          else inside == where):
                phases[phase] = phases.get(phase, 0.0) + ct
    top.sort(reverse=True)
    phases = {v: phases[v] for v in dict.fromkeys(_PHASES.values()) if v in phases}
    return {
        "spp": spp,
        "samples": scene.camera.width * scene.camera.height * spp,
        "seconds_unprofiled": plain,
        "seconds_profiled": total,
        "by_module_seconds": dict(sorted(by_module.items(), key=lambda kv: -kv[1])),
        "outside_lab_seconds": numpy_time,
        "lab_self_seconds": total - numpy_time,
        "phases_cumulative_seconds": phases,
        "top_functions": [{"seconds": t, "function": f, "calls": n} for t, f, n in top[:15]],
    }


# ---------------------------------------------------------------------------
# One scene


def bench_scene(path, preset: Preset, status: dict, workdir: Path, log=None, out: Path | None = None,
                mitsuba: bool = True) -> dict:
    """All measurements of one scene (see the module docstring)."""
    name = Path(path).stem
    scene, notes = prepare(path, preset.width)
    cam = scene.camera
    res = {"scene": name, "resolution": [cam.width, cam.height], "modifications": notes,
           "hemispherical": bool(scene.hemispherical_lights), "load_before": os.getloadavg()[0]}
    mask = interior_mask(scene)
    res["interior_pixels"] = int(mask.sum())
    pixels = cam.width * cam.height
    _say(log, f"  {name}: {cam.width}x{cam.height}, {mask.sum()} interior pixels")

    # -- same estimator: samples per second, the renderers interleaved so that
    # a change in machine load hits all alike
    rate, renderers, fns = {}, {}, {}
    lab_render(scene, 1, "mis", "independent", 0)  # warm-up (lazy imports, caster build)
    fns["lab"] = lambda seed: lab_render(scene, preset.rate_spp, "mis", "independent", seed)
    rate["lab"] = {"estimator": "mis", "sampler": "independent"}
    if mitsuba and status.get("available"):
        export = MitsubaExport(scene, workdir / name, preset.envmap_upsample)
        res["modifications"] += export.notes
        for v in VARIANTS:
            if not status["variants"].get(v, {}).get("ok"):
                rate[f"mitsuba_{v}"] = {"skipped": status["variants"].get(v, {}).get("reason")}
                continue
            r = MitsubaRenderer(export, v)
            _, first, _ = r.render(preset.rate_spp, _SEED_RATE)  # LLVM: JIT compilation (or kernel cache)
            rate[f"mitsuba_{v}"] = {"integrator": "direct", "sampler": "independent", "load_seconds": r.load_seconds,
                                    "first_render_seconds": first}
            renderers[v] = r
            fns[f"mitsuba_{v}"] = lambda seed, r=r: r.render(preset.rate_spp, seed)
    times = {k: [] for k in fns}
    for j in range(preset.rate_repeats):
        for k, fn in fns.items():
            times[k].append(fn(_SEED_RATE + 1 + j)[1:])
    for k, tc in times.items():
        wall, cpu = float(np.median([t[0] for t in tc])), float(np.median([t[1] for t in tc]))
        rate[k].update({"spp": preset.rate_spp, "seconds": [t[0] for t in tc], "cpu_seconds": [t[1] for t in tc],
                        "samples_per_second": pixels * preset.rate_spp / wall,
                        "samples_per_cpu_second": pixels * preset.rate_spp / cpu})
    for v in renderers:
        rate[f"lab_over_mitsuba_{v}"] = rate["lab"]["samples_per_second"] / rate[f"mitsuba_{v}"]["samples_per_second"]
        rate[f"lab_over_mitsuba_{v}_cpu"] = (rate["lab"]["samples_per_cpu_second"]
                                            / rate[f"mitsuba_{v}"]["samples_per_cpu_second"])
    if renderers:
        try:
            res["camera_probe"] = camera_probe(scene, export)
        except Exception as exc:  # noqa: BLE001 - a probe failure is a result, not a crash
            res["camera_probe"] = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        res["tangent_frames"] = tangent_frames(scene, export, mask)
    res["same_estimator"] = rate
    _say(log, "    samples/s (wall; per CPU s): " + ", ".join(
        f"{k} {v['samples_per_second'] / 1e6:.3g} M; {v['samples_per_cpu_second'] / 1e6:.3g} M"
        for k, v in rate.items() if isinstance(v, dict) and "samples_per_second" in v))

    # -- the lab's best estimator x point set, and the reference
    scr = screen(scene, preset, log)
    res["screening"] = scr
    best = scr["best"]
    cand = next(c for c in scr["candidates"] if c["estimator"] == best["estimator"] and c["sampler"] == best["sampler"])
    s2 = preset.screen_spp[1]
    per_spp = cand["seconds"][str(s2)] / s2 * pixels / (scr["width"] * round(scr["width"] * cam.height / cam.width))
    spp_ref = min(preset.ref_max_spp, _pow2_floor(preset.ref_seconds / preset.ref_batches / max(per_spp, 1e-9)))
    if cand["exact"]:
        spp_ref = min(spp_ref, 16)
    ref, var_ref, ref_sec = batches(lambda spp, seed: lab_render(scene, spp, best["estimator"], best["sampler"], seed),
                                    preset.ref_batches, spp_ref, _SEED_REF)
    res["reference"] = {"estimator": best["estimator"], "sampler": best["sampler"], "batches": preset.ref_batches,
                        "spp_per_batch": spp_ref, "seconds": ref_sec,
                        "lab_noise_rmse": math.sqrt(float(np.mean(var_ref[mask])))}
    _say(log, f"    lab high-spp: {best['estimator']} x {best['sampler']}, {preset.ref_batches} x {spp_ref} spp, "
              f"{ref_sec:.1f} s")

    # -- the neutral reference: Mitsuba's high-spp image cross-checked against the lab's; the gate
    check_variant = next((v for v in ("llvm_ad_rgb", "scalar_rgb") if v in renderers), None)
    res["closed_forms"] = closed_forms(scene)
    if check_variant:
        r = renderers[check_variant]
        per = 1.0 / rate[f"mitsuba_{check_variant}"]["samples_per_second"] * pixels
        spp_m = min(preset.ref_max_spp, _pow2_floor(preset.check_seconds / preset.ref_batches / per))
        mref, var_m, msec = batches(r.render, preset.ref_batches, spp_m, _SEED_CHECK)
        agr = agreement(ref, var_ref, mref, var_m, mask, preset.ref_batches)
        agr.update({"variant": check_variant, "spp_per_batch": spp_m, "seconds": msec})
        res["mitsuba_agreement"] = agr
        res["verdict"] = "agree" if agr["agree"] else "disagree"
        _say(log, f"    Mitsuba {check_variant} high-spp ({preset.ref_batches} x {spp_m} spp) vs lab: mean ratio "
                  f"{agr['mean_ratio']:.4f}, z(mean) {agr['z_of_mean_difference']:.2f}, rms difference "
                  f"{agr['rms_difference']:.3g} vs noise {agr['rms_noise']:.3g}, systematic {agr['bias_floor']:.3g} "
                  f"-> {res['verdict'].upper()}" + "".join(f"; {f}" for f in agr["failures"]))
        if out is not None:
            _save_images(out, name, ref, mref, var_ref + var_m, mask)
        reference, var = neutral_reference(ref, var_ref, mref, var_m)
    else:
        res["verdict"] = "unchecked (no Mitsuba: the lab's own image is the reference)"
        if out is not None:
            _save_images(out, name, ref, None, None, mask)
        reference, var = ref, var_ref
    noise2 = float(np.mean(var[mask]))
    # The corrected RMSE^2 = RMSE^2 - noise^2 is uncertain by the standard error of noise^2 (a mean of
    # per-pixel batch variances); errors below sqrt(3 se) are not resolved by this reference.
    noise2_se = float(np.std(var[mask]) / math.sqrt(var[mask].size)) if noise2 > 0 else 0.0
    floor = math.sqrt(3.0 * noise2_se)
    res["reference"].update({"kind": "neutral" if check_variant else "lab", "noise_rmse": math.sqrt(noise2),
                             "resolution_floor": floor})
    if res["verdict"] == "disagree":
        # A scene the two renderers do not agree on has no speed figure: whichever is wrong, its time is not one.
        res["time_to_error"], res["time_to_error_ratios"] = {}, {}
        res["summary"] = scene_summary(res)
        return res

    # -- time to error: spp ladders up to a target or the time cap
    tte = {}
    auto_sampler = scene.render.sampler
    runs = {"lab_auto": ("auto", auto_sampler)}
    if (best["estimator"], best["sampler"]) != ("auto", auto_sampler):
        runs["lab_best"] = (best["estimator"], best["sampler"])
    runs["lab_mis_independent"] = ("mis", "independent")
    for label, (est, smp) in runs.items():
        c = curve(lambda spp, est=est, smp=smp: (*lab_render(scene, spp, est, smp, _SEED_CURVE), spp), reference,
                  mask, noise2, preset.curve_seconds, preset.curve_max_spp, log, f"{label} ({est} x {smp})", floor)
        c.update({"estimator": est, "sampler": smp})
        tte[label] = c
    if "lab_best" not in tte:
        tte["lab_best"] = {"same_as": "lab_auto", **tte["lab_auto"]}
    mitsuba_curves = {}
    for v in renderers:
        for smp in MITSUBA_SAMPLERS:
            r = renderers[v] if smp == "independent" else MitsubaRenderer(export, v, smp)
            r.render(1, _SEED_CURVE + 1)  # LLVM: this sampler's kernels are compiled outside the ladder
            c = curve(lambda spp, r=r: (*r.render(spp, _SEED_CURVE), r.spp_used), reference, mask, noise2,
                      preset.curve_seconds, preset.curve_max_spp, log, f"mitsuba {v} x {smp}", floor)
            c.update({"variant": v, "sampler": smp})
            mitsuba_curves[f"mitsuba_{v}_{smp}"] = c
    tte.update(mitsuba_curves)
    res["time_to_error"] = tte
    res["mitsuba_best"] = best_of(mitsuba_curves) if mitsuba_curves else {}
    ratios = {}
    for tg in (f"{t:g}" for t in TARGETS):
        mb = res["mitsuba_best"].get(tg, {})
        for lab in ("lab_auto", "lab_best"):
            ratios[f"{lab}/mitsuba_best@{tg}"] = _ratio(tte[lab]["time_to_error"][tg]["seconds"], mb.get("seconds"))
        for v in renderers:
            ratios[f"lab_mis_independent/mitsuba_{v}_independent@{tg}"] = _ratio(
                tte["lab_mis_independent"]["time_to_error"][tg]["seconds"],
                tte[f"mitsuba_{v}_independent"]["time_to_error"][tg]["seconds"])
    res["time_to_error_ratios"] = ratios
    res["summary"] = scene_summary(res)
    return res


def _ratio(a, b):
    return a / b if (a is not None and b) else None


def closed_forms(scene) -> dict:
    """Which materials the lab's ``auto`` solves exactly (its plan says so), and which it samples.

    Returns
    -------
    dict
        ``{"exact": {material: strategy}, "monte_carlo": {material: strategy}}``
        (strategies from :func:`radiometry.render.plans_for`; ``closed-form``,
        ``delta`` and ``none`` have no Monte Carlo noise).
    """
    from radiometry.estimators import EXACT_STRATEGIES
    from radiometry.render import plans_for

    out = {"exact": {}, "monte_carlo": {}}
    for k, p in plans_for(scene, "auto").items():
        out["exact" if p.strategy in EXACT_STRATEGIES else "monte_carlo"][scene.materials[k].name] = p.strategy
    return out


def scene_summary(res: dict) -> dict:
    """The per-scene headline of a :func:`bench_scene` result (what ``bench --json`` leads with).

    The headline ratio (lab ``auto`` over Mitsuba's best sampler) is given
    only for a scene the two renderers agree on and where ``auto`` solves no
    material in closed form; a closed-form scene's ratio goes to its own
    ``closed_form_ratio``. ``efficiency_ratio`` compares ``1 / (MSE t)`` at
    the end of the ladders (lab ``auto`` against Mitsuba's most efficient
    configuration, and the same-estimator pairs), which exists where a
    target was not reached.
    """
    tte = res.get("time_to_error", {})

    def times(label):
        c = tte.get(label)
        return None if c is None else {tg: describe_time(c["time_to_error"][tg]) for tg in c["time_to_error"]}

    rate = res.get("same_estimator", {})
    closed = bool(res.get("closed_forms", {}).get("exact")) and any(
        s == "closed-form" for s in res["closed_forms"]["exact"].values())
    out = {"verdict": res.get("verdict"), "failures": res.get("mitsuba_agreement", {}).get("failures", []),
           "solved_exactly": res.get("closed_forms", {}).get("exact", {}),
           "lab_auto": times("lab_auto"), "lab_same_estimator": times("lab_mis_independent"),
           "samples_per_second_ratio": {k: v for k, v in rate.items() if k.startswith("lab_over_")}}
    mb = res.get("mitsuba_best") or {}
    out["mitsuba_best"] = {tg: {"config": b["label"], "by": b["by"],
                                "time": describe_time(tte[b["label"]]["time_to_error"][tg]) if b["label"] else None}
                           for tg, b in mb.items()}
    out["mitsuba_same_estimator"] = {v: times(f"mitsuba_{v}_independent") for v in VARIANTS
                                     if f"mitsuba_{v}_independent" in tte}
    r = res.get("time_to_error_ratios", {})
    auto = {k.split("@")[1]: v for k, v in r.items() if k.startswith("lab_auto/mitsuba_best@")}
    out["headline_ratio" if not closed else "closed_form_ratio"] = auto
    out["same_estimator_ratio"] = {k: v for k, v in r.items() if k.startswith("lab_mis_independent/")}
    # Where a target is not reached the times give no ratio; 1 / (MSE t) at the end of each ladder still does.
    eff = {k: efficiency(c["points"]) for k, c in tte.items() if "points" in c}
    mitsuba_eff = [(v, k) for k, v in eff.items() if k.startswith("mitsuba_") and v is not None]
    if mitsuba_eff:
        top, label = max(mitsuba_eff)
        out["efficiency_ratio"] = {"lab_auto/" + label: _ratio(eff.get("lab_auto"), top)}
        out["efficiency_ratio"].update({f"lab_mis_independent/mitsuba_{v}_independent": _ratio(
            eff.get("lab_mis_independent"), eff.get(f"mitsuba_{v}_independent")) for v in VARIANTS
            if f"mitsuba_{v}_independent" in eff})
    return out


def _save_images(out: Path, name: str, ref, mref, var, mask):
    from radiometry.io import save_image

    out.mkdir(parents=True, exist_ok=True)
    save_image(out / f"{name}_reference.pfm", ref)
    save_image(out / f"{name}_reference.png", ref)
    if mref is not None:
        save_image(out / f"{name}_mitsuba.pfm", mref)
        save_image(out / f"{name}_mitsuba.png", mref)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(var > 0, (mref - ref) / np.sqrt(var), 0.0).mean(axis=2) * np.sqrt(3.0)
        z = np.where(mask, z, np.nan)
        fig, ax = plt.subplots(1, 3, figsize=(12, 4))
        ax[0].imshow(np.clip(ref, 0, 1) ** (1 / 2.2))
        ax[0].set_title("lab reference")
        ax[1].imshow(np.clip(mref, 0, 1) ** (1 / 2.2))
        ax[1].set_title("Mitsuba converged")
        im = ax[2].imshow(z, cmap="coolwarm", vmin=-5, vmax=5)
        ax[2].set_title("z = (Mitsuba - lab) / sigma, interior")
        fig.colorbar(im, ax=ax[2])
        for a in ax:
            a.axis("off")
        fig.savefig(out / f"{name}_agreement.png", dpi=100, bbox_inches="tight")
        plt.close(fig)


# ---------------------------------------------------------------------------
# Targets and the whole run


def _targets(result: dict) -> list:
    out = []
    rl = result.get("ray_layer", {})
    for c in rl.get("cases", []):
        if c["threads"] == 1:
            out.append({"target": "ray layer >= 0.9x raw embreex, 1 thread", "case": f"{c['scene']}, {c['query']}",
                        "value": c["ratio"], "threshold": 0.9, "met": c["ratio"] >= 0.9})
        elif c["threads"] >= 2:
            out.append({"target": f"ray layer >= 1.8x raw single-thread on {c['threads']} cores",
                        "case": f"{c['scene']}, {c['query']}", "value": c["vs_raw_1thread"], "threshold": 1.8,
                        "met": c["vs_raw_1thread"] >= 1.8})
    for name, s in result.get("scenes", {}).items():
        r = s.get("same_estimator", {}).get("lab_over_mitsuba_scalar_rgb")
        if r is not None:
            out.append({"target": "same estimator samples/s >= 1.0x Mitsuba scalar_rgb", "case": name,
                        "value": r, "threshold": 1.0, "met": r >= 1.0})
        if s.get("hemispherical"):
            tg = f"{min(TARGETS):g}"
            what = f"time to RMSE {tg}, auto <= 1.0x Mitsuba's best sampler"
            if s.get("verdict") == "disagree":
                out.append({"target": what, "case": f"{name}: the renderers disagree (no speed figure)",
                            "value": None, "threshold": 1.0, "met": False})
            elif s.get("mitsuba_best"):
                head = s["summary"].get("headline_ratio")
                v = (head if head is not None else s["summary"]["closed_form_ratio"]).get(tg)
                case = name if head is not None else f"{name} (closed form)"
                out.append({"target": what, "case": case, "value": v, "threshold": 1.0,
                            "met": (v is not None and v <= 1.0)})
            else:
                why = (s.get("same_estimator", {}).get("mitsuba_llvm_ad_rgb") or {}).get("skipped", "Mitsuba not used")
                out.append({"target": what, "case": f"{name}: skipped ({why})",
                            "value": None, "threshold": 1.0, "met": False})
    m = result.get("memory")
    if m:
        out.append({"target": "peak memory independent of the sample count", "case":
                    f"{m['scene']}, spp {m['runs'][0]['spp']} -> {m['runs'][1]['spp']} (peak RSS ratio)",
                    "value": m["rss_ratio"], "threshold": 1.1,
                    "met": m["rss_ratio"] <= 1.1 and m["tracemalloc_ratio"] <= 1.1})
        if len(m["runs"]) > 2:
            r, a = m["runs"][2], m["runs"][0]
            v = r["tracemalloc_peak_mb"] / max(a["tracemalloc_peak_mb"], 1e-9)
            out.append({"target": "peak memory independent of the sample count", "case":
                        f"{m['scene']}, spp {a['spp']} -> {r['spp']}: one row > chunk (tracemalloc ratio)",
                        "value": v, "threshold": 1.1, "met": v <= 1.1})
    return out


def run(quick: bool = True, out: Path | None = None, log=print, *, scenes=None, mitsuba: bool | None = None,
        ray_layer: bool = True, memory_check: bool = True, profiling: bool = True, cold: bool = True,
        preset: Preset | None = None) -> dict:
    """Run the benchmark; return (and, with ``out``, write) its results.

    Parameters
    ----------
    quick : bool
        The quick preset (128 px wide, minutes) or the full one (256 px).
    out : Path, optional
        Folder for ``results.json``, the reference and Mitsuba images and
        the agreement maps.
    log : callable or None
        Progress lines.
    scenes : sequence of str or Path, optional
        Scene files (default: :data:`SCENES` from ``experiments/scenes``).
    mitsuba : bool, optional
        Compare with Mitsuba (default: when it is importable).
    ray_layer, memory_check, profiling, cold : bool
        Run those parts (``cold``: :func:`cold_start` on ``envmap_sun`` when it is among the scenes, else the first).
    preset : Preset, optional
        Overrides ``quick``.

    Returns
    -------
    dict (JSON-ready)
    """
    t_start = time.perf_counter()
    preset = preset or (QUICK if quick else FULL)
    paths = [Path(s) if str(s).endswith(".toml") else SCENE_DIR / f"{s}.toml" for s in (scenes or SCENES)]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise ValueError(f"scene files not found: {', '.join(missing)}")
    import embreex
    import scipy

    status = mitsuba_status() if mitsuba is not False else {"available": False, "reason": "disabled by the caller"}
    if mitsuba and not status.get("available"):
        raise ValueError(f"mitsuba requested but {status.get('reason')}")
    use_mitsuba = bool(status.get("available"))
    result = {
        "preset": asdict(preset),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__, "scipy": scipy.__version__,
                    "embreex": getattr(embreex, "__version__", "?"), "load_before": os.getloadavg()[0]},
        "mitsuba": status,
        "conventions": CONVENTIONS,
    }
    _say(log, f"bench ({preset.name}): {len(paths)} scenes, Mitsuba "
              + (f"{status['version']}: " + ", ".join(f"{v} {'ok' if s['ok'] else 'skipped: ' + str(s['reason'])}"
                                                        for v, s in status["variants"].items())
                 if use_mitsuba else f"not used ({status.get('reason')})"))
    if ray_layer:
        try:
            from experiments import bench_rays
        except ImportError as exc:
            result["ray_layer"] = {"skipped": f"experiments.bench_rays not importable: {exc}"}
        else:
            _say(log, "  ray layer (experiments.bench_rays) ...")
            result["ray_layer"] = bench_rays.run(quick=preset.name != "full")
            for c in result["ray_layer"]["cases"]:
                _say(log, f"    {c['scene']}, {c['query']}, {c['threads']} thr: wrapper {c['wrapper_mrays']:.2f} "
                          f"Mrays/s, raw {c['raw_mrays']:.2f}, ratio {c['ratio']:.2f}, vs raw 1 thread "
                          f"{c['vs_raw_1thread']:.2f}")
    if use_mitsuba:
        try:
            result["envmap_probe"] = envmap_probe(preset.envmap_upsample)
            _say(log, "  envmap probe: " + "; ".join(
                f"up {c['up']} rot {c['rotation']}: resampled {c['resampled']['angle_deg']:.3f} deg, naive "
                f"{c['naive']['angle_deg']:.1f} deg" for c in result["envmap_probe"]["cases"]))
        except Exception as exc:  # noqa: BLE001 - reported, the rest still runs
            result["envmap_probe"] = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    # The cold start and the memory check on the scene that needs the most kernels (an envmap, MIS).
    heavy = next((p for p in paths if p.stem == "envmap_sun"), paths[0])
    if cold:
        result["cold_start"] = cold_start(heavy, preset.width, log)
    result["scenes"] = {}
    with tempfile.TemporaryDirectory(prefix="radiometry-bench-") as tmp:
        for p in paths:
            s = bench_scene(p, preset, status, Path(tmp), log, out, use_mitsuba)
            s["load_after"] = os.getloadavg()[0]
            if cold:
                s["summary"]["cold_start"] = _cold_summary(result["cold_start"])
            result["scenes"][p.stem] = s
    if memory_check:
        result["memory"] = memory(heavy, preset.memory_width, preset.memory_spp, log)
    if profiling:
        result["profile"] = {}
        for p in paths:
            scene, _ = prepare(p, preset.width)
            result["profile"][p.stem] = profile(scene, preset.profile_spp)
            pr = result["profile"][p.stem]
            _say(log, f"  profile {p.stem}: " + ", ".join(f"{k} {v:.2f}s" for k, v in
                                                         list(pr["by_module_seconds"].items())[:5]))
    result["targets"] = _targets(result)
    # The per-scene headline first: verdict, times to each target (measured or not reached), Mitsuba's best.
    result = {"summary": {k: v["summary"] for k, v in result["scenes"].items()}, **result}
    result["machine"]["load_after"] = os.getloadavg()[0]
    result["seconds"] = time.perf_counter() - t_start
    if out is not None:
        from radiometry.io import write_json

        Path(out).mkdir(parents=True, exist_ok=True)
        write_json(Path(out) / "results.json", result)
    _say(log, f"bench done in {result['seconds']:.0f} s")
    return result


def _cold_summary(c: dict) -> dict:
    return {"scene": c["scene"], "first_render_empty_cache_s": c["empty_numba_cache"]["first_render_seconds"],
            "first_render_filled_cache_s": c["filled_numba_cache"]["first_render_seconds"],
            "warm_render_s": c["filled_numba_cache"]["warm_render_seconds"],
            "cli_first_output_s": {k: v["first_output_seconds"] for k, v in c["cli"].items()}}


# ---------------------------------------------------------------------------
# Text summary


def _fmt(x, spec=".3g"):
    return "—" if x is None else format(x, spec)


def format_summary(result: dict) -> str:
    """The headline tables of a :func:`run` result as plain text."""
    lines = []
    rl = result.get("ray_layer")
    if rl and "cases" in rl:
        lines.append("Ray layer (Mrays/s)")
        lines.append(f"  {'scene':28} {'query':19} {'thr':>3} {'wrapper':>8} {'raw':>8} {'ratio':>6} {'vs raw 1t':>9}")
        for c in rl["cases"]:
            lines.append(f"  {c['scene']:28} {c['query']:19} {c['threads']:3d} {c['wrapper_mrays']:8.2f} "
                         f"{c['raw_mrays']:8.2f} {c['ratio']:6.2f} {c['vs_raw_1thread']:9.2f}")
    lines.append("Same estimator (MIS, independent): Msamples/s")
    lines.append(f"  {'scene':20} {'lab':>8} {'mi scalar':>10} {'mi llvm':>8} {'lab/scalar':>10} {'lab/llvm':>9}")
    for name, s in result.get("scenes", {}).items():
        r = s["same_estimator"]
        g = lambda k: (r.get(k) or {}).get("samples_per_second")  # noqa: E731
        lines.append(f"  {name:20} {_fmt(g('lab') and g('lab') / 1e6):>8} "
                     f"{_fmt(g('mitsuba_scalar_rgb') and g('mitsuba_scalar_rgb') / 1e6):>10} "
                     f"{_fmt(g('mitsuba_llvm_ad_rgb') and g('mitsuba_llvm_ad_rgb') / 1e6):>8} "
                     f"{_fmt(r.get('lab_over_mitsuba_scalar_rgb')):>10} "
                     f"{_fmt(r.get('lab_over_mitsuba_llvm_ad_rgb')):>9}")
    lines.append("Time to RMSE (measured on an spp ladder up to a time cap; extrapolated only within 2x of the "
                 "last measured spp)")
    for name, s in result.get("scenes", {}).items():
        ref = s["reference"]
        lines.append(f"  {name}: verdict {s['verdict']}; reference {ref['kind']} (lab {ref['estimator']} x "
                     f"{ref['sampler']} {ref['batches']}x{ref['spp_per_batch']} spp), noise {ref['noise_rmse']:.2g}")
        a = s.get("mitsuba_agreement")
        if a:
            lines.append(f"    Mitsuba {a['variant']} high-spp vs lab: mean ratio {a['mean_ratio']:.4f}, z(mean) "
                         f"{a['z_of_mean_difference']:.2f}, rms difference {a['rms_difference']:.2g} vs noise "
                         f"{a['rms_noise']:.2g}, |z|>3 {a['fraction_abs_z_gt_3']:.2%} (expect "
                         f"{a['expected_fraction']:.2%})" + "".join(f"; {f}" for f in a["failures"]))
        if s["closed_forms"]["exact"]:
            lines.append("    solved exactly by auto: " + ", ".join(f"{k} ({v})" for k, v in
                                                                  s["closed_forms"]["exact"].items()))
        for label, c in s["time_to_error"].items():
            cells = [f"{tg}: {describe_time(tt)}" for tg, tt in c["time_to_error"].items()]
            extra = f" ({c['estimator']} x {c['sampler']})" if "estimator" in c else ""
            lines.append(f"    {label + extra:44} " + "  ".join(cells))
        summ = s["summary"]
        for tg, b in summ.get("mitsuba_best", {}).items():
            lines.append(f"    Mitsuba best @ {tg}: {b['config']} (by {b['by']}): {b['time']}")
        for key in ("headline_ratio", "closed_form_ratio", "same_estimator_ratio", "efficiency_ratio"):
            if summ.get(key):
                lines.append(f"    {key.replace('_', ' ')}: " + ", ".join(f"{k} {_fmt(v)}" for k, v in summ[key].items()))
    c = result.get("cold_start")
    if c:
        cs = _cold_summary(c)
        lines.append(f"Cold start ({cs['scene']}, auto, 1 spp): first render {cs['first_render_empty_cache_s']:.1f} s "
                     f"(empty numba cache), {cs['first_render_filled_cache_s']:.2f} s (filled), warm "
                     f"{cs['warm_render_s']:.3f} s; " + ", ".join(f"{k}: first output {v:.2f} s"
                                                              for k, v in cs["cli_first_output_s"].items()))
    m = result.get("memory")
    if m:
        lines.append(f"Memory ({m['scene']}): " + ", ".join(
            f"spp {r['spp']}: peak RSS {r['peak_rss_mb']:.0f} MB, tracemalloc peak {r['tracemalloc_peak_mb']:.1f} MB"
            for r in m["runs"]))
    for name, p in (result.get("profile") or {}).items():
        tot = p["seconds_profiled"]
        lines.append(f"Profile {name} (spp {p['spp']}, {p['seconds_unprofiled']:.2f} s unprofiled, "
                     f"{tot:.2f} s profiled; one thread)")
        lines.append("  by module: " + ", ".join(f"{k} {v / tot:.0%}" for k, v in p["by_module_seconds"].items()
                                                if v >= 0.005 * tot))
        lines.append("  phases (cumulative): " + ", ".join(f"{k.strip()} {v / tot:.0%}"
                                                          for k, v in p["phases_cumulative_seconds"].items()))
    lines.append("Targets")
    for t in result.get("targets", []):
        lines.append(f"  [{'x' if t['met'] else ' '}] {t['target']} — {t['case']}: {_fmt(t['value'])} "
                     f"(threshold {t['threshold']})")
    return "\n".join(lines)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=None)
    parser.add_argument("--scenes", nargs="*", default=None)
    parser.add_argument("--no-rays", action="store_true")
    parser.add_argument("--no-memory", action="store_true")
    parser.add_argument("--no-profile", action="store_true")
    args = parser.parse_args()
    res = run(quick=args.quick, out=Path(args.out) if args.out else None, scenes=args.scenes,
              ray_layer=not args.no_rays, memory_check=not args.no_memory, profiling=not args.no_profile,
              log=lambda m: print(m, file=sys.stderr, flush=True))
    print(format_summary(res))
