"""Helmholtz reciprocity of every model: relative error maps f(wo, wi) vs f(wi, wo).

For each representative parameter set of :mod:`experiments.lobes` the
relative asymmetry

    e(wo, wi) = |f(wo, wi) − f(wi, wo)| / max(f(wo, wi), f(wi, wo))

(0 where both vanish) is mapped on a log colour scale

* over (θi, θo) in the plane of incidence (Δφ = 180°, wo at φo = 30° so the
  anisotropic models see both tangent axes), and
* over (θi, Δφ) for θo = 60°.

Reciprocal models should show rounding-level errors (≲ 1e-15, or exactly 0),
the classic Phong lobe (f ∝ cos^n α / cos θi) an error 1 − cos θ< / cos θ>
of order 1 near grazing. Every parameter set of every model's ``examples()``
is then checked with :func:`radiometry.checks.reciprocity` over the
adversarial and random pairs of :func:`radiometry.checks.direction_pairs`,
against the model's RECIPROCAL claim.
"""

from __future__ import annotations

import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from radiometry import checks  # noqa: E402
from radiometry.brdfs import MODELS, Flags  # noqa: E402
from radiometry.frames import spherical_direction  # noqa: E402
from radiometry.io import write_json  # noqa: E402

from .lobes import _grid_shape, _title, representative  # noqa: E402

NAME = "reciprocity"
DESCRIPTION = "Relative reciprocity error maps |f(wo,wi) − f(wi,wo)| / max over (θi, θo) and Δφ for every model"

PRESETS = {
    "quick": {"n_theta": 90, "n_phi": 90, "n_random": 4096, "models": None, "examples": None},
    "full": {"n_theta": 360, "n_phi": 360, "n_random": 65536, "models": None, "examples": None},
    # Tests only: three map models (Lambert, mirror, classic Phong), two example sets per model.
    "tiny": {"n_theta": 8, "n_phi": 8, "n_random": 64, "models": (0, 1, 6), "examples": 2},
}
PHI_O = 30.0
THETA_O_SLICE = 60.0
# Errors are drawn on [FLOOR, 1]; exact zeros are drawn at FLOOR.
FLOOR = 1e-18
RTOL = 1e-9  # checks.reciprocity's rounding tolerance
ZERO_COLOUR = "#d9d9d9"


def config(ctx) -> dict:
    return PRESETS["quick" if ctx.quick else "full"]


def relative_asymmetry(brdf, wo, wi) -> np.ndarray:
    """e(wo, wi) per pair, largest channel for RGB; 0 where both values are 0."""
    fwd = np.asarray(brdf.eval(wo, wi), dtype=np.float64)
    rev = np.asarray(brdf.eval(wi, wo), dtype=np.float64)
    den = np.maximum(np.abs(fwd), np.abs(rev))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(den > 0, np.abs(fwd - rev) / np.where(den > 0, den, 1.0), 0.0)
    return e.max(axis=-1) if e.ndim == wo.ndim else e


def maps(brdf, n_theta: int, n_phi: int) -> dict:
    """The two error maps of one model and their axes (degrees)."""
    th = np.linspace(0.0, 90.0, n_theta + 1)
    th = 0.5 * (th[1:] + th[:-1])  # cell centres, 0 < θ < 90
    ti, to = np.meshgrid(th, th, indexing="xy")  # rows: θo, columns: θi
    wo = spherical_direction(np.radians(to), np.radians(PHI_O))
    wi = spherical_direction(np.radians(ti), np.radians(PHI_O + 180.0))
    plane = relative_asymmetry(brdf, wo, wi)
    dphi = np.linspace(0.0, 360.0, n_phi + 1)
    dphi = 0.5 * (dphi[1:] + dphi[:-1])
    ti2, dp = np.meshgrid(th, dphi, indexing="xy")  # rows: Δφ, columns: θi
    wo2 = np.broadcast_to(spherical_direction(np.radians(THETA_O_SLICE), np.radians(PHI_O)), ti2.shape + (3,))
    wi2 = spherical_direction(np.radians(ti2), np.radians(PHI_O + dp))
    slice_ = relative_asymmetry(brdf, wo2, wi2)
    return {"theta": th, "dphi": dphi, "plane": plane, "slice": slice_}


def _map_figure(models, data, key, title, xlabel, ylabel, extent):
    rows, cols = _grid_shape(len(models))
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 3.0 * rows + 0.8), sharex=True, sharey=True)
    axes = np.atleast_1d(axes).ravel()
    norm = LogNorm(vmin=FLOOR, vmax=1.0)
    cmap = plt.get_cmap("magma").with_extremes(bad=ZERO_COLOUR)
    im = None
    for ax, (lab, brdf) in zip(axes, models):
        e = data[lab][key]
        shown = np.ma.masked_where(e == 0, np.clip(e, FLOOR, 1.0))
        im = ax.imshow(shown, origin="lower", extent=extent, aspect="auto", norm=norm, cmap=cmap,
                       interpolation="nearest")
        zero = float(np.mean(e == 0))
        note = "δ lobe: eval ≡ 0" if brdf.is_delta else f"max {e.max():.2g}; exact 0: {100 * zero:.0f} %"
        ax.set_title(f"{_title(lab)}\n{note}", fontsize=7.5)
        ax.tick_params(labelsize=7)
    for ax in axes[len(models):]:
        ax.axis("off")
    for ax in axes[(rows - 1) * cols:]:
        ax.set_xlabel(xlabel, fontsize=8)
    for ax in axes[::cols]:
        ax.set_ylabel(ylabel, fontsize=8)
    fig.suptitle(title, fontsize=10.5)
    fig.tight_layout(rect=(0, 0, 0.92, 0.96))
    cax = fig.add_axes((0.93, 0.12, 0.012, 0.74))
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("relative asymmetry (light grey: exactly 0)", fontsize=8)
    return fig


def _strip_figure(per_set):
    names = list(MODELS)
    fig, ax = plt.subplots(figsize=(8.5, 0.45 * len(names) + 1.4))
    rng = np.random.default_rng(0)  # vertical jitter only; no result depends on it
    for y, name in enumerate(names):
        rows = [r for r in per_set if r["model"] == name]
        for r in rows:
            x = _error_value(r)
            colour = "tab:blue" if r["claimed"] else "tab:red"
            marker = ">" if r["nonfinite"] else ("X" if r["claimed"] and not r["reciprocal"] else "o")
            ax.scatter(x, y + rng.uniform(-0.18, 0.18), s=22, color=colour, marker=marker, alpha=0.8,
                       edgecolor="none")
    ax.axvline(RTOL, color="k", ls="--", lw=0.8)
    ax.text(RTOL, len(names) - 0.4, " rounding tolerance 1e-9", fontsize=7.5, va="bottom")
    ax.set_xscale("log")
    ax.set_xlim(FLOOR / 3, 3.0)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_ylim(-0.6, len(names) - 0.1)
    ax.set_xlabel(f"max relative asymmetry over checks.direction_pairs (exact 0 drawn at {FLOOR:g})", fontsize=8.5)
    ax.scatter([], [], color="tab:blue", label="claims RECIPROCAL")
    ax.scatter([], [], color="tab:red", label="no claim")
    ax.scatter([], [], color="0.3", marker="X", label="claimed but not reciprocal")
    ax.scatter([], [], color="0.3", marker=">", label="non-finite f_r (drawn at 2)")
    ax.legend(fontsize=7.5, loc="lower right")
    ax.grid(alpha=0.3, axis="x")
    ax.set_title("checks.reciprocity for every parameter set of every model's examples()", fontsize=10)
    fig.tight_layout()
    return fig


def _json_float(x):
    """A float, or the string "inf"/"nan" (results.json refuses non-finite numbers)."""
    x = float(x)
    return x if np.isfinite(x) else str(x)


def _error_value(r) -> float:
    """Plot position of a per-set error: non-finite values go to the right edge."""
    return 2.0 if r["nonfinite"] else max(float(r["max_relative_error"]), FLOOR)


def run(ctx) -> dict:
    cfg = config(ctx)
    times = {}
    models = representative(cfg["models"])
    t0 = time.perf_counter()
    data = {lab: maps(b, cfg["n_theta"], cfg["n_phi"]) for lab, b in models}
    times["maps"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    per_set = []
    for name, cls in MODELS.items():
        for k, params in enumerate(cls.examples()[: cfg["examples"]]):
            brdf = cls(**params)
            r = checks.reciprocity(brdf, n_random=cfg["n_random"], seed=ctx.seed)
            claimed = bool(brdf.flags & Flags.RECIPROCAL)
            d = r.to_dict()
            per_set.append({"model": name, "example": k, "params": brdf.params(), "claimed": claimed,
                            "max_relative_error": _json_float(d["max_relative_error"]),
                            "nonfinite": not np.isfinite(d["max_relative_error"]),
                            "wo": d["wo"], "wi": d["wi"], "forward": _json_float(d["forward"]),
                            "reverse": _json_float(d["reverse"]), "pairs": d["pairs"], "reciprocal": d["reciprocal"]})
    times["checks"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    ctx.figure(_map_figure(models, data, "plane",
                           f"Relative reciprocity error in the plane of incidence (φo = {PHI_O:g}°, φi = φo + 180°)",
                           "θi (degrees)", "θo (degrees)", (0, 90, 0, 90)), "plane",
               "Relative asymmetry |f(wo,wi) − f(wi,wo)| / max over (θi, θo) in the plane of incidence, log colour "
               "scale: the reciprocal models are exactly symmetric or within a few ulp; the classic Phong lobe's "
               "1/cos θi makes it asymmetric by 1 − cos θ> / cos θ< wherever the glossy term dominates.")
    ctx.figure(_map_figure(models, data, "slice",
                           f"Relative reciprocity error over (θi, Δφ) at θo = {THETA_O_SLICE:g}° (φo = {PHI_O:g}°)",
                           "θi (degrees)", "Δφ = φi − φo (degrees)", (0, 90, 0, 360)), "slice",
               f"The same error over (θi, Δφ) for θo = {THETA_O_SLICE:g}°: the Phong asymmetry follows its lobe "
               "around the mirror direction (Δφ = 180°) and vanishes at θi = θo; everything else stays at rounding.")
    ctx.figure(_strip_figure(per_set), "checks",
               "checks.reciprocity over the adversarial and random direction pairs for every parameter set of every "
               "model's examples() (blue: the model claims RECIPROCAL; crosses: the check contradicts the claim; "
               "triangles: f_r itself is non-finite at some pair); the classic Phong sets (no claim) are "
               "asymmetric by O(1).")
    times["figures"] = time.perf_counter() - t0
    write_json(ctx.out / "timings.json", {"seconds": times})

    per_model = {}
    for lab, b in models:
        d = data[lab]
        per_model[lab] = {
            "model": type(b).name, "params": b.params(), "claimed": bool(b.flags & Flags.RECIPROCAL),
            "plane_max": float(d["plane"].max()), "plane_median": float(np.median(d["plane"])),
            "plane_exact_zero_fraction": float(np.mean(d["plane"] == 0)),
            "slice_max": float(d["slice"].max()), "slice_median": float(np.median(d["slice"])),
        }
    claimed = [r for r in per_set if r["claimed"]]
    unclaimed = [r for r in per_set if not r["claimed"]]
    worst_claimed = max(claimed, key=_error_value)
    contradictions = [r for r in per_set if r["claimed"] and not r["reciprocal"]]
    headline = {
        "worst claimed-reciprocal error": f"{_error_value(worst_claimed):.3g} ({worst_claimed['model']})"
        if not worst_claimed["nonfinite"] else f"non-finite f_r ({worst_claimed['model']})",
        "claimed sets failing": f"{len(contradictions)} of {len(claimed)} "
                                f"({', '.join(sorted({r['model'] for r in contradictions})) or 'none'})",
        "unclaimed sets found non-reciprocal": f"{sum(not r['reciprocal'] for r in unclaimed)} of {len(unclaimed)}",
    }
    for lab, b in models:
        if type(b).name == "phong":
            headline["classic phong max error (plane map)"] = round(per_model[lab]["plane_max"], 4)
    recip = [v["plane_max"] for v in per_model.values() if v["claimed"]]
    if recip:
        headline["claimed-reciprocal models, max error on the maps"] = float(f"{max(recip):.3g}")
    return {
        "summary": (
            "Relative reciprocity error |f(wo,wi) − f(wi,wo)| / max maps for one representative set of every "
            f"model over (θi, θo) in the plane of incidence and over (θi, Δφ) at θo = {THETA_O_SLICE:g}° "
            f"({cfg['n_theta']}² and {cfg['n_theta']}×{cfg['n_phi']} cells, log colour scale), plus "
            f"checks.reciprocity over {per_set[0]['pairs']} adversarial and random pairs for all "
            f"{len(per_set)} example parameter sets, against each model's RECIPROCAL claim."
        ),
        "headline": headline,
        "maps": per_model,
        "examples": per_set,
        "contradictions": contradictions,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    claimed = [r for r in res["examples"] if r["claimed"]]
    failing = [r for r in claimed if not r["reciprocal"]]
    worst = max(r["max_relative_error"] for r in claimed)
    maps = res["maps"].values()
    on_maps = max(max(m["plane_max"], m["slice_max"]) for m in maps if m["claimed"])
    unclaimed = max((max(m["plane_max"], m["slice_max"]), m["model"]) for m in maps if not m["claimed"])
    errors = ("exactly reciprocal (relative error 0) over the adversarial pairs and on the maps"
              if worst == 0 and on_maps == 0 else
              f"worst relative error {worst:.1g} over the adversarial pairs and {on_maps:.1g} on the maps")
    return (f"{len(failing)} of {len(claimed)} claimed-reciprocal parameter sets fail, {errors}; `{unclaimed[1]}` "
            f"(reciprocity not claimed) is off by up to {unclaimed[0]:.0%}")
