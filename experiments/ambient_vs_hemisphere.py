"""The ambient term k_a I_a against the true hemispherical integral with occlusion.

The classic ambient term adds ``k_a I_a`` to every point, whatever it sees.
Physically, a Lambert surface under a sky of uniform radiance ``I_a`` above
the horizon reflects

    L = kd/π ∫_{H+} I_a V(x, ω) cos θ dω = kd I_a · (cos-weighted visible sky fraction),

which equals ``kd I_a`` only on an upward-facing, unoccluded surface. The
experiment renders one scene (a sphere resting on a floor and a bowl
standing on it, all Lambert) twice: (a) with an ambient light ``I_a`` and
``ka = kd``; (b) with an upper-hemisphere DomeLight of radiance ``I_a`` and
shadow rays (cosine-weighted hemisphere sampling), and maps the difference.

Three points have closed forms, used to check (b):

* the top of the sphere sees the whole upper hemisphere: ``L = kd I_a``;
* a point on the sphere whose normal is tilted by β = 135° from the zenith,
  on the side away from the bowl, sees the sky fraction (1 + cos β)/2 and
  nothing else above the horizon: ``L = kd I_a (1 + cos β)/2``;
* the bottom of the bowl sees the sky through the rim, and the form factor
  from any point of a sphere's inside to a spherical cap of it (here the
  missing upper half, i.e. the aperture) is the cap's area over the
  sphere's, 1/2: ``L = kd I_a / 2``;

and a floor point at distance r from where a sphere of radius R rests on it
sees the sphere with form factor F = R³ / (r² + R²)^{3/2} (a sphere wholly
above the tangent plane of a point: F = (R/D)² cos φ), so
``L = kd I_a (1 − F)``: checked on the sphere alone (no bowl) by probes.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from radiometry.io import tonemap, write_json
from radiometry.probe import probe
from radiometry.render import render
from radiometry.scene import parse_scene
from experiments.runner import derive_seed

NAME = "ambient-vs-hemisphere"
DESCRIPTION = "ambient term k_a I_a vs the occluded hemispherical integral (sphere and bowl on a floor, Lambert)"

KD = 0.6
I_A = 1.0
SPHERE_C = (-1.6, 0.0, 1.0)
BOWL_C = (1.6, 0.0, 1.0)
EXPOSURE = 1.0

PRESETS = {
    "quick": {"width": 160, "height": 112, "spp": 32, "probe_samples": 16384, "profile_samples": 8192},
    "full": {"width": 320, "height": 224, "spp": 128, "probe_samples": 262144, "profile_samples": 65536},
}


def scene_doc(lighting: str, width: int, height: int, *, bowl: bool = True) -> dict:
    """The scene with ``lighting`` = "ambient" (k_a I_a) or "dome" (upper hemisphere, shadows)."""
    mat = {"brdf": "lambert", "kd": KD, "ka": KD}
    objects = [
        {"name": "floor", "mesh": "plane", "size": 2.0, "scale": 5.0, "material": "floor"},
        {"name": "sphere", "mesh": "sphere", "subdivisions": 5, "translate": list(SPHERE_C), "material": "sphere"},
    ]
    if bowl:
        objects.append({"name": "bowl", "mesh": "bowl", "segments": 128, "rings": 32, "translate": list(BOWL_C),
                        "material": "bowl"})
    light = ({"type": "ambient", "intensity": I_A} if lighting == "ambient"
             else {"type": "dome", "radiance": I_A, "up": [0.0, 0.0, 1.0], "upper_only": True})
    return {
        "camera": {"position": [0.0, -6.5, 4.6], "look_at": [0.0, 0.0, 0.45], "up": [0.0, 0.0, 1.0], "fov": 40.0,
                   "width": width, "height": height},
        "materials": {"floor": dict(mat), "sphere": dict(mat), "bowl": dict(mat)},
        "objects": objects,
        "lights": [light],
        "render": {"shading": "exact", "shadows": True, "estimator": "cosine"},
    }


def build(lighting: str, width: int, height: int, *, bowl: bool = True):
    return parse_scene(scene_doc(lighting, width, height, bowl=bowl), base_dir=Path("."),
                       source=f"<ambient-vs-hemisphere: {lighting}>")


def object_ids(scene) -> np.ndarray:
    """Object index seen through each pixel centre, (H, W) int (-1: background)."""
    cam = scene.camera
    j, i = np.mgrid[0:cam.height, 0:cam.width]
    xy = np.stack([i.ravel() + 0.5, j.ravel() + 0.5], axis=1).astype(np.float64)
    o, d = cam.generate_rays(xy)
    return scene.caster().intersect(o, d).geom.reshape(cam.height, cam.width)


def probe_points() -> list[dict]:
    """Probe points on the full scene: position, normal, material, closed form (or None)."""
    c = np.asarray(SPHERE_C)
    b = np.asarray(BOWL_C)
    tilt = np.array([-np.sqrt(0.5), 0.0, -np.sqrt(0.5)])      # β = 135°, facing away from the bowl
    return [
        {"name": "sphere top", "at": c + [0, 0, 1.0], "normal": [0, 0, 1.0], "material": "sphere",
         "closed_form": KD * I_A, "why": "whole upper hemisphere visible"},
        {"name": "sphere side, beta = 135 deg", "at": c + tilt, "normal": tilt, "material": "sphere",
         "closed_form": KD * I_A * (1.0 + np.cos(np.radians(135.0))) / 2.0, "why": "sky fraction (1 + cos β)/2"},
        {"name": "bowl bottom", "at": b - [0, 0, 1.0], "normal": [0, 0, 1.0], "material": "bowl",
         "closed_form": KD * I_A / 2.0, "why": "form factor to the aperture 1/2 (polygonal rim: ~1e-3 off)"},
        {"name": "bowl wall, half depth", "at": b + [0.0, -np.sqrt(0.75), -0.5], "normal": [0.0, np.sqrt(0.75), 0.5],
         "material": "bowl", "closed_form": KD * I_A / 2.0, "why": "form factor to the aperture 1/2"},
        {"name": "floor, 0.25 from sphere contact", "at": [c[0] - 0.25, 0.0, 0.0], "normal": [0, 0, 1.0],
         "material": "floor", "closed_form": None, "why": "sphere and bowl occlude"},
        {"name": "floor between sphere and bowl", "at": [0.0, 0.0, 0.0], "normal": [0, 0, 1.0], "material": "floor",
         "closed_form": None, "why": "sphere and bowl occlude"},
        {"name": "floor, open corner", "at": [-4.0, -4.0, 0.0], "normal": [0, 0, 1.0], "material": "floor",
         "closed_form": None, "why": "little occlusion"},
    ]


def snap_to_mesh(scene, at, normal, reach: float = 1e-3) -> np.ndarray:
    """The mesh point under ``at`` along ``-normal`` (closest hit of a ray from ``at + reach n``).

    Vertices of the tessellated sphere and bowl lie on the analytic surface
    and their facets slightly inside it, so an analytic point can sit just
    behind the mesh; probing there would shadow it by its own facet.
    """
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    o = (np.asarray(at, dtype=np.float64) + reach * n)[None]
    hits = scene.caster().intersect(o, -n[None])
    if not hits.hit[0]:
        return np.asarray(at, dtype=np.float64)
    return o[0] - hits.t[0] * n


def sphere_form_factor(r, radius=1.0):
    """Form factor from a floor point at distance r from the contact point to a sphere resting there."""
    r = np.asarray(r, dtype=np.float64)
    return radius**3 / (r * r + radius**2) ** 1.5


def _figure_images(ctx, amb, true, err, rel, ids, stats, cfg):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11.5, 8.6), layout="constrained")
    axes[0, 0].imshow(tonemap(amb, EXPOSURE), interpolation="nearest")
    axes[0, 0].contour(ids, levels=[-0.5, 0.5, 1.5], colors="C1", linewidths=0.6)
    axes[0, 0].set_title(f"(a) ambient term k_a I_a (k_a = kd = {KD}); orange: object outlines", fontsize=10)
    axes[0, 1].imshow(tonemap(true, EXPOSURE), interpolation="nearest")
    axes[0, 1].set_title(f"(b) upper-hemisphere dome I_a with shadows ({2 * cfg['spp']} spp, cosine)", fontsize=10)
    e = err[..., 1]
    lim = float(np.percentile(np.abs(e), 99.8))
    im = axes[1, 0].imshow(e, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
    axes[1, 0].set_title(f"ambient − true (green channel); RMSE {stats['rmse']:.3g} "
                         f"(noise-corrected {stats['rmse_noise_corrected']:.3g})", fontsize=10)
    fig.colorbar(im, ax=axes[1, 0], shrink=0.85, label="radiance error  [W m⁻² sr⁻¹]")
    im2 = axes[1, 1].imshow(np.clip(rel[..., 1], 0, 1), cmap="magma", vmin=0, vmax=1, interpolation="nearest")
    axes[1, 1].contour(ids, levels=[-0.5, 0.5, 1.5], colors="w", linewidths=0.5)
    axes[1, 1].set_title("relative error (ambient − true) / ambient = 1 − visible sky fraction", fontsize=10)
    fig.colorbar(im2, ax=axes[1, 1], shrink=0.85, label="[1]  (0: ambient right; 1: point sees no sky)")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Ambient term vs the true occluded hemispherical integral (Lambert, sky radiance I_a = 1)")
    return ctx.figure(
        fig, "ambient_images",
        f"(a) The classic ambient term k_a I_a with k_a = kd = {KD}, I_a = {I_A:g} (no sampling: the same value "
        f"everywhere). (b) The same scene under an upper-hemisphere dome of radiance I_a with shadow rays, "
        f"cosine-weighted sampling, two renders of {cfg['spp']} spp averaged ({cfg['width']}×{cfg['height']} px); "
        f"sRGB, exposure {EXPOSURE}. Bottom: the signed error and the relative error, which is one minus the "
        "cosine-weighted visible sky fraction: zero on open upward surfaces, ½ throughout the bowl, approaching 1 "
        "in the contact shadow under the sphere and on its underside. White lines: object outlines.")


def _figure_probes(ctx, probes, profile, cfg):
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.25, 1]})
    names = [p["name"] for p in probes]
    y = np.arange(len(probes))
    est = np.array([p["true"] for p in probes])
    se = np.array([p["true_stderr"] for p in probes])
    ax.barh(y, est, xerr=2 * se, color="C0", alpha=0.75, label="true (dome with shadows), ± 2 s.e.")
    ax.axvline(KD * I_A, color="C3", ls="--", label="ambient k_a I_a", zorder=3)
    cf = [(i, p["closed_form"]) for i, p in enumerate(probes) if p["closed_form"] is not None]
    ax.scatter([c for _, c in cf], [i for i, _ in cf], marker="D", s=30, color="k", zorder=4, label="closed form")
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("reflected radiance  [W m⁻² sr⁻¹]")
    ax.set_title(f"Probes ({cfg['probe_samples']} cosine samples each)")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.45, -0.13), ncol=3)
    ax.grid(alpha=0.3, axis="x")
    r = np.asarray(profile["r"])
    rr = np.linspace(0.0, r.max(), 200)
    ax2.plot(rr, 1.0 - sphere_form_factor(rr), color="k", label="closed form 1 − R³/(r² + R²)^{3/2}")
    ax2.errorbar(r, np.asarray(profile["true"]) / (KD * I_A), yerr=2 * np.asarray(profile["true_stderr"]) / (KD * I_A),
                 fmt="o", ms=4, capsize=3, color="C0", label="probe, dome with shadows (± 2 s.e.)")
    ax2.axhline(1.0, color="C3", ls="--", label="ambient term")
    ax2.set_xlabel("distance r from the sphere's contact point on the floor  [m]  (R = 1 m)")
    ax2.set_ylabel("L / (kd I_a)  [1]")
    ax2.set_ylim(0, 1.08)
    ax2.set_title(f"Contact shadow of a sphere alone ({cfg['profile_samples']} samples per probe)")
    ax2.legend(fontsize=8, loc="lower right")
    ax2.grid(alpha=0.3)
    fig.suptitle("Where the ambient term is wrong: probes with standard errors")
    fig.tight_layout()
    return ctx.figure(
        fig, "ambient_probes",
        "Left: reflected radiance at probe points of the scene, the true value (upper-hemisphere dome with shadow "
        "rays, cosine sampling, ± 2 standard errors) against the ambient term (red) and the closed form where "
        "one exists (diamonds). Right: the floor's radiance against distance from where a unit sphere (alone, no "
        "bowl) touches it, relative to the ambient term: the closed form 1 − F with the sphere's form factor F "
        "and the probes agree; the ambient term misses the whole contact shadow.")


def run(ctx) -> dict:
    cfg = dict(PRESETS["quick" if ctx.quick else "full"])
    t_start = time.perf_counter()
    timings: dict = {}
    w, h, spp = cfg["width"], cfg["height"], cfg["spp"]
    amb_scene = build("ambient", w, h)
    dome_scene = build("dome", w, h)
    t0 = time.perf_counter()
    amb = render(amb_scene, spp=spp, seed=derive_seed(ctx.seed, 1), progress=False).image
    timings["render_ambient"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    r1 = render(dome_scene, spp=spp, seed=derive_seed(ctx.seed, 2), progress=False)
    r2 = render(dome_scene, spp=spp, seed=derive_seed(ctx.seed, 3), progress=False)
    timings["render_dome_two_seeds"] = time.perf_counter() - t0
    true = 0.5 * (r1.image + r2.image)
    # Noise of the averaged render from the two independent halves: Var(mean) = E[(A - B)²] / 4.
    noise_var = float(np.mean((r1.image - r2.image) ** 2) / 4.0)
    ids = object_ids(amb_scene)
    covered = ids >= 0
    err = amb - true
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(amb > 0, err / np.where(amb > 0, amb, 1.0), 0.0)
    mse = float(np.mean(err[covered] ** 2))
    stats = {
        "pixels": int(covered.sum()),
        "rmse": float(np.sqrt(mse)),
        "noise_rms_of_true_render": float(np.sqrt(noise_var)),
        "rmse_noise_corrected": float(np.sqrt(max(mse - noise_var, 0.0))),
        "mean_error": float(err[covered].mean()),
        "mean_error_stderr": float(np.sqrt(noise_var / covered.sum())),
        "mean_relative_error": float(rel[covered].mean()),
        "fraction_pixels_relative_error_gt_0.1": float(np.mean(rel[covered][:, 1] > 0.1)),
        "fraction_pixels_relative_error_gt_0.5": float(np.mean(rel[covered][:, 1] > 0.5)),
        "samples_true": 2 * int(r1.samples),
        "estimator_true": r1.plans,
    }
    regions = {}
    for k, obj in enumerate(amb_scene.objects):
        m = ids == k
        if not m.any():
            continue
        e = err[m][:, 1]
        rl = rel[m][:, 1]
        regions[obj.name] = {
            "pixels": int(m.sum()),
            "mean_error": float(e.mean()),
            "rmse": float(np.sqrt(np.mean(e * e))),
            "mean_relative_error": float(rl.mean()),
            "p95_relative_error": float(np.percentile(rl, 95)),
            "max_relative_error": float(rl.max()),
        }
    stats["by_object"] = regions

    # Probes: the true integral at chosen points, with standard errors.
    t0 = time.perf_counter()
    probes = []
    for i, p in enumerate(probe_points()):
        p = dict(p, at=snap_to_mesh(dome_scene, p["at"], p["normal"]))
        # wo along the normal: a Lambert surface reflects the same toward every viewer, and a wo
        # on the far side would turn the (two-sided) probe's normal around.
        res = probe(dome_scene, p["at"], p["normal"], wo=p["normal"], material=p["material"],
                    samples=cfg["probe_samples"], estimator="cosine", sampler="independent",
                    seed=derive_seed(ctx.seed, 10, i))
        amb_p = probe(amb_scene, p["at"], p["normal"], wo=p["normal"], material=p["material"], samples=1, seed=0)
        entry = {
            "name": p["name"], "at": np.asarray(p["at"], float), "normal": np.asarray(p["normal"], float),
            "material": p["material"], "samples": res["samples"],
            "true": res["radiance"][1], "true_stderr": res["radiance_stderr"][1],
            "ambient": amb_p["radiance"][1], "closed_form": p["closed_form"], "closed_form_note": p["why"],
            "ambient_minus_true": amb_p["radiance"][1] - res["radiance"][1],
            "relative_error_of_ambient": (amb_p["radiance"][1] - res["radiance"][1]) / amb_p["radiance"][1],
        }
        if p["closed_form"] is not None:
            diff = res["radiance"][1] - p["closed_form"]
            entry["difference_from_closed_form"] = diff
            # A zero-variance estimate (every sample sees the sky) has a stderr of rounding size.
            se = max(res["radiance_stderr"][1], 1e-12)
            entry["z_vs_closed_form"] = diff / se if abs(diff) > 1e-12 else 0.0
        probes.append(entry)
    timings["probes"] = time.perf_counter() - t0

    # Contact-shadow profile on the sphere-only scene against its closed form.
    t0 = time.perf_counter()
    solo = build("dome", 8, 8, bowl=False)
    r_vals = np.array([0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0])
    prof_true, prof_se = [], []
    for i, r in enumerate(r_vals):
        res = probe(solo, [SPHERE_C[0] - r, 0.0, 0.0], [0, 0, 1.0], wo=[0, 0, 1.0], material="floor",
                    samples=cfg["profile_samples"], estimator="cosine", sampler="independent",
                    seed=derive_seed(ctx.seed, 20, i))
        prof_true.append(res["radiance"][1])
        prof_se.append(res["radiance_stderr"][1])
    timings["profile"] = time.perf_counter() - t0
    prof_true, prof_se = np.array(prof_true), np.array(prof_se)
    cf = KD * I_A * (1.0 - sphere_form_factor(r_vals))
    # Cosine sampling of a Lambert floor under the dome scores kd I_a V with V ~ Bernoulli(1 - F):
    # the standard error the closed form predicts (the estimated one is 0 when every sample is occluded).
    p_vis = 1.0 - sphere_form_factor(r_vals)
    se_cf = KD * I_A * np.sqrt(p_vis * (1.0 - p_vis) / cfg["profile_samples"])
    z = (prof_true - cf) / se_cf
    profile = {"r": r_vals, "true": prof_true, "true_stderr": prof_se, "closed_form": cf,
               "closed_form_stderr": se_cf, "z": z, "z_note": "(probe - closed form) / closed-form Bernoulli stderr",
               "chi2": float(np.sum(z * z)), "dof": int(len(z)), "samples_per_probe": cfg["profile_samples"],
               "ambient": KD * I_A}

    _figure_images(ctx, amb, true, err, rel, ids, stats, cfg)
    _figure_probes(ctx, probes, profile, cfg)
    timings["total"] = time.perf_counter() - t_start
    write_json(Path(ctx.out) / "timings.json", {"seconds": timings, "note": "wall times, kept out of results.json"})

    worst = max(regions.items(), key=lambda kv: kv[1]["mean_relative_error"])
    cf_probes = [p for p in probes if p["closed_form"] is not None]
    max_z = max(abs(p["z_vs_closed_form"]) for p in cf_probes)
    headline = {
        "RMSE ambient vs true": f"{stats['rmse']:.4f} (noise-corrected {stats['rmse_noise_corrected']:.4f})",
        "mean relative error of ambient": f"{stats['mean_relative_error']:.3f}",
        **{f"mean relative error on {k}": f"{v['mean_relative_error']:.3f}" for k, v in regions.items()},
        "pixels with relative error > 50 %": f"{100 * stats['fraction_pixels_relative_error_gt_0.5']:.1f} %",
        **{f"probe {p['name']}": f"{p['true']:.4f} ± {p['true_stderr']:.4f} (ambient {p['ambient']:.2f}"
           + (f", closed form {p['closed_form']:.4f})" if p["closed_form"] is not None else ")") for p in probes[:4]},
        "contact profile chi2 / dof vs closed form": f"{profile['chi2']:.1f} / {profile['dof']}",
    }
    summary = (
        f"A sphere and a bowl on a floor (all Lambert, kd = ka = {KD}), rendered (a) with the ambient term "
        f"k_a I_a and (b) under an upper-hemisphere dome of radiance I_a = {I_A:g} with shadow rays (cosine "
        f"sampling, 2 × {spp} spp, {w}×{h} px, seeds from {ctx.seed}). The ambient image is wrong by RMSE "
        f"{stats['rmse']:.3g} ({stats['rmse_noise_corrected']:.3g} after removing the render noise of "
        f"{stats['noise_rms_of_true_render']:.2g}); it always overestimates, most on the {worst[0]} (mean relative "
        f"error {worst[1]['mean_relative_error']:.2f}), in the contact shadow under the sphere and on its "
        f"underside (relative error → 1), and by ½ throughout the bowl (form factor of the aperture). Probes "
        f"({cfg['probe_samples']} samples) match the closed forms within {max_z:.1f} standard errors and the "
        f"contact-shadow profile of a lone sphere gives chi² {profile['chi2']:.1f} for {profile['dof']} points. "
        "Timings in timings.json."
    )
    return {
        "summary": summary,
        "headline": headline,
        "config": {**cfg, "kd": KD, "ka": KD, "I_a": I_A, "sphere_center": SPHERE_C, "bowl_center": BOWL_C,
                   "exposure": EXPOSURE},
        "units": "radiance W m^-2 sr^-1 (sky radiance I_a = 1); errors on the green channel for maps (grey scene)",
        "image_stats": stats,
        "probes": probes,
        "contact_profile": profile,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    s = record["results"]["image_stats"]
    by = s["by_object"]
    return (f"the ambient term overestimates everywhere it differs (RMSE {s['rmse']:.3f}); its relative error "
            f"(ambient − true) / ambient, one minus the visible sky fraction, averages "
            f"{by['bowl']['mean_relative_error']:.2f} in the bowl and {by['sphere']['mean_relative_error']:.2f} on the "
            f"sphere and reaches {max(o['max_relative_error'] for o in by.values()):.2f} in contact shadows")
