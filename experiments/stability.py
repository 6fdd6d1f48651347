"""Robustness of every model on the hard-case grid (issue "robustness").

The grid is :mod:`radiometry.hardcases` — the same one the robustness tests
run: every model × its ``examples()`` and the edges of its parameter ranges
(exponents 0 and 1e6, roughness 1e-4 and 1, anisotropy 100:1, kd + ks = 1)
× direction pairs at the pole, 1e-8 rad from it, 45°, 89.9°, just above the
horizon (z = 1e-12, 1e-300), on it (z = 0 and −0.0) and just below it, with
wi = wo, wi = −wo, wi = reflect(wo) and reflect(wo) ± 1e-9 rad, × ``eval``,
``pdf``, ``sample`` (u at 0, 1e-9, 1/2, 1 − 1e-9 and 1 − ε in every
combination, plus random points) and the uniform, cosine and BRDF albedo
estimators of :func:`radiometry.checks.albedo`.

Counted per model (all must be 0): NaN/inf values, negative values or pdfs,
valid samples below the horizon or off unit length, and floating-point
warnings. Then the worst relative errors against a high-precision reference
where one exists: mpmath evaluations of the model formulas (cosine powers
with exponents up to 1e6, GGX and Beckmann D at roughness 1e-4, the full
microfacet, Ward and Ashikhmin-Shirley formulas), each judged against the
error floor (:func:`radiometry.hardcases.error_floor`: the formula's
relative change under a unit roundoff of the inputs plus the rounding of an
exponent), and the closed forms (Lambert albedo kd, mirror albedo and
weight ks).
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from radiometry import checks, hardcases  # noqa: E402
from radiometry.brdfs import MODELS  # noqa: E402
from radiometry.frames import half_vector  # noqa: E402
from radiometry.io import write_json  # noqa: E402

NAME = "stability"
DESCRIPTION = "Hard-case grid: NaN/inf/negative counts of every model at edge parameters and directions; errors vs mpmath"

# Values that measure rounding errors themselves (errors against mpmath and the closed forms, their floors,
# ratios and where the worst occurs): another C library's last-ulp differences move them by their own size,
# so a comparison between machines checks only their structure, counts and verdicts (experiments.reproducibility).
ROUNDING_ERROR_PATHS = (
    "/results/references",
    "/results/closed_forms",
    "/headline/worst relative error vs mpmath",
    "/headline/worst error / error floor",
    "/headline/worst closed-form relative error",
)

PRESETS = {
    "quick": {"albedo_samples": 64, "grid_sets": None, "reference": "edges", "max_sets": 5, "reference_pairs": "near-mirror", "dps": 34},
    "full": {"albedo_samples": 1024, "grid_sets": None, "reference": "all", "max_sets": 1000, "reference_pairs": "near-mirror+grid",
             "dps": 50},
    # Tests only: the first two parameter sets of every model.
    "tiny": {"albedo_samples": 4, "grid_sets": 2, "reference": "first", "max_sets": 1, "reference_pairs": "few", "dps": 30},
}
EPS = 2.0 ** -53
REFERENCE_MIN_Z = 1e-100
# The right end of the precision figure's error axis (larger errors are drawn at it, labelled with their value).
_ERR_MAX = 30.0
# A float64 result is "backward stable" when its error is within this many error floors (hardcases.error_floor).
STABLE_FACTOR = 16.0
COUNT_LABELS = {
    "eval_nonfinite": "eval NaN/inf",
    "eval_negative": "eval < 0",
    "pdf_nonfinite": "pdf NaN/inf",
    "pdf_negative": "pdf < 0",
    "sample_nonfinite": "sample NaN/inf",
    "sample_negative": "sample value/pdf/weight < 0",
    "sample_below_horizon": "valid sample below horizon",
    "sample_nonunit": "sampled wi not unit",
    "albedo_nonfinite": "albedo estimate NaN/inf",
    "albedo_negative": "albedo estimate < 0",
    "fp_warnings": "floating-point warnings",
}


def config(ctx) -> dict:
    return PRESETS["quick" if ctx.quick else "full"]


# -- the grid ---------------------------------------------------------------------

def _grid_task(task):
    """Counts over every parameter set of one model (a worker task)."""
    name, albedo_samples, cap, seed = task
    total = hardcases.GridCounts()
    offenders = []
    sets = hardcases.parameter_sets(name)[:cap]
    for params in sets:
        one = hardcases.run_grid(MODELS[name](**params), albedo_samples=albedo_samples, seed=seed)
        total.merge(one)
        if one.total:
            offenders.append({"params": params, "counts": {k: v for k, v in one.counts.items() if v},
                              "first": one.first})
    return {"model": name, "sets": len(sets), **total.to_dict(), "offending_sets": offenders}


# -- references ---------------------------------------------------------------------

def _is_edge(params: dict) -> bool:
    """Parameter sets where float64 accuracy is at stake: big exponents, tiny roughness."""
    exps = [params[k] for k in ("n", "nu", "nv") if k in params]
    alphas = [params[k] for k in ("alpha_x", "alpha_y") if k in params]
    return any(e >= 1e3 for e in exps) or any(a <= 1e-2 for a in alphas)


def _reference_sets(name: str, which: str, cap: int) -> list[dict]:
    """Scalar-colour parameter sets with a reference: all, or the first ``cap`` edge sets (examples first)."""
    out = []
    for params in hardcases.parameter_sets(name):
        brdf = MODELS[name](**params)
        if not hardcases.has_reference(brdf):
            continue
        if which == "all" or (which == "edges" and (_is_edge(params) or not out)) or (which == "first" and not out):
            out.append(params)
    return out[:cap]


def _reference_pairs(which: str):
    wo, wi = hardcases.reference_pairs()
    if which == "few":
        return wo[::9], wi[::9]
    if which == "near-mirror+grid":
        # The grid's pairs above the horizon, except z = 1e-300: there products of cosines underflow
        # and the models' documented convention (a 0 where 1/cos would overflow) takes over.
        g_wo, g_wi, _ = hardcases.direction_pairs()
        up = (g_wo[:, 2] > REFERENCE_MIN_Z) & (g_wi[:, 2] > REFERENCE_MIN_Z)
        return np.concatenate([wo, g_wo[up]]), np.concatenate([wi, g_wi[up]])
    return wo, wi


def _reference_task(task):
    """Relative errors of eval (and D) against mpmath for one model's reference sets."""
    name, which_sets, cap, which_pairs, dps = task
    wo, wi = _reference_pairs(which_pairs)
    rows = []
    for params in _reference_sets(name, which_sets, cap):
        brdf = MODELS[name](**params)
        parts = [("eval", np.asarray(brdf.eval(wo, wi), dtype=np.float64))]
        if callable(getattr(brdf, "D", None)):
            h, _ = half_vector(wo, wi)
            parts.append(("D", np.asarray(brdf.D(h), dtype=np.float64)))
        for part, got in parts:
            ref = hardcases.reference_eval(brdf, wo, wi, dps=dps, part=part)
            cond = hardcases.reference_conditioning(brdf, wo, wi, dps=dps, part=part)
            rel = hardcases.relative_error(got, ref)
            floor = hardcases.error_floor(ref, cond)
            ratio = rel / floor
            k = int(np.argmax(rel))
            kr = int(np.argmax(ratio))
            rows.append({
                "model": name, "params": params, "part": part, "pairs": len(wo),
                "max_relative_error": float(rel[k]), "at_wo": wo[k].tolist(), "at_wi": wi[k].tolist(),
                "value": float(got[k]), "reference": float(ref[k]), "conditioning_at_worst": float(cond[k]),
                "floor_at_worst": float(floor[k]),
                "max_error_over_floor": float(ratio[kr]), "ratio_at_wo": wo[kr].tolist(),
                "ratio_at_wi": wi[kr].tolist(), "ratio_value": float(got[kr]), "ratio_reference": float(ref[kr]),
                "ratio_relative_error": float(rel[kr]), "ratio_conditioning": float(cond[kr]),
                "ratio_floor": float(floor[kr]),
                "stable": bool(ratio[kr] <= STABLE_FACTOR),
                "scatter": {"rel": rel.tolist(), "cond": floor.tolist()},
            })
    return rows


def _closed_forms(seed) -> list[dict]:
    """Lambert albedo = kd and mirror albedo/weight = ks at the hard-case directions."""
    labels, d = hardcases.directions()
    up = d[:, 2] > 0
    rows = []
    for params in hardcases.parameter_sets("lambert"):
        b = MODELS["lambert"](**params)
        kd = np.broadcast_to(np.asarray(b.kd, dtype=np.float64), (len(d),) + np.shape(b.kd))
        truth = np.where(up.reshape((-1,) + (1,) * np.ndim(b.kd)), kd, 0.0)
        for what, got in (("albedo() closed form", b.albedo(d)),
                          ("checks.albedo, cosine estimator", checks.albedo(b, d, samples=256, estimator="cosine", seed=seed).albedo),
                          ("checks.albedo, BRDF estimator", checks.albedo(b, d, samples=256, estimator="brdf", seed=seed).albedo)):
            rel = hardcases.relative_error(np.asarray(got, dtype=np.float64), truth, tiny=1e-300)
            k = int(np.unravel_index(np.argmax(rel), rel.shape)[0])
            rows.append({"model": "lambert", "params": params, "check": what, "truth": "kd (0 below the horizon)",
                         "max_relative_error": float(np.max(rel)), "at": labels[k]})
    for params in hardcases.parameter_sets("mirror"):
        b = MODELS["mirror"](**params)
        ks = np.asarray(b.ks, dtype=np.float64)
        truth = np.where(up.reshape((-1,) + (1,) * ks.ndim), np.broadcast_to(ks, (len(d),) + ks.shape), 0.0)
        s = b.sample(d, np.full((len(d), 3), 0.5))
        # The delta lobe's weight (ks / cos θ) cos θ / 1 is ks exactly at every cos θ > 0, z = 1e-300
        # included: the truth is the physics, not the model's own horizon rule.
        for what, got in (("albedo() closed form", b.albedo(d)),
                          ("checks.albedo (one exact sample)", checks.albedo(b, d, seed=seed).albedo),
                          ("sample().weight", s.weight)):
            rel = hardcases.relative_error(np.asarray(got, dtype=np.float64), truth, tiny=1e-300)
            k = int(np.unravel_index(np.argmax(rel), rel.shape)[0])
            rows.append({"model": "mirror", "params": params, "check": what, "truth": "ks (0 below the horizon)",
                         "max_relative_error": float(np.max(rel)), "at": labels[k]})
    return rows


def _map(fn, tasks, ctx):
    jobs = ctx.workers(len(tasks))
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            return list(pool.map(fn, tasks))
    return [fn(t) for t in tasks]


# -- figures ------------------------------------------------------------------------

def _grid_figure(grid):
    names = [g["model"] for g in grid]
    keys = list(hardcases.COUNTS)
    m = np.array([[g["counts"][k] for k in keys] for g in grid])
    fig, ax = plt.subplots(figsize=(13, 0.5 * len(names) + 2.6))
    colours = np.where(m == 0, 0.0, 1.0)
    ax.imshow(colours, cmap=matplotlib.colors.ListedColormap(["#cfe8cf", "#f4a6a6"]), vmin=0, vmax=1, aspect="auto")
    for i in range(len(names)):
        for j in range(len(keys)):
            ax.text(j, i, str(m[i, j]), ha="center", va="center", fontsize=9,
                    fontweight="bold" if m[i, j] else "normal")
    ax.set_xticks(range(len(keys)), [COUNT_LABELS[k] for k in keys], rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), [f"{g['model']} ({g['sets']} sets)" for g in grid], fontsize=8.5)
    ev = grid[0]["evaluated"] if grid else {}
    tot = {k: sum(g["evaluated"].get(k, 0) for g in grid) for k in ev}
    ax.set_title("Hard-case grid: count per model and check (all must be 0)\n"
                 f"{tot.get('pairs', 0)} eval/pdf pairs, {tot.get('samples', 0)} samples, "
                 f"{tot.get('albedo', 0)} albedo estimates in total", fontsize=10)
    ax.set_xticks(np.arange(-0.5, len(keys)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(names)), minor=True)
    ax.grid(which="minor", color="w", lw=1.5)
    ax.tick_params(which="minor", length=0)
    fig.tight_layout()
    return fig


def _worst_by(rows, key_fn, value="max_relative_error"):
    """The row with the largest ``value`` per key, in first-seen key order."""
    out = {}
    for r in rows:
        k = key_fn(r)
        if k not in out or r[value] > out[k][value]:
            out[k] = r
    return out


def _precision_figure(refs, closed):
    worst_ref = _worst_by(refs, lambda r: (r["model"], r["part"]))
    worst_closed = _worst_by(closed, lambda c: (c["model"], c["check"]))
    n = len(worst_ref) + len(worst_closed)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(15.5, max(5.5, 0.36 * n + 2.2)),
                                   gridspec_kw={"width_ratios": [1.15, 1]})
    floor = 1e-18
    rows = [(f"{m} [{part}] worst: {_short(r['params'])}", r) for (m, part), r in worst_ref.items()]
    rows += [(f"{m} [{check}]", c) for (m, check), c in worst_closed.items()]
    y = np.arange(len(rows))
    # Drawn inside the axis range [floor/10, 30]: a huge or infinite error would
    # overflow matplotlib's log-scale autoscaling (the labels carry the true value).
    err = np.clip([max(r["max_relative_error"], floor) for _, r in rows], floor, _ERR_MAX)
    colours = ["tab:red" if ("stable" in r and not r["stable"]) else
               ("tab:orange" if "stable" not in r and r["max_relative_error"] > 1e-12 else "tab:blue") for _, r in rows]
    ax1.barh(y, err - floor / 10, left=floor / 10, color=colours, height=0.6)
    cond = np.clip([max(r["floor_at_worst"], floor) for _, r in rows[: len(worst_ref)]], floor, _ERR_MAX)
    ax1.scatter(cond, y[: len(worst_ref)], marker="|", s=160, color="k", zorder=3,
                label="error floor at the worst pair")
    ax1.axvline(EPS, color="0.4", ls=":", lw=1)
    ax1.text(EPS, -0.8, " ε = 2⁻⁵³", fontsize=7, color="0.3")
    for yy, (_, r) in zip(y, rows):
        # The label sits right of its bar, or inside the axis's right end for an error off the scale: a
        # label placed at the true value (2e300) would stretch the saved figure (bbox_inches="tight").
        x = max(r["max_relative_error"], floor) * 2.0
        inside = x < _ERR_MAX
        ax1.text(x if inside else _ERR_MAX, yy, f"{r['max_relative_error']:.2g}", va="center",
                 ha="left" if inside else "right", fontsize=6.5)
    ax1.set_yticks(y, [r[0] for r in rows], fontsize=7)
    ax1.invert_yaxis()
    ax1.set_xscale("log")
    ax1.set_xlim(floor / 10, _ERR_MAX)
    ax1.set_xlabel("worst relative error against the mpmath reference / closed form (exact: drawn at 1e-18)",
                   fontsize=8)
    ax1.legend(fontsize=7.5, loc="lower right")
    ax1.set_title("Worst relative error per model and quantity, over its edge parameter sets\n"
                  "(red: > 16× the error floor somewhere; orange: closed form off by more than rounding)",
                  fontsize=9)
    ax1.grid(alpha=0.3, axis="x")
    models = sorted({r["model"] for r in refs})
    cmap = plt.get_cmap("tab10")
    for c, name in enumerate(models):
        rel = np.concatenate([r["scatter"]["rel"] for r in refs if r["model"] == name])
        cnd = np.concatenate([r["scatter"]["cond"] for r in refs if r["model"] == name])
        keep = rel > 0
        ax2.scatter(np.maximum(cnd[keep], floor), rel[keep], s=7, alpha=0.55, color=cmap(c % 10), label=name)
    xs = np.array([floor, 1.0])
    ax2.plot(xs, xs, color="k", lw=0.8, label="error = floor")
    ax2.fill_between(xs, STABLE_FACTOR * xs, 1.0, color="tab:red", alpha=0.06, lw=0)
    ax2.plot(xs, STABLE_FACTOR * xs, color="k", lw=0.8, ls="--", label=f"error = {STABLE_FACTOR:g}× floor")
    ax2.axhline(EPS, color="0.4", ls=":", lw=1)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlim(1e-17, 1e-3)
    ax2.set_ylim(1e-17, 1e-3)
    ax2.set_xlabel("error floor: Σ relative change of the reference under a 1-ulp change of each input "
                   "component + (1 + |ln f|) ε", fontsize=8)
    ax2.set_ylabel("relative error of float64 eval / D", fontsize=8)
    ax2.legend(fontsize=7, loc="lower right", markerscale=2)
    ax2.set_title("Every reference pair (exact agreements not shown): far above the dashed line = accuracy lost\n"
                  "in the model's own arithmetic", fontsize=9)
    ax2.grid(alpha=0.3, which="both", lw=0.4)
    fig.suptitle("Accuracy against high-precision references (mpmath) and closed forms", fontsize=10.5)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig


def _short(params: dict) -> str:
    keys = {"n": "n", "nu": "nu", "nv": "nv", "alpha_x": "αx", "alpha_y": "αy", "kd": "kd", "ks": "ks",
            "Rs": "Rs", "Rd": "Rd", "F0": "F0"}
    parts = []
    for k, v in params.items():
        if isinstance(v, str):
            if k in ("variant", "normalization") or (k == "masking" and v != "height-correlated"):
                parts.append(v)
            continue
        if k in keys and not isinstance(v, list):
            parts.append(f"{keys[k]}={v:g}")
    return "(" + ", ".join(parts) + ")"


def _finite(x):
    """Non-finite floats as strings, recursively (results.json refuses NaN and inf)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else str(x)
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def run(ctx) -> dict:
    cfg = config(ctx)
    times = {}
    t0 = time.perf_counter()
    grid = _map(_grid_task, [(name, cfg["albedo_samples"], cfg["grid_sets"], ctx.seed) for name in MODELS], ctx)
    times["grid"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    try:
        import mpmath  # noqa: F401

        have_mp = True
    except ImportError:  # pragma: no cover - mpmath ships with the test extra
        have_mp = False
    refs = []
    if have_mp:
        names = [n for n in MODELS if any(hardcases.has_reference(MODELS[n](**p)) for p in hardcases.parameter_sets(n))]
        for rows in _map(_reference_task, [(n, cfg["reference"], cfg["max_sets"], cfg["reference_pairs"], cfg["dps"])
                                            for n in names], ctx):
            refs.extend(rows)
    closed = _closed_forms(ctx.seed)
    times["references"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    ctx.figure(_grid_figure(grid), "grid",
               "Hard-case grid (radiometry.hardcases): per model, over its examples() and the edges of its parameter "
               "ranges, the number of NaN/inf and negative eval/pdf values, bad samples (non-finite, negative, below "
               "the horizon, non-unit) and albedo estimates (uniform, cosine, BRDF), and floating-point warnings. "
               "Every cell must be 0; red cells are bugs.")
    if refs or closed:
        ctx.figure(_precision_figure(refs, closed), "precision",
                   "Left: worst relative error of eval (and of D for the microfacet models) against an mpmath "
                   "evaluation of the model formula over edge parameter sets, with the unavoidable error floor at "
                   "that pair (tick: the formula's conditioning under a 1-ulp input change plus the rounding of an "
                   "exponent, (1 + |ln f|) ε), and of the closed forms (Lambert kd, mirror ks). Right: error against "
                   "floor for every pair; points in the shaded region (> 16× the floor) lose accuracy in the model's "
                   "own arithmetic.")
    times["figures"] = time.perf_counter() - t0
    write_json(ctx.out / "timings.json", {"seconds": times})

    for r in refs:
        del r["scatter"]
    total = {k: sum(g["counts"][k] for g in grid) for k in hardcases.COUNTS}
    bad_models = [g["model"] for g in grid if sum(g["counts"].values())]
    worst = max(refs, key=lambda r: r["max_relative_error"]) if refs else None
    unstable = [r for r in refs if not r["stable"]]
    worst_ratio = max(refs, key=lambda r: r["max_error_over_floor"]) if refs else None
    closed_worst = max(closed, key=lambda c: c["max_relative_error"]) if closed else None
    headline = {
        "non-finite values (eval, pdf, sample, albedo)": total["eval_nonfinite"] + total["pdf_nonfinite"]
        + total["sample_nonfinite"] + total["albedo_nonfinite"],
        "negative values": total["eval_negative"] + total["pdf_negative"] + total["sample_negative"]
        + total["albedo_negative"],
        "models with a non-zero count": ", ".join(bad_models) if bad_models else "none",
    }
    if worst is not None:
        headline["worst relative error vs mpmath"] = (f"{worst['max_relative_error']:.2g} ({worst['model']} "
                                                      f"{_short(worst['params'])} {worst['part']}, floor "
                                                      f"{worst['floor_at_worst']:.2g})")
        headline["worst error / error floor"] = (f"{worst_ratio['max_error_over_floor']:.3g} "
                                                        f"({worst_ratio['model']} {_short(worst_ratio['params'])})")
    if closed_worst is not None:
        headline["worst closed-form relative error"] = (f"{closed_worst['max_relative_error']:.2g} ({closed_worst['model']} "
                                                        f"{closed_worst['check']} at {closed_worst['at']})")
    summary = (
        f"The hard-case grid of radiometry.hardcases ({sum(g['sets'] for g in grid)} parameter sets over "
        f"{len(grid)} models × edge directions × eval/pdf/sample/albedo estimators) with NaN/inf, negative and "
        "invalid-sample counts per model, and the worst relative errors of eval and microfacet D against mpmath "
        f"evaluations of the model formulas ({len(refs)} cases, each against its error floor) and of "
        "the Lambert and mirror closed forms."
        + ("" if have_mp else " mpmath is not installed: the high-precision references were skipped.")
    )
    return _finite({
        "summary": summary,
        "headline": headline,
        "totals": total,
        "grid": grid,
        "references": refs,
        "unstable_references": len(unstable),
        "closed_forms": closed,
        "mpmath": have_mp,
    })


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found, formatted from its ``results.json`` record (``timings`` unused)."""
    res = record["results"]
    t = res["totals"]
    bad = sum(t[f"{k}_{kind}"] for k in ("eval", "pdf", "sample", "albedo") for kind in ("nonfinite", "negative"))
    pairs = sum(g["evaluated"]["pairs"] for g in res["grid"])
    samples = sum(g["evaluated"]["samples"] for g in res["grid"])
    text = f"{bad} non-finite or negative values over {pairs} pairs and {samples} samples"
    if res["references"]:
        w = max(res["references"], key=lambda r: r["max_relative_error"])
        within = "within" if w["max_relative_error"] <= w["floor_at_worst"] else "above"
        text += (f"; worst error {w['max_relative_error']:.2g} against mpmath ({w['model']} {_short(w['params'])} "
                 f"{w['part']}), {within} its conditioning floor {w['floor_at_worst']:.2g}")
    return text
