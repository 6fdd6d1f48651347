"""The lab's calculator for one surface point: reflected radiance and irradiance.

Estimates are progressive (emcee's ``sample`` generator / ``run_mcmc``
split): :func:`probe_progress` yields the running mean, its standard error
and the sample count after every chunk, and :func:`probe` runs it to the
requested count. Each chunk is an independent randomized point set, so for
``stratified`` and ``sobol`` points the standard error comes from the spread
of the chunk means (randomized QMC); for independent points it comes from
the per-sample variance. Exact terms (delta lights, closed forms, delta
lobes) have zero standard error and take one sample.

The irradiance E = ∫ L_i cos θ V dω is estimated as π times the radiance
reflected by a virtual white Lambert surface (kd = 1, ka = 1) with the same
estimator, so both numbers come from one machinery.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .brdfs import Lambert
from .coverage import unseen_lobe_notes
from .estimators import EXACT_STRATEGIES, HEMI_DIMS, make_surface, shade
from .render import estimator_notes, plans_for, show_notes
from .samplers import KINDS, points
from .shading import tangent_hint
from .validation import as_directions, as_vectors

__all__ = ["Progressive", "probe", "probe_progress"]


class Progressive:
    """Running mean and standard error of (n, 3) sample values or chunk means.

    ``add(values)`` takes the values of one chunk. With ``replicates=True``
    each chunk counts as one randomized replicate (its mean is one
    observation); otherwise every value is one observation. Chunks are
    merged with Chan, Golub & LeVeque's (1979) pairwise update of the mean
    and the sum of squared deviations, which keeps small variances accurate
    where the one-pass sum of squares cancels.
    """

    def __init__(self, replicates: bool):
        self.replicates = replicates
        self.n = 0
        self._obs = 0
        self._mean = np.zeros(3)
        self._m2 = np.zeros(3)

    def add(self, values: np.ndarray) -> None:
        values = np.asarray(values, dtype=np.float64).reshape(-1, 3)
        self.n += len(values)
        obs = values.mean(axis=0, keepdims=True) if self.replicates else values
        k = len(obs)
        if k == 0:
            return
        mean_b = obs.mean(axis=0)
        m2_b = ((obs - mean_b) ** 2).sum(axis=0)
        total = self._obs + k
        delta = mean_b - self._mean
        self._mean = self._mean + delta * (k / total)
        self._m2 = self._m2 + m2_b + delta * delta * (self._obs * k / total)
        self._obs = total

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    @property
    def stderr(self) -> np.ndarray:
        if self._obs < 2:
            return np.zeros(3)
        return np.sqrt(self._m2 / (self._obs - 1) / self._obs)


@dataclass(frozen=True)
class ProbeStep:
    """One step of :func:`probe_progress`: running estimates after ``samples`` samples.

    ``notes`` says what the probe defaulted or left unused (also issued as
    :class:`~radiometry.scene.SceneWarning` before the first step).
    """

    radiance: np.ndarray
    radiance_stderr: np.ndarray
    irradiance: np.ndarray
    irradiance_stderr: np.ndarray
    samples: int
    notes: tuple = field(default=())


def _white(materials):
    return tuple(replace(m, brdf=Lambert(kd=1.0), ka=1.0) for m in materials)


#: Hemisphere samples of a probe that states none.
DEFAULT_SAMPLES = 65536


def probe_progress(scene, at, normal, *, wo=None, material=None, samples=None, estimator=None,
                   sampler=None, seed=None, chunk=4096, tangent=None):
    """Yield :class:`ProbeStep` after every chunk of hemisphere samples.

    Parameters
    ----------
    scene : Scene
    at : (3,) float
        The surface point, world units.
    normal : (3,) float
        Its normal (normalized here).
    wo : (3,) float, optional
        Direction toward the viewer; default: toward the scene camera, else
        along the normal.
    material : str, optional
        Material name; default the scene's first material.
    samples : int, optional
        Hemisphere samples in total; default :data:`DEFAULT_SAMPLES`. An
        exact estimate takes one (with a note if more were asked for).
    estimator, sampler, seed
        Override the scene's ``[render]`` settings.
    chunk : int
        Samples per step.
    tangent : (3,) float, optional
        World-space tangent hint; default (or zero) the material's, else
        (anisotropic materials only) :data:`radiometry.shading.DEFAULT_TANGENT`,
        with a note.
    """
    p = as_vectors("at", at).reshape(1, 3)
    n = as_directions("normal", normal).reshape(1, 3)
    if wo is None:
        wo = (np.asarray(scene.camera.position) - p[0]) if scene.camera is not None else n[0]
    wo = as_directions("wo", wo).reshape(1, 3)
    notes = []
    if float(wo[0] @ n[0]) < 0.0:
        # Surfaces are two-sided: a viewer behind the stated normal sees the other face.
        notes.append("probe: wo is behind the stated normal; shading the surface's back face "
                     "(its normal turned toward wo)")
    if not scene.materials:
        raise ValueError("the scene defines no [materials]: probe needs one to shade with")
    m = 0 if material is None else scene.material_index(material)
    asked = samples
    samples = DEFAULT_SAMPLES if samples is None else samples
    if not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    settings = scene.render
    estimator = settings.estimator if estimator is None else estimator
    sampler = settings.sampler if sampler is None else sampler
    if sampler not in KINDS:
        raise ValueError(f"sampler must be one of {', '.join(KINDS)}, got {sampler!r}")
    seed = settings.seed if seed is None else seed
    tangent = None if tangent is None else as_vectors("tangent", tangent).reshape(1, 3)
    if tangent is None or not np.any(tangent):  # zero: no tangent given, as in make_surface
        tangent, tangent_notes = tangent_hint(scene.materials[m], "the probe point")
        notes += tangent_notes
    tangent = np.zeros((1, 3)) if tangent is None else np.asarray(tangent, dtype=np.float64).reshape(1, 3)

    white = _white(scene.materials)
    plans = plans_for(scene, estimator, on_surface=False)
    plan_r = plans[m]
    plan_e = plans_for(scene, estimator, white, on_surface=False)[m]
    notes += estimator_notes(scene, estimator, plans, {m})
    # The viewer's side is the front face (two-sided surfaces), hence |cos|.
    notes += unseen_lobe_notes(scene.materials, {m: plan_r}, abs(float(wo[0] @ n[0])), samples, what="probe radiance")
    exact = plan_r.strategy in EXACT_STRATEGIES and plan_e.strategy in EXACT_STRATEGIES
    if exact:
        if asked is not None and asked > 1:
            notes.append(f"samples: 1, not {samples}: the estimate is exact ({plan_r.reason}), "
                         "one sample is the answer")
        samples = chunk = 1
    show_notes(notes)
    replicates = sampler != "independent"
    if replicates:
        # Randomized QMC needs several independent replicates for a standard
        # error, each a power of two long so Sobol' chunks are balanced nets.
        chunk = min(chunk, 1 << max((samples // 8).bit_length() - 1, 0))
    else:
        chunk = min(chunk, samples)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 3]))
    rad, irr = Progressive(replicates), Progressive(replicates)
    caster = scene.caster() if scene.objects else None
    done = 0
    while done < samples:
        k = min(chunk, samples - done)
        u = points(sampler, k, HEMI_DIMS, rng)
        rep = np.zeros(k, dtype=np.int64)
        surf = make_surface(p[rep], n[rep], n[rep], tangent[rep], wo[rep], np.full(k, m))
        rad.add(shade(scene, surf, u, plans={m: plan_r}, caster=caster, on_surface=False))
        irr.add(np.pi * shade(scene, surf, u, plans={m: plan_e}, materials=white, caster=caster, on_surface=False))
        done += k
        yield ProbeStep(rad.mean, rad.stderr, irr.mean, irr.stderr, done, tuple(notes))


def probe(scene, at, normal, **kwargs) -> dict:
    """Run :func:`probe_progress` to the end; a JSON-ready dict.

    Returns
    -------
    dict with ``radiance``, ``radiance_stderr``, ``irradiance``,
    ``irradiance_stderr`` (RGB lists), ``samples``, ``material`` (the one
    shaded), ``estimator`` (the plan used and why) and ``notes`` (what was
    defaulted or left unused).
    """
    step = None
    for step in probe_progress(scene, at, normal, **kwargs):
        pass
    est = kwargs.get("estimator") or scene.render.estimator
    m = 0 if kwargs.get("material") is None else scene.material_index(kwargs["material"])
    pl = plans_for(scene, est, on_surface=False)[m]
    return {
        "radiance": step.radiance.tolist(),
        "radiance_stderr": step.radiance_stderr.tolist(),
        "irradiance": step.irradiance.tolist(),
        "irradiance_stderr": step.irradiance_stderr.tolist(),
        "samples": step.samples,
        "material": scene.materials[m].name,
        "estimator": {"strategy": pl.strategy, "reason": pl.reason},
        "notes": list(step.notes),
    }
