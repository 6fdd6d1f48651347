"""RMSE against wall time for every estimator × point set on the bench scenes, with Mitsuba 3 alongside.

For each scene of :data:`experiments.bench.SCENES` (``lambert_dome``,
``ggx_dome``, ``envmap_sun``, ``ggx_point_occluder``) each combination of
estimator (uniform, cosine, brdf, light, mis, auto) and point set
(independent, stratified, sobol) renders the image at spp = 1, 2, 4, ...,
``spp_max``; the RMSE over the interior pixels (every sub-pixel position
sees one and the same object, :func:`experiments.bench.interior_mask`)
against a reference gives one curve per combination on log-log axes of
RMSE against the render's wall time. From the curves:

* **efficiency** ``1 / (MSE · t)`` per combination (Veach 1997, §2.4.1),
  at every spp and at the largest (the headline number: the least
  dominated by fixed per-render costs);
* the **Pareto front** per scene: the renders no other render beats in
  both time and error;
* where **auto** lands (its efficiency rank, its renders on the front) and
  what it chose (``RenderResult.plans``);
* **Mitsuba 3** ``direct`` (scalar_rgb and llvm_ad_rgb) on the same axes,
  with the scene exported by :class:`experiments.bench.MitsubaExport`, when
  ``mitsuba`` imports (skipped with a note otherwise); time-to-RMSE ratios
  by :func:`experiments.bench.time_to_error`.

What is deterministic and what is not
-------------------------------------
Every image depends only on the seed, so the RMSEs and sample counts do,
and they alone go into ``results.json`` (identical for equal seeds). Wall
times are measured: the times, efficiencies, Pareto fronts, efficiency
ranks and Mitsuba time ratios go to ``timings.json`` and the figures. Each
render is timed ``timing_repeats`` times (the same seed, the same image)
and the fastest is kept; renders run one after the other (``ctx.jobs`` is
not used, so that no render shares the cores with another).

The model
---------
Scenes are loaded by :func:`experiments.bench.prepare`, the form Mitsuba
renders identically (phong shading, GGX with F0 = 1 and separable
masking), for the lab and Mitsuba alike. Combinations that would give the
very same image as one already rendered are not rendered again: an
estimator whose per-material strategies equal those of another (with
``brdf`` = ``cosine`` on a Lambert surface: its BRDF sampling *is* cosine
sampling) — on the point-light scene, with no hemispherical light, every
estimator reduces to the exact sum over the point light plus pixel
anti-aliasing, so only ``auto`` is rendered there; and where ``auto``
picks one strategy for every material, that strategy's curve is auto's.

The reference is the mean of ``ref_batches`` renders of ``ref_spp`` spp,
by ``mis`` on Sobol points (by ``auto`` on Sobol points where auto's plans
are all exact: the closed form, the point-light sum), with seeds no curve
uses; the RMSE is corrected for the reference's own noise,
``sqrt(max(rmse^2 - noise^2, 0))``, and errors below the reference's
resolution (``sqrt(3 se(noise^2))``, as in the bench) are flagged.
Mitsuba's curves are measured against the same lab reference, so a model
difference between the renderers (the environment map's bilinear
interpolation in Mitsuba) shows as a floor of its curve.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from radiometry.brdfs import Lambert
from radiometry.estimators import ESTIMATORS, EXACT_STRATEGIES, STRATEGIES
from radiometry.io import write_json
from radiometry.render import plans_for, render
from radiometry.samplers import KINDS

from . import bench

NAME = "speed-vs-error"
DESCRIPTION = ("RMSE vs wall time for 6 estimators × 3 point sets on the 4 bench scenes: efficiency 1/(MSE·t), "
               "Pareto fronts, where auto lands, Mitsuba 3 scalar/llvm alongside")

PRESETS = {
    "quick": {"width": 64, "spp_max": 32, "ref_batches": 8, "ref_spp": 96, "timing_repeats": 2,
              "scenes": bench.SCENES, "estimators": ESTIMATORS, "samplers": KINDS, "mitsuba": None,
              "envmap_upsample": 4},
    "full": {"width": 128, "spp_max": 256, "ref_batches": 8, "ref_spp": 1024, "timing_repeats": 5,
             "scenes": bench.SCENES, "estimators": ESTIMATORS, "samplers": KINDS, "mitsuba": None,
             "envmap_upsample": 8},
    # For the tests: a few seconds, no Mitsuba.
    "tiny": {"width": 16, "spp_max": 4, "ref_batches": 2, "ref_spp": 8, "timing_repeats": 1,
             "scenes": ("lambert_dome", "envmap_sun", "ggx_point_occluder"), "estimators": ("light", "mis", "auto"),
             "samplers": ("independent", "sobol"), "mitsuba": False, "envmap_upsample": 1},
}

#: Estimator -> colour; point set -> marker (the figures' two legends).
COLOURS = {"uniform": "#1f77b4", "cosine": "#ff7f0e", "brdf": "#2ca02c", "light": "#d62728", "mis": "#9467bd",
           "auto": "#000000"}
MARKERS = {"independent": "o", "stratified": "s", "sobol": "^"}
MITSUBA_STYLE = {"scalar_rgb": ("#8c564b", "--", "X"), "llvm_ad_rgb": ("#e377c2", "-.", "P")}
#: An RMSE at most this fraction of the reference's mean level is a float-rounding zero: an exact estimator.
EXACT_RELATIVE = 1e-12


def _seed(root: int, *tags: int) -> int:
    """A 31-bit seed derived from the root seed and tags (fits Mitsuba's 32-bit seed too)."""
    return int(np.random.SeedSequence([root, *tags]).generate_state(1)[0] >> 1)


def _key(c: dict) -> str:
    return f"{c['estimator']} × {c['sampler']}"


def curve_key(res: dict, estimator: str, sampler: str):
    """The key of the curve that holds ``estimator × sampler`` (the one it repeats, if skipped); None if absent."""
    est = res["skipped"].get(estimator, {}).get("same_as", estimator)
    key = f"{est} × {sampler}"
    return key if key in res["curves"] else None


# ---------------------------------------------------------------------------
# Which combinations give distinct images


def combinations(scene, estimators, samplers):
    """``(render, skipped)``: the combinations worth rendering and those that would repeat one.

    Two estimators give the same image (same seed, same points) when they
    apply the same strategy to every material; ``brdf`` on a Lambert
    material counts as ``cosine`` (Lambert's BRDF sampling is the cosine
    warp of the same two point dimensions). ``auto`` is kept first, then
    :data:`STRATEGIES` in order. Returns a list of ``(estimator, sampler)``
    and a dict ``estimator -> {"same_as", "reason"}``.
    """
    order = [e for e in ("auto",) + STRATEGIES if e in estimators]
    kept, skipped, seen = [], {}, {}
    for est in order:
        plans = plans_for(scene, est)
        key = tuple("cosine" if (p.strategy == "brdf" and isinstance(scene.materials[k].brdf, Lambert)) else p.strategy
                    for k, p in sorted(plans.items()))
        if key in seen:
            other = seen[key]
            if all(s == "none" for s in key):
                why = "no hemispherical light: every estimator is the exact sum over the delta lights"
            elif est == "brdf" and "cosine" in key:
                why = "Lambert BRDF sampling is cosine sampling"
            else:
                why = f"same strategy per material as {other}"
            skipped[est] = {"same_as": other, "reason": f"{why} (identical images)"}
            continue
        seen[key] = est
        kept.append(est)
    return [(e, s) for e in kept for s in samplers if s in KINDS], skipped


# ---------------------------------------------------------------------------
# Measurements


def _timed_render(scene, spp, estimator, sampler, seed, repeats):
    """``(RenderResult, fastest wall seconds)``: the image of the first, the least time of ``repeats``."""
    r = render(scene, spp=spp, estimator=estimator, sampler=sampler, seed=seed, progress=False)
    best = r.seconds
    for _ in range(repeats - 1):
        best = min(best, render(scene, spp=spp, estimator=estimator, sampler=sampler, seed=seed,
                                progress=False).seconds)
    return r, best


def _errors(img, ref, mask, noise2, floor, level):
    e = bench.rmse(img, ref, mask)
    corrected = math.sqrt(max(e * e - noise2, 0.0))
    exact = e <= EXACT_RELATIVE * max(level, 1e-300)
    return e, (0.0 if exact else corrected), exact, (not exact and corrected < floor)


def _reference(scene, cfg, seed, auto_exact, mask):
    """The reference image and its noise (mean per-pixel variance of the mean) over the mask."""
    est = "auto" if auto_exact else "mis"
    ref, var, _ = bench.batches(lambda spp, s: bench.lab_render(scene, spp, est, "sobol", s), cfg["ref_batches"],
                                cfg["ref_spp"], seed)
    noise2 = float(np.mean(var[mask]))
    # As bench.bench_scene: the corrected RMSE^2 is uncertain by the standard error of noise^2.
    se = float(np.std(var[mask]) / math.sqrt(var[mask].size)) if noise2 > 0 else 0.0
    return ref, {"estimator": est, "sampler": "sobol", "batches": cfg["ref_batches"], "spp_per_batch": cfg["ref_spp"],
                 "noise_rmse": math.sqrt(noise2), "resolution_floor": math.sqrt(3.0 * se),
                 "mean_level": float(np.mean(ref[mask]))}, noise2


def _mitsuba_curves(scene, cfg, status, workdir, ref, mask, noise2, floor, level, spps, seed):
    """Mitsuba ``direct`` curves per usable variant: (results, timings)."""
    res, tim = {}, {}
    try:
        export = bench.MitsubaExport(scene, workdir, cfg["envmap_upsample"])
    except ValueError as exc:
        return {"skipped": f"scene not exportable: {exc}"}, {}
    res_notes = list(export.notes)
    for v in bench.VARIANTS:
        vs = status["variants"].get(v, {})
        if not vs.get("ok"):
            res[v] = {"skipped": vs.get("reason")}
            continue
        r = bench.MitsubaRenderer(export, v)
        r.render(1, seed)  # warm-up (LLVM: JIT compilation or the kernel cache)
        pts, secs = [], []
        for spp in spps:
            img, sec, _ = r.render(spp, seed + spp)
            for _ in range(cfg["timing_repeats"] - 1):
                img2, s2, _ = r.render(spp, seed + spp)
                sec = min(sec, s2)
            if cfg["timing_repeats"] > 1 and spp == spps[-1]:
                # Mitsuba is seeded: a repeat must give the same image (results.json relies on it).
                res.setdefault("deterministic", True)
                res["deterministic"] = res["deterministic"] and bool(np.array_equal(img, img2))
            e, corr, exact, below = _errors(img, ref, mask, noise2, floor, level)
            pts.append({"rmse": e, "rmse_corrected": corr, "exact": exact, "below_reference_resolution": below})
            secs.append(sec)
        res[v] = {"integrator": "direct (emitter_samples 1, bsdf_samples 1)", "sampler": "independent",
                  "spp": list(spps), "samples": [scene.camera.width * scene.camera.height * s for s in spps],
                  "rmse": [p["rmse"] for p in pts], "rmse_corrected": [p["rmse_corrected"] for p in pts],
                  "below_reference_resolution": [p["below_reference_resolution"] for p in pts]}
        tim[v] = {"seconds": secs, "load": r.load_seconds}
    res["export_notes"] = res_notes
    return res, tim


def run_scene(name: str, cfg: dict, seed: int, index: int, status: dict, workdir: Path):
    """Every curve of one scene. Returns (results, timings)."""
    path = bench.SCENE_DIR / f"{name}.toml"
    scene, notes = bench.prepare(path, cfg["width"])
    cam = scene.camera
    mask = bench.interior_mask(scene)
    spps = [1 << k for k in range(int(math.log2(cfg["spp_max"])) + 1)]
    combos, skipped = combinations(scene, cfg["estimators"], cfg["samplers"])
    auto_plans = {scene.materials[k].name: {"strategy": p.strategy, "reason": p.reason}
                  for k, p in plans_for(scene, "auto").items()}
    auto_exact = all(p["strategy"] in EXACT_STRATEGIES for p in auto_plans.values())

    t0 = time.perf_counter()
    bench.lab_render(scene, 1, "mis", "independent", 0)  # warm-up: caster, lazy imports
    ref, ref_info, noise2 = _reference(scene, cfg, _seed(seed, index, 99), auto_exact, mask)
    t_ref = time.perf_counter() - t0
    floor, level = ref_info["resolution_floor"], ref_info["mean_level"]

    curves, curve_times = {}, {}
    for est, smp in combos:
        c = {"estimator": est, "sampler": smp, "spp": spps, "samples": [], "rmse": [], "rmse_corrected": [],
             "exact": [], "below_reference_resolution": []}
        secs = []
        for spp in spps:
            # Common random numbers: at one spp every combination sees the same seed.
            r, sec = _timed_render(scene, spp, est, smp, _seed(seed, index, 1, spp), cfg["timing_repeats"])
            e, corr, exact, below = _errors(r.image, ref, mask, noise2, floor, level)
            c["samples"].append(r.samples)
            c["rmse"].append(e)
            c["rmse_corrected"].append(corr)
            c["exact"].append(exact)
            c["below_reference_resolution"].append(below)
            secs.append(sec)
            if est == "auto":
                c["plans"] = r.plans
        curves[_key(c)] = c
        curve_times[_key(c)] = secs
    # Where auto picks one strategy for all materials, that strategy's curve is auto's.
    for est, sk in skipped.items():
        for smp in cfg["samplers"]:
            src = f"{sk['same_as']} × {smp}"
            if src in curves:
                curves[src].setdefault("also", []).append(est)

    res = {"scene": name, "resolution": [cam.width, cam.height], "interior_pixels": int(mask.sum()),
           "modifications": notes, "hemispherical": bool(scene.hemispherical_lights), "auto_plans": auto_plans,
           "auto_exact": auto_exact, "default_sampler": scene.render.sampler, "reference": ref_info,
           "skipped": skipped, "curves": curves}
    tim = {"reference": t_ref, "curves": curve_times}
    if status.get("available"):
        t1 = time.perf_counter()
        mres, mtim = _mitsuba_curves(scene, cfg, status, workdir / name, ref, mask, noise2, floor, level, spps,
                                     _seed(seed, index, 3))
        res["mitsuba"] = mres
        tim["mitsuba"] = mtim
        tim["mitsuba_total"] = time.perf_counter() - t1
    else:
        res["mitsuba"] = {"skipped": status.get("reason", "mitsuba not used")}
    return res, tim


# ---------------------------------------------------------------------------
# Derived (time-dependent) quantities: for timings.json and the figures only


def _plot_rmse(res, corrected):
    """Errors for the axes: the corrected RMSE, floored at the reference's resolution (not for exact ones)."""
    floor = res["reference"]["resolution_floor"]
    return [max(c, floor) if c > 0 else 0.0 for c in corrected]


def efficiency(rmse: float, seconds: float):
    """``1 / (MSE · t)``; None for an exact estimator (MSE 0: unbounded)."""
    if rmse <= 0:
        return None
    return 1.0 / (rmse * rmse * max(seconds, 1e-9))


def pareto_front(points: list) -> list:
    """The points no other point beats in both time and error: sorted by time, strictly falling error."""
    front, best = [], math.inf
    for p in sorted(points, key=lambda p: (p["seconds"], p["rmse"])):
        if p["rmse"] < best:
            front.append(p)
            best = p["rmse"]
    return front


def derive(res: dict, tim: dict) -> dict:
    """Efficiencies, ranks, the Pareto front, auto's place and the Mitsuba ratios of one scene."""
    out = {"combinations": {}, "pareto_front": [], "auto": {}}
    points = []
    for key, c in res["curves"].items():
        secs = tim["curves"][key]
        err = _plot_rmse(res, c["rmse_corrected"])
        eff = [efficiency(e, s) for e, s in zip(err, secs)]
        out["combinations"][key] = {"seconds": secs, "efficiency": eff, "efficiency_at_max_spp": eff[-1],
                                    "exact": bool(all(c["exact"])), "zero_error_at_max_spp": bool(c["exact"][-1]),
                                    "efficiency_is_lower_bound": bool(c["below_reference_resolution"][-1])}
        for spp, e, s in zip(c["spp"], err, secs):
            points.append({"combination": key, "estimator": c["estimator"], "sampler": c["sampler"], "spp": spp,
                           "seconds": s, "rmse": e})
    # Rank: exact estimators (RMSE 0 at every spp) first, fastest at spp 1 first; then those whose render at
    # the largest spp happened to be exact (unbounded efficiency there), fastest first; then by efficiency there.
    combos = out["combinations"]

    def order(k):
        c = combos[k]
        if c["exact"]:
            return (0, c["seconds"][0])
        if c["efficiency_at_max_spp"] is None:
            return (1, c["seconds"][-1])
        return (2, -c["efficiency_at_max_spp"])

    ranked = sorted(combos, key=order)
    out["ranking"] = ranked
    for i, k in enumerate(ranked):
        combos[k]["rank"] = i + 1
    best = ranked[0]
    out["most_efficient"] = best
    front = pareto_front(points)
    out["pareto_front"] = front
    out["pareto_share"] = {k: sum(p["combination"] == k for p in front) for k in dict.fromkeys(
        p["combination"] for p in front)}
    autos = [k for k in ranked if res["curves"][k]["estimator"] == "auto"]
    if autos:
        a = autos[0]
        default = f"auto × {res['default_sampler']}"
        out["auto"] = {
            "best_point_set": res["curves"][a]["sampler"], "rank": combos[a]["rank"], "of": len(ranked),
            "efficiency_vs_best": (None if None in (combos[a]["efficiency_at_max_spp"],
                                                    combos[best]["efficiency_at_max_spp"])
                                   else combos[a]["efficiency_at_max_spp"] / combos[best]["efficiency_at_max_spp"]),
            "exact": combos[a]["exact"],
            "points_on_front": sum(p["estimator"] == "auto" for p in front), "front_points": len(front),
            "default_point_set_rank": combos[default]["rank"] if default in combos else None,
        }
    # Mitsuba against the lab, on the same targets.
    mres = res.get("mitsuba", {})
    mt = tim.get("mitsuba") or {}
    if mt:
        ratios, tte = {}, {}
        lab = {"lab_auto": curve_key(res, "auto", res["default_sampler"]), "lab_best": best,
               "lab_mis_independent": curve_key(res, "mis", "independent")}
        lab = {k: v for k, v in lab.items() if v is not None}
        curves = {k: [{"spp": s, "seconds": t, "rmse_corrected": e} for s, t, e in
                      zip(res["curves"][v]["spp"], tim["curves"][v],
                          _plot_rmse(res, res["curves"][v]["rmse_corrected"]))]
                  for k, v in lab.items()}
        for v, t in mt.items():
            curves[f"mitsuba_{v}"] = [{"spp": s, "seconds": sec, "rmse_corrected": e} for s, sec, e in
                                      zip(mres[v]["spp"], t["seconds"], _plot_rmse(res, mres[v]["rmse_corrected"]))]
        # The common target: the smallest error every compared curve reaches (interpolated, never extrapolated).
        reach = [min(p["rmse_corrected"] for p in pts) for pts in curves.values()]
        common = max(reach) if reach else None
        targets = {"common": common} if common and common > 0 else {}
        targets.update({f"{t:g}": t for t in bench.TARGETS})
        floor = res["reference"]["resolution_floor"]
        for label, pts in curves.items():
            tte[label] = {name: bench.time_to_error(pts, tg, floor=floor) for name, tg in targets.items()}
        for name in targets:
            for lab_label in lab:
                for v in mt:
                    a = tte[lab_label][name]["seconds"]
                    b = tte[f"mitsuba_{v}"][name]["seconds"]
                    ratios[f"{lab_label}/mitsuba_{v}@{name}"] = (a / b) if (a is not None and b) else None
        out["mitsuba"] = {"targets": targets, "time_to_error": tte, "time_ratios": ratios,
                          "efficiency_at_max_spp": {v: efficiency(_plot_rmse(res, mres[v]["rmse_corrected"])[-1],
                                                                  t["seconds"][-1]) for v, t in mt.items()}}
    return out


# ---------------------------------------------------------------------------
# Figures


def _fmt_plans(plans: dict) -> str:
    strategies = {}
    for mat, p in plans.items():
        strategies.setdefault(p["strategy"], []).append(mat)
    return ", ".join(f"{s} ({', '.join(m)})" for s, m in strategies.items())


def _figure_curves(ctx, results, derived, timings, cfg):
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = list(results)
    ncol = 2 if len(names) > 1 else 1
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.4 * ncol, 5.6 * nrow), squeeze=False)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    any_below = False
    for ax, name in zip(axes.ravel(), names):
        res, der = results[name], derived[name]
        all_err = []
        for key, c in res["curves"].items():
            all_err += [e for e in _plot_rmse(res, c["rmse_corrected"]) if e > 0]
        for v, m in res.get("mitsuba", {}).items():
            if isinstance(m, dict) and "rmse_corrected" in m:
                all_err += [e for e in _plot_rmse(res, m["rmse_corrected"]) if e > 0]
        lo = min(all_err) if all_err else 1e-3
        hi = max(all_err) if all_err else 1.0
        has_exact = any(any(c["exact"]) for c in res["curves"].values())
        y_exact = lo / 4.0  # exact estimators (RMSE 0) sit on a line below the rest
        front = der["pareto_front"]
        if front:
            fx = [p["seconds"] for p in front]
            fy = [p["rmse"] if p["rmse"] > 0 else y_exact for p in front]
            ax.step(fx, fy, where="post", color="0.55", lw=6, alpha=0.35, zorder=1, solid_capstyle="round")
            ax.plot(fx, fy, ls="", marker="o", ms=13, color="0.55", alpha=0.35, zorder=1, mec="none")
        for key, c in res["curves"].items():
            secs = np.asarray(der["combinations"][key]["seconds"])
            err = np.asarray(_plot_rmse(res, c["rmse_corrected"]))
            is_auto = c["estimator"] == "auto"
            col = COLOURS[c["estimator"]]
            style = {"color": col, "marker": MARKERS[c["sampler"]], "ms": 5.5 if is_auto else 4,
                     "zorder": 4 if is_auto else 3, "alpha": 1.0 if is_auto else 0.75}
            # Lines join the measured errors only; an exact render (RMSE 0) is a marker on the exact line.
            ax.plot(secs, np.where(err > 0, err, np.nan), lw=2.0 if is_auto else 0.9, **style)
            if np.any(err <= 0):
                ax.plot(secs[err <= 0], np.full(int(np.sum(err <= 0)), y_exact), ls="", **style)
            below = np.asarray(c["below_reference_resolution"])
            if below.any():
                ax.plot(secs[below], err[below], ls="", mfc="white", **style)
        for v, m in res.get("mitsuba", {}).items():
            if not (isinstance(m, dict) and "rmse_corrected" in m):
                continue
            col, ls, mk = MITSUBA_STYLE[v]
            err = np.asarray(_plot_rmse(res, m["rmse_corrected"]))
            ax.plot(timings[name]["mitsuba"][v]["seconds"], np.where(err > 0, err, np.nan), color=col, ls=ls, lw=1.6,
                    marker=mk, ms=6, zorder=5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim((y_exact if has_exact else lo) / 1.8, hi * 1.8)
        if has_exact:
            ax.axhline(y_exact, color="0.3", lw=0.6, ls=":", zorder=2)
            ax.text(0.99, y_exact * 1.15, "exact (RMSE 0)", transform=ax.get_yaxis_transform(), ha="right",
                    va="bottom", fontsize=7.5, color="0.3")
        ax.grid(alpha=0.3, which="both")
        ax.set_xlabel("wall time of the render  [s]")
        ax.set_ylabel("RMSE over interior pixels  [W m⁻² sr⁻¹]")
        w, h = res["resolution"]
        ax.set_title(f"{name}  ({w}×{h}, spp 1…{cfg['spp_max']})", fontsize=10.5)
        a = der.get("auto", {})
        txt = "auto chose: " + _fmt_plans(res["auto_plans"])
        if a and a["exact"]:
            t1 = min(der["combinations"][k]["seconds"][0] for k in der["combinations"]
                     if k.startswith("auto ") and der["combinations"][k]["exact"])
            f0 = front[-1]  # the lowest error on the front: the fastest exact render, if any
            txt += (f"\nauto exact from spp 1 ({t1 * 1e3:.1f} ms); {len(front)} Pareto render(s), ending at "
                    f"{f0['combination']} spp {f0['spp']} ({f0['seconds'] * 1e3:.1f} ms, "
                    + ("exact" if f0["rmse"] == 0 else f"RMSE {f0['rmse']:.2g}") + ")")
        elif a:
            txt += (f"\nauto's best point set: {a['best_point_set']}, rank {a['rank']}/{a['of']} by 1/(MSE·t); "
                    f"{a['points_on_front']} of the {a['front_points']} Pareto renders")
        txt += f"\nmost efficient: {der['most_efficient']}"
        if res["skipped"]:
            same = {s["same_as"] for s in res["skipped"].values()}
            if not res["hemispherical"] and same == {"auto"}:
                txt += "\nevery estimator = auto (no hemispherical light: exact sum + pixel AA)"
            else:
                txt += "\nnot rendered (same image): " + ", ".join(f"{e} = {s['same_as']}"
                                                                 for e, s in res["skipped"].items())
        ax.text(0.0, -0.16, txt, transform=ax.transAxes, fontsize=7.8, va="top", ha="left")
        any_below = any_below or any(any(c["below_reference_resolution"]) for c in res["curves"].values())
    # Two legends for the whole figure: estimator = colour, point set = marker; then the extras.
    used_est = [e for e in ("auto",) + STRATEGIES if any(c["estimator"] == e for r in results.values()
                                                           for c in r["curves"].values())]
    h_est = [Line2D([], [], color=COLOURS[e], lw=2.0 if e == "auto" else 1.2, label=e) for e in used_est]
    h_smp = [Line2D([], [], color="0.3", ls="", marker=MARKERS[s], label=s) for s in cfg["samplers"]]
    h_more = [Line2D([], [], color="0.55", lw=6, alpha=0.35, label="Pareto front (lab)")]
    for v, (col, ls, mk) in MITSUBA_STYLE.items():
        if any(isinstance(r.get("mitsuba", {}).get(v), dict) and "rmse" in r["mitsuba"][v] for r in results.values()):
            h_more.append(Line2D([], [], color=col, ls=ls, marker=mk, label=f"Mitsuba {v} (direct)"))
    if any_below:
        h_more.append(Line2D([], [], color="0.3", ls="", marker="o", mfc="white",
                             label="below the reference's resolution"))
    fig.legend(handles=h_est, title="estimator (colour)", loc="upper center", bbox_to_anchor=(0.2, 0.0), ncol=3,
               fontsize=8.5, title_fontsize=9, frameon=False)
    fig.legend(handles=h_smp, title="point set (marker)", loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=1,
               fontsize=8.5, title_fontsize=9, frameon=False)
    fig.legend(handles=h_more, loc="upper center", bbox_to_anchor=(0.8, 0.0), ncol=1, fontsize=8.5, frameon=False)
    fig.suptitle("Speed against error: RMSE vs wall time per estimator × point set", y=1.0)
    fig.tight_layout()
    mitsuba_note = ("Mitsuba 3 direct (scalar and LLVM) on the same exported scenes, against the same reference"
                    if any("rmse" in str(r.get("mitsuba")) for r in results.values())
                    else "Mitsuba not run: " + next(iter(results.values()))["mitsuba"].get("skipped", ""))
    return ctx.figure(
        fig, "speed_vs_error",
        f"RMSE over the interior pixels (noise of the reference removed) against the wall time of each render "
        f"(fastest of {cfg['timing_repeats']}), spp 1…{cfg['spp_max']} doubling, one panel per scene, "
        f"{cfg['width']} px wide. Colour: estimator (auto black, thick); marker: point set; hollow: below the "
        f"reference's resolution (plotted at it). Grey band: the Pareto front of the lab's renders. Exact "
        f"estimators (RMSE 0) sit on the dotted line. {mitsuba_note}. Times and efficiencies are measured "
        f"(timings.json); the RMSEs are seeded (results.json).")


def _figure_efficiency(ctx, results, derived, cfg):
    import matplotlib.pyplot as plt

    names = list(results)
    ests = [e for e in ("auto",) + STRATEGIES if e in cfg["estimators"]]
    smps = [s for s in KINDS if s in cfg["samplers"]]
    fig, axes = plt.subplots(1, len(names), figsize=(3.3 * len(names) + 1.2, 0.45 * len(ests) + 2.0),
                             squeeze=False)
    im = None
    for n_ax, (ax, name) in enumerate(zip(axes[0], names)):
        res, der = results[name], derived[name]
        combos = der["combinations"]
        finite = [c["efficiency_at_max_spp"] for c in combos.values() if c["efficiency_at_max_spp"]]
        top = max(finite) if finite else 1.0
        grid = np.full((len(ests), len(smps)), np.nan)
        for i, e in enumerate(ests):
            for j, s in enumerate(smps):
                k = f"{e} × {s}"
                if k in combos:
                    c = combos[k]
                    if c["efficiency_at_max_spp"] is None:
                        grid[i, j] = 0.5
                        txt = f"#{c['rank']}\n" + ("exact" if c["exact"] else "RMSE 0")
                    else:
                        grid[i, j] = math.log10(c["efficiency_at_max_spp"] / top)
                        txt = (f"#{c['rank']}\n{c['efficiency_at_max_spp'] / top:.2g}"
                               + ("≥" if c["efficiency_is_lower_bound"] else ""))
                    colour = "w" if grid[i, j] < -2.0 else "k"
                elif e in res["skipped"]:
                    txt, colour = f"= {res['skipped'][e]['same_as']}", "0.35"
                else:
                    txt, colour = "—", "0.35"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7, color=colour)
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.92")
        im = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=-4, vmax=0.5, aspect="auto")
        ax.set_xticks(range(len(smps)))
        ax.set_xticklabels(smps, fontsize=8, rotation=20)
        ax.set_yticks(range(len(ests)))
        ax.set_yticklabels(ests if n_ax == 0 else [], fontsize=8.5)
        norm = "best non-exact" if any(c["exact"] for c in combos.values()) else "best"
        ax.set_title(f"{name}\n(÷ {norm}: {top:.3g})", fontsize=9.5)
    fig.colorbar(im, ax=axes[0].tolist(), label="log10 (efficiency / scene's best non-exact); exact: top",
                 shrink=0.9)
    fig.suptitle(f"Efficiency 1/(MSE · t) at spp {cfg['spp_max']} per estimator × point set, relative to each "
                 f"scene's most efficient", y=1.04, fontsize=11)
    return ctx.figure(
        fig, "speed_vs_error_efficiency",
        f"Efficiency 1/(MSE·t) [1/((W m⁻² sr⁻¹)² s)] of every estimator (rows) × point set (columns) at spp "
        f"{cfg['spp_max']}, divided by the scene's most efficient non-exact combination (numbers; colour log10), "
        f"with the rank (#). 'exact': RMSE 0 at every spp (the closed form), ranked first, fastest first; "
        f"'RMSE 0': that render happened to be exact (cosine-weighted Lambert under a uniform dome: exact unless a "
        f"sample falls below the geometric tangent plane), ranked next. Grey '= x': the same image as estimator x, not rendered again; '—': not "
        f"in the preset. '≥': the error is below the reference's resolution, the efficiency a lower bound. "
        f"Times measured (timings.json).")


# ---------------------------------------------------------------------------
# The experiment


def run(ctx) -> dict:
    cfg = dict(PRESETS["quick" if ctx.quick else "full"])
    t_start = time.perf_counter()
    load_before = os.getloadavg()[0]
    if cfg["mitsuba"] is False:
        status = {"available": False, "reason": "disabled by the preset"}
    else:
        status = bench.mitsuba_status()
    results, timings = {}, {}
    with tempfile.TemporaryDirectory(prefix="radiometry-speed-") as tmp:
        for name in cfg["scenes"]:
            index = list(bench.SCENES).index(name) if name in bench.SCENES else len(bench.SCENES)
            results[name], timings[name] = run_scene(name, cfg, ctx.seed, index, status, Path(tmp))
    derived = {name: derive(results[name], timings[name]) for name in results}
    _figure_curves(ctx, results, derived, timings, cfg)
    _figure_efficiency(ctx, results, derived, cfg)

    # --- timings.json: everything that depends on measured time
    t_head = {}
    for name, der in derived.items():
        c = der["combinations"][der["most_efficient"]]
        eff = c["efficiency_at_max_spp"]
        t_head[f"{name}: most efficient"] = (f"{der['most_efficient']} (exact)" if eff is None else
                                             f"{der['most_efficient']} (1/(MSE t) = {eff:.3g} at spp {cfg['spp_max']})")
        a = der.get("auto")
        if a:
            rel = "" if a["efficiency_vs_best"] is None else f", {a['efficiency_vs_best']:.2g}× the best's efficiency"
            t_head[f"{name}: auto"] = (f"best with {a['best_point_set']} points, rank {a['rank']}/{a['of']}{rel}; "
                                       f"{a['points_on_front']}/{a['front_points']} Pareto renders")
        m = der.get("mitsuba")
        if m:
            for k, v in m["time_ratios"].items():
                if v is not None and k.endswith("@common"):
                    t_head[f"{name}: time ratio {k}"] = round(v, 3)
    timings["total"] = time.perf_counter() - t_start
    write_json(Path(ctx.out) / "timings.json", {
        "machine": {"cpus": os.cpu_count(), "load_before": load_before, "load_after": os.getloadavg()[0],
                    "note": "a 1-minute load average above the CPU count means the times were taken on a shared, "
                            "busy machine"},
        "note": "wall times and everything derived from them (efficiency 1/(MSE t), ranks, Pareto fronts, "
                "Mitsuba time ratios); kept out of results.json, which is seed-determined",
        "headline": t_head, "seconds": timings, "derived": derived})

    # --- results.json: seed-determined only
    headline, lines = {}, []
    for name, res in results.items():
        last = {k: c["rmse_corrected"][-1] for k, c in res["curves"].items()}
        order = sorted(last, key=lambda k: last[k])
        autos = [k for k in order if res["curves"][k]["estimator"] == "auto"]
        best = order[0]
        headline[f"{name}: auto chose"] = _fmt_plans(res["auto_plans"])
        headline[f"{name}: lowest RMSE at spp {cfg['spp_max']}"] = (
            f"{best} ({'exact' if last[best] == 0 else format(last[best], '.3g')})")
        if autos:
            a = autos[0]
            headline[f"{name}: auto at spp {cfg['spp_max']}"] = (
                f"{a}: RMSE {last[a]:.3g}, {order.index(a) + 1}/{len(order)} by RMSE at equal spp")
        lines.append(f"{name}: auto chose {_fmt_plans(res['auto_plans'])}; lowest RMSE at spp {cfg['spp_max']} "
                     f"{best}" + (f", auto {order.index(autos[0]) + 1}/{len(order)}" if autos else ""))
        m = res.get("mitsuba", {})
        for v in bench.VARIANTS:
            mv = m.get(v)
            same = curve_key(res, "mis", "independent")
            if isinstance(mv, dict) and "rmse" in mv and same is not None:
                lab = res["curves"][same]["rmse_corrected"][-1]
                ratio = lab / mv["rmse_corrected"][-1] if mv["rmse_corrected"][-1] > 0 else None
                res.setdefault("same_estimator_rmse_ratio", {})[v] = ratio
                if ratio is not None:
                    label = f"{name}: RMSE lab mis×independent / Mitsuba {v} at spp {cfg['spp_max']}"
                    headline[label] = round(ratio, 3)
    if status.get("available"):
        mnote = (f"Mitsuba {status.get('version')} direct integrator (" + ", ".join(
            f"{v} {'used' if s.get('ok') else 'skipped: ' + str(s.get('reason'))}"
            for v, s in status["variants"].items()) + ") on the same exported scenes and reference")
    else:
        mnote = f"Mitsuba skipped: {status.get('reason')}"
    summary = (
        f"RMSE over the interior pixels against wall time for estimator × point set on {len(results)} scenes at "
        f"{cfg['width']} px wide, spp 1…{cfg['spp_max']} doubling, seed {ctx.seed}; references "
        f"{cfg['ref_batches']} × {cfg['ref_spp']} spp on Sobol points (mis, or auto where its plans are exact). "
        f"Combinations that give the same image as one rendered are not repeated (the point-light scene renders "
        f"auto only). "
        + "; ".join(lines) + f". {mnote}. results.json holds only seed-determined numbers (RMSE per spp, sample "
        f"counts, plans); wall times, efficiency 1/(MSE·t), efficiency ranks, Pareto fronts and Mitsuba time "
        f"ratios are measured and go to timings.json and the figures."
    )
    return {
        "summary": summary,
        "headline": headline,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.items()},
        "units": "RMSE in the scenes' radiance units (W m^-2 sr^-1) over interior pixels and RGB; samples = camera "
                 "samples (pixels x spp)",
        "mitsuba": {k: v for k, v in status.items() if k != "variants"} | (
            {"variants": {v: {"ok": s.get("ok"), "reason": s.get("reason")} for v, s in status["variants"].items()}}
            if "variants" in status else {}),
        "scenes": results,
    }


def findings(record: dict, timings: dict) -> str:
    """One sentence of what the run found: RMSE ranks from ``results.json``, efficiency ranks from ``timings.json``.

    Parameters
    ----------
    record : dict
        The experiment's ``results.json``.
    timings : dict
        Its ``timings.json`` (measured, machine-dependent); ``{}`` when absent.
    """
    scenes = record["results"]["scenes"]
    spp = record["results"]["config"]["spp_max"]
    first = []
    for name, res in scenes.items():
        last = {k: c["rmse_corrected"][-1] for k, c in res["curves"].items()}
        best = min(last.values())
        if any(last[k] == best for k in last if res["curves"][k]["estimator"] == "auto"):
            first.append(name)
    text = f"auto has the lowest RMSE at spp {spp} on {len(first)} of {len(scenes)} scenes"
    derived = timings.get("derived")
    if not derived:
        return text + "; no timings.json, so no efficiency ranks"
    ranks = []
    for name, der in derived.items():
        a = der["auto"]
        if not a:  # the preset rendered no auto combination on this scene
            ranks.append(f"not rendered on {name}")
            continue
        rank = f"{a['rank']}/{a['of']} on {name}"
        if a["rank"] > 1 and a["efficiency_vs_best"] is not None:
            rank += f" ({der['most_efficient']} {1 / a['efficiency_vs_best']:.2g}× as efficient)"
        ranks.append(rank)
    on_front = sum(der["auto"].get("points_on_front", 0) > 0 for der in derived.values())
    return (text + f"; by measured efficiency 1/(MSE·t) at spp {spp} (timings.json, machine-dependent) it ranks "
            + ", ".join(ranks) + f", and lands on the Pareto front on {on_front} of {len(derived)}")
