"""Local shading frames and the direction geometry every BRDF needs.

Conventions (pbrt-v4, Mitsuba 3): directions are float64 arrays of shape
``(..., 3)``; in the local frame the surface normal is +z, the tangent +x and
the bitangent +y; both ``wo`` and ``wi`` point away from the surface.

The per-sample operations (dot products, normalization, frame construction
and change of basis, half vectors) run as compiled kernels over ``(M, 3)``
rows; see :func:`radiometry.validation.as_rows` for how inputs are broadcast.

References
----------
Duff, Burgess, Christensen, Hery, Kensler, Liani, Villemin (2017),
"Building an Orthonormal Basis, Revisited", JCGT 6(1).
Pharr, Jakob, Humphreys (2023), *Physically Based Rendering*, 4th ed., 3.8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .jit import kernel
from .validation import as_array, as_directions, as_rows, as_vectors

__all__ = [
    "Frame",
    "coordinate_system",
    "dot",
    "normalize",
    "cos_theta",
    "cos2_theta",
    "sin2_theta",
    "tan2_theta",
    "cos_phi",
    "sin_phi",
    "spherical_angles",
    "spherical_direction",
    "reflect",
    "half_vector",
]


def _shaped(out: np.ndarray, lead: tuple[int, ...]):
    """Kernel output ``(M, ...)`` reshaped to ``lead + (...)``; a numpy scalar for ``lead = ()``."""
    out = out.reshape(lead + out.shape[1:])
    return out[()] if out.ndim == 0 else out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis: ``(..., d), (..., d) -> (...)``, the same ``d`` for both."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape[-1:] != b.shape[-1:] or not a.ndim:
        # as_rows would stretch a length-1 axis: dot([2], [1, 2, 3]) would be 12.
        raise ValueError(f"a and b must be vectors of one length, got shapes {a.shape} and {b.shape}")
    lead, (a, b) = as_rows(a, b)
    out = np.empty(math.prod(lead))
    _dot_rows(a, b, out)
    return _shaped(out, lead)


@kernel(inline="always")
def _row_dot(a, i, b, j):
    """``a[i] . b[j]`` of rows of length d, summed as numpy's ``einsum`` sums.

    einsum accumulates even and odd components in separate SIMD lanes and
    adds the lanes last: ``(a0 b0 + a2 b2) + a1 b1`` for d = 3. Summing in
    the same order keeps the kernels bit-identical to the numpy code they
    replaced.
    """
    if a.shape[1] == 3:
        return _dot3(a[i, 0], a[i, 1], a[i, 2], b[j, 0], b[j, 1], b[j, 2])
    even = 0.0
    odd = 0.0
    for k in range(0, a.shape[1], 2):
        even += a[i, k] * b[j, k]
    for k in range(1, a.shape[1], 2):
        odd += a[i, k] * b[j, k]
    return even + odd


@kernel(inline="always")
def _dot3(ax, ay, az, bx, by, bz):
    """``a . b`` of 3-vectors in :func:`_row_dot`'s order.

    einsum's lanes start at +0.0, so a sum of -0.0 products is +0.0 there too.
    """
    return ((0.0 + ax * bx) + az * bz) + (0.0 + ay * by)


@kernel
def _dot_rows(a, b, out):
    """``out[i] = a[i] . b[i]`` for rows ``(M, d)`` or one row ``(1, d)`` reused for all."""
    sa = 1 if a.shape[0] > 1 else 0
    sb = 1 if b.shape[0] > 1 else 0
    for i in range(out.shape[0]):
        out[i] = _row_dot(a, i * sa, b, i * sb)


def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vectors along ``v`` ``(..., 3)``; zero vectors stay zero."""
    lead, (v,) = as_rows(v)
    out = np.empty_like(v)
    _normalize_rows(v, out)
    return out.reshape(lead + out.shape[1:])


@kernel
def _normalize_rows(v, out):
    """``out[i] = v[i] / |v[i]|`` for rows ``(M, d)``; a zero (or NaN) row is copied."""
    for i in range(v.shape[0]):
        n = math.sqrt(_row_dot(v, i, v, i))
        n = n if n > 0.0 else 1.0
        for k in range(v.shape[1]):
            out[i, k] = v[i, k] / n


def coordinate_system(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``s, t`` completing unit normals ``n`` to a basis.

    ``(s, t, n)`` is right-handed and orthonormal to float64 rounding for
    every unit ``n``, including normals arbitrarily close to -z, because the
    construction branches on the sign of ``n_z`` instead of dividing by
    ``1 + n_z``.

    Parameters
    ----------
    n : (..., 3) float
        Unit normals.

    Returns
    -------
    s, t : (..., 3) float

    References
    ----------
    Duff et al. (2017), "Building an Orthonormal Basis, Revisited", Listing 3.
    """
    lead, (n,) = as_rows(_vec3("n", n), dims=3)
    s, t = _basis(n, _NO_TANGENT)
    return s.reshape(lead + (3,)), t.reshape(lead + (3,))


def _vec3(name: str, v) -> np.ndarray:
    """``v`` as float64 ``(..., 3)``, its shape checked (not its values: NaN propagates).

    :func:`~radiometry.validation.as_rows` stretches a trailing axis of
    length 1, which would read ``[0.5]`` as the vector (0.5, 0.5, 0.5).
    """
    return as_vectors(name, v, finite=False)


# A zero tangent hint has no projection, so _frame_rows takes the Duff basis.
_NO_TANGENT = np.zeros((1, 3))
# The relative bound of _frame_rows at the floor of the hint's squared length.
_MIN_PLEN2 = 1e-12 * 1e-300


def _basis(n: np.ndarray, tangent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``s, t`` (M, 3) for rows ``n`` (M, 3) and tangent hints (M, 3) or (1, 3)."""
    s = np.empty_like(n)
    t = np.empty_like(n)
    _frame_rows(n, tangent, s, t)
    return s, t


@kernel
def _frame_rows(n, tangent, s, t):
    """Tangent ``s`` and bitangent ``t`` of unit normals, from a tangent hint if it has one.

    Gram-Schmidt ``s = normalize(tangent - (tangent . n) n)``, ``t = n x s``
    where the projected hint is longer than 1e-6 of the hint (relative
    squared length 1e-12; NaN and inf hints fail the test); elsewhere the
    basis of Duff et al. (2017), Listing 3.

    Parameters
    ----------
    n : (M, 3) float64
        Unit normals.
    tangent : (M, 3) or (1, 3) float64
        Hints, any length; a single row serves every normal.
    s, t : (M, 3) float64
        Output.
    """
    st = 1 if tangent.shape[0] > 1 else 0
    for i in range(n.shape[0]):
        (s[i, 0], s[i, 1], s[i, 2]), (t[i, 0], t[i, 1], t[i, 2]) = _frame3(
            n[i, 0], n[i, 1], n[i, 2], tangent[i * st, 0], tangent[i * st, 1], tangent[i * st, 2])


@kernel(inline="always")
def _frame3(x, y, z, tx, ty, tz):
    """``(s, t)`` of one unit normal ``(x, y, z)`` and tangent hint, as :func:`_frame_rows`."""
    tn = _dot3(tx, ty, tz, x, y, z)
    px, py, pz = tx - tn * x, ty - tn * y, tz - tn * z
    plen2 = _dot3(px, py, pz, px, py, pz)
    tlen2 = _dot3(tx, ty, tz, tx, ty, tz)
    # Below this relative length the projected hint is dominated by
    # rounding. The floor's bound is a constant: computing the subnormal
    # 1e-12 * 1e-300 per row (zero hints) takes a microcode assist.
    bound = _MIN_PLEN2 if tlen2 < 1e-300 else 1e-12 * tlen2
    if plen2 > bound:
        p = math.sqrt(plen2)
        sx, sy, sz = px / p, py / p, pz / p
        return (sx, sy, sz), (y * sz - z * sy, z * sx - x * sz, x * sy - y * sx)
    sign = 1.0 if z >= 0.0 else -1.0
    a = -1.0 / (sign + z)
    b = x * y * a
    return (1.0 + sign * x * x * a, sign * b, -sign * x), (b, sign + y * y * a, -y)


@dataclass(frozen=True, eq=False)
class Frame:
    """An orthonormal shading frame ``(s, t, n)`` per point.

    Attributes
    ----------
    s, t, n : (..., 3) float
        Tangent, bitangent and normal, unit length and mutually orthogonal.
    """

    s: np.ndarray
    t: np.ndarray
    n: np.ndarray

    @classmethod
    def from_normal(cls, normal) -> "Frame":
        """A frame about ``normal`` ``(..., 3)`` (normalized here; zero rejected)."""
        n = as_directions("normal", normal)
        _, (rows,) = as_rows(n)
        s, t = _basis(rows, _NO_TANGENT)
        return cls(s.reshape(n.shape), t.reshape(n.shape), n)

    @classmethod
    def from_normal_tangent(cls, normal, tangent) -> "Frame":
        """A frame whose x axis is ``tangent`` projected onto the tangent plane.

        Gram-Schmidt: ``s = normalize(tangent - (tangent . n) n)``. Where the
        tangent hint is (nearly) parallel to the normal the projection carries
        no direction, and the frame of :meth:`from_normal` is used instead, so
        the result is always a valid orthonormal basis.

        Parameters
        ----------
        normal, tangent : (..., 3) float
            Broadcastable; need not be unit length. ``tangent`` may be zero
            where no tangent is known (a scalar 0 for all points); it must
            be finite (a NaN hint would quietly give the frame of
            :meth:`from_normal`).
        """
        n = as_directions("normal", normal)
        hint = as_array("tangent", tangent)
        if hint.ndim:
            hint = as_vectors("tangent", hint)
        lead, (rows, hint) = as_rows(n, hint, dims=3)
        m = math.prod(lead)
        if rows.shape[0] != m:
            # One normal for many hints: the frame stores a normal per point.
            rows = np.repeat(rows, m, axis=0)
        s, t = _basis(rows, hint)
        shape = lead + (3,)
        return cls(s.reshape(shape), t.reshape(shape), rows.reshape(shape))

    def to_local(self, v: np.ndarray) -> np.ndarray:
        """World vectors ``(..., 3)`` expressed in this frame."""
        lead, rows = as_rows(_vec3("v", v), self.s, self.t, self.n, dims=3)
        out = np.empty((math.prod(lead), 3))
        _to_local_rows(*rows, out)
        return out.reshape(lead + (3,))

    def to_world(self, v: np.ndarray) -> np.ndarray:
        """Local vectors ``(..., 3)`` expressed in world coordinates."""
        lead, rows = as_rows(_vec3("v", v), self.s, self.t, self.n, dims=3)
        out = np.empty((math.prod(lead), 3))
        _to_world_rows(*rows, out)
        return out.reshape(lead + (3,))


@kernel
def _to_local_rows(v, s, t, n, out):
    """``out[i] = (v.s, v.t, v.n)`` per row; each input (M, 3) or one row (1, 3)."""
    sv, ss = (1 if v.shape[0] > 1 else 0), (1 if s.shape[0] > 1 else 0)
    st, sn = (1 if t.shape[0] > 1 else 0), (1 if n.shape[0] > 1 else 0)
    for i in range(out.shape[0]):
        iv, i_s, it, i_n = i * sv, i * ss, i * st, i * sn
        out[i, 0] = _row_dot(v, iv, s, i_s)
        out[i, 1] = _row_dot(v, iv, t, it)
        out[i, 2] = _row_dot(v, iv, n, i_n)


@kernel
def _to_world_rows(v, s, t, n, out):
    """``out[i] = v_x s + v_y t + v_z n`` per row; each input (M, 3) or one row (1, 3)."""
    sv, ss = (1 if v.shape[0] > 1 else 0), (1 if s.shape[0] > 1 else 0)
    st, sn = (1 if t.shape[0] > 1 else 0), (1 if n.shape[0] > 1 else 0)
    for i in range(out.shape[0]):
        iv, i_s, it, i_n = i * sv, i * ss, i * st, i * sn
        out[i, 0], out[i, 1], out[i, 2] = _world3(v[iv, 0], v[iv, 1], v[iv, 2], s[i_s], t[it], n[i_n])


@kernel(inline="always")
def _world3(x, y, z, s, t, n):
    """World components of the local vector ``(x, y, z)`` in the frame ``s, t, n`` (each (3,))."""
    return (x * s[0] + y * t[0] + z * n[0], x * s[1] + y * t[1] + z * n[1], x * s[2] + y * t[2] + z * n[2])


def cos_theta(w: np.ndarray) -> np.ndarray:
    """cos θ of local directions ``(..., 3) -> (...)``."""
    return w[..., 2]


def cos2_theta(w: np.ndarray) -> np.ndarray:
    """cos² θ of local directions."""
    return w[..., 2] * w[..., 2]


def sin2_theta(w: np.ndarray) -> np.ndarray:
    """sin² θ = x² + y², exact near the pole where 1 − cos² θ cancels."""
    return w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1]


def tan2_theta(w: np.ndarray) -> np.ndarray:
    """tan² θ = (x² + y²) / z²; inf at the horizon (z = 0), never NaN."""
    z2 = w[..., 2] * w[..., 2]
    s2 = sin2_theta(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(z2 > 0, s2 / np.where(z2 > 0, z2, 1.0), np.inf)


def cos_phi(w: np.ndarray) -> np.ndarray:
    """cos φ; 1 at the pole where φ is undefined."""
    r = np.sqrt(sin2_theta(w))
    return np.where(r > 0, w[..., 0] / np.where(r > 0, r, 1.0), 1.0)


def sin_phi(w: np.ndarray) -> np.ndarray:
    """sin φ; 0 at the pole where φ is undefined."""
    r = np.sqrt(sin2_theta(w))
    return np.where(r > 0, w[..., 1] / np.where(r > 0, r, 1.0), 0.0)


def spherical_angles(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle θ in [0, π] and azimuth φ in [0, 2π) of ``w`` ``(..., 3)``.

    θ = atan2(sqrt(x² + y²), z) stays accurate at both poles, where
    ``arccos(z)`` loses half of the significant digits.
    """
    w = np.asarray(w, dtype=np.float64)
    theta = np.arctan2(np.sqrt(sin2_theta(w)), w[..., 2])
    phi = np.mod(np.arctan2(w[..., 1], w[..., 0]), 2.0 * np.pi)
    return theta, phi


def spherical_direction(theta, phi) -> np.ndarray:
    """Unit direction with polar angle ``theta`` and azimuth ``phi`` (radians)."""
    theta = np.asarray(theta, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    st = np.sin(theta)
    return np.stack(np.broadcast_arrays(st * np.cos(phi), st * np.sin(phi), np.cos(theta)), axis=-1)


def reflect(w: np.ndarray, n: np.ndarray | None = None) -> np.ndarray:
    """Mirror reflection of ``w`` about the unit normal ``n`` (default +z).

    ``reflect(w, n) = 2 (w . n) n - w``; both ``w`` and the result point away
    from the surface.
    """
    w = _vec3("w", w)
    if n is None:
        return np.stack([-w[..., 0], -w[..., 1], w[..., 2]], axis=-1)
    n = _vec3("n", n)
    return 2.0 * dot(w, n)[..., None] * n - w


def half_vector(wo: np.ndarray, wi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit half vector ``(wo + wi) / |wo + wi|`` and where it is defined.

    When ``wi`` is (nearly) ``-wo`` the sum vanishes and the half vector is
    undefined; there the result is the local normal (0, 0, 1) and ``valid``
    is false, so callers can zero their BRDF value instead of producing NaN.

    Returns
    -------
    h : (..., 3) float
    valid : (...) bool
    """
    lead, (wo, wi) = as_rows(_vec3("wo", wo), _vec3("wi", wi), dims=3)
    m = math.prod(lead)
    h = np.empty((m, 3))
    valid = np.empty(m, dtype=np.bool_)
    _half_rows(wo, wi, h, valid)
    return h.reshape(lead + (3,)), _shaped(valid, lead)


@kernel
def _half_rows(wo, wi, h, valid):
    """Half vectors ``h`` (M, 3) and their ``valid`` mask (M,) of rows (M, 3) or (1, 3)."""
    so = 1 if wo.shape[0] > 1 else 0
    si = 1 if wi.shape[0] > 1 else 0
    for i in range(h.shape[0]):
        h[i, 0], h[i, 1], h[i, 2], _, _, valid[i] = _half3(
            wo[i * so, 0], wo[i * so, 1], wo[i * so, 2], wi[i * si, 0], wi[i * si, 1], wi[i * si, 2])


@kernel(inline="always")
def _reflect3(x, y, z, hx, hy, hz):
    """``2 (w . h) h - w``: the mirror image of ``w`` about the unit vector ``h``, as :func:`reflect`."""
    w_h2 = 2.0 * _dot3(x, y, z, hx, hy, hz)
    return w_h2 * hx - x, w_h2 * hy - y, w_h2 * hz - z


# |wo + wi|^2 = 2 + 2 cos(angle) at or below which h is undefined; 1e-24 keeps
# h accurate to ~1e-4 relative.
HALF_EPS2 = 1e-24


@kernel(inline="always")
def _half3(ox, oy, oz, ix, iy, iz):
    """``(hx, hy, hz, |wo + wi|², |wo + wi|, valid)`` of one pair, as :func:`half_vector`.

    ``h`` is (0, 0, 1) where it is undefined (``valid`` false).
    """
    x, y, z = ox + ix, oy + iy, oz + iz
    n2 = _dot3(x, y, z, x, y, z)
    n = math.sqrt(n2)
    if n2 > HALF_EPS2:
        return x / n, y / n, z / n, n2, n, True
    return 0.0, 0.0, 1.0, n2, n, False
