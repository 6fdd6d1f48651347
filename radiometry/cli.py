"""The ``radiometry`` command: parses arguments and calls the library.

Every verb reports bad input as one line on stderr and exits with status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import sys

from . import __version__

__all__ = ["main", "build_parser"]


class UsageError(ValueError):
    """Contradictory or malformed options, reported like any bad input."""


def parse_value(text: str):
    """A ``--param`` value: a number, a comma-separated RGB triple, or a word."""
    parts = text.split(",")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        if len(parts) > 1:
            raise UsageError(f"parameter value {text!r} must be a number or three comma-separated numbers") from None
        return text
    if len(nums) == 1:
        return nums[0]
    if len(nums) == 3:
        return tuple(nums)
    raise UsageError(f"parameter value {text!r} must be a number or three comma-separated numbers")


def parse_params(items) -> dict:
    """``["alpha_x=0.1", "kd=0.2,0.3,0.4"]`` -> ``{"alpha_x": 0.1, "kd": (0.2, 0.3, 0.4)}``."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--param takes NAME=VALUE, got {item!r}")
        out[name.strip()] = parse_value(value.strip())
    return out


def parse_vector(text: str, what: str) -> tuple[float, float, float]:
    """``"1,2,3"`` -> ``(1.0, 2.0, 3.0)``, naming ``what`` on error."""
    try:
        vals = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"{what} must be three comma-separated numbers, got {text!r}") from None
    if len(vals) != 3:
        raise UsageError(f"{what} must be three comma-separated numbers, got {text!r}")
    return vals


def _int_at_least(low: int, why: str):
    """An argparse type: an integer >= ``low``, with ``why`` in its help."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
        return value

    parse.__doc__ = f"argparse type: an integer >= {low} ({why})."
    return parse


# numpy's seeds cannot be negative; counts such as --jobs start at 1.
_seed = _int_at_least(0, "seeds")
_positive = _int_at_least(1, "counts such as --jobs")


def _check_writable(path, what: str, *, folder: bool = False) -> None:
    """Fail before a long computation if ``path`` (a file, or a folder) cannot be written.

    Nothing is created: the deepest existing ancestor must be a folder in
    which a file can be made.
    """
    import os
    import tempfile
    from pathlib import Path

    target = Path(path)
    if target.is_dir() and not folder:
        raise UsageError(f"{what} {str(path)!r} is a folder, not a file")
    if target.exists() and not target.is_dir() and folder:
        raise UsageError(f"{what} {str(path)!r} is a file, not a folder")
    probe = target if folder and target.is_dir() else target.parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{what} {str(path)!r}: {str(probe)!r} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".radiometry-write-test.", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise UsageError(f"{what} {str(path)!r}: cannot write in {str(probe)!r} ({exc.strerror or exc})") from None


def _print_json(data) -> None:
    from .io import _json_default

    print(json.dumps(data, indent=2, default=_json_default, allow_nan=False))


# -- experiments and reports -------------------------------------------------

def _cmd_list(args) -> int:
    from experiments.runner import describe_all

    for name, desc in describe_all():
        print(f"{name:24s} {desc}")
    return 0


def _cmd_run(args) -> int:
    from experiments.runner import run_experiment

    run_experiment(args.name, quick=args.quick, seed=args.seed, out=args.out, jobs=args.jobs)
    return 0


def _cmd_report(args) -> int:
    from experiments.runner import run_report

    index = run_report(quick=args.quick, seed=args.seed, out=args.out, jobs=args.jobs)
    print(f"report written: {index}")
    return 0


def _add_experiment_verbs(sub) -> None:
    p = sub.add_parser("list", help="list the experiments with one-line descriptions")
    p.set_defaults(func=_cmd_list)

    def common(p):
        p.add_argument("--quick", action="store_true", help="the quick preset (minutes, not hours)")
        p.add_argument("--seed", type=_seed, default=0, help="root seed (default 0)")
        p.add_argument("--out", default="reports", help="output folder (default reports/)")
        p.add_argument("--jobs", type=_positive, default=1, help="worker processes for sweep points (default 1)")

    p = sub.add_parser("run", help="run one experiment into OUT/NAME")
    p.add_argument("name", help="experiment name (see `radiometry list`)")
    common(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("report", help="run every experiment and write OUT/index.html and index.md")
    common(p)
    p.set_defaults(func=_cmd_report)


# -- scenes: render and probe -------------------------------------------------

def _scene_overrides(args) -> dict:
    return {k: getattr(args, k) for k in ("spp", "shading", "estimator", "sampler", "seed")
            if getattr(args, k, None) is not None}


def _cmd_render(args) -> int:
    from .io import IMAGE_FORMATS, save_image
    from .render import render
    from .scene import load_scene

    ext = "." + args.out.rsplit(".", 1)[-1].lower() if "." in args.out else ""
    if ext not in IMAGE_FORMATS:
        raise UsageError(f"--out must end in one of {', '.join(IMAGE_FORMATS)}, got {args.out!r}")
    if not (args.exposure > 0 and args.exposure != float("inf")):
        raise UsageError(f"--exposure must be a finite number > 0, got {args.exposure}")
    _check_writable(args.out, "--out")
    scene = load_scene(args.scene)
    result = render(scene, **_scene_overrides(args), threads=args.threads,
                    progress=None if not args.quiet else False)
    save_image(args.out, result.image, exposure=args.exposure)
    summary = result.summary()
    summary["out"] = args.out
    if args.json:
        _print_json(summary)
    else:
        plans = "; ".join(f"{m}: {p['strategy']} ({p['reason']})" for m, p in summary["plans"].items())
        print(f"{args.out}: {summary['samples']} samples in {summary['seconds']:.2f} s, "
              f"mean radiance {', '.join(f'{x:.4g}' for x in summary['mean_radiance'])}")
        print(f"estimator: {plans}")
    return 0


def _cmd_probe(args) -> int:
    from .probe import probe
    from .scene import load_scene

    if args.wo is not None and args.toward_camera:
        raise UsageError("--wo and --toward-camera contradict each other: give one")
    scene = load_scene(args.scene)
    at = parse_vector(args.at, "--at")
    normal = parse_vector(args.normal, "--normal")
    wo = parse_vector(args.wo, "--wo") if args.wo is not None else None
    if args.toward_camera and scene.camera is None:
        raise UsageError("--toward-camera needs a [camera] in the scene")
    names = [m.name for m in scene.materials]
    if args.material is not None and args.material not in names:
        raise UsageError(f"--material {args.material!r} is not in the scene; defined: {', '.join(names) or 'none'}")
    if wo is None and not args.toward_camera and scene.camera is None:
        wo = normal
    kwargs = dict(wo=wo, material=args.material, samples=args.samples,
                  estimator=args.estimator, sampler=args.sampler, seed=args.seed)
    result = probe(scene, at, normal, **kwargs)
    if args.json:
        _print_json(result)
    else:
        fmt = lambda v, e: ", ".join(f"{a:.6g} ± {b:.2g}" for a, b in zip(v, e))  # noqa: E731
        print(f"radiance   [W/(m² sr)]: {fmt(result['radiance'], result['radiance_stderr'])}")
        print(f"irradiance [W/m²]     : {fmt(result['irradiance'], result['irradiance_stderr'])}")
        print(f"samples: {result['samples']}, estimator: {result['estimator']['strategy']} "
              f"({result['estimator']['reason']})")
    return 0


def _add_scene_verbs(sub) -> None:
    from .estimators import ESTIMATORS
    from .samplers import KINDS
    from .shading import SHADING_MODES

    def estimation(p):
        p.add_argument("--estimator", choices=ESTIMATORS, help="hemisphere estimator (default: the scene's, else auto)")
        p.add_argument("--sampler", choices=KINDS, help="point set (default: the scene's, else sobol)")
        p.add_argument("--seed", type=_seed, help="seed (default: the scene's, else 0)")
        p.add_argument("--json", action="store_true", help="print a JSON summary")

    p = sub.add_parser("render", help="render a TOML scene to an image (.npy, .pfm, .exr, .hdr, .png)")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", required=True, help="output image; the format follows the extension")
    p.add_argument("--spp", type=int, help="samples per pixel")
    p.add_argument("--shading", choices=SHADING_MODES, help="flat, gouraud, phong or exact")
    p.add_argument("--exposure", type=float, default=1.0, help="exposure multiplier for .png previews")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=_positive, help="tiles rendered at once (default: the CPU count; "
                   "the image does not depend on it)")
    estimation(p)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("probe", help="reflected radiance and irradiance at one surface point")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--at", required=True, help="the point X,Y,Z")
    p.add_argument("--normal", required=True, help="its normal NX,NY,NZ")
    p.add_argument("--wo", help="direction toward the viewer X,Y,Z (default: toward the camera)")
    p.add_argument("--toward-camera", action="store_true", help="view from the scene camera")
    p.add_argument("--material", help="material name (default: the first)")
    p.add_argument("--samples", type=int, help="hemisphere samples (default 65536; an exact estimate takes 1)")
    estimation(p)
    p.set_defaults(func=_cmd_probe)


# -- fitting: simulated gonioreflectometer data and emcee inference -----------

def _parse_fix(items) -> dict:
    for item in items or ():
        if "=" not in item or item.startswith("="):
            raise UsageError(f"--fix takes NAME=VALUE, got {item!r}")
    return parse_params(items)


def _parse_noise(text: str) -> dict:
    """``none`` | ``gaussian:SIGMA_REL`` | ``poisson:EXPOSURE_S`` -> keyword arguments of gonio.measure."""
    kind, _, level = text.partition(":")
    if kind == "none" and not level:
        return {"noise": "none"}
    if kind in ("gaussian", "poisson") and level:
        try:
            value = float(level)
        except ValueError:
            raise UsageError(f"--noise level must be a number, got {level!r}") from None
        return {"noise": kind, ("sigma_rel" if kind == "gaussian" else "exposure"): value}
    raise UsageError(f"--noise must be none, gaussian:SIGMA_REL or poisson:EXPOSURE_S, got {text!r}")


def _parse_axis(name: str, text: str) -> list:
    """``START:STOP:COUNT`` (inclusive, evenly spaced) or ``V1,V2,...``, in degrees."""
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            n = int(count)
            if n < 1:
                raise ValueError
            return [float(start) + (float(stop) - float(start)) * k / max(n - 1, 1) for k in range(n)]
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--grid {name}= takes START:STOP:COUNT or V1,V2,..., got {text!r}") from None


def _parse_grid(items) -> dict:
    from .gonio import DEFAULT_AXES

    axes = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or name not in DEFAULT_AXES:
            raise UsageError(f"--grid takes AXIS=VALUES with AXIS one of {', '.join(DEFAULT_AXES)}, got {item!r}")
        axes[name] = _parse_axis(name, text)
    return axes


def _cmd_gonio(args) -> int:
    from .brdfs import make_brdf
    from .gonio import DEFAULT_AXES, Setup, grid, measure

    noise = _parse_noise(args.noise)
    if args.no_sigma and noise["noise"] != "gaussian":
        raise UsageError("--no-sigma applies to gaussian noise only")
    brdf = make_brdf(args.model, **parse_params(args.param))
    axes = {**DEFAULT_AXES, **_parse_grid(args.grid)}
    setup = Setup(geometry=args.geometry, intensity=args.intensity, distance=args.distance,
                  detector_distance=args.distance)
    table = measure(brdf, grid(**axes), setup=setup, report_sigma=not args.no_sigma, seed=args.seed, **noise)
    table.write_csv(args.out)
    print(f"{args.out}: {len(table)} rows of {table.kind}; dropped {table.meta['dropped']}")
    return 0


def _cmd_fit(args) -> int:
    from pathlib import Path

    import warnings

    from .fit import FitModel, MisspecificationWarning, fit
    from .io import write_json
    from .measurements import read_csv

    _check_writable(args.out, "--out", folder=True)
    table = read_csv(args.data)
    model = FitModel(args.model, fit=args.fit, fixed=_parse_fix(args.fix))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MisspecificationWarning)  # printed below as one line
        result = fit(table, model, walkers=args.walkers, steps=args.steps, seed=args.seed, progress=args.progress)
    gof = result.goodness_of_fit
    for note in model.held_notes() + model.notes + ([gof["note"]] if gof["note"] else []):
        print(f"radiometry fit: note: {note}", file=sys.stderr)
    if gof["misspecified"]:
        print(f"radiometry fit: warning: {gof['warning']}", file=sys.stderr)
    out = Path(args.out)
    summary = result.to_dict()
    summary["data"] = str(args.data)
    write_json(out / "fit.json", summary)
    result.corner_plot(out / "corner.png")
    result.predictive_plot(table, out / "predictive.png")
    if args.json:
        _print_json(summary)
    else:
        for name, s in result.summary.items():
            print(f"{name:>12s} = {s['median']:.6g}  68% [{s['p16']:.6g}, {s['p84']:.6g}]  "
                  f"95% [{s['p2.5']:.6g}, {s['p97.5']:.6g}]")
        d, c = result.diagnostics, result.criteria
        print(f"{result.likelihood} likelihood, {c['n_data']} rows: WAIC {c['waic']:.2f} ± {c['waic_se']:.2f}, "
              f"BIC {c['bic']:.2f}; acceptance {d['acceptance_mean']:.2f}, chain {d['chain_over_tau']:.0f} τ"
              f"{'' if d['converged'] else ' (NOT converged)'}")
        print(f"goodness of fit: chi2/dof {gof['chi2_per_dof']:.3g} over {gof['dof']} dof at the optimum, "
              f"posterior predictive p {gof['ppc_p_value']:.3g}{' (MISSPECIFIED)' if gof['misspecified'] else ''}")
        print(f"wrote {out / 'fit.json'}, {out / 'corner.png'}, {out / 'predictive.png'}")
    return 0


def _add_fit_verbs(sub) -> None:
    from .brdfs import MODELS
    from .gonio import GEOMETRIES

    p = sub.add_parser("gonio", help="simulate a gonioreflectometer measurement table (CSV)")
    p.add_argument("model", choices=list(MODELS), help="BRDF model")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
    p.add_argument("--noise", default="gaussian:0.02",
                   help="none, gaussian:SIGMA_REL or poisson:EXPOSURE_S (default gaussian:0.02)")
    p.add_argument("--no-sigma", action="store_true", help="gaussian noise: omit the sigma column (fit infers it)")
    p.add_argument("--grid", action="append", metavar="AXIS=VALUES",
                   help="override an axis (theta_i, phi_i, theta_o, phi_o) with START:STOP:COUNT or V1,V2,... degrees")
    p.add_argument("--geometry", choices=GEOMETRIES, default="patch", help="sample shape (default patch)")
    p.add_argument("--intensity", type=float, default=1.0, help="light intensity, W/sr (default 1)")
    p.add_argument("--distance", type=float, default=1.0, help="light and detector distance, m (default 1)")
    p.add_argument("--seed", type=_seed, default=0, help="noise seed (default 0)")
    p.add_argument("--out", required=True, help="output CSV")
    p.set_defaults(func=_cmd_gonio)

    p = sub.add_parser("fit", help="infer BRDF parameters from a measurement CSV with emcee")
    p.add_argument("data", help="measurement table (CSV)")
    p.add_argument("--model", required=True, choices=list(MODELS), help="BRDF model to fit")
    p.add_argument("--fit", nargs="+", metavar="NAME", help="parameters to infer (default: every numeric one not fixed)")
    p.add_argument("--fix", action="append", metavar="NAME=VALUE", help="fixed parameter (repeatable)")
    p.add_argument("--walkers", type=int, default=32, help="emcee walkers (default 32)")
    p.add_argument("--steps", type=int, default=2000, help="steps per walker (default 2000)")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    p.add_argument("--progress", action="store_true", help="show emcee's progress bar")
    p.add_argument("--out", required=True, help="output folder for fit.json, corner.png, predictive.png")
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.set_defaults(func=_cmd_fit)


# -- speed against error: the benchmark against Mitsuba 3 -------------------

def _cmd_bench(args) -> int:
    from pathlib import Path

    from experiments.bench import format_summary, run

    out = Path(args.out) if args.out else None
    if out is not None:
        _check_writable(out, "--out", folder=True)
    result = run(quick=args.quick, out=out, log=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        _print_json(result)
    else:
        print(format_summary(result))
        if out is not None:
            print(f"wrote {out / 'results.json'}")
    return 0


def _add_bench_verbs(sub) -> None:
    p = sub.add_parser("bench", help="speed against error: ray layer, samples/s and time to RMSE vs Mitsuba 3")
    p.add_argument("--quick", action="store_true", help="the quick preset (128 px wide, minutes)")
    p.add_argument("--json", action="store_true", help="print the full results as JSON")
    p.add_argument("--out", help="folder for results.json and the reference/Mitsuba/agreement images")
    p.set_defaults(func=_cmd_bench)


# -- BRDF property checks: albedo and the check table ------------------------

def _parse_number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{what} must be a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise UsageError(f"{what} must be finite, got {text!r}")
    return value


def _parse_count(text: str, what: str) -> int:
    """An integer count, also written as 1e6."""
    value = _parse_number(text, what)
    if value != int(value) or value < 2:
        raise UsageError(f"{what} must be an integer >= 2, got {text!r}")
    return int(value)


def _with_notes(verb: str, call):
    """``call()``, its UnseenLobeWarnings printed on stderr as one line each and returned as notes for --json.

    Returns
    -------
    result, notes : whatever ``call`` returns, list of str
    """
    import warnings

    from .coverage import UnseenLobeWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnseenLobeWarning)
        result = call()
    notes = []
    for w in caught:
        if not issubclass(w.category, UnseenLobeWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            continue
        notes.append(str(w.message))
        print(f"radiometry {verb}: warning: {w.message}", file=sys.stderr)
    return result, notes


def _cmd_albedo(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from .brdfs import make_brdf
    from .checks import albedo
    from .frames import spherical_direction

    theta = _parse_number(args.theta, "--theta")
    if not 0.0 <= theta <= 90.0:
        raise UsageError(f"--theta must be in [0, 90] degrees, got {args.theta}")
    phi = _parse_number(args.phi, "--phi")
    samples = _parse_count(args.samples, "--samples")
    brdf = make_brdf(args.model, **parse_params(args.param))
    wo = spherical_direction(np.radians(theta), np.radians(phi))
    with tqdm(total=samples, unit="samples", leave=False, disable=not sys.stderr.isatty()) as bar:
        result, notes = _with_notes("albedo", lambda: albedo(
            brdf, wo, samples=samples, estimator=args.estimator, sampler=args.sampler,
            seed=args.seed, incident=args.incident, progress=bar.update))
    if args.json:
        _print_json({**result.to_dict(), "notes": notes})
        return 0
    a, e = np.atleast_1d(result.albedo), np.atleast_1d(result.stderr)
    value = ", ".join(f"{x:.6g} ± {s:.2g}" for x, s in zip(a, e))
    what = "reflectance R(wi)" if args.incident else "albedo ρ(wo)"
    how = "exact (delta lobe)" if brdf.is_delta else f"{args.estimator} estimator, {args.sampler} points"
    print(f"{args.model} {what} at θ = {theta:g}°, φ = {phi:g}°: {value}  ({result.samples} samples, {how})")
    return 0


def _cmd_check(args) -> int:
    import time

    from .brdfs import make_brdf
    from .checks import check_all

    brdf = make_brdf(args.model, **parse_params(args.param))
    start = time.perf_counter()
    rows = check_all(brdf, quick=not args.thorough, seed=args.seed, figure_dir=args.figures)
    seconds = time.perf_counter() - start
    failed = [r.property for r in rows if r.verdict == "fail"]
    found = [r.property for r in rows if r.verdict == "violation found"]
    if args.json:
        _print_json({"model": args.model, "params": brdf.params(), "rows": [r.to_dict() for r in rows],
                     "failed": failed, "violations_found": found, "seconds": seconds})
    else:
        claimed = {True: "yes", False: "no", None: "-"}
        table = [("property", "claimed", "measured", "verdict")]
        table += [(r.property, claimed[r.claimed], r.measured, r.verdict) for r in rows]
        widths = [max(len(row[k]) for row in table) for k in range(4)]
        for row in table:
            print(" | ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        print(f"{args.model} {brdf.params()}: {len(failed)} claimed properties fail, "
              f"{len(found)} violations found in unclaimed ones ({seconds:.1f} s)")
    return 1 if failed else 0


def _add_check_verbs(sub) -> None:
    from .checks import ESTIMATORS
    from .samplers import KINDS

    def model(p):
        # Free strings, checked by the library: a bad name or value is a
        # one-line error like every other bad input.
        p.add_argument("model", help="BRDF model name")
        p.add_argument("--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
        p.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
        p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("albedo", help="directional albedo of a BRDF (white furnace) with its standard error")
    model(p)
    p.add_argument("--theta", required=True, metavar="DEG", help="polar angle of the direction, degrees in [0, 90]")
    p.add_argument("--phi", default="0", metavar="DEG", help="azimuth, degrees (default 0)")
    p.add_argument("--samples", default=str(1 << 20), metavar="N", help="samples (default 1048576; 1e6 is accepted)")
    p.add_argument("--estimator", default="brdf", metavar="NAME",
                   help=f"{', '.join(ESTIMATORS)} (default brdf: the model's own importance sampling)")
    p.add_argument("--sampler", default="independent", metavar="KIND",
                   help=f"{', '.join(KINDS)} (default independent)")
    p.add_argument("--incident", action="store_true",
                   help="the direction is the light's: reflectance ∫ f(wo, wi) cos θo dωo (differs for non-reciprocal models)")
    p.set_defaults(func=_cmd_albedo)

    p = sub.add_parser("check", help="property checks of a BRDF: claimed | measured | verdict table")
    model(p)
    p.add_argument("--figures", metavar="DIR", help="save the figure of every failed chi-square test here")
    p.add_argument("--thorough", action="store_true", help="16x the samples and more azimuths (minutes)")
    p.set_defaults(func=_cmd_check)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="radiometry",
        description="A ray-traced BRDF sampling and radiometry lab.",
    )
    parser.add_argument("--version", action="version", version=f"radiometry {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    _add_scene_verbs(sub)
    _add_fit_verbs(sub)
    _add_check_verbs(sub)
    _add_experiment_verbs(sub)
    _add_bench_verbs(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``radiometry`` console script."""
    from .allocator import retain_freed_memory
    from .cpu_dispatch import pin_numeric_dispatch

    retain_freed_memory()  # renders reuse their temporaries' pages (see radiometry.allocator)
    # Same seed, same bits on other CPUs (see radiometry.cpu_dispatch); a no-op when a caller of main()
    # imported numpy first, as the console script never does.
    pin_numeric_dispatch()
    try:
        parser = build_parser()  # imports most of the library: a Ctrl-C here is common
        args, extra = parser.parse_known_args(argv)
    except KeyboardInterrupt:
        print("radiometry: interrupted", file=sys.stderr)
        return 130
    if extra:  # reported by the verb's parser, so that the message names the verb and its usage
        verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        verbs.choices[args.verb].error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return args.func(args) or 0
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"radiometry {args.verb}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"radiometry {args.verb}: interrupted", file=sys.stderr)
        return 130
    except MemoryError as exc:
        if args.debug:
            raise
        print(f"radiometry {args.verb}: error: out of memory ({_one_line(exc) or 'MemoryError'})", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug, but still one line unless --debug
        if args.debug:
            raise
        print(f"radiometry {args.verb}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(run with --debug for the traceback)", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (numpy arrays in messages span several)."""
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
