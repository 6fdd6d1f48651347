"""RMSE against sample count for every estimator × point set, with fitted slopes.

At four probe configurations (a surface point with a BRDF under a
hemispherical light, nothing occluding) each reflected-radiance estimator
of :mod:`radiometry.estimators` (uniform, cosine, BRDF, light sampling,
MIS) is driven by each point set of :mod:`radiometry.samplers`
(independent, stratified, Sobol), and the RMSE of the luminance of the
estimate against a reference is measured over independent replicates at
sample counts N = 2^k. A straight line fitted to log RMSE against log N
gives the convergence rate (−1/2 for plain Monte Carlo; steeper for
stratified and randomized quasi-Monte Carlo points on smooth integrands).

How each curve is made
----------------------
* **independent** points: one progressive run of
  :func:`radiometry.probe.probe_progress` per replicate; its running mean
  after N samples is the N-sample estimate, so one run yields the whole
  curve.
* **stratified** and **sobol** points: a progressive run cannot give these
  curves, because ``probe_progress`` draws each chunk as a fresh randomized
  point set, so after k chunks its estimate is the mean of k independent
  chunk-sized sets and converges as N^-1/2 beyond the first chunk (shown
  for Sobol as a dotted line). The N-point rate needs one randomized set of
  N points per estimate: the experiment shades such sets with
  :func:`radiometry.estimators.shade`, the function the probe calls.
* **reference**: the strategy with the smallest variance per sample
  (measured with :func:`experiments.estimator_variance.measure`), driven by
  scrambled Sobol sets of 16 N_max points from a seed no curve uses; its
  standard error is the spread of those sets' means.

The dashed lines in the independent panels are sqrt(σ²/N) with σ² the
per-sample variance from :func:`experiments.estimator_variance.measure`:
the prediction the measured curves must follow.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from radiometry.estimators import HEMI_DIMS, STRATEGIES, Plan, make_surface, shade
from radiometry.io import write_json
from radiometry.lights import luminance
from radiometry.probe import probe_progress
from radiometry.samplers import KINDS, points
from radiometry.scene import parse_scene

from .estimator_variance import measure
from experiments.runner import derive_seed

NAME = "convergence"
DESCRIPTION = "RMSE vs sample count for 5 estimators × 3 point sets at 4 probe configurations, with fitted slopes"

PRESETS = {
    "quick": {"log2_min": 6, "log2_max": 12, "replicates": 12, "chunk": 64, "reference_sets": 8,
              "reference_factor": 16, "variance_samples": 4096, "demo_replicates": 12},
    "full": {"log2_min": 7, "log2_max": 15, "replicates": 32, "chunk": 128, "reference_sets": 16,
             "reference_factor": 16, "variance_samples": 16384, "demo_replicates": 32},
}


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _dir(theta_deg: float, phi_deg: float = 0.0) -> list:
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return [float(np.sin(t) * np.cos(p)), float(np.sin(t) * np.sin(p)), float(np.cos(t))]


_SUN = {"type": "envmap", "builtin": "sun-sky", "sun_direction": _dir(42.0, 185.0), "sun_angle": 2.5}
_BETA = 60.0  # tilt of the Lambert probe's normal from the sky's zenith

#: name -> (title, material, light, normal, wo)
CONFIGS = {
    "lambert-sky": ("Lambert kd 0.7 under sky/ground (1 / 0.2), normal tilted 60°",
                    {"brdf": "lambert", "kd": 0.7}, {"type": "sky", "sky": 1.0, "ground": 0.2},
                    _dir(_BETA), _dir(_BETA + 30.0)),
    "ggx-0.1-sunsky": ("GGX α = 0.1 under the procedural sun-sky map, sun 8° from the mirror direction",
                       {"brdf": "ggx", "alpha_x": 0.1, "alpha_y": 0.1, "F0": 0.9}, _SUN, [0, 0, 1.0], _dir(50.0)),
    "ggx-0.4-sunsky": ("GGX α = 0.4 under the procedural sun-sky map",
                       {"brdf": "ggx", "alpha_x": 0.4, "alpha_y": 0.4, "F0": 0.9}, _SUN, [0, 0, 1.0], _dir(50.0)),
    "phong-norm-dome": ("normalized Phong (kd 0.3, ks 0.6, n 50) under a uniform dome",
                        {"brdf": "phong-normalized", "kd": 0.3, "ks": 0.6, "n": 50.0},
                        {"type": "dome", "radiance": 1.0}, [0, 0, 1.0], _dir(40.0)),
}


def lambert_sky_closed_form() -> float:
    """Luminance of kd [sky (1 + cos β) + ground (1 − cos β)] / 2 for the lambert-sky probe."""
    c = np.cos(np.radians(_BETA))
    return 0.7 * (1.0 * (1.0 + c) + 0.2 * (1.0 - c)) / 2.0


def config_scene(name: str):
    _, mat, light, _, _ = CONFIGS[name]
    return parse_scene({"materials": {"m": mat}, "lights": [light]}, base_dir=Path("."),
                       source=f"<convergence: {name}>")


def _surface(name: str, n: int):
    _, _, _, normal, wo = CONFIGS[name]
    nrm = np.tile(_unit(normal), (n, 1))
    return make_surface(np.zeros((n, 3)), nrm, nrm, np.zeros((n, 3)), np.tile(_unit(wo), (n, 1)),
                        np.zeros(n, dtype=np.int64))


def shade_sets(scene, name: str, strategy: str, u: np.ndarray, n_sets: int) -> np.ndarray:
    """Luminance estimates of ``n_sets`` sets of equal size whose points are stacked in ``u``, (n_sets,)."""
    values = luminance(shade(scene, _surface(name, len(u)), u, plans={0: Plan(strategy, "requested")},
                             on_surface=False))
    return values.reshape(n_sets, -1).mean(axis=1)


def rmse_stats(estimates: np.ndarray, ref: float) -> dict:
    """RMSE of replicate estimates (R, ...) about ``ref`` along axis 0, with a delta-method standard error."""
    e2 = (np.asarray(estimates) - ref) ** 2
    r = e2.shape[0]
    mse = e2.mean(axis=0)
    se_mse = e2.std(axis=0, ddof=1) / np.sqrt(r)
    rmse = np.sqrt(mse)
    se = np.where(rmse > 0, se_mse / (2.0 * np.where(rmse > 0, rmse, 1.0)), 0.0)
    return {"rmse": rmse, "rmse_stderr": se}


def fit_slope(n: np.ndarray, rmse: np.ndarray) -> dict:
    """Least-squares line through (log N, log RMSE): slope, its standard error, intercept."""
    from scipy.stats import linregress

    ok = rmse > 0
    if ok.sum() < 3:
        return {"slope": 0.0, "slope_stderr": 0.0, "intercept": 0.0, "points": int(ok.sum())}
    fit = linregress(np.log(n[ok]), np.log(rmse[ok]))
    return {"slope": float(fit.slope), "slope_stderr": float(fit.stderr), "intercept": float(fit.intercept),
            "points": int(ok.sum())}


def samples_to_reach(n: np.ndarray, rel_rmse: np.ndarray, target: float = 0.01):
    """Smallest N (log-interpolated) at which the relative RMSE falls to ``target``; None if not reached."""
    below = np.flatnonzero(rel_rmse <= target)
    if not len(below):
        return None
    k = int(below[0])
    if k == 0:
        return float(n[0])
    x0, x1 = np.log(n[k - 1]), np.log(n[k])
    y0, y1 = np.log(rel_rmse[k - 1]), np.log(rel_rmse[k])
    return float(np.exp(x0 + (np.log(target) - y0) * (x1 - x0) / (y1 - y0)))


def run_config(name: str, cfg: dict, seed: int, index: int) -> tuple[dict, dict]:
    """Every curve of one configuration. Returns (results, timings)."""
    timings = {}
    scene = config_scene(name)
    _, _, _, normal, wo = CONFIGS[name]
    grid = 2 ** np.arange(cfg["log2_min"], cfg["log2_max"] + 1)
    n_max = int(grid[-1])
    reps = cfg["replicates"]

    # Per-sample variance of each strategy (independent points), reused from estimator_variance.
    t0 = time.perf_counter()
    var = measure(scene, [0, 0, 0], normal, wo=wo, strategies=STRATEGIES, samples=cfg["variance_samples"],
                  replicates=4, sampler="independent", seed=derive_seed(seed, index, 90))
    timings["variance"] = time.perf_counter() - t0
    best = min(STRATEGIES, key=lambda s: var[s]["variance"])

    # Reference: the lowest-variance strategy on Sobol sets, from a seed no curve uses.
    t0 = time.perf_counter()
    m_ref = cfg["reference_factor"] * n_max
    rng = np.random.default_rng(np.random.SeedSequence([seed, index, 99]))
    ref_sets = np.array([shade_sets(scene, name, best, points("sobol", m_ref, HEMI_DIMS, rng), 1)[0]
                         for _ in range(cfg["reference_sets"])])
    ref = float(ref_sets.mean())
    ref_se = float(ref_sets.std(ddof=1) / np.sqrt(len(ref_sets)))
    timings["reference"] = time.perf_counter() - t0

    curves = {}
    for si, sampler in enumerate(KINDS):
        for ei, strategy in enumerate(STRATEGIES):
            t0 = time.perf_counter()
            est = np.empty((reps, len(grid)))
            if sampler == "independent":
                for r in range(reps):
                    at = {}
                    for step in probe_progress(scene, [0, 0, 0], normal, wo=wo, samples=n_max, estimator=strategy,
                                               sampler=sampler, chunk=cfg["chunk"],
                                               seed=derive_seed(seed, index, si, ei, r)):
                        at[step.samples] = float(luminance(step.radiance))
                    est[r] = [at[int(n)] for n in grid]
            else:
                rng = np.random.default_rng(np.random.SeedSequence([seed, index, si, ei]))
                for j, n in enumerate(grid):
                    u = np.concatenate([points(sampler, int(n), HEMI_DIMS, rng) for _ in range(reps)])
                    est[:, j] = shade_sets(scene, name, strategy, u, reps)
            timings[f"{sampler}/{strategy}"] = time.perf_counter() - t0
            st = rmse_stats(est, ref)
            rel = st["rmse"] / ref
            curves[f"{sampler}/{strategy}"] = {
                "sampler": sampler, "estimator": strategy,
                "rmse": st["rmse"], "rmse_stderr": st["rmse_stderr"], "relative_rmse": rel,
                "mean_estimate": est.mean(axis=0), "replicates": reps,
                "fit": fit_slope(grid.astype(float), st["rmse"]),
                "samples_to_1_percent": samples_to_reach(grid.astype(float), rel),
                "method": "probe_progress running mean" if sampler == "independent"
                          else "one randomized N-point set per replicate (estimators.shade)",
            }

    # probe_progress driven by Sobol points: chunks are re-randomized, so the curve bends to N^-1/2.
    t0 = time.perf_counter()
    demo_chunk = cfg["chunk"] * 4
    demo = np.empty((cfg["demo_replicates"], len(grid)))
    for r in range(cfg["demo_replicates"]):
        at = {}
        for step in probe_progress(scene, [0, 0, 0], normal, wo=wo, samples=n_max, estimator=best, sampler="sobol",
                                   chunk=demo_chunk, seed=derive_seed(seed, index, 7, r)):
            at[step.samples] = float(luminance(step.radiance))
        demo[r] = [at.get(int(n), np.nan) for n in grid]
    ok = ~np.isnan(demo[0])
    st = rmse_stats(demo[:, ok], ref)
    timings["probe_progress_sobol_demo"] = time.perf_counter() - t0

    smallest = min(float(c["rmse"][-1]) for c in curves.values())
    out = {
        "title": CONFIGS[name][0],
        "material": CONFIGS[name][1], "light": CONFIGS[name][2], "normal": normal, "wo": wo,
        "grid": grid,
        "reference": {"value": ref, "stderr": ref_se, "strategy": best, "sampler": "sobol",
                      "sets": cfg["reference_sets"], "samples_per_set": m_ref,
                      "samples": m_ref * cfg["reference_sets"],
                      "stderr_over_smallest_rmse": ref_se / smallest if smallest > 0 else 0.0,
                      "smallest_rmse_shown": smallest},
        "variance_per_sample": {s: var[s]["variance"] for s in STRATEGIES},
        "variance_mean": {s: var[s]["mean"] for s in STRATEGIES},
        "variance_samples": cfg["variance_samples"] * 4,
        "curves": curves,
        "probe_progress_sobol": {"estimator": best, "chunk": demo_chunk, "replicates": cfg["demo_replicates"],
                                 "grid": grid[ok], "rmse": st["rmse"], "rmse_stderr": st["rmse_stderr"],
                                 "fit_beyond_first_chunk": fit_slope(grid[ok][1:].astype(float), st["rmse"][1:])},
    }
    if name == "lambert-sky":
        cf = lambert_sky_closed_form()
        out["reference"]["closed_form"] = cf
        out["reference"]["z_vs_closed_form"] = (ref - cf) / ref_se if ref_se > 0 else 0.0
    return out, timings


def _run_config_star(args):
    return run_config(*args)


STYLE = {"uniform": ("C0", "o"), "cosine": ("C1", "s"), "brdf": ("C2", "^"), "light": ("C3", "v"),
         "mis": ("C4", "D")}


def _figure_curves(ctx, results, cfg):
    import matplotlib.pyplot as plt

    names = list(results)
    fig, axes = plt.subplots(len(names), 3, figsize=(15, 4.1 * len(names)), sharex=True)
    axes = np.atleast_2d(axes)
    for i, name in enumerate(names):
        res = results[name]
        grid = np.asarray(res["grid"], dtype=float)
        ref = res["reference"]["value"]
        row_vals = [np.asarray(c["relative_rmse"]) for c in res["curves"].values()]
        lo = min(float(v[v > 0].min()) for v in row_vals if np.any(v > 0))
        hi = max(float(v.max()) for v in row_vals)
        for j, sampler in enumerate(KINDS):
            ax = axes[i, j]
            for strategy in STRATEGIES:
                c = res["curves"][f"{sampler}/{strategy}"]
                col, mk = STYLE[strategy]
                y = np.asarray(c["relative_rmse"])
                ye = np.asarray(c["rmse_stderr"]) / ref
                f = c["fit"]
                ax.errorbar(grid, y, yerr=ye, color=col, marker=mk, ms=3.5, lw=1.2, capsize=2,
                            label=f"{strategy}: slope {f['slope']:.2f} ± {f['slope_stderr']:.2f}")
                if sampler == "independent":
                    pred = np.sqrt(res["variance_per_sample"][strategy] / grid) / ref
                    ax.plot(grid, pred, color=col, ls="--", lw=0.8, alpha=0.8)
            if sampler == "sobol":
                d = res["probe_progress_sobol"]
                ax.plot(np.asarray(d["grid"], float), np.asarray(d["rmse"]) / ref, color="k", ls=":", lw=1.5,
                        label=f"{d['estimator']} via probe_progress, chunks of {d['chunk']}")
            ax.axhline(res["reference"]["stderr"] / ref, color="0.5", lw=0.8, ls="-.")
            ax.axhline(0.01, color="0.7", lw=0.6)
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            ax.set_ylim(min(lo, res["reference"]["stderr"] / ref) / 2, hi * 2)
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=6.5, loc="lower left")
            ax.set_title(f"{name} — {sampler} points", fontsize=10)
            if j == 0:
                ax.set_ylabel("relative RMSE of luminance  [1]", fontsize=9)
            if i == len(names) - 1:
                ax.set_xlabel("samples per estimate N")
    fig.suptitle("Convergence of the reflected-radiance estimators: RMSE against sample count", y=1.0)
    fig.tight_layout()
    return ctx.figure(
        fig, "convergence_rmse",
        f"Relative RMSE (RMSE / reference) of the luminance of the estimate against N = 2^{cfg['log2_min']}…"
        f"2^{cfg['log2_max']} samples, for five estimators (colours) and three point sets (columns) at four probe "
        "configurations (rows: " + "; ".join(f"{n}: {r['title']}" for n, r in results.items()) + "), each point "
        f"the RMSE over {cfg['replicates']} replicates ± its standard error; "
        "slopes from a least-squares fit of log RMSE on log N, ± the fit's standard error (the points of one "
        "independent curve share runs, so their errors are correlated and the slope error is optimistic). "
        "Independent: running means of one probe_progress run per replicate; dashed: sqrt(σ²/N) from the "
        "per-sample variance (estimator_variance.measure). Stratified, Sobol: one randomized N-point set per "
        "replicate. Dotted black: the best estimator on Sobol points through probe_progress, whose re-randomized "
        "chunks fall back to N^-1/2. Dash-dotted grey: the reference's standard error; thin grey: 1 %. "
        "Timings in timings.json.")


def _figure_slopes(ctx, results):
    import matplotlib.pyplot as plt

    names = list(results)
    rows = [(n, s) for n in names for s in KINDS]
    slope = np.array([[results[n]["curves"][f"{s}/{e}"]["fit"]["slope"] for e in STRATEGIES] for n, s in rows])
    serr = np.array([[results[n]["curves"][f"{s}/{e}"]["fit"]["slope_stderr"] for e in STRATEGIES] for n, s in rows])
    n1 = [[results[n]["curves"][f"{s}/{e}"]["samples_to_1_percent"] for e in STRATEGIES] for n, s in rows]
    fig, ax = plt.subplots(figsize=(10, 0.55 * len(rows) + 1.6))
    im = ax.imshow(slope, cmap="viridis_r", vmin=-1.1, vmax=-0.3, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(STRATEGIES)):
            reach = n1[i][j]
            first = float(results[rows[i][0]]["grid"][0])
            if reach is None:
                where = "1 %: not reached"
            elif reach <= first:
                where = f"1 % at N ≤ {first:.0f}"
            else:
                where = f"1 % at N ≈ {reach:.0f}"
            txt = f"{slope[i, j]:.2f} ± {serr[i, j]:.2f}\n{where}"
            ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                    color="w" if slope[i, j] > -0.75 else "k")
    ax.set_xticks(range(len(STRATEGIES)))
    ax.set_xticklabels(STRATEGIES)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{n} / {s}" for n, s in rows], fontsize=8)
    for k in range(1, len(names)):
        ax.axhline(3 * k - 0.5, color="w", lw=2)
    ax.set_xlabel("estimator")
    fig.colorbar(im, ax=ax, label="fitted slope of log RMSE vs log N  [1]")
    ax.set_title("Convergence rates (slope ± fit standard error) and samples to reach 1 % relative RMSE")
    fig.tight_layout()
    return ctx.figure(
        fig, "convergence_slopes",
        "Fitted slope of log RMSE against log N (± the standard error of the fit) for every configuration / "
        "point set (rows) and estimator (columns), and the sample count at which the relative RMSE first falls "
        "to 1 % (log-interpolated between grid points; 'not reached' within the largest N). Where uniform or cosine "
        "sampling rarely finds the sun, the replicate RMSE underestimates the true one at small N (heavy tails), "
        "so those slopes are not rates. −0.5 is plain Monte "
        "Carlo; stratified and Sobol points steepen it where the integrand is smooth and the strategy "
        "concentrates samples where it matters.")


def run(ctx) -> dict:
    cfg = dict(PRESETS["quick" if ctx.quick else "full"])
    names = list(cfg.get("configs", CONFIGS))
    t_start = time.perf_counter()
    jobs = [(name, cfg, ctx.seed, list(CONFIGS).index(name)) for name in names]
    workers = ctx.workers(len(jobs))
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            outs = list(pool.map(_run_config_star, jobs))
    else:
        outs = [run_config(*j) for j in jobs]
    results = {name: o[0] for name, o in zip(names, outs)}
    timings = {name: o[1] for name, o in zip(names, outs)}
    _figure_curves(ctx, results, cfg)
    _figure_slopes(ctx, results)
    timings["total"] = time.perf_counter() - t_start
    write_json(Path(ctx.out) / "timings.json", {"seconds": timings, "note": "wall times, kept out of results.json"})

    headline = {}
    lines = []
    for name, res in results.items():
        curves = res["curves"]
        best_key = min(curves, key=lambda k: curves[k]["rmse"][-1])
        indep = {e: curves[f"independent/{e}"]["fit"] for e in STRATEGIES}
        sob = curves[f"sobol/{res['reference']['strategy']}"]["fit"]
        mean_indep = float(np.mean([f["slope"] for f in indep.values()]))
        headline[f"{name}: lowest RMSE at N_max"] = (
            f"{best_key} ({curves[best_key]['relative_rmse'][-1]:.2g} relative)")
        headline[f"{name}: slope sobol/{res['reference']['strategy']}"] = (
            f"{sob['slope']:.2f} ± {sob['slope_stderr']:.2f}")
        headline[f"{name}: mean independent slope"] = round(mean_indep, 3)
        headline[f"{name}: reference s.e. / smallest RMSE"] = f"{res['reference']['stderr_over_smallest_rmse']:.2g}"
        lines.append(f"{name}: best {best_key}, independent slopes {mean_indep:.2f} on average, "
                     f"sobol/{res['reference']['strategy']} {sob['slope']:.2f} ± {sob['slope_stderr']:.2f}")
    summary = (
        f"Relative RMSE of the luminance against N = 2^{cfg['log2_min']}…2^{cfg['log2_max']} for 5 estimators × "
        f"3 point sets at {len(results)} probe configurations, {cfg['replicates']} replicates per point from seed "
        f"{ctx.seed}; independent curves from one probe_progress run per replicate, stratified/Sobol from one "
        f"randomized N-point set per replicate. References: the lowest-variance strategy on "
        f"{cfg['reference_sets']} Sobol sets of {cfg['reference_factor']}·N_max points from an unused seed, "
        f"standard error at most "
        f"{max(r['reference']['stderr_over_smallest_rmse'] for r in results.values()):.2g} of the smallest RMSE "
        f"shown. " + "; ".join(lines) + ". Timings in timings.json."
    )
    return {
        "summary": summary,
        "headline": headline,
        "config": cfg,
        "units": "luminance of radiance, W m^-2 sr^-1 (Rec. 709 weights); relative RMSE = RMSE / reference",
        "configurations": results,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    confs = record["results"]["configurations"]
    indep = [float(np.mean([c["curves"][f"independent/{e}"]["fit"]["slope"] for e in STRATEGIES]))
             for c in confs.values()]
    sobol = {name: (c["reference"]["strategy"], c["curves"][f"sobol/{c['reference']['strategy']}"]["fit"]["slope"])
             for name, c in confs.items()}
    slopes = [s for _, s in sobol.values()]
    return (f"independent points converge with mean fitted slopes {min(indep):.2f} to {max(indep):.2f} over the "
            f"{len(confs)} probes (plain Monte Carlo: -0.5); scrambled Sobol' with each probe's best strategy at "
            f"{max(slopes):.2f} to {min(slopes):.2f} ("
            + ", ".join(f"{name}: {st} {s:.2f}" for name, (st, s) in sobol.items()) + ")")
