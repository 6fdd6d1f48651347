"""A virtual gonioreflectometer: simulated BRDF measurements by ray casting.

A sample (a flat square patch, or a tessellated sphere touching the origin
from below) sits with its measured point at the world origin, normal +z,
tangent +x, so the sample's local frame is the world frame there. For each
row of a grid of angles (θo, φo, θi, φi) a point light of intensity I is
placed at distance D along wi and a detector at distance D_det along wo.
The instrument then

1. casts a shadow ray from the sample point to the light
   (:meth:`radiometry.rays.RayCaster.visible`): the irradiance is
   E = I cos θi / d² where the light is visible and above the surface,
   0 elsewhere (:class:`radiometry.lights.PointLight` gives I / d²);
2. casts a ray from the sample point to the detector: the detector sees the
   point where the segment is clear and wo is above the surface;
3. reads the reflected radiance L = f_r(wo, wi) E (one bounce, no
   inter-reflection), and adds noise:

   * ``"gaussian"``: L (1 + σ_rel ε), ε ~ N(0, 1), reported as radiance
     with its irradiance and (by default) the noise level σ_rel L;
   * ``"poisson"``: photon counts ~ Poisson(f_r k) with
     k = E G t / (h c / λ) the expected counts per unit f_r (sr), G the
     detector étendue (aperture area × field solid angle, m² sr), t the
     exposure (s) and λ the wavelength (:func:`radiometry.quantities.photon_rate`);
     k is recorded exactly, so a fit can use the Poisson likelihood;
   * ``"none"``: the exact radiance.

Rows where the light does not reach the point or the detector does not see
it carry no measurement and are dropped (a relative-noise reading of zero
signal carries none either); the table's ``meta`` says how many and why.
Noise is drawn from a :class:`numpy.random.Generator` (same seed, same bits).

On the sphere the point is the pole of a UV sphere (a mesh vertex, so the
measured point lies exactly on the mesh); lights and detectors below its
horizon are shadowed by the sphere itself. On the patch they are below the
surface (cosine zero), as the ray layer never lets a point's own surface
occlude it.

References
----------
Nicodemus et al. (1977), NBS Monograph 160 (BRDF, gonioreflectometry).
Marschner, Westin, Lafortune, Torrance (2000), "Image-based measurement of
the bidirectional reflectance distribution function", Applied Optics 39(16)
(a sphere as the sample).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .brdfs import BRDF
from .frames import spherical_direction
from .lights import PointLight
from .measurements import MeasurementTable
from .quantities import photon_rate
from .rays import RayCaster

__all__ = ["GEOMETRIES", "NOISES", "DEFAULT_AXES", "POISSON_MAX_MEAN", "Setup", "Readings", "grid", "simulate",
           "measure"]

GEOMETRIES = ("patch", "sphere")
NOISES = ("none", "gaussian", "poisson")

#: Default grid axes in degrees: five incidence angles in two planes (x and
#: y, so anisotropy is visible), 18 exitant polar angles, four azimuths.
DEFAULT_AXES = {
    "theta_i": (15.0, 30.0, 45.0, 60.0, 75.0),
    "phi_i": (0.0, 90.0),
    "theta_o": tuple(np.linspace(0.0, 85.0, 18).tolist()),
    "phi_o": (0.0, 90.0, 180.0, 270.0),
}

# UV-sphere resolution: 32 rings of 64 segments keep the facets within
# ~3 degrees of the ideal sphere, plenty for a shadow test.
_SPHERE_RINGS = 32
_SPHERE_SEGMENTS = 64
_ORIGIN = np.zeros(3)
_NORMAL = np.array([0.0, 0.0, 1.0])
#: The largest mean numpy's Poisson sampler draws from (``Generator.poisson`` refuses more).
POISSON_MAX_MEAN = float(np.iinfo(np.int64).max - 10.0 * np.sqrt(np.iinfo(np.int64).max))


@dataclass(frozen=True)
class Setup:
    """The instrument: sample geometry, light and detector.

    Parameters
    ----------
    geometry : {"patch", "sphere"}
        Flat square patch of side ``size``, or a sphere of radius ``size``.
    size : float
        Patch side or sphere radius, m, > 0.
    intensity : float
        Radiant intensity I of the point light, W/sr, > 0.
    distance : float
        Light distance D from the sample point, m, > 0.
    detector_distance : float
        Detector distance from the sample point, m, > 0.
    etendue : float
        Detector étendue G (aperture area × field solid angle), m² sr, > 0;
        the default is a 1 mm² aperture with a 1e-4 sr field.
    wavelength : float
        Vacuum wavelength of the (monochromatic) light, m, > 0.
    """

    geometry: str = "patch"
    size: float = 0.1
    intensity: float = 1.0
    distance: float = 1.0
    detector_distance: float = 1.0
    etendue: float = 1e-10
    wavelength: float = 550e-9

    def __post_init__(self):
        if self.geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {', '.join(GEOMETRIES)}, got {self.geometry!r}")
        for name in ("size", "intensity", "distance", "detector_distance", "etendue", "wavelength"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (V, 3), faces (F, 3))`` of the sample, the measured point at the origin."""
        if self.geometry == "patch":
            h = 0.5 * self.size
            vertices = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
            return vertices, np.array([[0, 1, 2], [0, 2, 3]])
        return _uv_sphere(self.size)


class Readings(NamedTuple):
    """Noise-free instrument readings, one per grid row.

    Attributes
    ----------
    wo, wi : (N, 3) float
        Local directions toward the detector and the light.
    irradiance : (N,) float
        E on the sample, W/m² (0 where not lit).
    f_r : (N,) float
        The BRDF at (wo, wi), 1/sr.
    radiance : (N,) float
        f_r E toward the detector, W/(m² sr).
    lit : (N,) bool
        The light is above the surface and its shadow ray is clear.
    seen : (N,) bool
        The detector is above the surface and sees the point.
    """

    wo: np.ndarray
    wi: np.ndarray
    irradiance: np.ndarray
    f_r: np.ndarray
    radiance: np.ndarray
    lit: np.ndarray
    seen: np.ndarray


def grid(theta_i=DEFAULT_AXES["theta_i"], phi_i=DEFAULT_AXES["phi_i"],
         theta_o=DEFAULT_AXES["theta_o"], phi_o=DEFAULT_AXES["phi_o"]) -> np.ndarray:
    """The Cartesian product of angle axes in degrees.

    Parameters
    ----------
    theta_i, phi_i, theta_o, phi_o : sequence of float
        Axis values in degrees; θ in [0, 180] (beyond 90 a light or the
        detector is below the sample plane), φ finite.

    Returns
    -------
    (N, 4) float
        Rows ``theta_o, phi_o, theta_i, phi_i`` (the table's column order),
        θi slowest, φo fastest.
    """
    axes = {}
    for name, values in (("theta_i", theta_i), ("phi_i", phi_i), ("theta_o", theta_o), ("phi_o", phi_o)):
        a = np.atleast_1d(np.asarray(values, dtype=np.float64))
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError(f"grid axis {name} must be a non-empty list of finite angles, got {values!r}")
        if name.startswith("theta") and (a.min() < 0.0 or a.max() > 180.0):
            raise ValueError(f"grid axis {name} must lie in [0, 180] degrees, got {a.min():g} .. {a.max():g}")
        axes[name] = a
    ti, pi, to, po = np.meshgrid(axes["theta_i"], axes["phi_i"], axes["theta_o"], axes["phi_o"], indexing="ij")
    return np.stack([to.ravel(), po.ravel(), ti.ravel(), pi.ravel()], axis=1)


def simulate(brdf: BRDF, angles, setup: Setup = Setup()) -> Readings:
    """Noise-free readings of the virtual gonioreflectometer.

    Parameters
    ----------
    brdf : BRDF
        A grey (non-RGB) model.
    angles : (N, 4) float
        Rows ``theta_o, phi_o, theta_i, phi_i`` in degrees, θ in [0, 180].
    setup : Setup

    Returns
    -------
    Readings

    Raises
    ------
    ValueError
        For an RGB model or malformed angles.
    """
    if not isinstance(brdf, BRDF):
        raise ValueError(f"brdf must be a BRDF, got {type(brdf).__name__}")
    if brdf.is_rgb:
        raise ValueError(f"the gonioreflectometer measures grey BRDFs; {brdf!r} is RGB")
    a = _check_angles(angles)
    rad = np.deg2rad(a)
    wo = spherical_direction(rad[:, 0], rad[:, 1])
    wi = spherical_direction(rad[:, 2], rad[:, 3])
    n = len(a)
    caster = RayCaster([setup.mesh()], threads=1)
    points = np.broadcast_to(_ORIGIN, (n, 3))
    normals = np.broadcast_to(_NORMAL, (n, 3))

    lights = setup.distance * wi
    # The grid repeats each light position for every detector position.
    unique, inverse = np.unique(lights, axis=0, return_inverse=True)
    perpendicular = np.empty(len(unique))
    to_light = np.empty((len(unique), 3))
    for k, position in enumerate(unique):
        inc = PointLight(position=position, intensity=setup.intensity).incident(_ORIGIN)
        perpendicular[k], to_light[k] = inc.irradiance, inc.wi
    cos_i = to_light[inverse.ravel()] @ _NORMAL
    lit = (cos_i > 0) & caster.visible(points, normals, lights)
    irradiance = np.where(lit, perpendicular[inverse.ravel()] * cos_i, 0.0)

    detectors = setup.detector_distance * wo
    seen = (wo[:, 2] > 0) & caster.visible(points, normals, detectors)
    f_r = np.asarray(brdf.eval(wo, wi), dtype=np.float64)
    with np.errstate(over="ignore"):  # an overflow is reported below, in words
        radiance = np.where(seen, f_r * irradiance, 0.0)
    if not np.all(np.isfinite(radiance)):
        worst = int(np.argmax(np.where(np.isfinite(radiance), 0.0, 1.0)))
        raise ValueError(f"the reflected radiance f_r E overflows float64 (f_r = {f_r[worst]:.3g} 1/sr times "
                         f"E = {irradiance[worst]:.3g} W/m^2 at row {worst}): lower the intensity "
                         f"(got {setup.intensity:g} W/sr)")
    return Readings(wo, wi, irradiance, f_r, radiance, lit, seen)


def measure(
    brdf: BRDF,
    angles=None,
    *,
    setup: Setup = Setup(),
    noise: str = "none",
    sigma_rel: float | None = None,
    exposure: float | None = None,
    report_sigma: bool = True,
    seed=None,
) -> MeasurementTable:
    """Simulate a measurement table: readings plus noise, unmeasurable rows dropped.

    Parameters
    ----------
    brdf : BRDF
        A grey model.
    angles : (N, 4) float, optional
        Rows ``theta_o, phi_o, theta_i, phi_i`` in degrees; default
        :func:`grid` of :data:`DEFAULT_AXES` (720 rows).
    setup : Setup
    noise : {"none", "gaussian", "poisson"}
    sigma_rel : float
        Relative standard deviation of the Gaussian noise, > 0 (``"gaussian"``).
    exposure : float
        Exposure time t in s, > 0 (``"poisson"``), such that every reading's
        expected count f_r k is at most :data:`POISSON_MAX_MEAN` (~9.2e18).
    report_sigma : bool
        With Gaussian noise, write the noise level σ_rel L as the ``sigma``
        column (a calibrated instrument); False leaves it for the fit to infer.
    seed : int or numpy.random.Generator, optional

    Returns
    -------
    MeasurementTable
        ``radiance`` + ``irradiance`` (+ ``sigma``) for ``"none"`` and
        ``"gaussian"``, ``counts`` + ``expected_per_unit`` for ``"poisson"``;
        ``meta`` records the model, setup, noise, seed and dropped rows.

    Raises
    ------
    ValueError
        For bad arguments, or when no row can be measured.
    """
    if noise not in NOISES:
        raise ValueError(f"noise must be one of {', '.join(NOISES)}, got {noise!r}")
    if noise == "gaussian":
        sigma_rel = _positive("sigma_rel", sigma_rel, "gaussian noise")
    elif sigma_rel is not None:
        raise ValueError(f"sigma_rel applies to gaussian noise only, not {noise!r}")
    if noise == "poisson":
        exposure = _positive("exposure", exposure, "poisson noise")
    elif exposure is not None:
        raise ValueError(f"exposure applies to poisson noise only, not {noise!r}")
    rng = np.random.default_rng(seed)
    angles = grid() if angles is None else angles
    r = simulate(brdf, angles, setup)
    a = _check_angles(angles)
    keep = r.lit & r.seen
    if noise == "gaussian":
        keep &= r.radiance > 0
    meta = {
        "source": "radiometry.gonio",
        "model": brdf.name,
        "params": repr(brdf.params()),
        "setup": repr(setup),
        "noise": noise + (f" sigma_rel={sigma_rel!r}" if noise == "gaussian" else "")
        + (f" exposure={exposure!r} s" if noise == "poisson" else ""),
        # A Generator's repr holds its address: record only that one was passed.
        "seed": repr(seed) if seed is None or isinstance(seed, (int, np.integer)) else "a numpy Generator",
        "dropped": f"{int((~keep).sum())} of {len(a)} rows (light not reaching the point: {int((~r.lit).sum())}, "
                   f"detector not seeing it: {int((~r.seen).sum())})",
    }
    if not keep.any():
        raise ValueError(f"no grid row can be measured: {meta['dropped']}")
    a = a[keep]
    cols = dict(theta_o=a[:, 0], phi_o=a[:, 1], theta_i=a[:, 2], phi_i=a[:, 3], meta=meta)
    radiance, irradiance = r.radiance[keep], r.irradiance[keep]
    if noise == "poisson":
        with np.errstate(over="ignore"):  # checked below, in words
            k = photon_rate(irradiance * setup.etendue, setup.wavelength) * exposure
            mean = r.f_r[keep] * k
        peak = float(np.max(mean))
        if not peak <= POISSON_MAX_MEAN:
            raise ValueError(f"poisson noise: the expected photon count reaches {peak:.3g} in one reading; "
                             f"allowed: at most {POISSON_MAX_MEAN:.3g} (numpy's Poisson sampler): lower the "
                             f"exposure (got {exposure:g} s) or the intensity (got {setup.intensity:g} W/sr)")
        counts = rng.poisson(mean).astype(np.float64)
        return MeasurementTable.from_angles(**cols, counts=counts, expected_per_unit=k)
    if noise == "gaussian":
        value = radiance * (1.0 + sigma_rel * rng.standard_normal(len(radiance)))
        sigma = sigma_rel * radiance if report_sigma else None
        return MeasurementTable.from_angles(**cols, radiance=value, irradiance=irradiance, sigma=sigma)
    return MeasurementTable.from_angles(**cols, radiance=radiance, irradiance=irradiance)


def _check_angles(angles) -> np.ndarray:
    try:
        a = np.array(angles, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("angles must be numeric, shape (N, 4)") from None
    if a.ndim != 2 or a.shape[1] != 4 or len(a) == 0:
        raise ValueError(f"angles must have shape (N, 4) with N >= 1, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("angles must be finite")
    theta = a[:, [0, 2]]
    if theta.min() < 0.0 or theta.max() > 180.0:
        raise ValueError(f"theta_o and theta_i must lie in [0, 180] degrees, got {theta.min():g} .. {theta.max():g}")
    return a


def _positive(name, value, what) -> float:
    if value is None:
        raise ValueError(f"{what} needs {name}")
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (0 < value < np.inf):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _uv_sphere(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere of ``radius`` whose north pole (a vertex) is the origin.

    Outward-facing triangles; the poles are single vertices, so the measured
    point lies on the mesh exactly and no facet rises above its tangent plane.
    """
    rings, segs = _SPHERE_RINGS, _SPHERE_SEGMENTS
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2.0 * np.pi, segs, endpoint=False)
    ring = spherical_direction(theta[:, None], phi[None, :]).reshape(-1, 3)
    vertices = np.concatenate([[[0.0, 0.0, 1.0]], ring, [[0.0, 0.0, -1.0]]]) * radius
    vertices[:, 2] -= radius
    north, south = 0, len(vertices) - 1
    idx = 1 + np.arange((rings - 1) * segs).reshape(rings - 1, segs)
    nxt = np.roll(idx, -1, axis=1)
    faces = [np.stack([np.full(segs, north), idx[0], nxt[0]], axis=1)]
    for k in range(rings - 2):
        a, b, c, d = idx[k], nxt[k], idx[k + 1], nxt[k + 1]
        faces += [np.stack([a, c, d], axis=1), np.stack([a, d, b], axis=1)]
    faces.append(np.stack([np.full(segs, south), nxt[-1], idx[-1]], axis=1))
    return vertices, np.concatenate(faces)
