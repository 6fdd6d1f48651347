"""Flat, Gouraud and Phong shading of a glossy icosphere against the true sphere.

Part 1 renders an icosphere (Blinn-Phong: diffuse plus a visible highlight)
under one point light with ``shading = flat, gouraud, phong`` and ``exact``
(the analytic sphere normal at the hit point) for several subdivisions, and
measures the RMSE of each against two references:

* the primary one, the *true sphere*: ``exact`` on a subdivision-7
  icosphere (327 680 triangles, facets within ~1e-5 of the sphere). This
  counts everything that makes a coarse mesh look unlike a sphere: the
  shading rule and the facet positions (hit points off the sphere);
* a secondary one, ``exact`` on the *same* mesh: the same silhouette and hit
  points, only the normals differ. The built-in sphere carries its exact
  radial vertex normals, and on a unit sphere at the origin their
  barycentric interpolation is the hit point itself, so Phong equals
  ``exact`` here by construction (to rounding) and this reference only
  measures flat and Gouraud against Phong; against the true sphere Phong's
  whole error is that of the facet positions, the error of ``exact`` on the
  same mesh.

Both are measured over the pixels that every render of the replicate fully
covers (all camera samples hit the sphere at every subdivision), with the
same seed, the same ``spp`` and hence the same camera samples for all
renders; the spread over jitter replicates (independent seeds) gives the
standard errors. Only delta lights are present, so each camera sample is
shaded exactly and the only randomness is the pixel jitter. The ranking of
the modes and the headline use the true-sphere RMSE.

Part 2 compares barycentric interpolation of the normals on the triangle
(3D, Embree's barycentrics: perspective-correct) with interpolation in
screen space (2D: barycentrics of the pixel sample inside the triangle's
projected vertices, perspective-incorrect, what a rasterizer without
perspective correction does) on a coarse mesh with a sharp highlight seen
from close up.

Wall times are written to ``timings.json`` beside ``results.json``, never
into it (equal seeds give equal results files).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from radiometry.estimators import make_surface, shade
from radiometry.frames import normalize
from radiometry.io import tonemap, write_json
from radiometry.lights import luminance
from radiometry.rays import Hits
from radiometry.render import plans_for, render
from radiometry.scene import parse_scene
from radiometry.shading import Geometry
from experiments.runner import derive_seed

NAME = "shading"
DESCRIPTION = "flat vs Gouraud vs Phong shading of a glossy icosphere against the true sphere; 2D vs 3D barycentrics"

MODES = ("flat", "gouraud", "phong")
# Text that prints rounding-level RMSEs (Phong against exact normals, 3D barycentrics: ~1e-16, moved by up
# to their own size under another C library); the floats themselves stay within the absolute tolerance
# (experiments.reproducibility).
ROUNDING_ERROR_PATHS = (
    "/summary",
    "/headline/RMSE vs same-mesh exact",
    "/headline/Phong RMSE 3D / 2D barycentrics",
    "/figures[2]/caption",
)
REFERENCE_SUBDIVISIONS = 7

PRESETS = {
    "quick": {"subdivisions": [1, 2, 3, 4], "size": 128, "spp": 4, "replicates": 3,
              "bary_subdivisions": [1, 2], "bary_size": 160, "bary_spp": 4},
    "full": {"subdivisions": [1, 2, 3, 4, 5], "size": 256, "spp": 8, "replicates": 6,
             "bary_subdivisions": [1, 2], "bary_size": 320, "bary_spp": 8},
}

MATERIAL = {"brdf": "blinn-phong", "kd": [0.55, 0.2, 0.1], "ks": 0.4, "n": 120.0}
LIGHT = {"type": "point", "position": [2.5, 2.5, 4.0], "intensity": 25.0}
EXPOSURE = 1.0


def sphere_scene(subdivisions: int, size: int, *, material=None, lights=None, camera=None, ka=None) -> object:
    """The test scene: one icosphere of radius 1 at the origin, camera on +z."""
    mat = dict(MATERIAL if material is None else material)
    if ka is not None:
        mat["ka"] = ka
    cam = {"position": [0.0, 0.0, 4.0], "look_at": [0.0, 0.0, 0.0], "fov": 32.0}
    cam.update(camera or {})
    cam.update({"width": size, "height": size})
    doc = {
        "camera": cam,
        "materials": {"glossy": mat},
        "objects": [{"name": "ball", "mesh": "sphere", "subdivisions": int(subdivisions), "material": "glossy"}],
        "lights": [LIGHT] if lights is None else lights,
        "render": {"shadows": False},
    }
    return parse_scene(doc, base_dir=Path("."), source=f"<shading: icosphere {subdivisions}>")


def coverage(subdivisions: int, size: int, spp: int, seed: int, camera=None, scene=None) -> np.ndarray:
    """Fraction of the camera samples of each pixel that hit the sphere, (H, W).

    Rendered with an ambient light of intensity 1 and ka = 1 as the only
    light, with the same seed and spp as the shaded renders, hence the same
    camera samples. ``scene`` may pass a prebuilt :func:`coverage_scene`.
    """
    sc = coverage_scene(subdivisions, size, camera) if scene is None else scene
    return render(sc, spp=spp, shading="phong", seed=seed, progress=False).image[..., 0]


def coverage_scene(subdivisions: int, size: int, camera=None):
    """The sphere with ka = 1 under an ambient light of intensity 1 only: renders its coverage."""
    return sphere_scene(subdivisions, size, material={"brdf": "lambert", "kd": 0.0}, ka=1.0,
                        lights=[{"type": "ambient", "intensity": 1.0}], camera=camera)


def rmse(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """RMSE of linear RGB radiance over the pixels of ``mask`` (all three channels)."""
    d = (a - b)[mask]
    return float(np.sqrt(np.mean(d * d)))


def _mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=np.float64)
    se = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0
    return float(v.mean()), se


# --------------------------------------------------------------------------
# 2D (screen-space) against 3D (on-triangle) barycentrics


def screen_barycentrics(camera, triangles: np.ndarray, pixel_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Barycentrics ``(u, v)`` of pixel positions inside projected triangles.

    Parameters
    ----------
    camera : Camera
    triangles : (N, 3, 3) float
        World vertices of the triangle hit by each sample.
    pixel_xy : (N, 2) float
        Continuous pixel coordinates of the samples.

    Returns
    -------
    u, v : (N,) float
        With ``x = (1 - u - v) P0 + u P1 + v P2`` for the projected vertices
        ``P_k``: screen-space (affine, perspective-incorrect) barycentrics,
        in the convention of :class:`radiometry.rays.Hits`.
    """
    proj = camera.project(triangles.reshape(-1, 3)).reshape(-1, 3, 2)
    e1 = proj[:, 1] - proj[:, 0]
    e2 = proj[:, 2] - proj[:, 0]
    r = pixel_xy - proj[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    ok = np.abs(det) > 0
    safe = np.where(ok, det, 1.0)
    u = np.where(ok, (r[:, 0] * e2[:, 1] - r[:, 1] * e2[:, 0]) / safe, 0.0)
    v = np.where(ok, (e1[:, 0] * r[:, 1] - e1[:, 1] * r[:, 0]) / safe, 0.0)
    return u, v


def render_barycentric_variants(scene, spp: int, seed: int) -> dict:
    """Exact, 3D-Phong and 2D-Phong images from the *same* camera samples.

    A small render loop: camera samples jittered in each pixel, closest hits
    from Embree, then three shading normals per hit: the analytic sphere
    normal, the vertex normals interpolated with Embree's barycentrics (on
    the triangle, what ``shading = "phong"`` does), and the vertex normals
    interpolated with the barycentrics of the sample's pixel position in the
    projected triangle (:func:`screen_barycentrics`). Each is shaded with
    :func:`radiometry.estimators.shade` at the same hit point.

    Returns
    -------
    dict of (H, W, 3) images ``exact``, ``3d``, ``2d`` and (H, W) ``coverage``.
    """
    cam = scene.camera
    w, h = cam.width, cam.height
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    n_pix = w * h
    py, px = np.divmod(np.repeat(np.arange(n_pix), spp), w)
    xy = np.stack([px + rng.random(len(px)), py + rng.random(len(px))], axis=1)
    origins, dirs = cam.generate_rays(xy)
    caster = scene.caster()
    geom = Geometry.from_scene(scene)
    plans = plans_for(scene, "auto")
    hits = caster.intersect(origins, dirs)
    idx = np.flatnonzero(hits.hit)
    hh = Hits(t=hits.t[idx], prim=hits.prim[idx], geom=hits.geom[idx], u=hits.u[idx], v=hits.v[idx],
              ng=hits.ng[idx])
    p = caster.hit_points(hh)
    wo = normalize(cam.position - p)
    face = geom.global_faces(hh)
    images = {}
    for key in ("exact", "3d", "2d"):
        if key == "2d":
            u2, v2 = screen_barycentrics(cam, geom.vertices[geom.faces[face]], xy[idx])
            ns = normalize(geom.interpolate(geom.normals, face, u2, v2))
            tangent = geom.interpolate(geom.tangents, face, u2, v2)
            surf = make_surface(p, hh.ng, ns, tangent, wo, geom.material[geom.face_object[face]])
        else:
            surf = geom.hit_surface(hits, cam.position, "exact" if key == "exact" else "phong", idx)
        radiance = np.zeros((len(xy), 3))
        radiance[idx] = shade(scene, surf, None, plans=plans, caster=caster)
        images[key] = radiance.reshape(h, w, spp, 3).mean(axis=2)
    images["coverage"] = hits.hit.reshape(h, w, spp).mean(axis=2)
    return images


# --------------------------------------------------------------------------


def _sweep(cfg: dict, seed: int, timings: dict):
    """All renders of part 1. Returns per-replicate images and stats."""
    size, spp = cfg["size"], cfg["spp"]
    subs = list(cfg["subdivisions"])
    reps = []
    # Built once: the caster (Embree scene) lives with the Scene object.
    cov_scenes = {k: coverage_scene(k, size) for k in subs + [REFERENCE_SUBDIVISIONS]}
    scenes = {k: sphere_scene(k, size) for k in subs + [REFERENCE_SUBDIVISIONS]}
    for r in range(cfg["replicates"]):
        s = derive_seed(seed, 1, r)
        cov = {k: coverage(k, size, spp, s, scene=sc) for k, sc in cov_scenes.items()}
        mask = np.logical_and.reduce([c == 1.0 for c in cov.values()])
        t0 = time.perf_counter()
        truth = render(scenes[REFERENCE_SUBDIVISIONS], spp=spp, shading="exact", seed=s, progress=False)
        timings.setdefault("reference_exact_s7", []).append(time.perf_counter() - t0)
        per = {}
        for k in subs:
            sc = scenes[k]
            imgs = {}
            for mode in MODES + ("exact",):
                res = render(sc, spp=spp, shading=mode, seed=s, progress=False)
                timings.setdefault(f"{mode}/{k}", []).append(res.seconds)
                imgs[mode] = res.image
            per[k] = {"images": imgs, "faces": len(sc.objects[0].faces), "vertices": len(sc.objects[0].vertices),
                      "hit_samples": int(round(float(cov[k].sum()) * spp))}
        reps.append({"mask": mask, "truth": truth.image, "per": per})
    return reps


def _stats(reps, subs) -> dict:
    """Per subdivision and mode: RMSE against the true sphere (primary) and the same-mesh exact render.

    The highlight is where the reference's luminance is at least 30 % of its
    peak over the mask; the peak ratio is the render's maximum luminance over
    the mask divided by the reference's.
    """
    out = {}
    for k in subs:
        row = {}
        for mode in MODES + ("exact",):
            acc = {key: [] for key in ("vs_truth", "hl_truth", "peak_truth", "vs_exact", "hl_exact", "peak_exact")}
            for rep in reps:
                imgs = rep["per"][k]["images"]
                m = rep["mask"]
                y = luminance(imgs[mode])[m].max()
                for tag, ref in (("truth", rep["truth"]), ("exact", imgs["exact"])):
                    y_ref = luminance(ref)
                    hl = m & (y_ref >= 0.3 * y_ref[m].max())
                    acc[f"vs_{tag}"].append(rmse(imgs[mode], ref, m))
                    acc[f"hl_{tag}"].append(rmse(imgs[mode], ref, hl))
                    acc[f"peak_{tag}"].append(float(y / y_ref[m].max()))
            row[mode] = {}
            for key, name in (("vs_truth", "rmse_vs_true_sphere"), ("hl_truth", "highlight_rmse_vs_true_sphere"),
                              ("peak_truth", "peak_luminance_ratio_vs_true_sphere"),
                              ("vs_exact", "rmse_vs_exact_same_mesh"), ("hl_exact", "highlight_rmse_vs_exact"),
                              ("peak_exact", "peak_luminance_ratio")):
                mean, se = _mean_se(acc[key])
                row[mode][name] = mean
                row[mode][name + "_stderr"] = se
        rep0 = reps[0]["per"][k]
        row["faces"] = rep0["faces"]
        row["vertices"] = rep0["vertices"]
        # Deterministic cost: shading evaluations per render (flat: one per face,
        # Gouraud: one per vertex, Phong/exact: one per camera sample that hits).
        row["shading_evaluations"] = {"flat": rep0["faces"], "gouraud": rep0["vertices"],
                                      "phong": rep0["hit_samples"], "exact": rep0["hit_samples"]}
        out[str(k)] = row
    return out


def _show(ax, img, title):
    ax.imshow(tonemap(img, EXPOSURE), interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def _hide_ticks(ax):
    ax.set_xticks([])
    ax.set_yticks([])


ERR_FLOOR = 1e-4  # W m^-2 sr^-1: errors below it are drawn black on the log scale


def _figure_maps(ctx, reps, subs, stats, cfg):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    rep = reps[0]
    m = rep["mask"]
    truth = rep["truth"]
    show_subs = list(dict.fromkeys([subs[0], subs[min(2, len(subs) - 1)]]))
    fig, axes = plt.subplots(2 * len(show_subs), 4, figsize=(10.5, 5.4 * len(show_subs)), layout="constrained")
    vmax = max(float(luminance(np.abs(rep["per"][k]["images"][mode] - truth))[m].max())
               for k in show_subs for mode in MODES)
    norm = LogNorm(vmin=ERR_FLOOR, vmax=max(vmax, 10 * ERR_FLOOR))
    im = None
    for i, k in enumerate(show_subs):
        imgs = rep["per"][k]["images"]
        top, bottom = axes[2 * i], axes[2 * i + 1]
        _show(top[0], truth, f"true sphere (exact normals,\nsubdivision {REFERENCE_SUBDIVISIONS})")
        for j, mode in enumerate(MODES):
            _show(top[j + 1], imgs[mode], f"{mode}, subdivision {k}\n({rep['per'][k]['faces']} triangles)")
        bottom[0].imshow(np.where(m, 1.0, 0.0), cmap="gray", vmin=0, vmax=1.5, interpolation="nearest")
        bottom[0].set_title(f"RMSE mask: {int(m.sum())} px\ncovered in every render", fontsize=9)
        _hide_ticks(bottom[0])
        for j, mode in enumerate(MODES):
            err = luminance(np.abs(imgs[mode] - truth))
            err = np.where(m, np.maximum(err, ERR_FLOOR), np.nan)
            im = bottom[j + 1].imshow(err, cmap="magma", norm=norm, interpolation="nearest")
            st = stats[str(k)][mode]
            bottom[j + 1].set_title(f"|{mode} − true sphere|, subdiv. {k}\n"
                                    f"RMSE {st['rmse_vs_true_sphere']:.3g} (mean of {cfg['replicates']})",
                                    fontsize=8)
            _hide_ticks(bottom[j + 1])
    cb = fig.colorbar(im, ax=[axes[2 * i + 1, j] for i in range(len(show_subs)) for j in range(1, 4)],
                      shrink=0.8, location="right")
    cb.set_label(f"luminance of |render − true sphere|  [W m⁻² sr⁻¹] (log; < {ERR_FLOOR:g} black)")
    fig.suptitle("Shading modes against the true sphere (Blinn-Phong n = 120, one point light)")

    def at(k, mode, key="rmse_vs_true_sphere"):
        return stats[str(k)][mode][key]

    per_sub = "; ".join(
        f"subdivision {k}: flat {at(k, 'flat'):.3g}, Gouraud {at(k, 'gouraud'):.3g}, Phong {at(k, 'phong'):.3g}"
        f" (Gouraud peak {at(k, 'gouraud', 'peak_luminance_ratio_vs_true_sphere'):.2f} of the true one)"
        for k in show_subs)
    return ctx.figure(
        fig, "shading_maps",
        f"The true sphere (exact normals on a subdivision-{REFERENCE_SUBDIVISIONS} icosphere) and flat, Gouraud and "
        f"Phong shading of icospheres of subdivision {' and '.join(map(str, show_subs))} ({cfg['size']}² px, "
        f"{cfg['spp']} camera samples per pixel, the same seed-derived jitter for all renders; sRGB, exposure "
        f"{EXPOSURE}), each with its map of the luminance of |render − true sphere| on one logarithmic colour "
        "scale over the pixels covered in every render (the mask); first replicate shown. Flat shading errs on "
        "every facet; Gouraud loses a highlight that falls inside a large triangle and smears it over the "
        "triangles around the nearest vertex; Phong's error is what remains of the facet positions (hit points "
        "off the sphere), the same as that of exact normals on the same mesh, since interpolating this mesh's "
        f"radial vertex normals gives the exact sphere normal. RMSE against the true sphere [W m⁻² sr⁻¹]: {per_sub}.")


def _floored(values, floor):
    v = np.asarray(values, dtype=np.float64)
    return np.maximum(v, floor), v < floor


def _figure_curves(ctx, stats, subs, timings, cfg):
    import matplotlib.pyplot as plt

    colours = {"flat": "C0", "gouraud": "C1", "phong": "C2", "exact": "C3"}
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax_rmse, ax_hl, ax_peak, ax_time = axes.ravel()
    x = np.array(subs)
    floor = 1e-5

    def series(mode, key):
        return (np.array([stats[str(k)][mode][key] for k in subs]),
                np.array([stats[str(k)][mode][key + "_stderr"] for k in subs]))

    for mode in MODES:
        for key, ls, mk, label, ax in (
            ("rmse_vs_true_sphere", "-", "o", "vs true sphere", ax_rmse),
            ("rmse_vs_exact_same_mesh", "--", "s", "vs exact, same mesh", ax_rmse),
            ("highlight_rmse_vs_true_sphere", "-", "o", "vs true sphere", ax_hl),
            ("highlight_rmse_vs_exact", "--", "s", "vs exact, same mesh", ax_hl),
        ):
            y, se = series(mode, key)
            yf, low = _floored(y, floor)
            ax.errorbar(x, yf, yerr=se, color=colours[mode], ls=ls, marker=mk, capsize=3, label=f"{mode} {label}")
            if low.any():
                ax.plot(x[low], yf[low], "v", color=colours[mode], ms=10)
                text = "= exact\n(rounding)" if np.all(y[low] < 1e-12) else f"< {floor:g}"
                ax.annotate(text, (x[low][0], floor), textcoords="offset points", xytext=(6, 4),
                            fontsize=7, color=colours[mode])
        y, se = series(mode, "peak_luminance_ratio_vs_true_sphere")
        ax_peak.errorbar(x, y, yerr=se, color=colours[mode], marker="o", capsize=3, label=mode)
    y, _ = series("exact", "rmse_vs_true_sphere")
    ax_rmse.plot(x, y, color=colours["exact"], marker="^", ls=":", ms=4,
                 label="exact normals, same mesh, vs true (facet positions; = Phong)")
    for ax, title, ylabel in (
        (ax_rmse, "RMSE over the covered pixels", "RMSE of RGB radiance  [W m⁻² sr⁻¹]"),
        (ax_hl, "RMSE inside the highlight (reference luminance ≥ 30 % of its peak)", "RMSE  [W m⁻² sr⁻¹]"),
    ):
        ax.set_yscale("log")
        ax.set_ylim(floor / 3, None)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    ax_peak.axhline(1.0, color="k", lw=0.8)
    ax_peak.set_ylim(0, 1.1)
    ax_peak.set_title("Highlight peak: max luminance / true sphere's max luminance", fontsize=10)
    ax_peak.set_ylabel("peak ratio  [1]")
    ax_peak.legend(fontsize=8)
    for mode in MODES + ("exact",):
        mean = [float(np.mean(timings[f"{mode}/{k}"])) for k in subs]
        ax_time.plot(x, mean, color=colours[mode], marker="o", label=mode)
    ax_time.set_yscale("log")
    ax_time.set_title("Wall time per render (from timings.json, not in results.json)", fontsize=10)
    ax_time.set_ylabel("wall time  [s]")
    ax_time.legend(fontsize=8)
    for ax in axes.ravel():
        ax.set_xticks(x)
        ax.set_xlabel("icosphere subdivisions")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Shading error and cost against mesh subdivision")
    fig.tight_layout()
    return ctx.figure(
        fig, "shading_rmse",
        f"RMSE of linear RGB radiance against the true sphere (exact normals on a subdivision-"
        f"{REFERENCE_SUBDIVISIONS} icosphere; solid, the primary measure) and against exact normals on the same "
        f"mesh (dashed, secondary: Phong equals it by construction, so only flat and Gouraud show), over the "
        f"pixels covered in every render, mean ± standard error over {cfg['replicates']} jitter replicates of "
        f"{cfg['size']}² px × {cfg['spp']} spp; the same inside the highlight (luminance of the reference at least "
        "30 % of its peak); the highlight's peak luminance relative to the true sphere's; and the wall time per "
        "render on this machine (flat and Gouraud shade once per face or vertex, Phong once per camera sample; "
        "small images, so fixed costs dominate). Phong's true-sphere error coincides with that of exact normals "
        "on the same mesh (dotted): it is the facet-position error alone. Values at rounding level are drawn at "
        f"the axis floor {floor:g} (▼).")


def _figure_bary(ctx, bary_all, imgs_first, cfg):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from matplotlib.colors import SymLogNorm

    stats = bary_all[0]
    bary = imgs_first
    m = bary["coverage"] == 1.0
    fig, axes = plt.subplots(2, 3, figsize=(11, 7.8), layout="constrained")
    _show(axes[0, 0], bary["exact"], "exact normals")
    _show(axes[0, 1], bary["3d"], f"Phong, 3D barycentrics (on the triangle)\nRMSE {stats['rmse_3d_vs_exact']:.3g}")
    _show(axes[0, 2], bary["2d"], f"Phong, 2D barycentrics (screen space)\nRMSE {stats['rmse_2d_vs_exact']:.3g}")
    d3 = np.where(m, np.maximum(luminance(np.abs(bary["3d"] - bary["exact"])), ERR_FLOOR), np.nan)
    d2 = np.where(m, np.maximum(luminance(np.abs(bary["2d"] - bary["exact"])), ERR_FLOOR), np.nan)
    dd = np.where(m, luminance(bary["2d"]) - luminance(bary["3d"]), np.nan)
    norm = LogNorm(vmin=ERR_FLOOR, vmax=max(float(np.nanmax(d2)), 10 * ERR_FLOOR))
    im = axes[1, 0].imshow(d3, cmap="magma", norm=norm, interpolation="nearest")
    axes[1, 0].set_title("|3D − exact|", fontsize=9)
    axes[1, 1].imshow(d2, cmap="magma", norm=norm, interpolation="nearest")
    axes[1, 1].set_title("|2D − exact|", fontsize=9)
    fig.colorbar(im, ax=axes[1, :2].tolist(), shrink=0.7, location="bottom",
                 label=f"luminance error  [W m⁻² sr⁻¹] (log; < {ERR_FLOOR:g} black)")
    lim = float(np.nanmax(np.abs(dd))) or 1.0
    im2 = axes[1, 2].imshow(dd, cmap="RdBu_r", norm=SymLogNorm(linthresh=1e-3, vmin=-lim, vmax=lim),
                            interpolation="nearest")
    axes[1, 2].set_title("2D − 3D, luminance (signed)", fontsize=9)
    cb2 = fig.colorbar(im2, ax=axes[1, 2], shrink=0.9, location="bottom",
                       label="[W m⁻² sr⁻¹] (symmetric log, linear within ±1e-3)")
    ticks = [t for t in (-1.0, -1e-2, 0.0, 1e-2, 1.0) if abs(t) <= lim]
    cb2.set_ticks(ticks)
    cb2.set_ticklabels([f"{t:g}" for t in ticks])
    for ax in axes.ravel():
        _hide_ticks(ax)
    fig.suptitle(f"Normal interpolation in screen space (2D) vs on the triangle (3D): "
                 f"{stats['faces']}-triangle icosphere, Blinn-Phong n = {BARY_MATERIAL['n']:g}")
    others = "; ".join(
        f"subdivision {b['subdivisions']}: 3D {b['rmse_3d_vs_exact']:.3g}, 2D {b['rmse_2d_vs_exact']:.3g}"
        for b in bary_all[1:])
    return ctx.figure(
        fig, "shading_barycentrics",
        f"A {stats['faces']}-triangle icosphere seen from close up (camera at distance "
        f"{BARY_CAMERA['position'][2]:g}, fov {BARY_CAMERA['fov']:g}°) with a sharp Blinn-Phong highlight "
        f"(n = {BARY_MATERIAL['n']:g}), {cfg['bary_size']}² px × {cfg['bary_spp']} spp, the same camera samples "
        "for all three images. Phong shading with Embree's barycentrics (3D, perspective-correct) against "
        "barycentrics of the pixel position in the projected triangle (2D, perspective-incorrect); errors against "
        "exact normals over fully covered pixels. The radial vertex normals of this mesh make 3D interpolation "
        "reproduce the sphere normal exactly; 2D interpolation bends it inside every triangle and moves the "
        f"highlight. RMSE [W m⁻² sr⁻¹]{' (' + others + ')' if others else ''}.")


BARY_MATERIAL = {"brdf": "blinn-phong", "kd": [0.3, 0.3, 0.35], "ks": 0.6, "n": 400.0}
BARY_CAMERA = {"position": [0.0, 0.0, 2.2], "look_at": [0.0, 0.0, 0.0], "fov": 62.0}
BARY_LIGHT = {"type": "point", "position": [1.2, 1.6, 3.0], "intensity": 12.0}


def _barycentric_part(cfg, subdivisions, seed, timings) -> tuple[dict, dict]:
    sc = sphere_scene(subdivisions, cfg["bary_size"], material=BARY_MATERIAL, lights=[BARY_LIGHT],
                      camera=BARY_CAMERA)
    t0 = time.perf_counter()
    imgs = render_barycentric_variants(sc, cfg["bary_spp"], derive_seed(seed, 2))
    timings[f"barycentric_variants/{subdivisions}"] = time.perf_counter() - t0
    m = imgs["coverage"] == 1.0
    ex = imgs["exact"]
    y = luminance(ex)
    hl = m & (y >= 0.3 * y[m].max())
    stats = {
        "subdivisions": subdivisions, "faces": len(sc.objects[0].faces),
        "pixels": int(m.sum()), "camera_samples": int(cfg["bary_size"] ** 2 * cfg["bary_spp"]),
        "rmse_3d_vs_exact": rmse(imgs["3d"], ex, m), "rmse_2d_vs_exact": rmse(imgs["2d"], ex, m),
        "rmse_2d_vs_3d": rmse(imgs["2d"], imgs["3d"], m),
        "highlight_pixels": int(hl.sum()),
        "highlight_rmse_3d_vs_exact": rmse(imgs["3d"], ex, hl),
        "highlight_rmse_2d_vs_exact": rmse(imgs["2d"], ex, hl),
        "max_abs_luminance_2d_minus_3d": float(np.abs(luminance(imgs["2d"]) - luminance(imgs["3d"]))[m].max()),
        "mean_exact_radiance": float(ex[m].mean()),
    }
    return stats, imgs


def run(ctx) -> dict:
    cfg = dict(PRESETS["quick" if ctx.quick else "full"])
    t_start = time.perf_counter()
    timings: dict = {}
    subs = list(cfg["subdivisions"])
    reps = _sweep(cfg, ctx.seed, timings)
    stats = _stats(reps, subs)
    bary_parts = [_barycentric_part(cfg, k, ctx.seed, timings) for k in cfg["bary_subdivisions"]]
    bary_all = [b for b, _ in bary_parts]
    bary = bary_all[0]

    mean_exact = float(np.mean([rep["per"][subs[0]]["images"]["exact"][rep["mask"]].mean() for rep in reps]))
    mean_truth = float(np.mean([rep["truth"][rep["mask"]].mean() for rep in reps]))
    pixels = [int(rep["mask"].sum()) for rep in reps]
    _figure_maps(ctx, reps, subs, stats, cfg)
    _figure_curves(ctx, stats, subs, {k: v for k, v in timings.items() if isinstance(v, list)}, cfg)
    _figure_bary(ctx, bary_all, bary_parts[0][1], cfg)

    def val(k, m, key="rmse_vs_true_sphere"):
        return stats[str(k)][m][key]

    def fmt(k, m, key="rmse_vs_true_sphere"):
        return f"{val(k, m, key):.3g} ± {val(k, m, key + '_stderr'):.1g}"

    k_lo, k_hi = str(subs[0]), str(subs[-1])
    # Primary measure: RMSE against the true sphere (same-mesh exact is secondary; Phong equals it there).
    ranking = {str(k): sorted(MODES, key=lambda m: val(k, m)) for k in subs}
    order_lo, order_hi = ranking[k_lo], ranking[k_hi]
    flat_worst = [k for k, r in ranking.items() if r[-1] == "flat"]
    gouraud_worst = [k for k, r in ranking.items() if r[-1] == "gouraud"]
    phong_best = [k for k, r in ranking.items() if r[0] == "phong"]
    verdict = (f"Against the true sphere Phong is the closest at subdivision(s) {', '.join(phong_best) or 'none'} "
               f"and flat the worst at {', '.join(flat_worst) or 'none'}")
    if gouraud_worst:
        verdict += ", but Gouraud is worse than flat at " + ", ".join(
            f"{k} ({fmt(k, 'gouraud')} against {fmt(k, 'flat')})" for k in gouraud_worst)
    verdict += f" (ranking at {k_lo}: {' < '.join(order_lo)}; at {k_hi}: {' < '.join(order_hi)})."
    peaks = {m: ", ".join(f"{val(k, m, 'peak_luminance_ratio_vs_true_sphere'):.2f}" for k in subs)
             for m in MODES}
    lost = [str(k) for k in subs if val(k, "gouraud", "peak_luminance_ratio_vs_true_sphere") < 0.25]
    highlight = (f"The highlight's peak luminance relative to the true sphere's at subdivisions "
                 f"{', '.join(map(str, subs))} is {peaks['gouraud']} with Gouraud"
                 + (f" (the highlight is lost at {', '.join(lost)}, smeared elsewhere)" if lost else " (smeared)")
                 + f", {peaks['flat']} with flat and {peaks['phong']} with Phong; inside the highlight the RMSE at "
                 f"subdivision {k_hi} is flat {val(k_hi, 'flat', 'highlight_rmse_vs_true_sphere'):.3g}, Gouraud "
                 f"{val(k_hi, 'gouraud', 'highlight_rmse_vs_true_sphere'):.3g}, Phong "
                 f"{val(k_hi, 'phong', 'highlight_rmse_vs_true_sphere'):.3g}.")
    phong_t = np.array([val(k, "phong") for k in subs])
    facet_gap = float(np.max(np.abs(phong_t - np.array([val(k, "exact") for k in subs]))))
    if len(subs) > 1:
        factor = float((phong_t[0] / phong_t[-1]) ** (1.0 / (subs[-1] - subs[0])))
        phong_conv = (f"Phong's error is that of the facet positions alone (it matches exact normals on the same mesh "
                      f"to {facet_gap:.1g}) and falls by a factor {factor:.2g} per subdivision, which halves the "
                      f"edge length: order {np.log2(factor):.2g} in the edge length.")
    else:
        factor = None
        phong_conv = (f"Phong's error is that of the facet positions alone (it matches exact normals on the same mesh "
                      f"to {facet_gap:.1g}).")
    same_mesh_phong = max(val(k, "phong", "rmse_vs_exact_same_mesh") for k in subs)
    secondary = (f"Against exact normals on the same mesh (secondary) Phong's RMSE is at most {same_mesh_phong:.1g}, "
                 "equal by construction since the barycentric interpolation of the radial vertex normals of a unit "
                 f"sphere is the hit point itself; flat {val(k_lo, 'flat', 'rmse_vs_exact_same_mesh'):.3g} and "
                 f"Gouraud {val(k_lo, 'gouraud', 'rmse_vs_exact_same_mesh'):.3g} at subdivision {k_lo}, "
                 f"{val(k_hi, 'flat', 'rmse_vs_exact_same_mesh'):.3g} and "
                 f"{val(k_hi, 'gouraud', 'rmse_vs_exact_same_mesh'):.3g} at {k_hi}.")
    timings["total"] = time.perf_counter() - t_start
    write_json(Path(ctx.out) / "timings.json", {"seconds": timings, "note": "wall times, kept out of results.json"})

    headline = {f"RMSE vs true sphere, {m} subdiv {k}": fmt(k, m) for k in (k_lo, k_hi) for m in MODES}
    headline.update({
        **{f"RMSE vs same-mesh exact (flat / Gouraud / Phong), subdiv {k}":
           f"{val(k, 'flat', 'rmse_vs_exact_same_mesh'):.3g} / {val(k, 'gouraud', 'rmse_vs_exact_same_mesh'):.3g}"
           f" / {val(k, 'phong', 'rmse_vs_exact_same_mesh'):.1g} (Phong = exact by construction)"
           for k in dict.fromkeys((k_lo, k_hi))},
        f"Gouraud peak / true-sphere peak, subdiv {k_lo}":
            round(val(k_lo, "gouraud", "peak_luminance_ratio_vs_true_sphere"), 3),
        f"Gouraud peak / true-sphere peak, subdiv {k_hi}":
            round(val(k_hi, "gouraud", "peak_luminance_ratio_vs_true_sphere"), 3),
        **{f"Phong RMSE 3D / 2D barycentrics, subdiv {b['subdivisions']}":
           f"{b['rmse_3d_vs_exact']:.3g} / {b['rmse_2d_vs_exact']:.3g}" for b in bary_all},
        "ranking vs true sphere (best first), coarsest": " < ".join(order_lo),
        "ranking vs true sphere (best first), finest": " < ".join(order_hi),
        "flat worst at subdivisions": ", ".join(flat_worst) or "none",
        "Gouraud worst at subdivisions": ", ".join(gouraud_worst) or "none",
    })
    if factor is not None:
        headline["Phong (facet-position) error reduction per subdivision"] = round(factor, 2)
    summary = (
        f"An icosphere (Blinn-Phong kd {MATERIAL['kd']}, ks {MATERIAL['ks']}, n {MATERIAL['n']:g}) under one point "
        f"light, rendered with flat, Gouraud, Phong and exact-normal shading at subdivisions "
        f"{', '.join(map(str, subs))} ({cfg['size']}² px, {cfg['spp']} spp, {cfg['replicates']} jitter replicates "
        f"from seed {ctx.seed}; delta light only, so every camera sample is shaded exactly) and compared with the "
        f"true sphere (exact normals on a subdivision-{REFERENCE_SUBDIVISIONS} icosphere): RMSE of RGB radiance "
        f"over the {min(pixels)}-{max(pixels)} pixels covered in every render (mean true-sphere radiance "
        f"{mean_truth:.3g}). " + verdict + " " + highlight + " " + phong_conv + " " + secondary
        + " With screen-space (2D) instead of Embree's (3D) barycentrics, Phong's RMSE against exact normals on the "
        f"{bary['faces']}-triangle mesh seen from close up is {bary['rmse_2d_vs_exact']:.3g} instead of "
        f"{bary['rmse_3d_vs_exact']:.2g}. Wall times are in timings.json."
    )
    return {
        "summary": summary,
        "headline": headline,
        "config": {**cfg, "material": MATERIAL, "light": LIGHT, "reference_subdivisions": REFERENCE_SUBDIVISIONS,
                   "barycentric_material": BARY_MATERIAL, "barycentric_camera": BARY_CAMERA,
                   "barycentric_light": BARY_LIGHT},
        "units": "RMSE of linear RGB radiance, W m^-2 sr^-1 (point-light intensity in W/sr)",
        "primary_measure": "rmse_vs_true_sphere",
        "ranking_by_subdivision": ranking,
        "rmse_pixels": pixels,
        "mean_exact_radiance": mean_exact,
        "mean_true_sphere_radiance": mean_truth,
        "samples_per_render": int(cfg["size"] ** 2 * cfg["spp"]),
        "by_subdivision": stats,
        "barycentrics": bary_all,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    by = res["by_subdivision"]
    subs = sorted(by, key=int)
    lo, hi = subs[0], subs[-1]
    ranking = res["ranking_by_subdivision"]
    shown = {"flat": "flat", "gouraud": "Gouraud", "phong": "Phong"}
    firsts = sorted({shown[r[0]] for r in ranking.values()})
    lasts = {m: [k for k in subs if ranking[k][-1] == m] for m in MODES}
    rmse = {m: by[lo][m]["rmse_vs_true_sphere"] for m in MODES}
    factor = (by[lo]["phong"]["rmse_vs_true_sphere"] / by[hi]["phong"]["rmse_vs_true_sphere"]) ** (
        1.0 / (int(hi) - int(lo))) if hi != lo else None
    worst = "; ".join(f"{shown[m]} worst at subdivision {', '.join(k)}" for m, k in lasts.items() if k)
    bary = res["barycentrics"][0]
    return (f"against the true sphere, {' and '.join(firsts)} closest at every subdivision (Phong RMSE "
            f"{rmse['phong']:.3f} at {by[lo]['faces']} triangles, {by[hi]['phong']['rmse_vs_true_sphere']:.1g} at "
            f"{by[hi]['faces']}" + (f", shrinking {factor:.1f}× per subdivision" if factor else "") + f"); {worst} "
            f"(flat {rmse['flat']:.2f}, Gouraud {rmse['gouraud']:.2f} at {by[lo]['faces']} triangles); Gouraud keeps "
            f"{by[lo]['gouraud']['peak_luminance_ratio_vs_true_sphere']:.0%} of the highlight peak on the coarsest "
            f"mesh; screen-space (2D) barycentrics cost Phong {bary['rmse_2d_vs_exact']:.2f} RMSE at "
            f"{bary['faces']} triangles where on-triangle (3D) ones are exact to {bary['rmse_3d_vs_exact']:.0e}")
