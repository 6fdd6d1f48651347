"""The ``radiometry`` command: parses arguments and calls the library.

Every verb reports bad input as one line on stderr and exits with status 2;
``--debug`` shows the traceback instead. The exit statuses are listed in
:data:`EXIT_CODES` (and in ``radiometry --help``).

Options follow three rules. A flag that can be given twice accumulates
(``--param``, ``--fix``, ``--fit``, ``--grid``), and naming one parameter or
axis twice is an error; any other flag given twice is an error naming it.
A value that starts with a minus sign is a value, not a flag, when it is a
number or a comma-separated list of numbers (``--normal -0.6,0,-0.8``).
Every size-like option has a cap (:data:`CAPS`), checked before any work.
Whatever the lab did not use or chose by itself is said in a note, on
stderr and in the ``notes`` of ``--json``.

Only the chosen verb's options are built, so ``radiometry --help`` imports
nothing numeric; a verb's own ``--help`` imports the registries its choices
come from.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import warnings

from . import __version__

__all__ = ["main", "build_parser", "EXIT_CODES", "CAPS"]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_CHECK_FAILED = 3
EXIT_BUSY = 4  # radiometry.io.FolderBusy.exit_status
EXIT_INTERRUPTED = 130

#: Exit status -> meaning, for every verb.
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_INTERNAL: "internal error (a bug): one line on stderr, --debug shows the traceback",
    EXIT_USAGE: "bad input or options: one line on stderr naming what was wrong",
    EXIT_CHECK_FAILED: "`check` ran, and a property the model claims failed",
    EXIT_BUSY: "the output folder is held by another running radiometry process",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
}

# One-core rates measured on the development machine, warm: albedo ~3.5 M samples/s (GGX,
# BRDF sampling), probe ~0.5 M samples/s (sun-sky map, MIS), render ~1.5 M camera samples/s
# (GGX under a dome, MIS). The caps keep one command within about an hour of one core.
#: verb -> option -> (largest value, why). Checked before any work; listed in each verb's --help.
CAPS = {
    "render": {
        "--spp": (1 << 20, "more is days of work per megapixel; render several seeds and average"),
        "camera samples": (1 << 32, "width x height x spp; about 50 minutes of one core at ~1.5 M samples/s"),
        "--threads": (256, "more threads than cores only adds overhead"),
    },
    "probe": {"--samples": (1 << 30, "about 35 minutes of one core at ~0.5 M samples/s")},
    "albedo": {"--samples": (1 << 32, "about 20 minutes of one core at ~3.5 M samples/s")},
    "gonio": {
        "--grid COUNT": (1 << 16, "values on one axis"),
        "grid rows": (1 << 21, "the product of the four axes; ~1 KiB of memory per row (262,144 rows "
                               "measured at +255 MiB), so ~2 GiB at the cap"),
    },
    "fit": {
        "--walkers": (4096, "emcee needs at least 2x the parameters; thousands only slow every step"),
        "--steps": (10**6, "the chain is kept in memory: steps x walkers x parameters float64"),
        "walkers x steps": (10**8, "log-posterior evaluations, each over every row of the table"),
    },
    "run": {"--jobs": (256, "worker processes; more than the cores only adds overhead")},
    "report": {"--jobs": (256, "worker processes; more than the cores only adds overhead")},
}

# A number, or comma-separated numbers, after a minus sign: a value such as -0.6,0,-0.8.
_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf(?:inity)?|nan"
_NEGATIVE_VALUES = re.compile(rf"^-(?:{_NUMBER})(?:,[-+]?(?:{_NUMBER}))*$", re.IGNORECASE)


class UsageError(ValueError):
    """Contradictory or malformed options, reported like any bad input."""


class _GivenOnce:
    """An argparse action that refuses to be given twice (mixed into store actions)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = vars(namespace).setdefault("_given", set())
        if self.dest in given:
            raise argparse.ArgumentError(self, "given more than once; give it once")
        given.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


class _StoreOnce(_GivenOnce, argparse._StoreAction):
    pass


class _StoreTrueOnce(_GivenOnce, argparse._StoreTrueAction):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with the lab's rules: negative vectors are values, single flags are single, errors are one line."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)
        # argparse treats '-0.6,0,-0.8' as a flag (its pattern knows only '-1' and '-.5').
        self._negative_number_matcher = _NEGATIVE_VALUES
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)
        self.register("action", "store_true", _StoreTrueOnce)

    def error(self, message):
        # One line, like every other bad input; the usage is one `--help` away.
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _cap(verb: str, option: str, value: int) -> int:
    """``value`` if within ``CAPS[verb][option]``, else a UsageError naming the cap and why."""
    limit, why = CAPS[verb][option]
    if value > limit:
        raise UsageError(f"{option} = {value:,} exceeds the cap of {limit:,} for `radiometry {verb}` ({why})")
    return value


def _caps_epilog(verb: str) -> str | None:
    caps = CAPS.get(verb)
    if not caps:
        return None
    return "caps (checked before any work):\n" + "\n".join(
        f"  {option} <= {limit:,}: {why}" for option, (limit, why) in caps.items())


def _exit_epilog() -> str:
    return "exit status:\n" + "\n".join(f"  {code:>3}  {meaning}" for code, meaning in EXIT_CODES.items())


def _note(args, text: str) -> None:
    """Say on stderr (and in ``--json``'s notes) what the lab chose or did not use."""
    args.notes.append(text)
    print(f"radiometry {args.verb}: note: {text}", file=sys.stderr, flush=True)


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


def parse_params(items, flag: str = "--param") -> dict:
    """``["alpha_x=0.1", "kd=0.2,0.3,0.4"]`` -> ``{"alpha_x": 0.1, "kd": (0.2, 0.3, 0.4)}``.

    A name given twice is an error: the second value would silently win.
    """
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"{flag} takes NAME=VALUE, got {item!r}")
        if name in out:
            raise UsageError(f"{flag} {name} is given twice ({out[name]!r}, then {value.strip()!r}); give it once")
        out[name] = parse_value(value.strip())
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


def _int_in(low: int, verb: str | None = None, option: str | None = None):
    """An argparse type: an integer >= ``low`` (and within ``CAPS[verb][option]`` when given)."""
    high, why = CAPS[verb][option] if verb else (None, "")

    def parse(text: str) -> int:
        allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high:,}]"
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {allowed}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"must be {allowed}{f' ({why})' if high is not None else ''}, "
                                             f"got {text!r}")
        return value

    parse.__doc__ = f"argparse type: an integer in [{low}, {high}]."
    return parse


# numpy's seeds cannot be negative.
_seed = _int_in(0)


def _parse_number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{what} must be a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise UsageError(f"{what} must be finite, got {text!r}")
    return value


def _parse_count(text: str, what: str, low: int, verb: str) -> int:
    """An integer count >= ``low``, also written as 1e6, within its cap."""
    try:
        value = int(text)  # exact beyond 2**53, where a float would round
    except ValueError:
        value = _parse_number(text, what)
    if value != int(value) or value < low:
        raise UsageError(f"{what} must be an integer >= {low}, got {text!r}")
    return _cap(verb, what, int(value))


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


def _with_notes(args, data: dict) -> dict:
    """``data`` with the command's notes added to (or after) its own."""
    # A library note can arrive twice: in its result and as the warning the CLI turned into a note.
    return {**data, "notes": list(dict.fromkeys([*data.get("notes", []), *args.notes]))}


def _dump_json(data: dict) -> None:
    from .io import _json_default

    print(json.dumps(data, indent=2, default=_json_default, allow_nan=False))


def _print_json(args, data: dict) -> None:
    _dump_json(_with_notes(args, data))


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


def _args_list(p) -> None:
    pass


def _args_experiments(p, verb: str) -> None:
    p.add_argument("--quick", action="store_true", help="the quick preset (minutes, not hours)")
    p.add_argument("--seed", type=_seed, default=0, help="root seed (default 0)")
    p.add_argument("--out", default="reports", help="output folder (default reports/); one writer at a time")
    p.add_argument("--jobs", type=_int_in(1, verb, "--jobs"), default=1,
                   help="worker processes for sweep points (default 1)")


def _args_run(p) -> None:
    p.add_argument("name", help="experiment name (see `radiometry list`)")
    _args_experiments(p, "run")


def _args_report(p) -> None:
    _args_experiments(p, "report")


# -- scenes: render and probe -------------------------------------------------

def _cmd_render(args) -> int:
    from .io import IMAGE_FORMATS, save_image
    from .render import render
    from .scene import load_scene

    ext = "." + args.out.rsplit(".", 1)[-1].lower() if "." in args.out else ""
    if ext not in IMAGE_FORMATS:
        raise UsageError(f"--out must end in one of {', '.join(IMAGE_FORMATS)}, got {args.out!r}")
    if args.exposure is not None and ext != ".png":
        raise UsageError(f"--exposure applies to .png previews only; {ext} stores linear radiance as computed")
    exposure = 1.0 if args.exposure is None else args.exposure
    if not (exposure > 0 and exposure != float("inf")):
        raise UsageError(f"--exposure must be a finite number > 0, got {args.exposure}")
    _check_writable(args.out, "--out")
    scene = load_scene(args.scene)
    if scene.camera is not None:
        spp = scene.render.spp if args.spp is None else args.spp
        _cap("render", "camera samples", scene.camera.width * scene.camera.height * spp)
    settings = {k: getattr(args, k) for k in ("spp", "shading", "estimator", "sampler", "seed")
                if getattr(args, k) is not None}
    result = render(scene, **settings, threads=args.threads, progress=None if not args.quiet else False)
    save_image(args.out, result.image, exposure=exposure)
    if args.json:
        summary = result.summary()
        summary["inputs"] = {"scene": args.scene, "out": args.out, "width": scene.camera.width,
                             "height": scene.camera.height, "spp": result.spp, "shading": result.shading,
                             "estimator": result.estimator, "sampler": result.sampler,
                             "seed": scene.render.seed if args.seed is None else args.seed,
                             "threads": args.threads, "exposure": exposure if ext == ".png" else None}
        summary["units"] = {"mean_radiance": "W/(m^2 sr)", "seconds": "s", "width": "px", "height": "px"}
        summary["out"] = args.out
        _print_json(args, summary)
    else:
        summary = result.summary()
        plans = "; ".join(f"{m}: {p['strategy']} ({p['reason']})" for m, p in summary["plans"].items())
        print(f"{args.out}: {summary['samples']} samples in {summary['seconds']:.2f} s, "
              f"mean radiance {', '.join(f'{x:.4g}' for x in summary['mean_radiance'])}")
        print(f"estimator: {plans}")
    return 0


def _cmd_probe(args) -> int:
    from .probe import DEFAULT_SAMPLES, probe
    from .scene import load_scene

    if args.wo is not None and args.toward_camera:
        raise UsageError("--wo and --toward-camera contradict each other: give one")
    samples = None if args.samples is None else _parse_count(args.samples, "--samples", 1, "probe")
    at = parse_vector(args.at, "--at")
    normal = parse_vector(args.normal, "--normal")
    scene = load_scene(args.scene)
    if args.toward_camera and scene.camera is None:
        raise UsageError("--toward-camera needs a [camera] in the scene")
    names = [m.name for m in scene.materials]
    if args.material is not None and args.material not in names:
        raise UsageError(f"--material {args.material!r} is not in the scene; defined: {', '.join(names) or 'none'}")
    if args.wo is not None:
        wo, wo_from = parse_vector(args.wo, "--wo"), "--wo"
    elif scene.camera is not None:
        wo = tuple(float(c) - float(p) for c, p in zip(scene.camera.position, at))
        wo_from = "toward the camera"
    else:
        wo, wo_from = normal, "along the normal"
        _note(args, "--wo not given and the scene has no [camera]: viewing along the normal")
    settings = scene.render
    kwargs = dict(wo=wo, material=args.material, samples=samples,
                  estimator=settings.estimator if args.estimator is None else args.estimator,
                  sampler=settings.sampler if args.sampler is None else args.sampler,
                  seed=settings.seed if args.seed is None else args.seed)
    result = probe(scene, at, normal, **kwargs)
    if args.json:
        result["inputs"] = {"scene": args.scene, "at": at, "normal": normal, "wo": wo, "wo_from": wo_from,
                            "material": args.material or (names[0] if names else None),
                            "samples": DEFAULT_SAMPLES if samples is None else samples,
                            **{k: kwargs[k] for k in ("estimator", "sampler", "seed")}}
        result["units"] = {"radiance": "W/(m^2 sr)", "irradiance": "W/m^2", "at": "world units"}
        _print_json(args, result)
    else:
        fmt = lambda v, e: ", ".join(f"{a:.6g} ± {b:.2g}" for a, b in zip(v, e))  # noqa: E731
        print(f"radiance   [W/(m² sr)]: {fmt(result['radiance'], result['radiance_stderr'])}")
        print(f"irradiance [W/m²]     : {fmt(result['irradiance'], result['irradiance_stderr'])}")
        print(f"samples: {result['samples']}, estimator: {result['estimator']['strategy']} "
              f"({result['estimator']['reason']})")
    return 0


def _estimation(p) -> None:
    from .estimators import ESTIMATORS
    from .samplers import KINDS

    p.add_argument("--estimator", choices=ESTIMATORS, help="hemisphere estimator (default: the scene's, else auto)")
    p.add_argument("--sampler", choices=KINDS, help="point set (default: the scene's, else sobol)")
    p.add_argument("--seed", type=_seed, help="seed (default: the scene's, else 0)")
    p.add_argument("--json", action="store_true", help="print a JSON summary (inputs, results, units, notes)")


def _args_render(p) -> None:
    from .shading import SHADING_MODES

    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", required=True, help="output image; the format follows the extension")
    p.add_argument("--spp", type=_int_in(1, "render", "--spp"), help="samples per pixel (default: the scene's)")
    p.add_argument("--shading", choices=SHADING_MODES, help="flat, gouraud, phong or exact")
    p.add_argument("--exposure", type=float, help="exposure multiplier of a .png preview (default 1; "
                   "other formats store radiance and refuse it)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=_int_in(1, "render", "--threads"),
                   help="tiles rendered at once (default: the CPU count; the image does not depend on it)")
    _estimation(p)


def _args_probe(p) -> None:
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--at", required=True, help="the point X,Y,Z")
    p.add_argument("--normal", required=True, help="its normal NX,NY,NZ")
    p.add_argument("--wo", help="direction toward the viewer X,Y,Z (default: toward the camera, "
                   "else along the normal, with a note)")
    p.add_argument("--toward-camera", action="store_true", help="view from the scene camera")
    p.add_argument("--material", help="material name (default: the first)")
    p.add_argument("--samples", metavar="N", help="hemisphere samples (default 65536; 1e6 is accepted; "
                   "an exact estimate takes 1, with a note)")
    _estimation(p)


# -- fitting: simulated gonioreflectometer data and emcee inference -----------

def _parse_noise(text: str) -> dict:
    """``none`` | ``gaussian:SIGMA_REL`` | ``poisson:EXPOSURE_S`` -> keyword arguments of gonio.measure."""
    kind, _, level = text.partition(":")
    if kind == "none" and not level:
        return {"noise": "none"}
    if kind in ("gaussian", "poisson") and level:
        what = "SIGMA_REL (relative standard deviation)" if kind == "gaussian" else "EXPOSURE_S (seconds)"
        try:
            value = float(level)
        except ValueError:
            value = float("nan")
        if not 0.0 < value < float("inf"):
            raise UsageError(f"--noise {kind}:{what} must be a finite number > 0, got {level!r}")
        return {"noise": kind, ("sigma_rel" if kind == "gaussian" else "exposure"): value}
    raise UsageError(f"--noise must be none, gaussian:SIGMA_REL or poisson:EXPOSURE_S, got {text!r}")


def _parse_axis(name: str, text: str) -> list:
    """``START:STOP:COUNT`` (inclusive, evenly spaced) or ``V1,V2,...``, in degrees."""
    usage = f"--grid {name}= takes START:STOP:COUNT or V1,V2,..., got {text!r}"
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            start, stop, n = float(start), float(stop), int(count)
            if n < 1:
                raise ValueError
        else:
            values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(usage) from None
    if ":" not in text:
        return _cap_axis(name, values)
    if n == 1 and start != stop:
        raise UsageError(f"--grid {name}={text}: one value cannot span {start:g} to {stop:g}; "
                         f"give COUNT >= 2 or START = STOP")
    _cap_axis(name, range(n))
    return [start + (stop - start) * k / max(n - 1, 1) for k in range(n)]


def _cap_axis(name: str, values):
    limit, why = CAPS["gonio"]["--grid COUNT"]
    if len(values) > limit:
        raise UsageError(f"--grid {name}: {len(values):,} values exceed the cap of {limit:,} ({why})")
    return values


def _parse_grid(items) -> dict:
    from .gonio import DEFAULT_AXES

    axes = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or name not in DEFAULT_AXES:
            raise UsageError(f"--grid takes AXIS=VALUES with AXIS one of {', '.join(DEFAULT_AXES)}, got {item!r}")
        if name in axes:
            raise UsageError(f"--grid {name} is given twice; give each axis once")
        axes[name] = _parse_axis(name, text)
    return axes


def _cmd_gonio(args) -> int:
    from math import prod

    from .brdfs import make_brdf
    from .gonio import DEFAULT_AXES, Setup, grid, measure

    noise = _parse_noise(args.noise)
    if args.no_sigma and noise["noise"] != "gaussian":
        raise UsageError("--no-sigma applies to gaussian noise only")
    if args.seed is not None and noise["noise"] == "none":
        raise UsageError("--seed is not used with --noise none (nothing is random); drop it")
    seed = 0 if args.seed is None else args.seed
    brdf = make_brdf(args.model, **parse_params(args.param))
    axes = {**DEFAULT_AXES, **_parse_grid(args.grid)}
    _cap("gonio", "grid rows", prod(len(v) for v in axes.values()))
    setup = Setup(geometry=args.geometry, intensity=args.intensity, distance=args.distance,
                  detector_distance=args.distance)
    table = measure(brdf, grid(**axes), setup=setup, report_sigma=not args.no_sigma,
                    seed=seed, **noise)
    table.write_csv(args.out)
    if args.json:
        _print_json(args, {
            "out": args.out, "rows": len(table), "kind": table.kind, "meta": table.meta,
            "inputs": {"model": args.model, "params": brdf.params(), **noise, "grid": axes,
                       "geometry": setup.geometry, "intensity": setup.intensity, "distance": setup.distance,
                       "seed": None if noise["noise"] == "none" else seed,
                       "report_sigma": noise["noise"] == "gaussian" and not args.no_sigma},
            "units": {"grid": "deg", "intensity": "W/sr", "distance": "m", "exposure": "s",
                      "sigma_rel": "1 (a fraction of the radiance)"},
        })
    else:
        print(f"{args.out}: {len(table)} rows of {table.kind}; dropped {table.meta['dropped']}")
    return 0


def _cmd_fit(args) -> int:
    from pathlib import Path

    from .fit import FitModel, MisspecificationWarning, fit
    from .io import lock_folder, write_json
    from .measurements import read_csv

    names = args.fit
    if names is not None and len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise UsageError(f"--fit {twice} is given twice; name each parameter once")
    _cap("fit", "walkers x steps", args.walkers * args.steps)
    _check_writable(args.out, "--out", folder=True)
    table = read_csv(args.data)
    model = FitModel(args.model, fit=names, fixed=parse_params(args.fix, "--fix"))
    out = Path(args.out)
    with lock_folder(out):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MisspecificationWarning)  # printed below as one line
            result = fit(table, model, walkers=args.walkers, steps=args.steps, seed=args.seed,
                         progress=args.progress)
        gof = result.goodness_of_fit
        for note in model.held_notes() + model.notes + ([gof["note"]] if gof["note"] else []):
            _note(args, note)
        if gof["misspecified"]:
            print(f"radiometry fit: warning: {gof['warning']}", file=sys.stderr)
        summary = result.to_dict()
        summary["data"] = str(args.data)
        summary = _with_notes(args, summary)
        write_json(out / "fit.json", summary)
        result.corner_plot(out / "corner.png")
        result.predictive_plot(table, out / "predictive.png")
    if args.json:
        _dump_json(summary)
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


def _args_gonio(p) -> None:
    from .brdfs import MODELS
    from .gonio import GEOMETRIES

    p.add_argument("model", choices=list(MODELS), help="BRDF model")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
    p.add_argument("--noise", default="gaussian:0.02",
                   help="none, gaussian:SIGMA_REL (> 0) or poisson:EXPOSURE_S (> 0, with expected counts "
                        "per reading <= 9.2e18) (default gaussian:0.02)")
    p.add_argument("--no-sigma", action="store_true", help="gaussian noise: omit the sigma column (fit infers it)")
    p.add_argument("--grid", action="append", metavar="AXIS=VALUES",
                   help="override an axis (theta_i, phi_i, theta_o, phi_o) with START:STOP:COUNT or V1,V2,... "
                        "degrees (repeatable, once per axis)")
    p.add_argument("--geometry", choices=GEOMETRIES, default="patch", help="sample shape (default patch)")
    p.add_argument("--intensity", type=float, default=1.0, help="light intensity, W/sr (default 1)")
    p.add_argument("--distance", type=float, default=1.0, help="light and detector distance, m (default 1)")
    p.add_argument("--seed", type=_seed, help="noise seed (default 0; refused with --noise none)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--json", action="store_true", help="print a JSON summary (inputs, rows, units, notes)")


def _args_fit(p) -> None:
    from .brdfs import MODELS

    p.add_argument("data", help="measurement table (CSV)")
    p.add_argument("--model", required=True, choices=list(MODELS), help="BRDF model to fit")
    p.add_argument("--fit", action="extend", nargs="+", metavar="NAME",
                   help="parameters to infer (repeatable: --fit a --fit b is --fit a b; "
                        "default: every numeric one not fixed)")
    p.add_argument("--fix", action="append", metavar="NAME=VALUE", help="fixed parameter (repeatable)")
    p.add_argument("--walkers", type=_int_in(1, "fit", "--walkers"), default=32, help="emcee walkers (default 32)")
    p.add_argument("--steps", type=_int_in(1, "fit", "--steps"), default=2000,
                   help="steps per walker (default 2000)")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    p.add_argument("--progress", action="store_true", help="show emcee's progress bar")
    p.add_argument("--out", required=True, help="output folder for fit.json, corner.png, predictive.png "
                   "(one writer at a time)")
    p.add_argument("--json", action="store_true", help="print the JSON summary")


# -- speed against error: the benchmark against Mitsuba 3 -------------------

def _cmd_bench(args) -> int:
    import contextlib
    from pathlib import Path

    from experiments.bench import format_summary, run

    from .io import lock_folder

    out = Path(args.out) if args.out else None
    if out is not None:
        _check_writable(out, "--out", folder=True)
    with lock_folder(out) if out is not None else contextlib.nullcontext():
        result = run(quick=args.quick, out=out, log=lambda m: print(m, file=sys.stderr, flush=True))
    if args.json:
        _print_json(args, result)
    else:
        print(format_summary(result))
        if out is not None:
            print(f"wrote {out / 'results.json'}")
    return 0


def _args_bench(p) -> None:
    p.add_argument("--quick", action="store_true", help="the quick preset (128 px wide, minutes)")
    p.add_argument("--json", action="store_true", help="print the full results as JSON")
    p.add_argument("--out", help="folder for results.json and the reference/Mitsuba/agreement images")


# -- BRDF property checks: albedo and the check table ------------------------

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
    samples = _parse_count(args.samples, "--samples", 2, "albedo")
    brdf = make_brdf(args.model, **parse_params(args.param))
    wo = spherical_direction(np.radians(theta), np.radians(phi))
    with tqdm(total=samples, unit="samples", leave=False, disable=not sys.stderr.isatty()) as bar:
        result = albedo(brdf, wo, samples=samples, estimator=args.estimator, sampler=args.sampler,
                        seed=args.seed, incident=args.incident, progress=bar.update)
    if brdf.is_delta:
        _note(args, f"{args.model} is a delta lobe: one exact sample; --samples, --estimator, --sampler "
                    "and --seed are not used")
    elif result.samples != samples:
        _note(args, f"--samples {samples} rounded up to {result.samples} (whole {args.sampler} point sets "
                    "in every replicate)")
    what = "reflectance R(wi)" if args.incident else "albedo ρ(wo)"
    if args.json:
        _print_json(args, {
            **result.to_dict(),
            "quantity": "reflectance R(wi)" if args.incident else "albedo rho(wo)",
            "inputs": {"model": args.model, "params": brdf.params(), "theta": theta, "phi": phi,
                       "direction": wo, "incident": args.incident, "samples": samples,
                       "estimator": args.estimator, "sampler": args.sampler, "seed": args.seed},
            "units": {"albedo": "1 (a fraction of the incident power)", "theta": "deg", "phi": "deg",
                      "direction": "unit vector, local frame (z = normal)"},
        })
        return 0
    a, e = np.atleast_1d(result.albedo), np.atleast_1d(result.stderr)
    value = ", ".join(f"{x:.6g} ± {s:.2g}" for x, s in zip(a, e))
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
        _print_json(args, {"model": args.model, "params": brdf.params(), "rows": [r.to_dict() for r in rows],
                           "failed": failed, "violations_found": found, "seconds": seconds,
                           "inputs": {"model": args.model, "params": brdf.params(), "seed": args.seed,
                                      "preset": "thorough" if args.thorough else "quick",
                                      "figures": args.figures},
                           "units": {"seconds": "s"},
                           "exit_status": EXIT_CHECK_FAILED if failed else EXIT_OK})
    else:
        claimed = {True: "yes", False: "no", None: "-"}
        table = [("property", "claimed", "measured", "verdict")]
        table += [(r.property, claimed[r.claimed], r.measured, r.verdict) for r in rows]
        widths = [max(len(row[k]) for row in table) for k in range(4)]
        for row in table:
            print(" | ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        print(f"{args.model} {brdf.params()}: {len(failed)} claimed properties fail, "
              f"{len(found)} violations found in unclaimed ones ({seconds:.1f} s)")
    return EXIT_CHECK_FAILED if failed else EXIT_OK


def _model_args(p) -> None:
    # Free strings, checked by the library: a bad name or value is a
    # one-line error like every other bad input.
    p.add_argument("model", help="BRDF model name")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="model parameter (repeatable)")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON (inputs, results, units, notes)")


def _args_albedo(p) -> None:
    from .checks import ESTIMATORS
    from .samplers import KINDS

    _model_args(p)
    p.add_argument("--theta", required=True, metavar="DEG", help="polar angle of the direction, degrees in [0, 90]")
    p.add_argument("--phi", default="0", metavar="DEG", help="azimuth, degrees (default 0)")
    p.add_argument("--samples", default=str(1 << 20), metavar="N", help="samples (default 1048576; 1e6 is accepted)")
    p.add_argument("--estimator", default="brdf", metavar="NAME",
                   help=f"{', '.join(ESTIMATORS)} (default brdf: the model's own importance sampling)")
    p.add_argument("--sampler", default="independent", metavar="KIND",
                   help=f"{', '.join(KINDS)} (default independent)")
    p.add_argument("--incident", action="store_true",
                   help="the direction is the light's: reflectance ∫ f(wo, wi) cos θo dωo (differs for non-reciprocal models)")


def _args_check(p) -> None:
    _model_args(p)
    p.add_argument("--figures", metavar="DIR", help="save the figure of every failed chi-square test here")
    p.add_argument("--thorough", action="store_true", help="16x the samples and more azimuths (minutes)")


#: verb -> (one-line help, argument builder, command). The builders import what their
#: choices come from, so only the chosen verb's are run.
_VERBS = {
    "render": ("render a TOML scene to an image (.npy, .pfm, .exr, .hdr, .png)", _args_render, _cmd_render),
    "probe": ("reflected radiance and irradiance at one surface point", _args_probe, _cmd_probe),
    "gonio": ("simulate a gonioreflectometer measurement table (CSV)", _args_gonio, _cmd_gonio),
    "fit": ("infer BRDF parameters from a measurement CSV with emcee", _args_fit, _cmd_fit),
    "albedo": ("directional albedo of a BRDF (white furnace) with its standard error", _args_albedo, _cmd_albedo),
    "check": ("property checks of a BRDF: claimed | measured | verdict table (exit 3 when a claimed one fails)",
              _args_check, _cmd_check),
    "list": ("list the experiments with one-line descriptions", _args_list, _cmd_list),
    "run": ("run one experiment into OUT/NAME", _args_run, _cmd_run),
    "report": ("run every experiment and write OUT/index.html and index.md", _args_report, _cmd_report),
    "bench": ("speed against error: ray layer, samples/s and time to RMSE vs Mitsuba 3", _args_bench, _cmd_bench),
}


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    """The command's parser: every verb's options, or only those of ``verb``.

    The other verbs are still listed (for ``--help`` and argparse's choice
    check) but their options, and the imports they need, are not built;
    ``verb=""`` builds none (``radiometry --help``).
    """
    parser = _Parser(prog="radiometry", description="A ray-traced BRDF sampling and radiometry lab.",
                     epilog=_exit_epilog())
    parser.add_argument("--version", action="version", version=f"radiometry {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks instead of one-line errors")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    for name, (text, add_arguments, command) in _VERBS.items():
        p = sub.add_parser(name, help=text, description=text, epilog=_caps_epilog(name))
        if verb is None or verb == name:
            add_arguments(p)
        p.set_defaults(func=command)
    return parser


def _verb_of(argv) -> str:
    """The verb in ``argv``: the first word that is not one of the (valueless) global flags, or ``""``."""
    return next((a for a in argv if not a.startswith("-")), "")


def main(argv=None) -> int:
    """Entry point of the ``radiometry`` console script."""
    from .allocator import retain_freed_memory
    from .cpu_dispatch import pin_numeric_dispatch

    retain_freed_memory()  # renders reuse their temporaries' pages (see radiometry.allocator)
    # Same seed, same bits on other CPUs (see radiometry.cpu_dispatch); a no-op when a caller of main()
    # imported numpy first, as the console script never does.
    pin_numeric_dispatch()
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser(_verb_of(argv))  # a verb's options import its registries: Ctrl-C here is common
        args, extra = parser.parse_known_args(argv)
    except KeyboardInterrupt:
        print("radiometry: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if extra:  # reported by the verb's parser, so that the message names the verb and its usage
        verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        verbs.choices[args.verb].error(f"unrecognized arguments: {' '.join(extra)}")
    args.notes = []

    def show(message, category, filename, lineno, file=None, line=None):
        # A library warning is one line, like every other message, and part of the JSON's notes.
        label = "" if issubclass(category, UserWarning) else f"{category.__name__}: "
        _note(args, f"{label}{_one_line(message)}")

    with warnings.catch_warnings():
        warnings.showwarning = show
        return _run(args)


def _run(args) -> int:
    """Run the verb, turning every exception into one line and its exit status."""
    try:
        return args.func(args) or EXIT_OK
    except KeyboardInterrupt:
        print(f"radiometry {args.verb}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - every kind still gets one line unless --debug
        if args.debug:
            raise
        status = getattr(exc, "exit_status", None)
        if status is not None:
            print(f"radiometry {args.verb}: error: {_one_line(exc)}", file=sys.stderr)
            return status
        if isinstance(exc, (ValueError, OSError)):
            print(f"radiometry {args.verb}: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_USAGE
        if isinstance(exc, MemoryError):
            print(f"radiometry {args.verb}: error: out of memory ({_one_line(exc) or 'MemoryError'})",
                  file=sys.stderr)
            return EXIT_USAGE
        print(f"radiometry {args.verb}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(run with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def _one_line(exc) -> str:
    """An exception's (or warning's) message on one line (numpy arrays in messages span several)."""
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())
