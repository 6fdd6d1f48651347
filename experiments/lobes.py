"""BRDF Explorer-style views of every reflectance model of the lab.

For one representative parameter set per model (anisotropic GGX, Ward and
Ashikhmin-Shirley among them):

1. polar plots of f_r cos θi in the plane of incidence (φ = 0, the tangent
   axis) for θo = 0, 30, 60 and 80°;
2. 3D lobe surfaces r(ωi) = f_r(wo, ωi) cos θi for θo = 45°;
3. lit spheres: an orthographic view of a unit sphere under one directional
   light, shaded analytically per pixel with the model's ``eval`` in a
   per-pixel frame (normal, and a tangent along the lines of latitude about
   the vertical axis — brushed-metal style — so anisotropic highlights
   stretch along them);
4. the directional albedo ρ(θo) = ∫ f_r cos θi dωi by
   :func:`radiometry.checks.albedo` with ±3σ bands (φo = 0 and 90° for the
   anisotropic models).

The delta mirror has no density: the polar plot marks its lobe with an
arrow of length ks (the reflected fraction), and the lit sphere sees the
light as a small disc (3° radius) so that its reflection is visible.
"""

from __future__ import annotations

import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from radiometry import checks  # noqa: E402
from radiometry.brdfs import make_brdf  # noqa: E402
from radiometry.frames import Frame, dot, reflect, spherical_direction  # noqa: E402
from radiometry.io import tonemap, write_json  # noqa: E402

NAME = "lobes"
DESCRIPTION = "BRDF Explorer views of every model: polar and 3D lobes, lit spheres, albedo vs θo"

# One representative parameter set per model (scalar colours, kd + ks <= 1).
REPRESENTATIVE = (
    ("lambert", {"kd": 0.8}),
    ("mirror", {"ks": 0.9}),
    ("ggx", {"alpha_x": 0.2, "alpha_y": 0.2}),
    ("ggx", {"alpha_x": 0.05, "alpha_y": 0.4}),
    ("beckmann", {"alpha_x": 0.2, "alpha_y": 0.2, "F0": 0.5}),
    ("ward", {"kd": 0.2, "ks": 0.6, "alpha_x": 0.06, "alpha_y": 0.3, "variant": "gm"}),
    ("phong", {"kd": 0.3, "ks": 0.5, "n": 20.0}),
    ("phong-normalized", {"kd": 0.3, "ks": 0.5, "n": 20.0}),
    ("blinn-phong", {"kd": 0.3, "ks": 0.5, "n": 80.0}),
    ("ashikhmin-shirley", {"nu": 1000.0, "nv": 20.0, "Rs": 0.1, "Rd": 0.5}),
)

PRESETS = {
    "quick": {"albedo_samples": 1 << 14, "albedo_thetas": 16, "sphere_px": 160, "lobe_grid": (46, 96),
              "polar_points": 1441, "models": None},
    "full": {"albedo_samples": 1 << 18, "albedo_thetas": 32, "sphere_px": 320, "lobe_grid": (91, 181),
             "polar_points": 2881, "models": None},
    # Tests only: three models (diffuse, delta, anisotropic glossy), coarse grids.
    "tiny": {"albedo_samples": 256, "albedo_thetas": 4, "sphere_px": 24, "lobe_grid": (10, 20),
             "polar_points": 91, "models": (0, 1, 3)},
}
POLAR_THETAS = (0.0, 30.0, 60.0, 80.0)
LOBE_THETA = 45.0
# Light of the lit spheres: up-left of the viewer, 50° from the view direction.
LIGHT = np.array([-0.55, 0.45, 0.70])
SUN_RADIUS_DEG = 3.0


def config(ctx) -> dict:
    """The preset of ``ctx`` (``PRESETS["quick"]`` or ``["full"]``)."""
    return PRESETS["quick" if ctx.quick else "full"]


def label(name: str, params: dict) -> str:
    """Short legend label: the model and the parameters that were set."""
    short = {"alpha_x": "αx", "alpha_y": "αy", "variant": "", "normalization": "", "masking": ""}
    parts = []
    for k, v in params.items():
        key = short.get(k, k)
        if isinstance(v, str):
            parts.append(v)
        else:
            parts.append(f"{key}={v:g}" if not isinstance(v, (list, tuple)) else f"{key}={tuple(v)}")
    return f"{name} ({', '.join(parts)})" if parts else name


def representative(which=None):
    """``(label, brdf)`` for every representative set (or those at the indices ``which``)."""
    sets = REPRESENTATIVE if which is None else [REPRESENTATIVE[i] for i in which]
    return [(label(n, p), make_brdf(n, **p)) for n, p in sets]


def _grid_shape(k: int) -> tuple[int, int]:
    cols = 5 if k > 6 else k
    return -(-k // cols), cols


# -- numbers -------------------------------------------------------------------------

def polar_curves(brdf, thetas_o, n_points: int) -> dict:
    """f_r cos θi in the plane of incidence (φ = 0) for every θo.

    Returns
    -------
    dict with ``t`` (signed θi in degrees; negative = the mirror side) and
    ``curves`` (θo -> (n_points,) array).
    """
    t = np.linspace(-90.0, 90.0, n_points)
    wi = np.stack([np.sin(np.radians(t)), np.zeros_like(t), np.cos(np.radians(t))], axis=-1)
    curves = {}
    for th in thetas_o:
        wo = spherical_direction(np.radians(th), 0.0)
        f = np.asarray(brdf.eval(np.broadcast_to(wo, wi.shape), wi), dtype=np.float64)
        curves[th] = f * np.maximum(wi[:, 2], 0.0)
    return {"t": t, "curves": curves}


def lobe_surface(brdf, theta_o: float, grid) -> tuple[np.ndarray, np.ndarray]:
    """Directions (T, P, 3) of a hemisphere grid and r = f_r cos θi on it."""
    nt, nph = grid
    th = np.radians(np.linspace(0.0, 90.0, nt))
    ph = np.radians(np.linspace(0.0, 360.0, nph))
    d = spherical_direction(th[:, None], ph[None, :])
    wo = spherical_direction(np.radians(theta_o), 0.0)
    r = np.asarray(brdf.eval(np.broadcast_to(wo, d.shape), d), dtype=np.float64) * np.maximum(d[..., 2], 0.0)
    return d, r


def lit_sphere(brdf, px: int) -> np.ndarray:
    """Linear radiance (px, px) of a unit sphere under a directional light of irradiance π.

    Orthographic camera looking down −z (the viewer at +z), image y up. The
    shading frame at each pixel is the sphere normal and the tangent of the
    latitude circle about the image's vertical axis. Delta models see the
    light as a disc of 3° radius and the same irradiance.
    """
    c = (np.arange(px) + 0.5) / px * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)
    r2 = x * x + y * y
    inside = r2 < 1.0
    n = np.stack([x, y, np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))], axis=-1)[inside]
    tangent = np.stack([n[:, 2], np.zeros(len(n)), -n[:, 0]], axis=-1)
    frame = Frame.from_normal_tangent(n, tangent)
    light = LIGHT / np.linalg.norm(LIGHT)
    view = np.array([0.0, 0.0, 1.0])
    wo = frame.to_local(np.broadcast_to(view, n.shape))
    wi = frame.to_local(np.broadcast_to(light, n.shape))
    irradiance = np.pi
    if brdf.is_delta:
        s = brdf.sample(wo, np.full((len(n), 3), 0.5))
        cos_r = np.cos(np.radians(SUN_RADIUS_DEG))
        solid = 2.0 * np.pi * (1.0 - cos_r)
        hit = dot(frame.to_world(s.wi), np.broadcast_to(light, n.shape)) >= cos_r
        w = np.asarray(s.weight, dtype=np.float64)
        w = w.mean(axis=-1) if w.ndim == 2 else w
        radiance = np.where(hit, w * irradiance / solid, 0.0)
    else:
        f = np.asarray(brdf.eval(wo, wi), dtype=np.float64)
        f = f.mean(axis=-1) if f.ndim == 2 else f
        radiance = f * irradiance * np.maximum(wi[:, 2], 0.0)
    img = np.zeros((px, px))
    img[inside] = radiance
    return img


def albedo_curves(brdf, thetas, samples: int, seed) -> dict:
    """ρ(θo) ± stderr at φo = 0 (and 90° for anisotropic models)."""
    from radiometry.brdfs import Flags

    phis = (0.0, 90.0) if brdf.flags & Flags.ANISOTROPIC else (0.0,)
    out = {}
    for phi in phis:
        wo = spherical_direction(np.radians(thetas), np.radians(phi))
        res = checks.albedo(brdf, wo, samples=samples, seed=seed)
        a, e = np.asarray(res.albedo, float), np.asarray(res.stderr, float)
        if a.ndim == 2:
            a, e = a.mean(axis=1), e.mean(axis=1)
        out[phi] = {"albedo": a, "stderr": e}
    return out


def albedo_thetas(k: int) -> np.ndarray:
    """θo from 0 to 89.9°, denser toward grazing (uniform in cos θ, then 89.9°)."""
    if k <= 2:
        return np.array([0.0, 89.9])[:k]
    c = np.linspace(1.0, np.cos(np.radians(85.0)), k - 2)
    return np.concatenate([np.degrees(np.arccos(c)), [88.0, 89.9]])


# -- figures ------------------------------------------------------------------------

def _title(lab: str) -> str:
    """Two-line subplot title: the model, then its parameters."""
    return lab.replace(" (", "\n(", 1)


def _polar_figure(ctx, models, polar):
    from matplotlib.ticker import MaxNLocator

    rows, cols = _grid_shape(len(models))
    fig = plt.figure(figsize=(3.9 * cols, 3.0 * rows + 0.9))
    colours = plt.cm.plasma(np.linspace(0.05, 0.8, len(POLAR_THETAS)))
    handles = []
    for k, (lab, brdf) in enumerate(models):
        ax = fig.add_subplot(rows, cols, k + 1, projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.set_thetamin(-90)
        ax.set_thetamax(90)
        data = polar[lab]
        rmax = max(float(np.max(v)) for v in data["curves"].values()) if not brdf.is_delta else 1.0
        rmax = rmax if rmax > 0 else 1.0
        for c, th in zip(colours, POLAR_THETAS):
            if brdf.is_delta:
                ks = float(np.mean(brdf.ks))
                ax.annotate("", xy=(np.radians(-th), ks), xytext=(0, 0),
                            arrowprops=dict(arrowstyle="-|>", color=c, lw=1.8))
            else:
                line, = ax.plot(np.radians(data["t"]), data["curves"][th], color=c, lw=1.4, label=f"θo = {th:g}°")
                if k == 0:
                    handles.append(line)
            ax.plot([np.radians(th)] * 2, [0, 1.05 * rmax], color=c, lw=0.8, ls=":")
        ax.set_rmax(1.05 * rmax)
        ax.yaxis.set_major_locator(MaxNLocator(3))
        ax.set_rlabel_position(-45)
        title = _title(lab) + ("  [δ lobe: arrow = ks]" if brdf.is_delta else "")
        ax.set_title(title, fontsize=8.5, pad=2)
        ax.tick_params(labelsize=6.5)
        ax.set_xticks(np.radians([-90, -60, -30, 0, 30, 60, 90]))
    fig.legend(handles=handles, loc="lower center", ncol=len(POLAR_THETAS), fontsize=9, frameon=False,
               title="wo (dotted line, right of the normal); mirror direction at θi = −θo")
    fig.suptitle("f_r·cos θi (1/sr, linear radius, own scale per model) in the plane of incidence φ = 0 "
                 "(tangent axis)", fontsize=11)
    fig.subplots_adjust(hspace=0.25, wspace=0.25, bottom=0.12, top=0.88)
    return fig


def _profile_figure(ctx, models, polar):
    """The same curves on Cartesian axes with a log scale: every θo readable at once."""
    rows, cols = _grid_shape(len(models))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows + 0.6), sharex=True)
    axes = np.atleast_1d(axes).ravel()
    colours = plt.cm.plasma(np.linspace(0.05, 0.8, len(POLAR_THETAS)))
    handles = []
    for k, (ax, (lab, brdf)) in enumerate(zip(axes, models)):
        data = polar[lab]
        if brdf.is_delta:
            ks = float(np.mean(brdf.ks))
            for c, th in zip(colours, POLAR_THETAS):
                ax.axvline(-th, color=c, lw=1.5)
            ax.text(0.5, 0.85, f"δ lobes at θi = −θo (reflect ks = {ks:g})", transform=ax.transAxes,
                    ha="center", va="center", fontsize=7.5, bbox=dict(fc="w", ec="0.7", lw=0.5))
            ax.set_yscale("log")
            ax.set_ylim(1e-3, 1e2)
        else:
            top = max(float(np.max(v)) for v in data["curves"].values())
            for c, th in zip(colours, POLAR_THETAS):
                y = np.where(data["curves"][th] > 0, data["curves"][th], np.nan)
                line, = ax.semilogy(data["t"], y, color=c, lw=1.2, label=f"θo = {th:g}°")
                if not handles or len(handles) < len(POLAR_THETAS):
                    handles.append(line)
            ax.set_ylim(max(top * 1e-4, 1e-6), top * 2.0)
        ax.set_title(_title(lab), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.set_xlim(-90, 90)
        ax.set_xticks([-90, -45, 0, 45, 90])
    for ax in axes[len(models):]:
        ax.axis("off")
    for ax in axes[(rows - 1) * cols:]:
        ax.set_xlabel("signed θi (degrees, < 0: mirror side)", fontsize=7.5)
    for ax in axes[::cols]:
        ax.set_ylabel("f_r·cos θi (1/sr)", fontsize=8)
    fig.legend(handles=handles[:len(POLAR_THETAS)], loc="lower center", ncol=len(POLAR_THETAS), fontsize=9,
               frameon=False)
    fig.suptitle("The plane-of-incidence curves of the polar plot on a log scale (4 decades below each "
                 "model's peak)", fontsize=11)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    return fig


def _lobe3d_figure(ctx, models, lobes):
    from matplotlib.ticker import MaxNLocator

    rows, cols = _grid_shape(len(models))
    fig = plt.figure(figsize=(3.8 * cols, 3.6 * rows))
    wo = spherical_direction(np.radians(LOBE_THETA), 0.0)
    for k, (lab, brdf) in enumerate(models):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        d, r = lobes[lab]
        if brdf.is_delta:
            m = reflect(wo) * float(np.mean(brdf.ks))
            ax.plot([0, m[0]], [0, m[1]], [0, m[2]], color="crimson", lw=3)
            scale = 1.0
            pts = np.stack([np.zeros(3), m, 0.9 * wo])
        else:
            scale = float(r.max()) if r.max() > 0 else 1.0
            xyz = d * r[..., None]
            colours = plt.cm.viridis(r / scale)
            ax.plot_surface(xyz[..., 0], xyz[..., 1], xyz[..., 2], facecolors=colours, rstride=1, cstride=1,
                            linewidth=0, antialiased=False, shade=False)
            pts = np.concatenate([xyz.reshape(-1, 3), [np.zeros(3), 0.4 * scale * wo]])
        # Tight, equal-aspect box around the lobe (and the origin), wo drawn to its edge.
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = np.maximum(hi - lo, 0.05 * scale)
        lo, hi = lo - 0.03 * span, lo + 1.03 * span
        reach = min((hi[0] - 0.0) / max(wo[0], 1e-9), hi[2] / max(wo[2], 1e-9))
        ax.plot([0, wo[0] * reach], [0, 0], [0, wo[2] * reach], color="k", ls="--", lw=1)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(0.0, hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - np.array([lo[0], lo[1], 0.0]), 1e-9)))
        ax.view_init(elev=30, azim=-115)
        ax.set_title(f"{_title(lab)}\npeak {scale:.3g} 1/sr", fontsize=8)
        ax.tick_params(labelsize=5.5, pad=0)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(3))
        ax.set_xlabel("x (tangent)", fontsize=6.5, labelpad=-6)
        ax.set_ylabel("y", fontsize=6.5, labelpad=-6)
    fig.suptitle(f"3D lobes r(ωi) = f_r(wo, ωi)·cos θi (1/sr), θo = {LOBE_THETA:g}° at φo = 0 "
                 "(dashed: wo; colour: r / max)", fontsize=11)
    fig.subplots_adjust(wspace=0.05, hspace=0.3)
    return fig


def _sphere_figure(ctx, models, spheres):
    rows, cols = _grid_shape(len(models))
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols, 3.2 * rows))
    axes = np.atleast_1d(axes).ravel()
    for ax, (lab, brdf) in zip(axes, models):
        img = spheres[lab]
        rgb = tonemap(np.repeat(img[..., None], 3, axis=-1))
        ax.imshow(rgb, interpolation="nearest", extent=(-1, 1, -1, 1))
        ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, color="0.45", lw=0.6))
        ax.set_xlim(-1.02, 1.02)
        ax.set_ylim(-1.02, 1.02)
        ax.set_title(_title(lab), fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.text(0.02, 0.02, f"peak L = {img.max():.3g}", transform=ax.transAxes, fontsize=7, color="w")
    for ax in axes[len(models):]:
        ax.axis("off")
    lt = LIGHT / np.linalg.norm(LIGHT)
    fig.suptitle("Lit spheres: directional light of irradiance π W/m² from "
                 f"({lt[0]:.2f}, {lt[1]:.2f}, {lt[2]:.2f}), orthographic view from +z; "
                 "radiance (W/m²/sr), sRGB, clipped at 1", fontsize=10)
    fig.subplots_adjust(wspace=0.04, hspace=0.18)
    return fig


def _albedo_figure(ctx, models, thetas, alb):
    rows, cols = _grid_shape(len(models))
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.7 * rows), sharex=True)
    axes = np.atleast_1d(axes).ravel()
    for ax, (lab, brdf) in zip(axes, models):
        for phi, style in zip(sorted(alb[lab]), ("C0", "C3")):
            a = alb[lab][phi]["albedo"]
            e = alb[lab][phi]["stderr"]
            ax.plot(thetas, a, color=style, lw=1.3, marker=".", ms=3, label=f"φo={phi:g}°")
            ax.fill_between(thetas, a - 3 * e, a + 3 * e, color=style, alpha=0.25, lw=0)
        ax.axhline(1.0, color="k", lw=0.7, ls="--")
        top = max(1.1, float(max(np.max(v["albedo"] + 3 * v["stderr"]) for v in alb[lab].values())) * 1.05)
        ax.set_ylim(0, top)
        ax.set_title(_title(lab), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if len(alb[lab]) > 1:
            ax.legend(fontsize=6.5, loc="lower left")
    for ax in axes[len(models):]:
        ax.axis("off")
    for ax in axes[(rows - 1) * cols:]:
        ax.set_xlabel("θo (degrees)", fontsize=8)
    for ax in axes[::cols]:
        ax.set_ylabel("albedo ρ(θo)", fontsize=8)
    fig.suptitle("Directional albedo ρ(wo) = ∫ f_r cos θi dωi (white furnace, BRDF sampling), ±3σ bands; "
                 "dashed: 1", fontsize=10)
    fig.tight_layout()
    return fig


# -- experiment ---------------------------------------------------------------------

def run(ctx) -> dict:
    cfg = config(ctx)
    times = {}
    models = representative(cfg["models"])

    t0 = time.perf_counter()
    polar = {lab: polar_curves(b, POLAR_THETAS, cfg["polar_points"]) for lab, b in models}
    lobes = {lab: lobe_surface(b, LOBE_THETA, cfg["lobe_grid"]) for lab, b in models}
    spheres = {lab: lit_sphere(b, cfg["sphere_px"]) for lab, b in models}
    times["eval"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    thetas = albedo_thetas(cfg["albedo_thetas"])
    seeds = np.random.SeedSequence(ctx.seed).spawn(len(models))
    alb = {lab: albedo_curves(b, thetas, cfg["albedo_samples"], seeds[k]) for k, (lab, b) in enumerate(models)}
    times["albedo"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    # The caption's claim about the classic lobe's height is measured, not asserted.
    phong = [polar[lab]["curves"] for lab, b in models if type(b).name == "phong"]
    change = [float(np.max(c[POLAR_THETAS[-1]]) / np.max(c[POLAR_THETAS[0]]) - 1.0) for c in phong]
    ctx.figure(_polar_figure(ctx, models, polar), "polar",
               "Polar plots of f_r·cos θi in the plane of incidence (φ = 0) for θo = 0, 30, 60, 80° "
               "(one subplot per model, radial axis linear in 1/sr, own scale per subplot); the peaks move "
               "to the mirror direction θi = −θo and grow toward grazing for the microfacet and Ward lobes"
               + (f", while the classic Phong lobe's peak changes by {100 * change[0]:+.0f} % from θo = "
                  f"{POLAR_THETAS[0]:g} to {POLAR_THETAS[-1]:g}°." if change else "."))
    ctx.figure(_profile_figure(ctx, models, polar), "profiles",
               "The polar plot's curves f_r·cos θi(θi) on log axes (four decades below each model's peak), so "
               "that the small normal-incidence lobes and the large grazing ones are readable together; the "
               "diffuse floor of the mixture models and the Fresnel rise of Beckmann (F0 = 0.5) show here.")
    ctx.figure(_lobe3d_figure(ctx, models, lobes), "lobes3d",
               f"3D lobe surfaces f_r·cos θi over the hemisphere of wi for θo = {LOBE_THETA:g}° "
               "(colour = fraction of the peak); anisotropic lobes (GGX αx ≠ αy, Ward, Ashikhmin-Shirley) "
               "are stretched across the plane of incidence.")
    ctx.figure(_sphere_figure(ctx, models, spheres), "spheres",
               "Lit spheres computed per pixel (no ray tracing): one directional light, orthographic camera, "
               "shading frame = normal + tangent along latitude circles about the vertical axis; anisotropic "
               "highlights stretch across the tangent. The mirror reflects a 3°-radius disc light.")
    ctx.figure(_albedo_figure(ctx, models, thetas, alb), "albedo",
               "Directional albedo ρ(θo) of each model from checks.albedo (BRDF sampling, "
               f"{cfg['albedo_samples']} samples per angle) with ±3σ bands; anisotropic models at φo = 0 and 90°.")
    times["figures"] = time.perf_counter() - t0
    write_json(ctx.out / "timings.json", {"seconds": times})

    per_model = {}
    for lab, b in models:
        pc = polar[lab]
        peaks = {}
        for th in POLAR_THETAS:
            c = pc["curves"][th]
            k = int(np.argmax(c))
            peaks[f"{th:g}"] = {"peak": float(c[k]), "at_theta_i": float(pc["t"][k])}
        per_model[lab] = {
            "model": type(b).name,
            "params": b.params(),
            "polar_peaks": peaks,
            "lobe3d_peak": float(lobes[lab][1].max()),
            "sphere_peak_radiance": float(spheres[lab].max()),
            "albedo": {f"{phi:g}": {"albedo": v["albedo"].tolist(), "stderr": v["stderr"].tolist()}
                       for phi, v in alb[lab].items()},
        }
    at0 = {lab: per_model[lab]["albedo"]["0"]["albedo"][0] for lab, _ in models}
    atg = {lab: per_model[lab]["albedo"]["0"]["albedo"][-1] for lab, _ in models}
    lo = min(atg, key=atg.get)
    headline = {
        "models shown": len(models),
        "albedo at θo=0 (min, max)": [round(min(at0.values()), 4), round(max(at0.values()), 4)],
        f"albedo at θo={thetas[-1]:g}° lowest": f"{lo}: {atg[lo]:.4f}",
    }
    for lab, b in models:
        if type(b).name in ("phong", "ggx"):
            headline[f"{lab} albedo θo=0 → {thetas[-1]:g}°"] = [round(at0[lab], 4), round(atg[lab], 4)]
    return {
        "summary": (
            f"BRDF Explorer views of {len(models)} representative parameter sets (every model, anisotropic "
            "GGX, Ward and Ashikhmin-Shirley included): polar plots of f_r cos θi in the plane of incidence "
            f"for θo = {', '.join(f'{t:g}' for t in POLAR_THETAS)}°, 3D lobes at θo = {LOBE_THETA:g}°, lit "
            "spheres shaded analytically per pixel with the model's eval in a per-pixel tangent frame, and "
            f"directional albedo curves from checks.albedo ({cfg['albedo_samples']} BRDF samples per angle, ±3σ)."
        ),
        "headline": headline,
        "thetas_albedo": thetas.tolist(),
        "polar_thetas": list(POLAR_THETAS),
        "lobe_theta": LOBE_THETA,
        "models": per_model,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    at0 = {lab: m["albedo"]["0"]["albedo"][0] for lab, m in record["results"]["models"].items()}
    lo, hi = min(at0, key=at0.get), max(at0, key=at0.get)
    return f"albedo at normal incidence from {at0[lo]:.2f} ({lo}) to {at0[hi]:.2f} ({hi})"
