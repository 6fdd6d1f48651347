"""Which BRDF parameters explain these measurements, with what uncertainty?

A virtual photon-counting gonioreflectometer (:mod:`radiometry.gonio`)
measures an anisotropic GGX sample with known roughness (αx ≠ αy) and
Fresnel F0; :func:`radiometry.fit.fit` infers the parameters back with
emcee (Poisson likelihood). The experiment reports

* recovery: posterior medians and 68 % / 95 % credible intervals against
  the truth, the corner plot and the posterior-predictive lobes;
* calibration: how often the intervals contain the truth over independent
  simulated data sets (nominal 68 % and 95 %, with Clopper-Pearson 95 %
  confidence intervals on the observed coverage);
* misspecification: isotropic Blinn-Phong fitted to the same data, ranked
  against GGX by WAIC (Watanabe 2010) with BIC alongside, and its misfit at
  grazing angles as the RMS standardized residual there; each fit's
  chi-square per degree of freedom and posterior predictive p-value
  (Gelman, Meng & Stern 1996), which flags Blinn-Phong as misspecified,
  and the p-values of the calibration fits;
* cost: seconds per 1000 log-probability evaluations of each model and the
  share spent building models (one validated model per walker).

References
----------
Foreman-Mackey et al. (2013), PASP 125(925) (emcee); Goodman & Weare (2010),
CAMCoS 5(1); Watanabe (2010), JMLR 11 (WAIC); Clopper & Pearson (1934),
Biometrika 26(4).
"""

from __future__ import annotations

import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from radiometry import gonio
from radiometry.brdfs import make_brdf
from radiometry.fit import ConvergenceWarning, FitModel, MisspecificationWarning, compare, fit
from radiometry.io import write_json

NAME = "fit"
DESCRIPTION = "emcee inference of BRDF parameters from a virtual gonioreflectometer: recovery, calibration, misspecification"

TRUTH = {"alpha_x": 0.1, "alpha_y": 0.3, "F0": 0.9}
# 1 µs exposures give ~270 counts per unit f_r at normal incidence: a few
# counts far from the lobe, thousands at its peak.
EXPOSURE = 1e-6
# Rows with θo or θi at or beyond this are "grazing" for the misfit measure.
GRAZING_DEG = 70.0
LEVELS = (0.68, 0.95)

PRESETS = {
    "quick": {
        "axes": {"theta_i": (20.0, 45.0, 70.0), "phi_i": (0.0, 90.0),
                 "theta_o": tuple(np.linspace(0.0, 80.0, 9)), "phi_o": (0.0, 90.0, 180.0, 270.0)},
        "walkers": 12, "steps": 2500, "datasets": 10, "coverage_walkers": 12, "coverage_steps": 600,
    },
    "full": {
        "axes": gonio.DEFAULT_AXES,
        "walkers": 32, "steps": 4000, "datasets": 100, "coverage_walkers": 16, "coverage_steps": 1500,
    },
}


def _coverage_one(job):
    """One calibration data set: simulate, fit, and which intervals contain the truth."""
    angles, data_seed, fit_seed, walkers, steps = job
    table = gonio.measure(make_brdf("ggx", **TRUTH), angles, noise="poisson", exposure=EXPOSURE, seed=data_seed)
    with warnings.catch_warnings():
        # Short chains by design; their convergence is reported, not fatal.
        warnings.simplefilter("ignore", ConvergenceWarning)
        # Recorded in the results as the p-values of these fits.
        warnings.simplefilter("ignore", MisspecificationWarning)
        r = fit(table, FitModel("ggx"), walkers=walkers, steps=steps, seed=fit_seed, map_starts=2, waic_draws=10)
    covered = {f"{n}@{lv}": bool(r.interval(n, lv)[0] <= v <= r.interval(n, lv)[1])
               for n, v in TRUTH.items() for lv in LEVELS}
    z = {n: (r.summary[n]["median"] - v) / r.summary[n]["sd"] for n, v in TRUTH.items()}
    return covered, z, r.diagnostics["converged"], r.goodness_of_fit["ppc_p_value"]


def _grazing_rms(result, table, seed) -> dict:
    """RMS standardized posterior-predictive residual at grazing and other rows."""
    res = result.predict(table, seed=seed)["residual"]
    ang = table.angles_deg()
    grazing = (ang[:, 0] >= GRAZING_DEG) | (ang[:, 2] >= GRAZING_DEG)
    rms = lambda m: float(np.sqrt(np.mean(res[m] ** 2)))  # noqa: E731
    return {"grazing": rms(grazing), "other": rms(~grazing), "grazing_rows": int(grazing.sum())}


def _summary_of(result, truth=None) -> dict:
    out = {}
    for name, s in result.summary.items():
        entry = {k: s[k] for k in ("median", "mean", "sd", "p2.5", "p16", "p84", "p97.5")}
        if truth and name in truth:
            entry["truth"] = truth[name]
            entry["z"] = (s["median"] - truth[name]) / s["sd"]
        out[name] = entry
    return out


def _coverage_figure(z, coverage, datasets):
    fig = Figure(figsize=(11, 3.4), layout="constrained")
    axes = fig.subplots(1, len(z) + 1)
    grid = np.linspace(-4, 4, 200)
    for ax, (name, values) in zip(axes, z.items()):
        ax.hist(values, bins=max(5, datasets // 5), density=True, histtype="stepfilled", alpha=0.4)
        ax.plot(grid, stats.norm.pdf(grid), "k-", lw=1, label="N(0, 1)")
        ax.set_title(f"{name}: (median − truth) / sd")
        ax.legend(fontsize=7)
    ax = axes[-1]
    labels = list(coverage)
    obs = [coverage[k]["observed"] for k in labels]
    err = np.array([[o - coverage[k]["ci95"][0], coverage[k]["ci95"][1] - o] for o, k in zip(obs, labels)]).T
    ax.errorbar(range(len(labels)), obs, yerr=err, fmt="o", capsize=3)
    for k, label in enumerate(labels):
        ax.plot([k - 0.3, k + 0.3], [coverage[label]["nominal"]] * 2, "r-")
    ax.set_xticks(range(len(labels)), labels, rotation=60, fontsize=7)
    ax.set_ylabel("coverage (red: nominal)")
    ax.set_title(f"interval coverage over {datasets} data sets")
    return fig


def run(ctx) -> dict:
    preset = PRESETS["quick" if ctx.quick else "full"]
    seeds = np.random.SeedSequence(ctx.seed)
    data_seed, ggx_seed, bp_seed, pred_seed, cov_seed = (int(s.generate_state(1)[0]) for s in seeds.spawn(5))
    angles = gonio.grid(**preset["axes"])
    table = gonio.measure(make_brdf("ggx", **TRUTH), angles, noise="poisson", exposure=EXPOSURE, seed=data_seed)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        warnings.simplefilter("always", MisspecificationWarning)
        ggx = fit(table, FitModel("ggx"), walkers=preset["walkers"], steps=preset["steps"], seed=ggx_seed)
        bp = fit(table, FitModel("blinn-phong"), walkers=preset["walkers"], steps=preset["steps"], seed=bp_seed)
    convergence_warnings = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
    misspecification_warnings = [str(w.message) for w in caught if issubclass(w.category, MisspecificationWarning)]
    ranking = compare(ggx, bp)

    ctx.figure(ggx.corner_figure(truths=TRUTH), "corner_ggx",
               f"GGX posterior from {len(table)} photon-count readings; blue lines: the true "
               f"αx = {TRUTH['alpha_x']}, αy = {TRUTH['alpha_y']}, F0 = {TRUTH['F0']} (log10 for the roughness).")
    ctx.figure(ggx.predictive_figure(table, seed=pred_seed), "predictive_ggx",
               "GGX fit: data, posterior median and 68/95 % posterior-predictive bands in the planes of "
               "incidence φi = 0° (smooth direction) and 90° (rough); residuals of every row below.")
    ctx.figure(bp.predictive_figure(table, seed=pred_seed), "predictive_blinn_phong",
               "Isotropic Blinn-Phong fitted to the same anisotropic GGX data: one lobe width for both planes, "
               "no Fresnel or masking, so the residuals grow at grazing angles.")

    jobs = []
    for child in np.random.SeedSequence(cov_seed).spawn(preset["datasets"]):
        d, f = child.generate_state(2)
        jobs.append((angles, int(d), int(f), preset["coverage_walkers"], preset["coverage_steps"]))
    workers = ctx.workers(len(jobs))
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            outcomes = list(pool.map(_coverage_one, jobs))
    else:
        outcomes = [_coverage_one(j) for j in jobs]
    m = len(outcomes)
    coverage = {}
    for key in outcomes[0][0]:
        k = sum(o[0][key] for o in outcomes)
        ci = stats.binomtest(k, m, float(key.split("@")[1])).proportion_ci(0.95, method="exact")
        coverage[key] = {"covered": k, "datasets": m, "observed": k / m,
                         "nominal": float(key.split("@")[1]), "ci95": [ci.low, ci.high]}
    z = {n: [o[1][n] for o in outcomes] for n in TRUTH}
    ctx.figure(_coverage_figure(z, coverage, m), "coverage",
               f"Calibration over {m} independent simulated data sets: standardized errors of the GGX "
               "posterior medians against N(0, 1), and the observed coverage of the 68 % and 95 % intervals "
               "with exact 95 % binomial confidence intervals.")

    grazing = {"ggx": _grazing_rms(ggx, table, pred_seed), "blinn-phong": _grazing_rms(bp, table, pred_seed)}
    rows = {r["model"]: r for r in ranking.rows}
    inside95 = all(ggx.interval(n, 0.95)[0] <= v <= ggx.interval(n, 0.95)[1] for n, v in TRUTH.items())
    pooled95 = np.mean([c["observed"] for k, c in coverage.items() if k.endswith("@0.95")])
    pooled68 = np.mean([c["observed"] for k, c in coverage.items() if k.endswith("@0.68")])
    timing = {name: {k: r.timing[k] for k in ("seconds_per_1000_evals", "construct_fraction", "total_seconds")}
              for name, r in (("ggx", ggx), ("blinn-phong", bp))}
    summary = (
        f"GGX parameters fitted to {len(table)} simulated photon-count readings are recovered "
        f"({'all' if inside95 else 'not all'} true values inside the 95 % intervals; "
        f"αx = {ggx.summary['alpha_x']['median']:.4f}, αy = {ggx.summary['alpha_y']['median']:.4f}, "
        f"F0 = {ggx.summary['F0']['median']:.4f}). Over {m} data sets the 68 % and 95 % intervals cover the "
        f"truth {pooled68:.0%} and {pooled95:.0%} of the time (pooled over parameters). Blinn-Phong, which "
        f"cannot be anisotropic, is worse by ΔWAIC = {rows['blinn-phong']['delta']:.0f} "
        f"(± {rows['blinn-phong']['delta_se']:.0f}); its RMS standardized residual is "
        f"{grazing['blinn-phong']['grazing']:.1f} at grazing angles (≥ {GRAZING_DEG:g}°) against "
        f"{grazing['blinn-phong']['other']:.1f} elsewhere (GGX: {grazing['ggx']['grazing']:.2f} / "
        f"{grazing['ggx']['other']:.2f}). Wall times (ms per log-probability per walker, totals) are in "
        f"timings.json, kept out of this file so equal seeds give equal results."
    )
    headline = {
        "alpha_x": f"{ggx.summary['alpha_x']['median']:.4f} [{ggx.summary['alpha_x']['p2.5']:.4f}, "
                   f"{ggx.summary['alpha_x']['p97.5']:.4f}] (true {TRUTH['alpha_x']})",
        "alpha_y": f"{ggx.summary['alpha_y']['median']:.4f} [{ggx.summary['alpha_y']['p2.5']:.4f}, "
                   f"{ggx.summary['alpha_y']['p97.5']:.4f}] (true {TRUTH['alpha_y']})",
        "coverage 68 % / 95 %": f"{pooled68:.0%} / {pooled95:.0%} over {m} data sets",
        "ΔWAIC Blinn-Phong − GGX": f"{rows['blinn-phong']['delta']:.0f} ± {rows['blinn-phong']['delta_se']:.0f}",
        "grazing RMS residual (Blinn-Phong / GGX)":
            f"{grazing['blinn-phong']['grazing']:.1f} / {grazing['ggx']['grazing']:.2f}",
    }
    write_json(ctx.out / "timings.json", {"fit": timing})
    return {
        "summary": summary,
        "headline": headline,
        "truth": TRUTH,
        "data": {"rows": len(table), "noise": "poisson", "exposure_s": EXPOSURE, "dropped": table.meta["dropped"],
                 "axes_deg": {k: list(v) for k, v in preset["axes"].items()}},
        "settings": {k: preset[k] for k in ("walkers", "steps", "datasets", "coverage_walkers", "coverage_steps")},
        "ggx": {"posterior": _summary_of(ggx, TRUTH), "map": ggx.map, "corr": ggx.corr.tolist(),
                "criteria": ggx.criteria, "diagnostics": ggx.diagnostics, "all_inside_95": inside95,
                "goodness_of_fit": ggx.goodness_of_fit, "held": ggx.fit_model.held},
        "blinn_phong": {"posterior": _summary_of(bp), "map": bp.map, "criteria": bp.criteria,
                        "diagnostics": bp.diagnostics, "notes": bp.fit_model.notes,
                        "goodness_of_fit": bp.goodness_of_fit, "held": bp.fit_model.held},
        "comparison": ranking.to_dict(),
        "criterion": "waic (BIC and AIC alongside)",
        "grazing_rms_residual": grazing,
        "coverage": coverage,
        "coverage_converged_fraction": float(np.mean([o[2] for o in outcomes])),
        "convergence_warnings": convergence_warnings,
        "misspecification_warnings": misspecification_warnings,
        "coverage_ppc_p_values": [o[3] for o in outcomes],
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    ax = res["ggx"]["posterior"]["alpha_x"]
    bp = next(r for r in res["comparison"]["rows"] if r["model"] == "blinn-phong")
    g = res["grazing_rms_residual"]
    inside = "inside" if res["ggx"]["all_inside_95"] else "not all inside"
    return (f"true GGX parameters {inside} the 95 % intervals (αx {ax['median']:.4f} [{ax['p2.5']:.4f}, "
            f"{ax['p97.5']:.4f}]); Blinn-Phong worse by ΔWAIC {bp['delta']:.0f} ± {bp['delta_se']:.0f} and misfits "
            f"grazing angles (RMS standardized residual {g['blinn-phong']['grazing']:.1f} vs "
            f"{g['ggx']['grazing']:.2f} for GGX)")
