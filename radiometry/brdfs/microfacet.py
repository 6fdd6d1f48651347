"""Microfacet BRDFs: Trowbridge-Reitz (GGX) and Beckmann, one structure.

Both models are the single-scattering Torrance-Sparrow / Cook-Torrance form
with Smith masking-shadowing,

    f_r(wo, wi) = D(h) G2(wo, wi, h) F(wo · h) / (4 cos θo cos θi),

with h = (wo + wi) / |wo + wi|, Schlick's Fresnel
F = F0 + (1 − F0)(1 − wo · h)^5, and a choice of Smith G2:

* ``"height-correlated"``: G2 = χ⁺(wo·h) χ⁺(wi·h) / (1 + Λ(wo) + Λ(wi)),
* ``"separable"``:         G2 = G1(wo, h) G1(wi, h), G1(w, h) = χ⁺(w·h) / (1 + Λ(w)),

where χ⁺ is the side check "w·h and w·n have the same sign" (Mitsuba 3's
``smith_g1``). In reflection both checks always pass, because
wo·h = wi·h = |wo + wi| / 2 > 0.

Both distributions are *shape invariant*: stretching the microsurface by
(1/αx, 1/αy) turns them into their unit-roughness isotropic form, so D,
Λ and the visible-normal sampler are written in stretched coordinates
(Heitz 2014, Sec. 5). Only three things differ between GGX and Beckmann:
D, Λ as a function of the stretched tan² θ, and the visible normals of the
unit-roughness distribution. Each is a scalar kernel per distribution
(``_ggx_*``, ``_beckmann_*``); a subclass names its distribution with the
class attribute ``_dist`` and the fused eval, pdf and sample kernels
dispatch on it, one pass over the directions per call.

Sampling is by visible normals, h ~ D_wo(h) = G1(wo, h) max(0, wo·h) D(h) / cos θo,
wi = reflect(wo, h), so the density of wi is

    pdf(wo, wi) = D_wo(h) / (4 wo·h) = G1(wo, h) D(h) / (4 cos θo)

and the sample weight is F G2 / G1(wo) ≤ 1.

The models are reciprocal (every factor is symmetric in wo, wi, since
wo·h = wi·h) and their albedo never exceeds 1: G2 ≤ G1(wo) and F ≤ 1 give
ρ(wo) ≤ ∫ D_wo(h) dh = 1, the weak white furnace identity. They *lose*
energy (no multiple scattering), most at high roughness and grazing angles.

References
----------
Trowbridge & Reitz (1975), "Average irregularity representation of a rough
surface for ray reflection", JOSA 65(5).
Beckmann & Spizzichino (1963), *The Scattering of Electromagnetic Waves
from Rough Surfaces*.
Walter, Marschner, Li, Torrance (2007), "Microfacet Models for Refraction
through Rough Surfaces", EGSR: eq. 20 (BRDF), 25 and 33 (D), 26-27 and 34 (G1).
Heitz (2014), "Understanding the Masking-Shadowing Function in
Microfacet-Based BRDFs", JCGT 3(2): Λ of both distributions, anisotropic
stretching, separable and height-correlated G2, the weak white furnace test.
Schlick (1994), "An Inexpensive BRDF Model for Physically-based
Rendering", CGF 13(3).
Jakob et al., Mitsuba 3 ``microfacet.h`` / ``roughconductor.cpp`` (the
``"separable"`` mode).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import ClassVar

import llvmlite.binding as llvm
import numpy as np
import scipy.special.cython_special as cython_special
from numba import types
from numba.extending import get_cython_function_address

from ..frames import _dot3, _half3, _reflect3, dot
from ..jit import kernel
from ..trig import cis_turns
from ..validation import as_rows
from .base import BRDF, Flags, Sample, finish_sample, param, sample_rows

__all__ = ["Microfacet", "GGX", "Beckmann"]

_INV_PI = 1.0 / np.pi
_INV_SQRT_PI = 1.0 / np.sqrt(np.pi)
_TINY = float(np.finfo(float).tiny)
_EPS = float(np.finfo(float).eps)
_MASKINGS = ("height-correlated", "separable")
# Safeguarded Newton (below) converges in 2-6 steps; bisection alone needs
# ~55 to exhaust float64 on [-1, 1], so this bound is never the limit.
_NEWTON_MAX_STEPS = 64
_ONE_MINUS = float(np.nextafter(1.0, 0.0))
# The kernels' distribution switch (the class attribute ``Microfacet._dist``).
_GGX, _BECKMANN = 0, 1


# -- scipy.special inside kernels -------------------------------------------
# Cython names each exported function's capsule by its C signature.
_capsule_signature = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", ctypes.pythonapi))


def _scipy_special(name: str):
    """scipy.special's float64 ``name`` as a function kernels can call.

    numba has no erfinv or erfcx, and Λ of Beckmann needs erfcx to full
    precision (1/(a√π) − erfcx(a) cancels ~2a²-fold). The kernels call
    scipy's own compiled function (the one the ufunc runs, so the values are
    scipy's bit for bit) through ``scipy.special.cython_special``. It is
    bound by symbol name rather than by address, so kernels cached on disk
    link to it again in a new process.

    The callable takes ``(x, 0)``: the second argument is Cython's
    ``skip_dispatch`` flag.
    """
    # Fused-type functions are exported once per specialization.
    for key in (name, f"__pyx_fuse_0{name}", f"__pyx_fuse_1{name}"):
        capsule = cython_special.__pyx_capi__.get(key)
        if capsule is not None and _capsule_signature(capsule) == b"double (double, int __pyx_skip_dispatch)":
            symbol = f"radiometry_scipy_{name}"
            llvm.add_symbol(symbol, get_cython_function_address("scipy.special.cython_special", key))
            return types.ExternalFunction(symbol, types.float64(types.float64, types.intc))
    raise ImportError(f"scipy.special.cython_special exports no float64 {name}")


_erf = _scipy_special("erf")
_erfcx = _scipy_special("erfcx")
_erfinv = _scipy_special("erfinv")


# -- stretched coordinates ------------------------------------------------
@kernel
def _scaled_sin2(x, y, ax, ay):
    """(x/ax)² + (y/ay)² of one direction's x, y.

    With ``ax == ay`` this is sin² θ / a² (the isotropic form, equal to the
    anisotropic one to rounding). The anisotropic form divides (rather than
    multiplying by 1/a²) so x = 0 stays 0 for any a > 0, and serves the
    isotropic case below a = 1e-154 (Ward allows any a > 0), where a² and
    x² (x ~ a near the lobe) would underflow.
    """
    if ax == ay:
        a2 = ax * ax
        if a2 >= _TINY:
            return (x * x + y * y) / a2
    x = x / ax
    y = y / ay
    return x * x + y * y


@kernel
def _scaled_tan2(x, y, z, ax, ay):
    """((x/ax)² + (y/ay)²) / z², the stretched tan² θ of one direction; inf at the horizon.

    As :func:`radiometry.frames.tan2_theta`, tan² θ is (x² + y²) / z², never
    1 − cos² θ.
    """
    z2 = z * z
    return _scaled_sin2(x, y, ax, ay) / z2 if z2 > 0 else np.inf


@kernel
def _tan2_rows(w, ax, ay, out):
    """:func:`_scaled_tan2` of every row of ``w`` ``(M, 3)`` into ``out`` ``(M,)``."""
    for r in range(out.shape[0]):
        out[r] = _scaled_tan2(w[r, 0], w[r, 1], w[r, 2], ax, ay)


def scaled_tan2(w: np.ndarray, ax: float, ay: float) -> np.ndarray:
    """((x/ax)² + (y/ay)²) / z², the stretched tan² θ of ``w`` ``(..., 3) -> (...)``; inf at the horizon."""
    lead, (rows,) = as_rows(w, dims=3)
    out = np.empty(math.prod(lead))
    _tan2_rows(rows, float(ax), float(ay), out)
    return out.reshape(lead)


# -- the two distributions --------------------------------------------------
@kernel
def _ggx_d(hx, hy, hz, ax, ay):
    """GGX D(h) of one unit normal, 1/sr (Walter 2007 eq. 33; Heitz 2014)."""
    # Written in the half-vector components: neither cos⁴ θh nor tan² θh is
    # formed, so no overflow or 0 · inf at α = 1e-4 or near the horizon.
    if not hz > 0:
        return 0.0
    q = _scaled_sin2(hx, hy, ax, ay) + hz * hz
    return _INV_PI / (ax * ay * (q * q))


@kernel
def _beckmann_d(hx, hy, hz, ax, ay):
    """Beckmann D(h) of one unit normal, 1/sr (Walter 2007 eq. 25; Heitz 2014)."""
    # exp(−E − 4 log hz) rather than exp(−E) / hz⁴: hz⁴ never underflows into 0/0.
    if not hz > 0:
        return 0.0
    e = _scaled_tan2(hx, hy, hz, ax, ay)
    return math.exp(-e - 4.0 * math.log(hz)) * (_INV_PI / (ax * ay))


@kernel
def _ggx_lambda(t):
    """GGX Smith Λ of t = α(φ)² tan² θ (Heitz 2014; Walter 2007 eq. 34)."""
    # (√(1 + t) − 1) / 2 as t / (2 (1 + √(1 + t))): no cancellation near the normal.
    if math.isinf(t):
        return np.inf
    return 0.5 * t / (1.0 + math.sqrt(1.0 + t))


@kernel
def _beckmann_lambda(t):
    """Beckmann Smith Λ of t = α(φ)² tan² θ, exact (Walter 2007 eq. 26)."""
    # exp(−a²)/2 · (1/(a√π) − erfcx(a)): no overflow for large a, no erf(a) − 1.
    a = 1.0 / math.sqrt(t)
    if a == 0.0:  # t = inf, the horizon
        return np.inf
    if math.isinf(a):  # t = 0, the normal
        return 0.0
    e = math.exp(-a * a)
    if e == 0.0:  # 0 times a finite factor: skip erfcx, the costly part
        return 0.0
    return 0.5 * e * (_INV_SQRT_PI / a - _erfcx(a, 0))


@kernel
def _ndf(hx, hy, hz, ax, ay, dist):
    """D(h) of the distribution ``dist``."""
    if dist == _GGX:
        return _ggx_d(hx, hy, hz, ax, ay)
    return _beckmann_d(hx, hy, hz, ax, ay)


@kernel
def _lambda_t(t, dist):
    """Λ(t) of the distribution ``dist``."""
    if dist == _GGX:
        return _ggx_lambda(t)
    return _beckmann_lambda(t)


@kernel
def _smith_lambda(x, y, z, lax, lay, dist):
    """Λ(w) with t = ((αx x)² + (αy y)²) / z²; ``lax, lay`` = 1/αx, 1/αy."""
    return _lambda_t(_scaled_tan2(x, y, z, lax, lay), dist)


@kernel
def _ndf_rows(h, ax, ay, dist, out):
    """D of every unit normal ``h`` ``(M, 3)`` into ``out`` ``(M,)``, 1/sr."""
    for r in range(out.shape[0]):
        out[r] = _ndf(h[r, 0], h[r, 1], h[r, 2], ax, ay, dist)


@kernel
def _lambda_rows(t, dist, out):
    """Smith Λ of every stretched tan² θ ``t`` ``(M, 1)`` into ``out`` ``(M,)``."""
    for r in range(out.shape[0]):
        out[r] = _lambda_t(t[r, 0], dist)


# -- visible normals of the unit-roughness distributions --------------------
@kernel
def _ggx_sample_std(vx, vy, vz, u1, u2):
    """A visible normal of unit GGX seen from the unit upper direction v (Dupuy & Benyoub 2023)."""
    # A uniform point c on the spherical cap z > -vz of the unit sphere;
    # v + c is then a visible normal of the hemisphere (= unit GGX).
    cos_phi, sin_phi = cis_turns(u1)
    z = (1.0 - u2) * (1.0 + vz) - vz
    # sin² = (1 - z)(1 + z) with 1 - z = u (1 + vz) and 1 + z = (1 - u)(1 + vz) + (1 - vz):
    # sums of non-negative terms, so no cancellation at either end of the cap.
    sin_t = math.sqrt(u2 * (1.0 + vz) * ((1.0 - u2) * (1.0 + vz) + (1.0 - vz)))
    return sin_t * cos_phi + vx, sin_t * sin_phi + vy, z + vz


@kernel
def _beckmann_sample_std(vx, vy, vz, u1, u2):
    """A (non-unit) visible normal of unit Beckmann seen from the unit upper direction v (Heitz & d'Eon 2014)."""
    r = math.sqrt(vx * vx + vy * vy)
    tan_t = r / vz  # vz > 0: the caller only passes upper directions
    cos_phi = vx / r if r > 0 else 1.0
    sin_phi = vy / r if r > 0 else 0.0
    sx = _beckmann_visible_slope(tan_t, u1)
    sy = _erfinv(min(max(2.0 * u2 - 1.0, -_ONE_MINUS), _ONE_MINUS), 0)
    # Rotate the slopes from the incidence plane (φ = 0) to v's azimuth.
    x = cos_phi * sx - sin_phi * sy
    y = sin_phi * sx + cos_phi * sy
    return -x, -y, 1.0


@kernel
def _beckmann_visible_slope(tan_t, u):
    """Slope x̃ of the visible unit-Beckmann normals along the incidence plane.

    For incidence at angle θ in the xz plane the visible slope density is
    ∝ (1 − x̃ tan θ) exp(−x̃²) / √π on x̃ < cot θ, with CDF ∝
    C(x̃) = 1 + erf(x̃) + tan θ exp(−x̃²) / √π. In the variable x = erf(x̃)
    C is increasing and concave, C'(x) = 1 − x̃ tan θ ≥ 0, so Newton iterates
    approach the root monotonically from the left after at most one
    overshoot; a bracket [-1, erf(cot θ)] with a bisection fallback keeps
    every step in the domain (C' vanishes at the right end). Iteration stops
    when the residual reaches its rounding floor, in 2-6 steps.

    Parameters
    ----------
    tan_t : float, >= 0
        tan θ of the stretched outgoing direction.
    u : float in [0, 1)

    Returns
    -------
    float
        A finite slope (the float64 tails are cut at |x̃| ≈ 5.9).

    References
    ----------
    Jakob (2014), "An Improved Visible Normal Sampling Routine for the
    Beckmann Distribution".
    """
    cot = 1.0 / tan_t
    lo = -1.0
    hi = _erf(cot, 0)
    k = tan_t * _INV_SQRT_PI
    # tan θ exp(-cot²) is 0 at normal incidence (0 · exp(-inf)).
    tail = k * math.exp(-cot * cot) if tan_t > 0 else 0.0
    norm = 1.0 + hi + tail
    target = u * norm
    # g is a sum of terms up to `norm`: below this it is rounding noise.
    g_floor = 8.0 * _EPS * norm
    # Jakob's initial guess: the inverse of a fitted approximation of C.
    x = hi - (hi + 1.0) * _erf(math.sqrt(-math.log(max(u, 1e-300))), 0)
    x = min(max(x, lo), hi)
    for _ in range(_NEWTON_MAX_STEPS):
        s = _erfinv(x, 0)
        g = 1.0 + x + (k * math.exp(-s * s) if tan_t > 0 else 0.0) - target
        if g <= 0:
            lo = x
        if g >= 0:
            hi = x
        x_new = x - g / (1.0 - (s * tan_t if tan_t > 0 else 0.0))
        # Inclusive: a converged iterate sits on the bracket end it just set.
        if not (x_new >= lo and x_new <= hi):  # NaN too
            x_new = 0.5 * (lo + hi)
        converged = abs(g) <= g_floor or abs(x_new - x) <= 4e-16 or hi - lo <= 4e-16
        x = x_new
        if converged:
            break
    return _erfinv(min(max(x, -_ONE_MINUS), _ONE_MINUS), 0)


# -- the fused BRDF steps ---------------------------------------------------
@kernel(inline="always")
def _terms(ox, oy, oz, ix, iy, iz, ax, ay, lax, lay, dist, separable, need_value, need_pdf):
    """D G2 / (4 cos θo cos θi), the pdf G1(wo) D / (4 cos θo), and |wo + wi|², for one pair.

    Both are 0 where either direction is at or below the horizon or h is
    undefined (wi ≈ −wo, as :func:`radiometry.frames.half_vector`).
    ``need_value`` / ``need_pdf`` skip what the caller does not use
    (compile-time constants at every call, so the branches fold away).
    """
    hx, hy, hz, n2, _, valid = _half3(ox, oy, oz, ix, iy, iz)
    if not (valid and oz > 0 and iz > 0):
        return 0.0, 0.0, n2
    d = _ndf(hx, hy, hz, ax, ay, dist)
    lam_o = _smith_lambda(ox, oy, oz, lax, lay, dist)
    o_h = _dot3(ox, oy, oz, hx, hy, hz)
    value = 0.0
    if need_value:
        denom = 4.0 * (oz * iz)
        # wo·h = wi·h in exact arithmetic; their mean keeps f(wo, wi) == f(wi, wo) bit for bit.
        c = 0.5 * (o_h + _dot3(ix, iy, iz, hx, hy, hz))
        # The product of both cosines can underflow.
        if denom > 0 and c * oz > 0 and c * iz > 0:
            lam_i = _smith_lambda(ix, iy, iz, lax, lay, dist)
            if separable:
                g2 = 1.0 / ((1.0 + lam_o) * (1.0 + lam_i))
            else:
                # The larger Λ first: a sum symmetric in wo and wi to the last bit.
                g2 = 1.0 / (1.0 + max(lam_o, lam_i) + min(lam_o, lam_i))
            value = d * g2 / denom
    pdf = 0.0
    if need_pdf and o_h * oz > 0:
        pdf = (1.0 / (1.0 + lam_o)) * d / (4.0 * oz)
    return value, pdf, n2


@kernel(inline="always")
def _put_value(out, r, base, ox, oy, oz, ix, iy, iz, n2, f0, fresnel):
    """Row ``r`` of ``out`` (N, len(f0)): ``base`` times Schlick's F per channel."""
    if not fresnel:  # Schlick with F0 = 1 is identically 1
        out[r, 0] = base
        return
    # 1 − wo·h = |wo − wi|² / (2 (2 + |wo + wi|)): no cancellation near normal incidence.
    dx, dy, dz = ox - ix, oy - iy, oz - iz
    c = _dot3(dx, dy, dz, dx, dy, dz) / (2.0 * (2.0 + math.sqrt(n2)))
    c2 = c * c
    c5 = c2 * c2 * c
    for k in range(f0.shape[0]):
        out[r, k] = base * (1.0 - c5) * f0[k] + base * c5


@kernel
def _eval_rows(wo, wi, ax, ay, lax, lay, dist, separable, f0, fresnel, out):
    """f_r of rows ``wo``, ``wi`` ((M, 3) or one row (1, 3) reused) into ``out`` (M, len(f0)), 1/sr."""
    so = 1 if wo.shape[0] > 1 else 0
    si = 1 if wi.shape[0] > 1 else 0
    for r in range(out.shape[0]):
        ox, oy, oz = wo[r * so, 0], wo[r * so, 1], wo[r * so, 2]
        ix, iy, iz = wi[r * si, 0], wi[r * si, 1], wi[r * si, 2]
        base, _, n2 = _terms(ox, oy, oz, ix, iy, iz, ax, ay, lax, lay, dist, separable, True, False)
        _put_value(out, r, base, ox, oy, oz, ix, iy, iz, n2, f0, fresnel)


@kernel
def _pdf_rows(wo, wi, ax, ay, lax, lay, dist, out):
    """Visible-normal sampling density of rows ``wo``, ``wi`` (as :func:`_eval_rows`) into ``out`` (M,), 1/sr."""
    so = 1 if wo.shape[0] > 1 else 0
    si = 1 if wi.shape[0] > 1 else 0
    for r in range(out.shape[0]):
        _, out[r], _ = _terms(wo[r * so, 0], wo[r * so, 1], wo[r * so, 2], wi[r * si, 0], wi[r * si, 1], wi[r * si, 2],
                              ax, ay, lax, lay, dist, False, False, True)


@kernel
def _sample_rows(wo, u, ax, ay, lax, lay, dist, separable, f0, fresnel, wi, value, pdf, weight):
    """Visible-normal samples of rows ``wo`` (M or 1, 3) driven by ``u[:, 1:3]`` (M or 1, >= 3).

    Writes wi (M, 3), value and weight (M, len(f0)) and pdf (M,), with the
    semantics of :func:`radiometry.brdfs.base.make_sample`.
    """
    so = 1 if wo.shape[0] > 1 else 0
    su = 1 if u.shape[0] > 1 else 0
    for r in range(pdf.shape[0]):
        ox, oy, oz = wo[r * so, 0], wo[r * so, 1], wo[r * so, 2]
        # Directions at or below the horizon give invalid samples (pdf 0);
        # sampling from the normal there keeps the arithmetic finite.
        vx, vy, vz = (ox * ax, oy * ay, oz) if oz > 0 else (0.0, 0.0, 1.0)
        nv = math.sqrt(_dot3(vx, vy, vz, vx, vy, vz))
        if nv > 0:
            vx, vy, vz = vx / nv, vy / nv, vz / nv
        if dist == _GGX:
            mx, my, mz = _ggx_sample_std(vx, vy, vz, u[r * su, 1], u[r * su, 2])
        else:
            mx, my, mz = _beckmann_sample_std(vx, vy, vz, u[r * su, 1], u[r * su, 2])
        # Unstretch the normal of the unit-roughness microsurface.
        mx, my = mx * ax, my * ay
        nm = math.sqrt(_dot3(mx, my, mz, mx, my, mz))
        if nm > 0:
            mx, my, mz = mx / nm, my / nm, mz / nm
        ix, iy, iz = _reflect3(ox, oy, oz, mx, my, mz)
        wi[r, 0], wi[r, 1], wi[r, 2] = ix, iy, iz
        base, p, n2 = _terms(ox, oy, oz, ix, iy, iz, ax, ay, lax, lay, dist, separable, True, True)
        _put_value(value, r, base, ox, oy, oz, ix, iy, iz, n2, f0, fresnel)
        finish_sample(value, weight, pdf, r, p, iz)


@dataclass(frozen=True, eq=False)
class Microfacet(BRDF):
    """Shared structure of the microfacet models (not registered itself).

    Parameters
    ----------
    alpha_x, alpha_y : float in [1e-4, 1]
        Roughness along the tangent (x) and bitangent (y): for Beckmann √2
        times the RMS slope along that axis; for GGX the aspect of the
        Trowbridge-Reitz ellipsoids.
    F0 : float or (3,) float in [0, 1]
        Reflectance at normal incidence of Schlick's Fresnel (1: no Fresnel).
    masking : {"height-correlated", "separable"}
        Smith G2 form; ``"separable"`` matches Mitsuba 3's ``roughconductor``.
    """

    alpha_x: float = param(0.1, 1e-4, 1.0, log=True, doc="roughness along the tangent")
    alpha_y: float = param(0.1, 1e-4, 1.0, log=True, doc="roughness along the bitangent")
    F0: float = param(1.0, 0.0, 1.0, rgb=True, doc="Schlick reflectance at normal incidence")
    masking: str = param("height-correlated", choices=_MASKINGS, doc="Smith G2 form")

    # The distribution the kernels evaluate (_GGX or _BECKMANN), set by each subclass.
    _dist: ClassVar[int]

    @classmethod
    def examples(cls):
        return [
            {},
            {"alpha_x": 1e-4, "alpha_y": 1e-4},
            {"alpha_x": 0.01, "alpha_y": 0.01, "masking": "separable"},
            {"alpha_x": 0.1, "alpha_y": 0.1, "F0": 0.04},
            {"alpha_x": 0.5, "alpha_y": 0.5, "F0": (0.95, 0.64, 0.54)},
            {"alpha_x": 1.0, "alpha_y": 1.0},
            {"alpha_x": 1.0, "alpha_y": 1.0, "masking": "separable"},
            {"alpha_x": 0.01, "alpha_y": 1.0},
            {"alpha_x": 1.0, "alpha_y": 0.01, "masking": "separable", "F0": (0.9, 0.5, 0.1)},
            {"alpha_x": 1e-4, "alpha_y": 0.01},
            {"alpha_x": 0.05, "alpha_y": 0.5, "F0": 0.0},
        ]

    @property
    def flags(self) -> Flags:
        f = Flags.GLOSSY | Flags.RECIPROCAL | Flags.ENERGY_CONSERVING
        return f | Flags.ANISOTROPIC if self.alpha_x != self.alpha_y else f

    def lobe_width(self) -> float:
        """sqrt(αx αy), the RMS slope of the microfacet normals (see :meth:`BRDF.lobe_width`)."""
        return float(np.sqrt(self.alpha_x * self.alpha_y))

    # -- the distribution -----------------------------------------------
    def D(self, h: np.ndarray) -> np.ndarray:
        """Normal distribution D(h) in 1/sr, 0 for h below the horizon.

        Normalized so that ∫ D(h) cos θh dωh = 1.

        Parameters
        ----------
        h : (..., 3) float
            Unit microfacet normals.

        Returns
        -------
        (...) float
        """
        lead, (rows,) = as_rows(h, dims=3)
        out = np.empty(math.prod(lead))
        _ndf_rows(rows, self.alpha_x, self.alpha_y, self._dist, out)
        return out.reshape(lead)

    def _lambda(self, t: np.ndarray) -> np.ndarray:
        """Smith Λ as a function of t = α(φ)² tan² θ (inf at the horizon).

        The fused kernels evaluate the same scalar function; this entry point
        serves :meth:`Lambda` and :meth:`G1`, the functions the checks module
        integrates.
        """
        t = np.asarray(t, dtype=np.float64)
        _, (rows,) = as_rows(t[..., None], dims=1)
        out = np.empty(t.size)
        _lambda_rows(rows, self._dist, out)
        return out.reshape(t.shape)

    # -- shared Smith machinery -----------------------------------------
    def Lambda(self, w: np.ndarray) -> np.ndarray:
        """Smith's Λ(w): G1 = 1 / (1 + Λ) for an unoccluded facet.

        Depends on w only through t = α(φ)² tan² θ with
        α(φ)² = αx² cos² φ + αy² sin² φ, computed as
        ((αx x)² + (αy y)²) / z² (Heitz 2014, anisotropic Λ). 0 at the
        normal, inf at the horizon.

        Parameters
        ----------
        w : (..., 3) float

        Returns
        -------
        (...) float
        """
        return self._lambda(scaled_tan2(w, 1.0 / self.alpha_x, 1.0 / self.alpha_y))

    def G1(self, w: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Smith masking G1(w, h) = χ⁺((w·h)(w·n)) / (1 + Λ(w)).

        The side check zeroes backfacing facets, as Mitsuba 3's ``smith_g1``.

        Parameters
        ----------
        w, h : (..., 3) float
            Direction and unit microfacet normal.

        Returns
        -------
        (...) float in [0, 1]
        """
        front = dot(w, h) * w[..., 2] > 0
        return np.where(front, 1.0 / (1.0 + self.Lambda(w)), 0.0)

    def G2(self, wo: np.ndarray, wi: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Smith masking-shadowing G2 in the model's ``masking`` form.

        height-correlated: χ⁺ χ⁺ / (1 + Λ(wo) + Λ(wi));
        separable: G1(wo, h) G1(wi, h). The height-correlated form is never
        smaller, since (1 + a)(1 + b) ≥ 1 + a + b for a, b ≥ 0.

        Parameters
        ----------
        wo, wi, h : (..., 3) float

        Returns
        -------
        (...) float in [0, 1]
        """
        # wo·h = wi·h in exact arithmetic; their mean keeps G2(wo, wi) == G2(wi, wo) bit for bit.
        c = 0.5 * (dot(wo, h) + dot(wi, h))
        front = (c * wo[..., 2] > 0) & (c * wi[..., 2] > 0)
        lo, li = self.Lambda(wo), self.Lambda(wi)
        if self.masking == "separable":
            g = 1.0 / ((1.0 + lo) * (1.0 + li))
        else:
            # The larger Λ first: a sum symmetric in wo and wi to the last bit.
            g = 1.0 / (1.0 + np.maximum(lo, li) + np.minimum(lo, li))
        return np.where(front, g, 0.0)

    def D_visible(self, wo: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Distribution of visible normals D_wo(h) = G1(wo, h) max(0, wo·h) D(h) / cos θo.

        A density over h (1/sr) that integrates to 1 for every wo above the
        horizon (Heitz 2014, weak white furnace); 0 for wo at or below it.
        """
        cos_o = wo[..., 2]
        up = cos_o > 0
        val = self.G1(wo, h) * np.maximum(dot(wo, h), 0.0) * self.D(h)
        return np.where(up, val / np.where(up, cos_o, 1.0), 0.0)

    # -- protocol -------------------------------------------------------
    def _shape_args(self) -> tuple:
        """The roughness arguments of the kernels: αx, αy, 1/αx, 1/αy, the distribution."""
        ax, ay = self.alpha_x, self.alpha_y
        return ax, ay, 1.0 / ax, 1.0 / ay, self._dist

    def _fresnel_args(self) -> tuple:
        """F0 per channel ((1,) or (3,)) and whether Schlick's factor is applied at all."""
        f0 = np.array(self.F0, dtype=np.float64, ndmin=1)
        return f0, bool(self.is_rgb or self.F0 != 1.0)

    def eval(self, wo, wi):
        lead, (wo, wi) = as_rows(wo, wi, dims=3)
        f0, fresnel = self._fresnel_args()
        out = np.empty((math.prod(lead), len(f0)))
        _eval_rows(wo, wi, *self._shape_args(), self.masking == "separable", f0, fresnel, out)
        return out.reshape(lead + (3,) if self.is_rgb else lead)

    def pdf(self, wo, wi):
        lead, (wo, wi) = as_rows(wo, wi, dims=3)
        out = np.empty(math.prod(lead))
        _pdf_rows(wo, wi, *self._shape_args(), out)
        return out.reshape(lead)

    def sample(self, wo, u) -> Sample:
        lead, wo, u = sample_rows(wo, u)
        f0, fresnel = self._fresnel_args()
        m = math.prod(lead)
        wi, value, pdf, weight = np.empty((m, 3)), np.empty((m, len(f0))), np.empty(m), np.empty((m, len(f0)))
        _sample_rows(wo, u, *self._shape_args(), self.masking == "separable", f0, fresnel, wi, value, pdf, weight)
        colour = lead + (3,) if self.is_rgb else lead
        return Sample(wi=wi.reshape(lead + (3,)), value=value.reshape(colour), pdf=pdf.reshape(lead),
                      weight=weight.reshape(colour), delta=np.zeros(lead, dtype=bool))


@dataclass(frozen=True, eq=False)
class GGX(Microfacet):
    """Trowbridge-Reitz (GGX) microfacet BRDF.

    D(h) = 1 / (π αx αy ((hx/αx)² + (hy/αy)² + hz²)²)   (Walter 2007 eq. 33,
    anisotropic form of Heitz 2014), written in the half-vector components
    so that neither cos⁴ θh nor tan² θh is formed: no overflow or 0 · inf at
    α = 1e-4 or near the horizon.

    Λ(w) = (√(1 + t) − 1) / 2 with t = α(φ)² tan² θ (Heitz 2014; G1 of
    Walter 2007 eq. 34), evaluated as t / (2 (1 + √(1 + t))) to avoid
    cancellation near the normal.

    Sampling: visible normals by spherical caps (Dupuy & Benyoub 2023) —
    exact, no rejection.

    References
    ----------
    Dupuy & Benyoub (2023), "Sampling Visible GGX Normals with Spherical
    Caps", CGF 42(8) (HPG). Equivalent to Heitz (2018), "Sampling the GGX
    Distribution of Visible Normals", JCGT 7(4).
    """

    name = "ggx"
    _dist = _GGX


@dataclass(frozen=True, eq=False)
class Beckmann(Microfacet):
    """Beckmann microfacet BRDF.

    D(h) = exp(−((hx/αx)² + (hy/αy)²) / hz²) / (π αx αy hz⁴)   (Walter 2007
    eq. 25, anisotropic form of Heitz 2014), evaluated as
    exp(−E − 4 log hz) / (π αx αy) so that hz⁴ never underflows into 0/0.

    Λ(w) = (erf(a) − 1) / 2 + exp(−a²) / (2 a √π), a = 1 / √t (Walter 2007
    eq. 26, exact — not the rational fit of eq. 27 that Mitsuba 3 uses),
    evaluated as exp(−a²)/2 · (1 / (a √π) − erfcx(a)) with the scaled
    complementary error function, which cannot overflow for large a and
    does not cancel erf(a) against 1.

    Sampling: visible normals (Heitz & d'Eon 2014) in the slope domain:
    the slope along the incidence plane is drawn by inverting its CDF with
    safeguarded Newton iterations in the erf domain (Jakob 2014, as Mitsuba),
    iterated to float64 convergence rather than Mitsuba's three steps; the
    orthogonal slope is erfinv(2u − 1).

    References
    ----------
    Heitz & d'Eon (2014), "Importance Sampling Microfacet-Based BSDFs using
    the Distribution of Visible Normals", CGF 33(4) (EGSR).
    Jakob (2014), "An Improved Visible Normal Sampling Routine for the
    Beckmann Distribution", technical report.
    """

    name = "beckmann"
    _dist = _BECKMANN
