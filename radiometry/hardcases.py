"""The hard-case grid every reflectance model must survive (issue "robustness").

One grid, shared by the ``stability`` experiment and the robustness tests:

* :func:`parameter_sets` — a model's ``examples()`` plus the edges of every
  parameter range (exponents 0 and 1e6, roughness 1e-4 and 1, anisotropy
  100:1 both ways, kd + ks = 1, every choice of every enumeration);
* :func:`directions` — the pole, 1e-8 rad from it, 45°, 89.9°, the horizon
  (z = 0 and z = −0.0 exactly) and just below it, at azimuths along both
  tangent axes and in between;
* :func:`direction_pairs` — every pair of those directions plus, for each
  wo, wi = wo, wi = −wo, wi = reflect(wo) and reflect(wo) turned by ±1e-9 rad;
* :func:`sample_points` — random numbers at the ends of [0, 1): 0, 1e-9,
  1/2, 1 − 1e-9, 1 − ε, in every combination, and a seeded random set;
* :func:`run_grid` — eval, pdf, sample and the three albedo estimators of
  :func:`radiometry.checks.albedo` over the grid, counting NaN/inf, negative
  values, valid samples below the horizon, non-unit sampled directions and
  floating-point warnings (every count must be 0);
* :func:`reference_eval` and :func:`reference_pairs` — a high-precision
  (mpmath) evaluation of the model formulas where one is known, to measure
  relative errors of the float64 code (cosine powers with exponents up to
  1e6, microfacet distributions at roughness 1e-4).

Angles are in radians here; directions are float64 ``(..., 3)`` in the local
frame (z = normal).

References
----------
Pharr, Jakob, Humphreys, pbrt-v4 ``bsdfs_test.cpp``; Jakob et al.,
Mitsuba 3 ``test_*`` BSDF suites (edge-of-range parameters, grazing angles).
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .brdfs import BRDF, MODELS
from .frames import Frame, reflect, spherical_direction

__all__ = [
    "ROUGHNESS_EDGES",
    "ANISOTROPY",
    "PAIR_KINDS",
    "COUNTS",
    "parameter_sets",
    "models",
    "directions",
    "direction_pairs",
    "sample_points",
    "GridCounts",
    "run_grid",
    "has_reference",
    "reference_eval",
    "reference_pairs",
    "reference_conditioning",
    "error_floor",
    "relative_error",
]

# Roughness and other log-scale parameters with an open lower bound get this
# edge (the microfacet models' own lower bound).
ROUGHNESS_EDGES = (1e-4, 1.0)
ANISOTROPY = 100.0
# Tilt of the near-mirror pairs (rad).
MIRROR_TILT = 1e-9
PAIR_KINDS = ("grid", "wi=wo", "wi=-wo", "mirror", "mirror+-1e-9")
# Every count run_grid returns; all must be 0.
COUNTS = (
    "eval_nonfinite",
    "eval_negative",
    "pdf_nonfinite",
    "pdf_negative",
    "sample_nonfinite",
    "sample_negative",
    "sample_below_horizon",
    "sample_nonunit",
    "albedo_nonfinite",
    "albedo_negative",
    "fp_warnings",
)


# -- parameters -------------------------------------------------------------------

def _model_class(model) -> type[BRDF]:
    if isinstance(model, str):
        if model not in MODELS:
            raise ValueError(f"unknown BRDF {model!r}; allowed: {', '.join(MODELS)}")
        return MODELS[model]
    if isinstance(model, BRDF):
        return type(model)
    if isinstance(model, type) and issubclass(model, BRDF):
        return model
    raise ValueError(f"model must be a BRDF class, instance or name, got {model!r}")


def _edges(spec) -> tuple[float, float]:
    """The lowest and highest allowed values of a numeric parameter."""
    lo, hi = float(spec.low), float(spec.high)
    if spec.low_open:
        lo = ROUGHNESS_EDGES[0] if spec.log and lo == 0.0 else lo + 1e-6 * (hi - lo)
    if spec.high_open:
        hi = hi - 1e-6 * (hi - lo)
    return lo, hi


def _pairs(specs) -> list[tuple[str, str]]:
    """Parameter pairs of one kind along the two tangent axes (anisotropy)."""
    out = []
    for a, b in (("alpha_x", "alpha_y"), ("nu", "nv")):
        if a in specs and b in specs:
            out.append((a, b))
    return out


def _candidates(cls) -> list[dict]:
    specs = cls.param_specs()
    numeric = [s for s in specs.values() if s.choices is None]
    choices = [s for s in specs.values() if s.choices is not None]
    edges: list[dict] = []
    for s in numeric:
        for v in _edges(s):
            edges.append({s.name: v})
    for a, b in _pairs(specs):
        lo, hi = _edges(specs[a])
        edges += [{a: lo, b: lo}, {a: hi, b: hi}]
        if specs[a].log and hi / max(lo, 1e-300) >= ANISOTROPY:
            # 100:1 both ways, anchored at the top of the range, and the extreme ratio.
            if lo == 0.0:  # exponents: 0 and 100, 1e4 and 1e6
                edges += [{a: 100.0, b: 1.0}, {a: 1.0, b: 100.0}, {a: hi, b: hi / ANISOTROPY}, {a: lo, b: hi}]
            else:
                edges += [{a: hi, b: hi / ANISOTROPY}, {a: hi / ANISOTROPY, b: hi}, {a: lo, b: hi}, {a: hi, b: lo}]
    if "kd" in specs and "ks" in specs:
        edges += [{"kd": 0.3, "ks": 0.7}, {"kd": 0.0, "ks": 1.0}, {"kd": 1.0, "ks": 0.0}, {"kd": 0.5, "ks": 0.5}]
    if "Rs" in specs and "Rd" in specs:
        edges += [{"Rs": 1.0, "Rd": 1.0}, {"Rs": 0.0, "Rd": 1.0}]
    out = [dict(e) for e in cls.examples()] + edges
    for c in choices:
        for value in c.choices:
            out.append({c.name: value})
            out += [{**e, c.name: value} for e in edges]
    return out


def _repair(cls, cand: dict) -> dict | None:
    """``cand`` if the model accepts it, else with the other colour parameters at 0.

    Cross-parameter constraints (kd + ks <= 1) reject an edge such as kd = 1
    with the default ks; zeroing the partner keeps the edge in the grid.
    """
    try:
        cls(**cand)
        return cand
    except ValueError:
        pass
    specs = cls.param_specs()
    fixed = dict(cand)
    for s in specs.values():
        if s.rgb and s.name not in cand:
            fixed[s.name] = 0.0
    try:
        cls(**fixed)
        return fixed
    except ValueError:
        return None


def parameter_sets(model) -> list[dict]:
    """The hard-case parameter sets of a model, deduplicated, in a fixed order.

    Parameters
    ----------
    model : str, BRDF class or BRDF
        A registered model.

    Returns
    -------
    list of dict
        Full parameter dicts (every parameter named; RGB as lists), each
        accepted by the model: ``cls(**d)`` builds it. The model's own
        ``examples()`` come first.
    """
    cls = _model_class(model)
    seen, out = set(), []
    for cand in _candidates(cls):
        ok = _repair(cls, cand)
        if ok is None:
            continue
        params = cls(**ok).params()
        key = json.dumps(params, sort_keys=True)
        if key not in seen:
            seen.add(key)
            out.append(params)
    return out


def models(model) -> list[BRDF]:
    """Instances for every :func:`parameter_sets` entry."""
    cls = _model_class(model)
    return [cls(**p) for p in parameter_sets(cls)]


# -- directions ---------------------------------------------------------------------

def directions() -> tuple[list[str], np.ndarray]:
    """The hard-case directions and their labels.

    Polar angles 0, 1e-8 rad, 45°, 89.9°, z = 1e-12 and 1e-300 (just above
    the horizon, where products of cosines underflow), 90° (z = 0 exactly),
    z = −0.0 exactly and z = −1e-12 (just below the horizon), at azimuths 0
    (the tangent), 90° (the bitangent) and 30°. The pole is listed once.

    Returns
    -------
    labels : list of str
    dirs : (N, 3) float
    """
    labels, dirs = ["θ=0"], [np.array([0.0, 0.0, 1.0])]
    for phi_deg in (0.0, 30.0, 90.0):
        phi = math.radians(phi_deg)
        c, s = math.cos(phi), math.sin(phi)
        if phi_deg == 90.0:
            c = 0.0  # exactly along the bitangent
        for label, theta in (("1e-8", 1e-8), ("45°", math.pi / 4), ("89.9°", math.radians(89.9))):
            d = spherical_direction(theta, phi)
            if phi_deg == 90.0:
                d = np.array([0.0, math.sin(theta), math.cos(theta)])
            labels.append(f"θ={label},φ={phi_deg:g}°")
            dirs.append(np.asarray(d, dtype=np.float64))
        for z in (1e-12, 1e-300):  # just above the horizon (z > 0 but cos θ underflows in products)
            r = math.sqrt(1.0 - z * z)
            labels.append(f"z={z:g},φ={phi_deg:g}°")
            dirs.append(np.array([r * c, r * s, z]))
        labels.append(f"θ=90°,φ={phi_deg:g}°")
        dirs.append(np.array([c, s, 0.0]))
        labels.append(f"z=-0.0,φ={phi_deg:g}°")
        dirs.append(np.array([c, s, -0.0]))
        z = -1e-12
        r = math.sqrt(1.0 - z * z)
        labels.append(f"z=-1e-12,φ={phi_deg:g}°")
        dirs.append(np.array([r * c, r * s, z]))
    return labels, np.stack(dirs)


def _tilted(w: np.ndarray, angle: float, azimuths) -> list[np.ndarray]:
    """``w`` turned by ``angle`` toward each azimuth of its own frame."""
    frame = Frame.from_normal(w)
    return [frame.to_world(spherical_direction(angle, a)) for a in azimuths]


def direction_pairs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(wo, wi) pairs of the hard-case grid and the kind of each pair.

    Every ordered pair of :func:`directions` ("grid"), and for every wo:
    wi = wo, wi = −wo, wi = reflect(wo) and reflect(wo) turned by 1e-9 rad
    toward four azimuths of its frame (the "±" of the grid).

    Returns
    -------
    wo, wi : (P, 3) float
    kind : (P,) str, one of :data:`PAIR_KINDS`
    """
    _, d = directions()
    n = len(d)
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    wo, wi, kind = [d[a.ravel()]], [d[b.ravel()]], [np.full(n * n, "grid")]
    for w in d:
        r = reflect(w)
        extra = [("wi=wo", w), ("wi=-wo", -w), ("mirror", r)]
        extra += [("mirror+-1e-9", t) for t in _tilted(r, MIRROR_TILT, (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi))]
        wo.append(np.stack([w] * len(extra)))
        wi.append(np.stack([e[1] for e in extra]))
        kind.append(np.array([e[0] for e in extra]))
    return np.concatenate(wo), np.concatenate(wi), np.concatenate(kind)


def sample_points(*, n_random: int = 64, seed: int = 0) -> np.ndarray:
    """Random numbers for ``sample``: every combination of the ends of [0, 1), plus random ones.

    Returns
    -------
    (K, 3) float in [0, 1)
    """
    ends = np.array([0.0, 1e-9, 0.5, 1.0 - 1e-9, np.nextafter(1.0, 0.0)])
    grid = np.stack(np.meshgrid(ends, ends, ends, indexing="ij"), axis=-1).reshape(-1, 3)
    rnd = np.random.default_rng(seed).random((n_random, 3))
    return np.concatenate([grid, rnd])


# -- the checks ---------------------------------------------------------------------

@dataclass
class GridCounts:
    """Counts of :func:`run_grid` for one model (all must be 0) and what was checked.

    Attributes
    ----------
    counts : dict
        :data:`COUNTS` -> int.
    evaluated : dict
        Values computed per family: eval/pdf pairs (both orders), samples,
        albedo estimates.
    first : dict
        For each non-zero count, a description of the first offending case.
    """

    counts: dict = field(default_factory=lambda: {k: 0 for k in COUNTS})
    evaluated: dict = field(default_factory=lambda: {"pairs": 0, "samples": 0, "albedo": 0})
    first: dict = field(default_factory=dict)

    def add(self, key: str, n: int, where) -> None:
        n = int(n)
        if n:
            self.counts[key] += n
            if key not in self.first:
                self.first[key] = where() if callable(where) else where

    def merge(self, other: "GridCounts") -> None:
        for k in COUNTS:
            self.counts[k] += other.counts[k]
        for k, v in other.evaluated.items():
            self.evaluated[k] = self.evaluated.get(k, 0) + v
        for k, v in other.first.items():
            self.first.setdefault(k, v)

    @property
    def total(self) -> int:
        return int(sum(self.counts.values()))

    def to_dict(self) -> dict:
        return {"counts": dict(self.counts), "evaluated": dict(self.evaluated), "first": dict(self.first)}


def _rows(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x.reshape(x.shape[0], -1) if x.ndim else x.reshape(1, 1)


def _fmt(v) -> str:
    return "(" + ", ".join(f"{c:.17g}" for c in np.asarray(v).ravel()) + ")"


def run_grid(brdf: BRDF, *, albedo_samples: int = 64, estimators=("uniform", "cosine", "brdf"),
             seed: int = 0, out: GridCounts | None = None) -> GridCounts:
    """Run eval, pdf, sample and the albedo estimators over the hard-case grid.

    Counts NaN/inf and negative values of ``eval`` and ``pdf`` over
    :func:`direction_pairs` (both orders); NaN/inf in any field of
    ``sample`` over :func:`directions` × :func:`sample_points`, negative
    value/pdf/weight, valid samples (pdf > 0) below the horizon and valid
    sampled directions off unit length by more than 1e-9; NaN/inf and
    negative estimates of :func:`radiometry.checks.albedo` with each
    estimator at every direction; and floating-point RuntimeWarnings
    (overflow, invalid, divide) raised by the model along the way.

    Parameters
    ----------
    brdf : BRDF
    albedo_samples : int
        Samples per direction and estimator (0 skips the albedo checks).
    estimators : sequence of {"uniform", "cosine", "brdf"}
    seed : int
    out : GridCounts, optional
        Accumulate into this record instead of a new one.

    Returns
    -------
    GridCounts
    """
    from . import checks  # checks sits beside this module; imported late to keep the grid light

    res = out if out is not None else GridCounts()
    name = repr(brdf)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        wo, wi, kind = direction_pairs()
        wo2, wi2 = np.concatenate([wo, wi]), np.concatenate([wi, wo])
        kind2 = np.concatenate([kind, kind])
        f = _rows(brdf.eval(wo2, wi2))
        p = _rows(brdf.pdf(wo2, wi2))
        res.evaluated["pairs"] += len(wo2)

        def where_pair(mask):
            k = int(np.argmax(mask))
            return lambda: f"{name}: wo={_fmt(wo2[k])}, wi={_fmt(wi2[k])} ({kind2[k]}): f={_fmt(f[k])}, pdf={_fmt(p[k])}"

        for key, mask in (
            ("eval_nonfinite", ~np.all(np.isfinite(f), axis=1)),
            ("eval_negative", np.any(f < 0, axis=1)),
            ("pdf_nonfinite", ~np.all(np.isfinite(p), axis=1)),
            ("pdf_negative", np.any(p < 0, axis=1)),
        ):
            res.add(key, np.count_nonzero(mask), where_pair(mask))

        labels, d = directions()
        u = sample_points(seed=seed)
        wo_s = np.repeat(d, len(u), axis=0)
        u_s = np.tile(u, (len(d), 1))
        s = brdf.sample(wo_s, u_s)
        res.evaluated["samples"] += len(wo_s)
        val, w, sp, swi = _rows(s.value), _rows(s.weight), np.asarray(s.pdf, float).ravel(), np.asarray(s.wi, float)
        finite = (np.all(np.isfinite(val), axis=1) & np.all(np.isfinite(w), axis=1)
                  & np.isfinite(sp) & np.all(np.isfinite(swi), axis=1))
        valid = finite & (sp > 0)
        norm_err = np.abs(np.sqrt(np.einsum("ij,ij->i", swi, swi)) - 1.0)

        def where_sample(mask):
            k = int(np.argmax(mask))
            return lambda: (f"{name}: wo={_fmt(wo_s[k])}, u={_fmt(u_s[k])}: wi={_fmt(swi[k])}, "
                            f"value={_fmt(val[k])}, pdf={sp[k]:.17g}, weight={_fmt(w[k])}")

        for key, mask in (
            ("sample_nonfinite", ~finite),
            ("sample_negative", np.any(val < 0, axis=1) | np.any(w < 0, axis=1) | (sp < 0)),
            ("sample_below_horizon", valid & ~np.asarray(s.delta, bool).ravel() & (swi[:, 2] < 0)),
            ("sample_nonunit", valid & (norm_err > 1e-9)),
        ):
            res.add(key, np.count_nonzero(mask), where_sample(mask))

        if albedo_samples:
            for est in estimators:
                a = checks.albedo(brdf, d, samples=albedo_samples, estimator=est, seed=seed)
                av, ae = _rows(a.albedo), _rows(a.stderr)
                res.evaluated["albedo"] += len(d)
                bad = ~(np.all(np.isfinite(av), axis=1) & np.all(np.isfinite(ae), axis=1))
                neg = np.any(av < 0, axis=1)
                for key, mask in (("albedo_nonfinite", bad), ("albedo_negative", neg)):
                    k = int(np.argmax(mask))
                    res.add(key, np.count_nonzero(mask),
                            lambda k=k, est=est: f"{name}: {est} estimator at {labels[k]}: {_fmt(av[k])} ± {_fmt(ae[k])}")
    fp = [c for c in caught if issubclass(c.category, RuntimeWarning)]
    if fp:
        res.add("fp_warnings", len(fp), f"{name}: {fp[0].message} ({fp[0].filename}:{fp[0].lineno})")
    return res


# -- high-precision references -------------------------------------------------------

_REFERENCE_MODELS = ("lambert", "phong", "phong-normalized", "blinn-phong", "ashikhmin-shirley", "ggx", "beckmann", "ward")


def has_reference(brdf: BRDF) -> bool:
    """Whether :func:`reference_eval` knows the model's formula (scalar colours only)."""
    return type(brdf).name in _REFERENCE_MODELS and not brdf.is_rgb


def reference_pairs(*, thetas_deg=(0.0, 1e-6, 30.0, 60.0, 85.0, 89.9),
                    offsets=(0.0, 1e-9, 1e-6, 1e-4, 1e-3, 3e-3, 1e-2, 0.1, 0.5),
                    azimuths=(0.0, 0.5 * np.pi), grazing=(1e-4, 1e-8, 1e-12)) -> tuple[np.ndarray, np.ndarray]:
    """Pairs near the mirror direction, where glossy lobes are large and cos^n is ill-conditioned.

    wo at polar angles ``thetas_deg`` (azimuth 30°), wi = reflect(wo) turned
    by each of ``offsets`` (rad) toward each of ``azimuths`` of its frame,
    kept when wi is above the horizon; plus, for each z in ``grazing``, wo
    with cos θo = z paired with wi at 45° (off the lobe) in both orders,
    where terms like 1 − (1 − cos θ / 2)^5 cancel.

    Returns
    -------
    wo, wi : (P, 3) float
    """
    wo, wi = [], []
    for t in thetas_deg:
        w = spherical_direction(math.radians(t), math.radians(30.0))
        for off in offsets:
            for v in _tilted(reflect(w), off, azimuths):
                if v[2] > 0:
                    wo.append(w)
                    wi.append(v)
    other = spherical_direction(math.radians(45.0), math.radians(200.0))
    for z in grazing:
        r = math.sqrt(1.0 - z * z)
        w = np.array([r * math.cos(math.radians(30.0)), r * math.sin(math.radians(30.0)), z])
        wo += [w, other]
        wi += [other, w]
    return np.stack(wo), np.stack(wi)


def reference_eval(brdf: BRDF, wo, wi, *, dps: int = 60, part: str = "eval") -> np.ndarray:
    """f_r(wo, wi) (or the microfacet D of the half vector) in ``dps``-digit arithmetic.

    The float64 inputs are taken as exact, normalized in high precision and
    pushed through the model's published formula (see each model's module),
    so the difference to ``brdf.eval`` is the float64 code's own error plus
    the conditioning of the formula to a unit roundoff in the inputs.

    Parameters
    ----------
    brdf : BRDF
        One of the models :func:`has_reference` accepts.
    wo, wi : (P, 3) float
    dps : int
        Decimal digits of the mpmath context.
    part : {"eval", "D", "pdf"}
        ``"D"``: the normal distribution D(h) of a microfacet model at
        h = normalize(wo + wi), only. ``"pdf"``: the sampling density of
        the models whose sampler's formula is written here (Ward).

    Returns
    -------
    (P,) float
        The reference rounded to float64.
    """
    import mpmath  # high precision is a test/experiment dependency only

    if not has_reference(brdf):
        raise ValueError(f"no high-precision reference for {brdf!r}")
    if part == "pdf" and type(brdf).name not in _REFERENCE_PDF:
        raise ValueError(f"no high-precision pdf reference for {brdf!r}; allowed: {', '.join(_REFERENCE_PDF)}")
    wo, wo_rel = _split(wo)
    wi, wi_rel = _split(wi)
    fn = (_REFERENCE_PDF if part == "pdf" else _REFERENCE)[type(brdf).name]
    out = np.empty(len(wo))
    with mpmath.workdps(dps):
        mp = mpmath.mp
        for k in range(len(wo)):
            o = _mp_unit(mp, wo[k], None if wo_rel is None else wo_rel[k])
            i = _mp_unit(mp, wi[k], None if wi_rel is None else wi_rel[k])
            if part == "D":
                out[k] = float(_mp_D(mp, brdf, o, i))
            elif o[2] <= 0 or i[2] <= 0:
                out[k] = 0.0
            else:
                out[k] = float(fn(mp, brdf, o, i))
    return out


def reference_conditioning(brdf: BRDF, wo, wi, *, dps: int = 60, part: str = "eval",
                           step: float = 2.0 ** -53) -> np.ndarray:
    """Relative change of the reference under a unit roundoff of the inputs.

    Each of the six input components (wo and wi) is multiplied by (1 + ε)
    in turn (a componentwise relative perturbation, exact in high
    precision; zero components stay exact, as they are in float64), the
    reference is re-evaluated, and the relative changes are summed: the
    first-order error floor Σ_k |v_k ∂f/∂v_k| ε / |f| that no float64
    implementation can beat for inputs given to float64 precision (the
    componentwise condition number times ε). A float64 result whose error
    is within a small multiple of it is backward stable; one far above it
    loses accuracy in its own arithmetic.

    The reference normalizes its inputs, so the floor does not contain the
    sensitivity to a direction's length: a formula that is exact only for
    unit vectors and amplifies their 1-ulp length errors shows up as an
    error above the floor.

    Returns
    -------
    (P,) float
    """
    wo = np.asarray(wo, dtype=np.float64).reshape(-1, 3)
    wi = np.asarray(wi, dtype=np.float64).reshape(-1, 3)
    base = reference_eval(brdf, wo, wi, dps=dps, part=part)
    total = np.zeros(len(wo))
    zero = np.zeros_like(wo)
    for which, v in ((0, wo), (1, wi)):
        for k in range(3):
            d = zero.copy()
            d[:, k] = v[:, k] * step  # exact: a power-of-two scaling
            args = ((wo, d), (wi, zero)) if which == 0 else ((wo, zero), (wi, d))
            ref = reference_eval(brdf, *args, dps=dps, part=part)
            total += relative_error(ref, base)
    return total


def error_floor(ref, conditioning) -> np.ndarray:
    """The relative error a float64 evaluation cannot avoid: conditioning + (1 + |ln f|) ε.

    Besides the inputs' roundoff (``conditioning``, from
    :func:`reference_conditioning`), a value computed as exp(y) — Gaussian
    lobes, cos^n α = exp(n log cos α) — inherits the rounding of y, a
    relative error |y| ε ≈ |ln f| ε; the leading 1 is the final rounding.
    """
    ref = np.abs(np.asarray(ref, dtype=np.float64))
    with np.errstate(divide="ignore"):
        log = np.where(ref > 0, np.abs(np.log(np.where(ref > 0, ref, 1.0))), 0.0)
    return np.asarray(conditioning, dtype=np.float64) + (1.0 + log) * 2.0 ** -53


def relative_error(x, ref, *, tiny: float = 1e-290) -> np.ndarray:
    """|x − ref| / max(|ref|, tiny), per element (values below ``tiny`` count as 0)."""
    x = np.asarray(x, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.abs(x - ref) / np.maximum(np.abs(ref), tiny)


def _split(v):
    """``(v, delta)`` pairs (an exact additive perturbation of v) or plain arrays."""
    if isinstance(v, tuple):
        a, r = v
        return np.asarray(a, dtype=np.float64).reshape(-1, 3), np.asarray(r, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    return a, None


def _mp_unit(mp, v, rel=None):
    x, y, z = (mp.mpf(float(c)) for c in v)
    if rel is not None:
        x, y, z = (c + mp.mpf(float(r)) for c, r in zip((x, y, z), rel))
    n = mp.sqrt(x * x + y * y + z * z)
    return (x / n, y / n, z / n)


def _mp_half(mp, o, i):
    h = [o[k] + i[k] for k in range(3)]
    n = mp.sqrt(h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
    return [c / n for c in h], n


def _mp_cos_alpha(mp, o, i):
    r = (-o[0], -o[1], o[2])
    return max(mp.mpf(0), i[0] * r[0] + i[1] * r[1] + i[2] * r[2])


def _mp_phong(mp, b, o, i):
    lobe = _mp_cos_alpha(mp, o, i) ** mp.mpf(b.n) / i[2]
    return mp.mpf(b.kd) / mp.pi + mp.mpf(b.ks) * lobe


def _mp_phong_normalized(mp, b, o, i):
    n = mp.mpf(b.n)
    return mp.mpf(b.kd) / mp.pi + mp.mpf(b.ks) * (n + 2) / (2 * mp.pi) * _mp_cos_alpha(mp, o, i) ** n


def _mp_blinn_phong(mp, b, o, i):
    n = mp.mpf(b.n)
    h, hn = _mp_half(mp, o, i)
    if hn == 0:
        return mp.mpf(b.kd) / mp.pi
    if b.normalization == "approx":
        norm = (n + 8) / (8 * mp.pi)
    else:
        norm = (n + 2) * (n + 4) / (8 * mp.pi * (mp.mpf(2) ** (-n / 2) + n))
    return mp.mpf(b.kd) / mp.pi + mp.mpf(b.ks) * norm * h[2] ** n


def _mp_ashikhmin_shirley(mp, b, o, i):
    nu, nv = mp.mpf(b.nu), mp.mpf(b.nv)
    rs, rd = mp.mpf(b.Rs), mp.mpf(b.Rd)
    h, hn = _mp_half(mp, o, i)
    kh = hn / 2
    diffuse = (28 * rd / (23 * mp.pi) * (1 - rs) * (1 - (1 - i[2] / 2) ** 5) * (1 - (1 - o[2] / 2) ** 5))
    if hn == 0:
        return diffuse
    s2 = h[0] ** 2 + h[1] ** 2
    e = nu if s2 == 0 else (nu * h[0] ** 2 + nv * h[1] ** 2) / s2
    fres = rs + (1 - rs) * (1 - kh) ** 5
    spec = mp.sqrt((nu + 1) * (nv + 1)) / (8 * mp.pi) * h[2] ** e / (kh * max(i[2], o[2])) * fres
    return spec + diffuse


def _mp_D(mp, b, o, i):
    h, hn = _mp_half(mp, o, i)
    if hn == 0 or h[2] <= 0:
        return mp.mpf(0)
    ax, ay = mp.mpf(b.alpha_x), mp.mpf(b.alpha_y)
    if type(b).name == "ggx":
        q = (h[0] / ax) ** 2 + (h[1] / ay) ** 2 + h[2] ** 2
        return 1 / (mp.pi * ax * ay * q * q)
    e = ((h[0] / ax) ** 2 + (h[1] / ay) ** 2) / h[2] ** 2
    return mp.exp(-e) / (mp.pi * ax * ay * h[2] ** 4)


def _mp_lambda(mp, b, w):
    ax, ay = mp.mpf(b.alpha_x), mp.mpf(b.alpha_y)
    t = ((ax * w[0]) ** 2 + (ay * w[1]) ** 2) / w[2] ** 2
    if type(b).name == "ggx":
        return (mp.sqrt(1 + t) - 1) / 2
    if t == 0:
        return mp.mpf(0)
    a = 1 / mp.sqrt(t)
    return (mp.erf(a) - 1) / 2 + mp.exp(-a * a) / (2 * a * mp.sqrt(mp.pi))


def _mp_microfacet(mp, b, o, i):
    h, hn = _mp_half(mp, o, i)
    if hn == 0:
        return mp.mpf(0)
    lo, li = _mp_lambda(mp, b, o), _mp_lambda(mp, b, i)
    g2 = 1 / ((1 + lo) * (1 + li)) if b.masking == "separable" else 1 / (1 + lo + li)
    f0 = mp.mpf(b.F0)
    c = o[0] * h[0] + o[1] * h[1] + o[2] * h[2]
    fres = f0 + (1 - f0) * (1 - c) ** 5
    return _mp_D(mp, b, o, i) * g2 * fres / (4 * o[2] * i[2])


def _mp_ward(mp, b, o, i):
    h, hn = _mp_half(mp, o, i)
    diffuse = mp.mpf(b.kd) / mp.pi
    if hn == 0:
        return diffuse
    ax, ay = mp.mpf(b.alpha_x), mp.mpf(b.alpha_y)
    e = ((h[0] / ax) ** 2 + (h[1] / ay) ** 2) / h[2] ** 2
    if b.variant == "ward":
        norm = mp.sqrt(o[2] * i[2])
    elif b.variant == "duer":
        norm = o[2] * i[2]
    else:
        c = o[0] * h[0] + o[1] * h[1] + o[2] * h[2]
        norm = c * c * h[2] ** 4
    return diffuse + mp.mpf(b.ks) * mp.exp(-e) / (4 * mp.pi * ax * ay * norm)


def _mp_ward_pdf(mp, b, o, i):
    """p exp(−E) / (4π αx αy (wo·h) cos³ θh) + (1 − p) cos θi / π (Walter 2005), p = Ward's lobe choice."""
    p = mp.mpf(b._p_specular)
    pdf = (1 - p) * i[2] / mp.pi
    h, hn = _mp_half(mp, o, i)
    if hn == 0:
        return pdf
    ax, ay = mp.mpf(b.alpha_x), mp.mpf(b.alpha_y)
    e = ((h[0] / ax) ** 2 + (h[1] / ay) ** 2) / h[2] ** 2
    return pdf + p * mp.exp(-e) / (4 * mp.pi * ax * ay * (hn / 2) * h[2] ** 3)


def _mp_lambert(mp, b, o, i):
    return mp.mpf(b.kd) / mp.pi


_REFERENCE = {
    "lambert": _mp_lambert,
    "phong": _mp_phong,
    "phong-normalized": _mp_phong_normalized,
    "blinn-phong": _mp_blinn_phong,
    "ashikhmin-shirley": _mp_ashikhmin_shirley,
    "ggx": _mp_microfacet,
    "beckmann": _mp_microfacet,
    "ward": _mp_ward,
}
_REFERENCE_PDF = {"ward": _mp_ward_pdf}
