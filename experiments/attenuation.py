"""Point-light attenuation: the inverse square law against 1 / (a + b d + c d²).

A long Lambert floor (kd = 0.5) is lit by one isotropic point light of
intensity I at height h. The radiance it reflects is, for any attenuation
f_att,

    L(d) = kd/π · I f_att(d) cos θ,    cos θ = h / d,

with d the distance from the light; for the physical law f_att = 1/d² this
is the closed form I cos θ / d² · kd/π. The experiment plots f_att(d) for
several (a, b, c), renders the floor under each model with one exposure,
and compares the radiance along the floor's centre line, from the library's
shading (:func:`radiometry.estimators.shade`, exact for a delta light) and
from the rendered pixels, with the closed form.

The heuristic's coefficients carry units (a is dimensionless, b per world
unit, c per world unit squared): unlike 1/d², a heuristic model changes its
shape, not only its scale, when the scene is rescaled.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from radiometry.estimators import make_surface, shade
from radiometry.io import tonemap, write_json
from radiometry.lights import Heuristic, InverseSquare
from radiometry.render import plans_for, render
from radiometry.scene import parse_scene
from experiments.runner import derive_seed

NAME = "attenuation"
DESCRIPTION = "inverse-square vs heuristic 1/(a + b d + c d²) point-light attenuation on a long Lambert floor"
# Text that prints shade()'s rounding-level error against the closed form (~1e-16: it can move by its own
# size under another C library; the floats stay within the absolute tolerance, experiments.reproducibility).
ROUNDING_ERROR_PATHS = ("/summary", "/headline/max |shade/closed form − 1|")

#: (label, attenuation as the scene file writes it)
MODELS = (
    ("inverse-square", "inverse-square"),
    ("(0, 0, 1)", {"a": 0.0, "b": 0.0, "c": 1.0}),
    ("(1, 0, 0): none", {"a": 1.0, "b": 0.0, "c": 0.0}),
    ("(1, 0.1, 0.01)", {"a": 1.0, "b": 0.1, "c": 0.01}),
    ("(0.5, 0.5, 0)", {"a": 0.5, "b": 0.5, "c": 0.0}),
    ("(0, 1, 0): 1/d", {"a": 0.0, "b": 1.0, "c": 0.0}),
    ("(1, 0, 1)", {"a": 1.0, "b": 0.0, "c": 1.0}),
    ("(0, 0, 0.5)", {"a": 0.0, "b": 0.0, "c": 0.5}),
)

KD = 0.5
HEIGHT = 1.0                  # light height above the floor, world units
INTENSITY = 2.0 * np.pi       # W/sr: L = 1 W m^-2 sr^-1 right below the light for 1/d²
FLOOR_Y = (-2.0, 22.0)        # floor extent along the line, world units
HALF_WIDTH = 10.0             # floor half width across the line, world units
EXPOSURE = 1.0

PRESETS = {
    "quick": {"width": 129, "height": 161, "spp": 4, "replicates": 8, "line_points": 200},
    "full": {"width": 257, "height": 321, "spp": 8, "replicates": 8, "line_points": 400},
}


def attenuation_object(spec):
    return InverseSquare() if spec == "inverse-square" else Heuristic(**spec)


def floor_scene(spec, width: int, height: int):
    """A Lambert floor (z = 0, along +y) and one point light at (0, 0, HEIGHT)."""
    y0, y1 = FLOOR_Y
    doc = {
        "camera": {"position": [0.0, -3.0, 2.2], "look_at": [0.0, 6.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 50.0,
                   "width": width, "height": height},
        "materials": {"floor": {"brdf": "lambert", "kd": KD}},
        "objects": [{"name": "floor", "mesh": "plane", "size": 2.0, "scale": [HALF_WIDTH, (y1 - y0) / 2.0, 1.0],
                     "translate": [0.0, (y0 + y1) / 2.0, 0.0], "material": "floor"}],
        "lights": [{"type": "point", "position": [0.0, 0.0, HEIGHT], "intensity": float(INTENSITY),
                    "attenuation": spec}],
        # A lone plane cannot shadow itself: no shadow rays needed.
        "render": {"shadows": False},
    }
    return parse_scene(doc, base_dir=Path("."), source="<attenuation floor>")


def closed_form(f_att, d: np.ndarray) -> np.ndarray:
    """kd/π · I f_att(d) cos θ on the floor at distance d from the light (cos θ = h/d)."""
    return KD / np.pi * INTENSITY * f_att(d) * (HEIGHT / d)


def line_points(n: int) -> np.ndarray:
    """Points (0, y, 0) on the floor's centre line, y from 0 (below the light) to 21, (n, 3)."""
    y = np.linspace(0.0, FLOOR_Y[1] - 1.0, n)
    return np.stack([np.zeros(n), y, np.zeros(n)], axis=1)


def shade_line(scene, pts: np.ndarray) -> np.ndarray:
    """Library radiance (grey) at floor points toward the camera, (n,)."""
    n = len(pts)
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    wo = scene.camera.position - pts
    wo = wo / np.linalg.norm(wo, axis=1, keepdims=True)
    surf = make_surface(pts, up, up, np.zeros((n, 3)), wo, np.zeros(n, dtype=np.int64))
    return shade(scene, surf, None, plans=plans_for(scene, "auto"))[:, 0]


def _floor_hits(cam, xy: np.ndarray):
    """Where rays through pixel positions ``xy`` (n, 2) meet z = 0: (points (n, 3), ok (n,))."""
    o, dirs = cam.generate_rays(xy)
    down = dirs[:, 2] < 0
    t = np.where(down, -o[:, 2] / np.where(down, dirs[:, 2], -1.0), 0.0)
    p = o + t[:, None] * dirs
    ok = down & (p[:, 1] < FLOOR_Y[1]) & (p[:, 1] >= FLOOR_Y[0]) & (np.abs(p[:, 0]) <= HALF_WIDTH)
    return p, ok


def centre_column(scene):
    """Rows of the centre pixel column that see the floor, and the floor distance of their pixel centres.

    Returns (rows (k,) int, d (k,) float): d from the light to where the ray
    through the pixel centre meets z = 0. Only rows whose centre lies on the
    floor at y in [0, 21] (a margin from the far edge) are kept.
    """
    cam = scene.camera
    rows = np.arange(cam.height)
    xy = np.stack([np.full(cam.height, cam.width / 2.0), rows + 0.5], axis=1)
    p, ok = _floor_hits(cam, xy)
    ok &= (p[:, 1] < FLOOR_Y[1] - 1.0) & (p[:, 1] >= 0.0)
    d = np.sqrt(p[ok, 1] ** 2 + HEIGHT**2)
    return rows[ok], d


def box_filtered_closed_form(scene, rows: np.ndarray, col: int, f_att, n: int = 32) -> np.ndarray:
    """The closed form averaged over each pixel's square (the render's box filter), (k,).

    Midpoint rule on an n × n grid of positions inside pixel (col, row);
    positions whose ray misses the floor count 0, as in the render.
    """
    cam = scene.camera
    g = (np.arange(n) + 0.5) / n
    gx, gy = np.meshgrid(g, g)
    sub = np.stack([gx.ravel(), gy.ravel()], axis=1)
    out = np.empty(len(rows))
    for i, r in enumerate(rows):
        p, ok = _floor_hits(cam, sub + [col, r])
        d = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2 + HEIGHT**2)
        out[i] = np.where(ok, closed_form(f_att, np.where(ok, d, 1.0)), 0.0).mean()
    return out


def _figure_curves(ctx, models):
    import matplotlib.pyplot as plt

    d = np.geomspace(0.05, 100.0, 400)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for k, (label, spec) in enumerate(MODELS):
        f = attenuation_object(spec)
        ls = "--" if label == "(0, 0, 1)" else "-"
        ax.loglog(d, f(d), ls=ls, color=f"C{k}", lw=2.2 if k == 0 else 1.5, label=label)
        ax2.semilogx(d, f(d) * d * d, ls=ls, color=f"C{k}", lw=2.2 if k == 0 else 1.5, label=label)
    for a in (ax, ax2):
        a.axvspan(HEIGHT, float(np.hypot(FLOOR_Y[1] - 1.0, HEIGHT)), color="0.9", zorder=0,
                  label="distances on the floor line")
        a.set_xlabel("distance from the light d  [world units, m]")
        a.grid(alpha=0.3, which="both")
    ax.set_ylabel("f_att(d)  [m⁻² for 1/d²]")
    ax.set_title("Attenuation factor")
    ax.set_ylim(1e-4, 1e3)
    ax2.set_yscale("log")
    ax2.set_ylabel("f_att(d) · d²  [1]  (1 = physical)")
    ax2.set_title("Relative to the inverse square law")
    fig.suptitle("Point-light attenuation: inverse square vs 1 / (a + b d + c d²)")
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, title="1/d² or (a, b, c)",
               title_fontsize=8)
    return ctx.figure(
        fig, "attenuation_curves",
        "Left: f_att(d) on log-log axes for the inverse square law and heuristic coefficients (a, b, c) "
        "(the (0, 0, 1) curve, dashed, lies on the physical one). Right: f_att · d², which is 1 for the physical "
        "law: the constant term a flattens the falloff near the light, the linear term b makes it 1/d at "
        "intermediate range, c takes over far away. Shaded: the distances spanned by the floor line of the other "
        "figures. Closed forms, no sampling.")


def _figure_renders(ctx, renders, cfg):
    import matplotlib.pyplot as plt

    n = len(MODELS)
    cols = 4
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.9 * rows), layout="constrained")
    for ax, (label, _), img in zip(axes.ravel(), MODELS, renders):
        ax.imshow(tonemap(img, EXPOSURE), interpolation="nearest")
        ax.axvline(cfg["width"] / 2.0 - 0.5, color="C3", lw=0.6, ls=":")
        ax.set_title(label if label == "inverse-square" else f"(a, b, c) = {label}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(f"Lambert floor (kd = {KD}) under one point light at height {HEIGHT:g} m, "
                 f"I = {INTENSITY:.3g} W/sr, same exposure")
    return ctx.figure(
        fig, "attenuation_renders",
        f"The floor rendered under each attenuation model with the same exposure ({EXPOSURE}, sRGB, clipped at "
        f"1 W m⁻² sr⁻¹): {cfg['width']}×{cfg['height']} px, {cfg['spp']} spp (pixel jitter only: the point light "
        "is summed exactly), first replicate seed. With I = 2π W/sr and kd = 0.5, the physical floor has radiance "
        "1 right below the light and falls as cos³θ; without attenuation ((1, 0, 0)) only the cos θ of the "
        "incidence angle remains and the far floor stays bright. Dotted: the centre column sampled in the "
        "radiance-vs-distance figure.")


def _figure_line(ctx, line, cfg):
    import matplotlib.pyplot as plt

    fig, (ax, ax2, ax3) = plt.subplots(3, 1, figsize=(9, 11.5), sharex=True,
                                       gridspec_kw={"height_ratios": [2.2, 1, 1]})
    d = np.asarray(line["distance"])
    phys = np.asarray(line["closed_form_inverse_square"])
    ax.loglog(d, phys, color="k", lw=4, alpha=0.3, label="closed form I cos θ / d² · kd/π")
    floor_rel = 1e-17
    for k, (label, _) in enumerate(MODELS):
        m = line["models"][label]
        ax.loglog(d, m["closed_form"], color=f"C{k}", lw=1.2, ls="--" if label == "(0, 0, 1)" else "-",
                  label=f"{label}: kd/π I f_att cos θ")
        ax.loglog(d[::8], np.asarray(m["shade"])[::8], "o", ms=3.5, mfc="none", color=f"C{k}")
        rd = np.asarray(m["render_distance"])
        ax.errorbar(rd[::3], np.asarray(m["render_mean"])[::3], yerr=np.asarray(m["render_stderr"])[::3], fmt=".",
                    ms=3, color=f"C{k}", alpha=0.7)
        rel_shade = np.abs(np.asarray(m["shade"]) / np.asarray(m["closed_form"]) - 1.0)
        ax2.semilogy(d, np.maximum(rel_shade, floor_rel), color=f"C{k}", lw=1)
        rel_render = np.abs(np.asarray(m["render_mean"]) / np.asarray(m["render_closed_form"]) - 1.0)
        ax2.semilogy(rd, np.maximum(rel_render, floor_rel), ".", ms=3, color=f"C{k}")
        ax3.plot(rd, m["render_z_vs_box_filtered"], ".", ms=3, color=f"C{k}")
    ax.plot([], [], "o", mfc="none", color="0.3", label="library shade() at points (exact)")
    ax.plot([], [], ".", color="0.3", label=f"rendered centre-column pixels (mean ± s.e., {cfg['replicates']} seeds)")
    ax.set_ylabel("reflected radiance L  [W m⁻² sr⁻¹]")
    ax.set_title("Radiance along the floor's centre line")
    ax.legend(fontsize=7, ncol=2)
    ax2.set_ylabel("|measured / closed form − 1|  [1]")
    ax2.set_title("Relative deviation from the closed form at the point: lines = shade() (rounding only), "
                  "dots = pixels (noise + footprint)", fontsize=9)
    ax2.set_ylim(floor_rel / 2, 1)
    ax3.axhspan(-2, 2, color="0.9", zorder=0)
    ax3.set_ylabel("z = (pixel − box-filtered\nclosed form) / s.e.  [1]")
    ax3.set_title(f"Pixels against the closed form averaged over the pixel (box filter): Student t with "
                  f"{cfg['replicates'] - 1} dof expected", fontsize=9)
    ax3.set_xlabel("distance from the light d  [m]   (cos θ = h/d, h = 1 m)")
    for a in (ax, ax2, ax3):
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return ctx.figure(
        fig, "attenuation_line",
        "Radiance reflected by the floor along its centre line against distance from the light, for every "
        "attenuation model: lines are the closed form kd/π · I f_att(d) cos θ (grey band: the physical "
        "I cos θ / d² · kd/π), open circles the library's shading at the same points (a delta light: one exact "
        "evaluation each), dots the rendered centre-column pixels at the distance of their centre (mean ± standard "
        f"error over {cfg['replicates']} seeds × {cfg['spp']} spp). Middle: relative deviation from the closed "
        "form at the point: ~1e-16 for shade() (rounding; 0 drawn at 1e-17); ~1e-3 for pixels, jitter noise plus "
        "the average of a curved profile over the pixel footprint. Bottom: the pixels against the closed form "
        "averaged over each pixel's square (32×32 midpoint rule), in standard errors: noise only (the models share "
        "the camera samples, so their z values coincide).")


def run(ctx) -> dict:
    cfg = dict(PRESETS["quick" if ctx.quick else "full"])
    t_start = time.perf_counter()
    timings: dict = {}
    pts = line_points(cfg["line_points"])
    d_line = np.sqrt(pts[:, 1] ** 2 + HEIGHT**2)
    seeds = [derive_seed(ctx.seed, 1, r) for r in range(cfg["replicates"])]
    samples_per_render = cfg["width"] * cfg["height"] * cfg["spp"]
    models = {}
    first_renders = []
    for label, spec in MODELS:
        f = attenuation_object(spec)
        sc = floor_scene(spec, cfg["width"], cfg["height"])
        t0 = time.perf_counter()
        images = [render(sc, spp=cfg["spp"], seed=s, progress=False).image for s in seeds]
        timings[f"render/{label}"] = (time.perf_counter() - t0) / len(seeds)
        first_renders.append(images[0])
        rows, d_pix = centre_column(sc)
        col = cfg["width"] // 2
        pix = np.array([img[rows, col, 0] for img in images])          # (R, k)
        lam = shade_line(sc, pts)
        cf = closed_form(f, d_line)
        cf_pix = closed_form(f, d_pix)
        rel_render = np.abs(pix.mean(axis=0) / cf_pix - 1.0)
        near = d_pix <= 5.0
        cf_box = box_filtered_closed_form(sc, rows, col, f)
        se_pix = pix.std(axis=0, ddof=1) / np.sqrt(len(seeds))
        z = (pix.mean(axis=0) - cf_box) / np.where(se_pix > 0, se_pix, np.inf)
        models[label] = {
            "attenuation": spec,
            "f_att": {f"d={x:g}": float(f(x)) for x in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0)},
            "f_att_times_d2": {f"d={x:g}": float(f(x) * x * x) for x in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0)},
            "closed_form": cf,
            "shade": lam,
            "shade_max_rel_error": float(np.max(np.abs(lam / cf - 1.0))),
            "render_distance": d_pix,
            "render_closed_form": cf_pix,
            "render_mean": pix.mean(axis=0),
            "render_stderr": se_pix,
            "render_box_filtered_closed_form": cf_box,
            "render_z_vs_box_filtered": z,
            "render_max_abs_z_vs_box_filtered": float(np.max(np.abs(z))),
            "render_chi2_per_dof_vs_box_filtered": float(np.mean(z * z)),
            "render_pixels_compared": int(len(rows)),
            "render_samples_per_pixel": cfg["spp"] * len(seeds),
            "render_max_rel_deviation_d_le_5": float(rel_render[near].max()) if near.any() else 0.0,
            "render_max_rel_deviation": float(rel_render.max()),
            "ratio_to_inverse_square_at_d=10": float(f(10.0) * 100.0),
            "mean_image_radiance": float(np.mean([img.mean() for img in images])),
            "mean_image_radiance_stderr": float(np.std([img.mean() for img in images], ddof=1) / np.sqrt(len(seeds))),
        }
    ref = models["inverse-square"]
    same = models["(0, 0, 1)"]
    identical_line = float(np.max(np.abs(np.asarray(same["shade"]) - np.asarray(ref["shade"]))))
    identical_image = float(np.max(np.abs(first_renders[1] - first_renders[0])))
    line = {"distance": d_line, "points_y": pts[:, 1],
            "closed_form_inverse_square": closed_form(InverseSquare(), d_line), "models": models}
    _figure_curves(ctx, models)
    _figure_renders(ctx, first_renders, cfg)
    _figure_line(ctx, line, cfg)
    timings["total"] = time.perf_counter() - t_start
    write_json(Path(ctx.out) / "timings.json", {"seconds": timings, "note": "wall times, kept out of results.json"})

    worst_shade = max(m["shade_max_rel_error"] for m in models.values())
    worst_pix = max(m["render_max_rel_deviation_d_le_5"] for m in models.values())
    chi2 = float(np.mean([m["render_chi2_per_dof_vs_box_filtered"] for m in models.values()]))
    r = cfg["replicates"]
    # E[t²] of Student t with r - 1 dof; infinite (undefined) for r <= 3.
    chi2_expected = (r - 1) / (r - 3) if r > 3 else None
    headline = {
        "max |shade/closed form − 1| (all models)": f"{worst_shade:.2g}",
        "max |pixel/closed form − 1|, d ≤ 5 m": f"{worst_pix:.2g}",
        "max |(0,0,1) − inverse-square| (line, image)": f"{identical_line:.2g}, {identical_image:.2g}",
        "pixels vs box-filtered closed form: mean z² (t expectation)":
            f"{chi2:.2f} ({chi2_expected:.2f})" if chi2_expected else f"{chi2:.2f}",
        **{f"f_att·d² at d=10, {label}": round(models[label]["ratio_to_inverse_square_at_d=10"], 3)
           for label, _ in MODELS[2:7]},
    }
    summary = (
        f"A Lambert floor (kd {KD}) under a point light of I = 2π W/sr at height {HEIGHT:g} m, rendered under "
        f"{len(MODELS)} attenuation models ({cfg['width']}×{cfg['height']} px, {cfg['spp']} spp, "
        f"{cfg['replicates']} seeds from seed {ctx.seed}; the delta light is summed exactly, pixel jitter is the only "
        f"randomness). Along the centre line the library's radiance matches kd/π · I f_att(d) cos θ to "
        f"{worst_shade:.1g} (relative) for every model, Heuristic(0, 0, 1) equals the inverse square law to "
        f"{max(identical_line, identical_image):.1g}, and rendered centre-column pixels lie within "
        f"{worst_pix:.1g} of the closed form at their centre up to 5 m; against the closed form averaged over each "
        f"pixel (the box filter) the mean z² is {chi2:.2f}, noise alone"
        + (f" (Student t expectation {chi2_expected:.2f}). " if chi2_expected else ". ") +
        "At 10 m the heuristics deliver from "
        f"{min(m['ratio_to_inverse_square_at_d=10'] for m in models.values()):.3g}× to "
        f"{max(m['ratio_to_inverse_square_at_d=10'] for m in models.values()):.3g}× the physical irradiance. "
        "Timings in timings.json."
    )
    return {
        "summary": summary,
        "headline": headline,
        "config": {**cfg, "kd": KD, "light_height": HEIGHT, "intensity": INTENSITY, "floor_y": FLOOR_Y,
                   "exposure": EXPOSURE, "samples_per_render": samples_per_render},
        "units": "radiance W m^-2 sr^-1, distance m (world units), intensity W/sr",
        "heuristic_001_vs_inverse_square_max_abs": {"line": identical_line, "image": identical_image},
        "pixels_vs_box_filtered": {"mean_z2": chi2, "expected_mean_z2_student_t": chi2_expected,
                                   "replicates": r},
        "line": line,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    shade = max(m["shade_max_rel_error"] for m in res["line"]["models"].values())
    same = res["heuristic_001_vs_inverse_square_max_abs"]
    gap = max(same["line"], same["image"])
    identical = "exactly" if gap == 0 else f"to {gap:.1g}"
    return (f"the library matches kd/π I f_att(d) cos θ to {shade:.1g} (relative) along the floor; (a, b, c) = "
            f"(0, 0, 1) equals the inverse square law {identical}")
