"""Does every sampler draw what its pdf says? Chi-square tests, histograms and weights.

1. :func:`radiometry.checks.sampler_chi2` (Mitsuba-style chi-square of
   ``sample`` against ``pdf`` on near-equiprobable cells) for every non-delta
   model at moderate parameters and θo = 0, 30, 60, 80, 89°; the p-values
   are shown against the Šidák-corrected per-test level that gives the whole
   table a family-wise significance of 1 %.
2. Histogram against pdf for a few representative cases: observed and
   expected densities (1/sr) over (φ, cos θ) of the upper hemisphere, and
   the standardized residual, from :func:`radiometry.chi2.chi2_directions`
   on a plain grid uniform in cos θ ∈ [0, 1] and φ (the sphere's z' = 2 cos θ − 1
   bijection, density pdf / 2), with its own p-value.
3. :func:`radiometry.checks.weight_consistency`: the largest relative
   disagreement of ``sample``'s value, pdf and weight with ``eval``, ``pdf``
   and value·cos θi / pdf at the sampled directions (mirror included).
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from radiometry import checks  # noqa: E402
from radiometry.brdfs import make_brdf  # noqa: E402
from radiometry.chi2 import chi2_directions, sidak  # noqa: E402
from radiometry.frames import spherical_direction  # noqa: E402
from radiometry.io import write_json  # noqa: E402

from .lobes import label  # noqa: E402

NAME = "sampling"
DESCRIPTION = "Chi-square p-values of every sampler vs its pdf at θo = 0..89°, histogram-vs-pdf maps, weight consistency"

PRESETS = {
    "quick": {"n": 100_000, "hist_n": 400_000, "hist_grid": (24, 48), "weight_n": 4096,
              "thetas": (0.0, 30.0, 60.0, 80.0, 89.0), "max_models": None, "max_histograms": None},
    "full": {"n": 1_000_000, "hist_n": 4_000_000, "hist_grid": (40, 80), "weight_n": 65536,
             "thetas": (0.0, 30.0, 60.0, 80.0, 89.0), "max_models": None, "max_histograms": None},
    # Tests only: two samplers, one angle, one histogram.
    "tiny": {"n": 2000, "hist_n": 4000, "hist_grid": (6, 12), "weight_n": 64, "thetas": (60.0,),
             "max_models": 2, "max_histograms": 1},
}
PHI_O = 30.0
ALPHA = 0.01

# Moderate parameters: lobes the chi-square cells resolve (roughness >= 0.1, exponents <= 200).
MODERATE = (
    ("lambert", {"kd": 0.8}),
    ("ggx", {"alpha_x": 0.3, "alpha_y": 0.3}),
    ("ggx", {"alpha_x": 0.1, "alpha_y": 0.4}),
    ("beckmann", {"alpha_x": 0.3, "alpha_y": 0.3}),
    ("beckmann", {"alpha_x": 0.1, "alpha_y": 0.4}),
    ("ward", {"kd": 0.2, "ks": 0.6, "alpha_x": 0.1, "alpha_y": 0.3, "variant": "gm"}),
    ("phong", {"kd": 0.3, "ks": 0.5, "n": 20.0}),
    ("phong-normalized", {"kd": 0.3, "ks": 0.5, "n": 20.0}),
    ("blinn-phong", {"kd": 0.3, "ks": 0.5, "n": 80.0}),
    ("ashikhmin-shirley", {"nu": 200.0, "nv": 20.0, "Rs": 0.1, "Rd": 0.5}),
)
# Histogram figures: (index into MODERATE, θo).
HISTOGRAMS = ((2, 60.0), (5, 30.0), (9, 80.0), (8, 89.0))
WEIGHT_MODELS = MODERATE + (("mirror", {"ks": 0.9}),)


def config(ctx) -> dict:
    return PRESETS["quick" if ctx.quick else "full"]


def _wo(theta: float) -> np.ndarray:
    return spherical_direction(np.radians(theta), np.radians(PHI_O))


def _chi2_task(task):
    model, params, theta, n, n_tests, entropy = task
    brdf = make_brdf(model, **params)
    r = checks.sampler_chi2(brdf, _wo(theta), n=n, alpha=ALPHA, n_tests=n_tests,
                            seed=np.random.SeedSequence(entropy))
    d = r.to_dict()
    return {k: d.get(k) for k in ("theta_o", "passed", "p_value", "statistic", "dof", "significance", "reason")}


def _hist_task(task):
    """Plain-grid histogram vs pdf over the upper hemisphere (z' = 2 cos θ − 1)."""
    model, params, theta, n, grid, entropy = task
    brdf = make_brdf(model, **params)
    wo = _wo(theta)

    def sample(u):
        s = brdf.sample(np.broadcast_to(wo, (len(u), 3)), u)
        wi = s.wi
        zp = np.clip(2.0 * wi[:, 2] - 1.0, -1.0, 1.0)
        r = np.sqrt(np.maximum(1.0 - zp * zp, 0.0))
        phi = np.arctan2(wi[:, 1], wi[:, 0])
        return np.stack([r * np.cos(phi), r * np.sin(phi), zp], axis=-1), (s.pdf > 0) & ~np.asarray(s.delta, bool)

    def pdf(d):
        z = 0.5 * (d[..., 2] + 1.0)
        r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
        phi = np.arctan2(d[..., 1], d[..., 0])
        h = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
        return 0.5 * brdf.pdf(np.broadcast_to(wo, h.shape), h)

    n_cos, n_phi = grid
    res = chi2_directions(sample, pdf, n=n, n_cos=n_cos, n_phi=n_phi, alpha=ALPHA,
                          seed=np.random.default_rng(np.random.SeedSequence(entropy)))
    cell = (1.0 / n_cos) * (2.0 * np.pi / n_phi)  # solid angle of a cell on the hemisphere
    return {"observed": res.observed / (n * cell), "expected": res.expected / (n * cell),
            "resid": np.where(res.expected > 0, (res.observed - res.expected) / np.sqrt(np.maximum(res.expected, 1e-300)), 0.0),
            "p_value": float(res.p_value), "statistic": float(res.statistic), "dof": int(res.dof),
            "passed": bool(res.passed), "mass": float(res.mass), "reason": res.reason}


def _map(fn, tasks, ctx):
    jobs = ctx.workers(len(tasks))
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            return list(pool.map(fn, tasks))
    return [fn(t) for t in tasks]


def _pvalue_figure(labels, thetas, table, level):
    nm, nt = len(labels), len(thetas)
    p = np.full((nm, nt), np.nan)
    for i in range(nm):
        for j in range(nt):
            r = table[i][j]
            if r["passed"] is not None and r["p_value"] is not None and np.isfinite(r["p_value"]):
                p[i, j] = max(r["p_value"], 1e-16)
    fig, ax = plt.subplots(figsize=(2.0 + 1.25 * nt, 0.5 * nm + 1.9))
    cmap = plt.get_cmap("viridis").with_extremes(bad="#cccccc")
    im = ax.imshow(np.ma.masked_invalid(p), norm=LogNorm(vmin=1e-6, vmax=1.0), cmap=cmap, aspect="auto")
    for i in range(nm):
        for j in range(nt):
            r = table[i][j]
            if r["passed"] is None:
                txt, colour = "n/a", "k"
            else:
                txt = f"{r['p_value']:.2g}"
                colour = "w" if p[i, j] < 1e-2 else "k"
            ax.text(j, i, txt, ha="center", va="center", fontsize=8, color=colour)
            if r["passed"] is False:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="red", lw=2.5))
    ax.set_xticks(range(nt), [f"{t:g}°" for t in thetas])
    ax.set_yticks(range(nm), labels, fontsize=8)
    ax.set_xlabel(f"θo (φo = {PHI_O:g}°)")
    cb = fig.colorbar(im, ax=ax, pad=0.02)
    cb.set_label("chi-square p-value (log)")
    cb.ax.axhline(level, color="red", lw=2)
    cb.ax.text(1.5, level, f" Šidák level\n {level:.2g}", color="red", fontsize=7, va="center",
               transform=cb.ax.get_yaxis_transform())
    ax.set_title(f"checks.sampler_chi2 p-values; a test fails below the Šidák-corrected level {level:.2g}\n"
                 f"(family-wise α = {ALPHA:g} over {nm * nt} tests; red frame: failed; grey: not resolved)",
                 fontsize=9.5)
    fig.tight_layout()
    return fig


def _hist_figure(cases, hists):
    rows = len(cases)
    fig, axes = plt.subplots(rows, 3, figsize=(13.5, 2.9 * rows + 0.4), squeeze=False)
    extent = (0.0, 360.0, 0.0, 1.0)
    for (lab, theta), h, ax_row in zip(cases, hists, axes):
        vmax = max(float(h["observed"].max()), float(h["expected"].max()), 1e-12)
        # Rows of the chi2 grid run from cos θ' = +1 down: flip so that cos θ increases upward.
        for ax, key, name in ((ax_row[0], "observed", "observed density"), (ax_row[1], "expected", "pdf (cell average)")):
            im = ax.imshow(h[key][::-1], extent=extent, origin="lower", aspect="auto", cmap="magma", vmin=0, vmax=vmax)
            ax.set_title(f"{lab}, θo = {theta:g}°\n{name}", fontsize=7.5)
            cb = fig.colorbar(im, ax=ax, pad=0.01)
            cb.set_label("1/sr", fontsize=7)
            cb.ax.tick_params(labelsize=6.5)
        lim = max(4.0, float(np.abs(h["resid"]).max()))
        im = ax_row[2].imshow(h["resid"][::-1], extent=extent, origin="lower", aspect="auto", cmap="RdBu_r",
                              vmin=-lim, vmax=lim)
        ax_row[2].set_title(f"(obs − exp)/√exp\nχ² = {h['statistic']:.0f}, dof {h['dof']}, p = {h['p_value']:.3g}",
                            fontsize=7.5)
        cb = fig.colorbar(im, ax=ax_row[2], pad=0.01)
        cb.set_label("standardized residual", fontsize=7)
        cb.ax.tick_params(labelsize=6.5)
        for ax in ax_row:
            ax.set_ylabel("cos θi", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.set_xticks([0, 90, 180, 270, 360])
    for ax in axes[-1]:
        ax.set_xlabel("φi (degrees)", fontsize=8)
    fig.suptitle("Histogram of sampled wi against the pdf over the upper hemisphere (cells uniform in cos θ and φ)",
                 fontsize=10.5)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    return fig


def _weight_figure(labels, thetas, werr):
    nm, nt = len(labels), len(thetas)
    keys = ("max_weight_error", "max_pdf_error", "max_value_error")
    short = {"max_weight_error": "w", "max_pdf_error": "p", "max_value_error": "v"}
    fig, ax = plt.subplots(figsize=(3.2 + 1.1 * nt, 0.42 * nm + 1.8))
    floor = 1e-18
    cmap = plt.get_cmap("magma").with_extremes(bad="#d9d9d9")
    m = np.array([[max(werr[i][j][k] for k in keys) for j in range(nt)] for i in range(nm)])
    im = ax.imshow(np.ma.masked_where(m == 0, np.clip(m, floor, 1.0)), norm=LogNorm(vmin=floor, vmax=1e-6),
                   cmap=cmap, aspect="auto")
    for i in range(nm):
        for j in range(nt):
            v = m[i, j]
            if v == 0:
                txt = "0"
            else:
                worst = max(keys, key=lambda k: werr[i][j][k])
                txt = f"{v:.0e} ({short[worst]})"
            nonfinite = werr[i][j]["nonfinite"]
            if nonfinite:
                txt += f"\n{nonfinite} non-finite"
            ax.text(j, i, txt, ha="center", va="center", fontsize=7, color="k" if v == 0 or v > 1e-12 else "w")
    ax.set_xticks(range(nt), [f"{t:g}°" for t in thetas], fontsize=8)
    ax.set_xlabel(f"θo (φo = {PHI_O:g}°)")
    ax.set_yticks(range(nm), labels, fontsize=7.5)
    fig.colorbar(im, ax=ax, pad=0.02).set_label("max relative error (grey: exactly 0)", fontsize=8)
    ax.set_title("checks.weight_consistency: max relative disagreement of sample() with\n"
                 "value·cos θi/pdf (w), pdf(wo, wi) (p) and eval(wo, wi) (v); must be ≤ 1e-8", fontsize=9)
    fig.tight_layout()
    return fig


def run(ctx) -> dict:
    cfg = config(ctx)
    thetas = tuple(cfg["thetas"])
    times = {}
    moderate = MODERATE[: cfg["max_models"]]
    labels = [label(n, p) for n, p in moderate]
    n_tests = len(moderate) * len(thetas)
    level = sidak(ALPHA, n_tests)

    t0 = time.perf_counter()
    tasks = [(n, p, t, cfg["n"], n_tests, [ctx.seed, i, j])
             for i, (n, p) in enumerate(moderate) for j, t in enumerate(thetas)]
    flat = _map(_chi2_task, tasks, ctx)
    table = [flat[i * len(thetas):(i + 1) * len(thetas)] for i in range(len(moderate))]
    times["chi2"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    cases = [(i, t) for i, t in HISTOGRAMS][: cfg["max_histograms"]]
    htasks = [(MODERATE[i][0], MODERATE[i][1], t, cfg["hist_n"], cfg["hist_grid"], [ctx.seed, 1000 + k])
              for k, (i, t) in enumerate(cases)]
    hists = _map(_hist_task, htasks, ctx)
    times["histograms"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    weight_models = WEIGHT_MODELS if cfg["max_models"] is None else WEIGHT_MODELS[: cfg["max_models"]] + WEIGHT_MODELS[-1:]
    wlabels = [label(n, p) for n, p in weight_models]
    werr = []
    for i, (n, p) in enumerate(weight_models):
        brdf = make_brdf(n, **p)
        row = []
        for j, t in enumerate(thetas):
            r = checks.weight_consistency(brdf, _wo(t), n=cfg["weight_n"], seed=np.random.SeedSequence([ctx.seed, 2000 + i, j]))
            row.append(r.to_dict())
        werr.append(row)
    times["weights"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    ctx.figure(_pvalue_figure(labels, thetas, table, level), "pvalues",
               f"Chi-square p-values of every non-delta sampler (moderate parameters) at θo = "
               f"{', '.join(f'{t:g}' for t in thetas)}° from checks.sampler_chi2 ({cfg['n']} samples each); a test "
               f"fails below the Šidák level {level:.2g} (family-wise 1 % over {n_tests} tests).")
    ctx.figure(_hist_figure([(label(*MODERATE[i]), t) for i, t in cases], hists), "histograms",
               "Observed density of sampled directions against the pdf (cell averages, 1/sr) over (φ, cos θ) of the "
               f"upper hemisphere for {len(cases)} representative cases ({cfg['hist_n']} samples, "
               f"{cfg['hist_grid'][0]}×{cfg['hist_grid'][1]} cells), and the standardized residual with the "
               "chi-square p-value of this plain grid.")
    ctx.figure(_weight_figure(wlabels, thetas, werr), "weights",
               "Largest relative disagreement of sample()'s weight, pdf and value with value·cos θi/pdf, pdf() and "
               f"eval() at {cfg['weight_n']} sampled directions per cell (checks.weight_consistency), the largest of "
               "the three per cell; grey cells agree to the last bit.")
    times["figures"] = time.perf_counter() - t0
    write_json(ctx.out / "timings.json", {"seconds": times})

    def clean(r):
        out = dict(r)
        for k in ("p_value", "statistic"):
            v = out.get(k)
            out[k] = None if v is None or not np.isfinite(v) else float(v)
        return out

    tested = [r for row in table for r in row if r["passed"] is not None]
    failed = [dict(clean(r), model=labels[i]) for i, row in enumerate(table) for r in row if r["passed"] is False]
    unresolved = [dict(clean(r), model=labels[i]) for i, row in enumerate(table) for r in row if r["passed"] is None]
    pmin = min((r["p_value"] for r in tested), default=None)
    worst_w = max(max(c["max_weight_error"], c["max_pdf_error"], c["max_value_error"]) for row in werr for c in row)
    headline = {
        "chi2 tests passed": f"{sum(r['passed'] for r in tested)} of {len(tested)} (not resolved: {len(unresolved)})",
        "smallest p-value": None if pmin is None else float(f"{pmin:.3g}"),
        "Šidák per-test level": float(f"{level:.3g}"),
        "largest weight/pdf/value disagreement": float(f"{worst_w:.3g}"),
    }
    return {
        "summary": (
            f"Chi-square tests (checks.sampler_chi2, {cfg['n']} samples) of {len(moderate)} non-delta samplers at "
            f"moderate parameters and θo = {', '.join(f'{t:g}' for t in thetas)}°, judged at the Šidák level "
            f"{level:.2g} (family-wise 1 %); histogram-vs-pdf maps over (φ, cos θ) for {len(cases)} cases; and "
            "checks.weight_consistency of sample() against eval()/pdf() for every model."
        ),
        "headline": headline,
        "thetas": list(thetas),
        "phi_o": PHI_O,
        "significance": level,
        "chi2": {labels[i]: [clean(r) for r in row] for i, row in enumerate(table)},
        "failed": failed,
        "unresolved": unresolved,
        "histograms": [{"model": label(*MODERATE[i]), "theta_o": t, "p_value": h["p_value"], "statistic": h["statistic"],
                        "dof": h["dof"], "passed": h["passed"], "mass": h["mass"],
                        "max_abs_residual": float(np.abs(h["resid"]).max())} for (i, t), h in zip(cases, hists)],
        "weights": {wlabels[i]: row for i, row in enumerate(werr)},
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    tested = [r for rows in res["chi2"].values() for r in rows if r["passed"] is not None]
    worst = max(max(c["max_weight_error"], c["max_pdf_error"], c["max_value_error"])
                for rows in res["weights"].values() for c in rows)
    weights = ("sample weights equal eval·cos/pdf exactly" if worst == 0 else
               f"sample weights agree with eval·cos/pdf to {worst:.1g} (relative)")
    return (f"{sum(r['passed'] for r in tested)} of {len(tested)} chi-square tests pass at the Šidák level "
            f"{res['significance']:.1g} (family-wise 1 %), {len(res['unresolved'])} unresolved; {weights}")
