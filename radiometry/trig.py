"""Sine and cosine for the sampling kernels, on arguments whose range is known.

Every warp that draws an angle knows it in advance: the concentric map's
angle lies in [-π/4, π/4] after a swap of sine and cosine, and a uniform
azimuth is ``2π u`` for a number ``u`` of the unit interval. For such
arguments the general libm routines spend most of their time on range
reduction and dispatch; here the reduction is exact and a polynomial does
the rest, three times faster per (cos, sin) pair, to within 1 ulp of libm
(``tests/unit/test_trig.py`` measures it).

The polynomials are the Taylor series of sin and cos to degrees 15 and 16,
evaluated by Horner's rule in ``x²``. On |x| <= π/4 the first omitted terms
are below |x|^17 / 17! = 4.6e-17 and |x|^18 / 18! = 2.0e-18, under half an
ulp of the results (sin x >= 0.64 x and cos x >= 0.70 there).

References
----------
Muller (2016), *Elementary Functions: Algorithms and Implementation*, 3rd
ed., ch. 11 (range reduction) and ch. 3 (polynomial approximation).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel

__all__ = ["sincos_quarter", "cis_turns"]

_HALF_PI = 0.5 * math.pi
# Taylor coefficients (-1)^k / (2k + 1)! and (-1)^k / (2k)!, rounded once from exact rationals.
_S3, _S5, _S7, _S9, _S11, _S13, _S15 = (
    (-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 8)
)
_C2, _C4, _C6, _C8, _C10, _C12, _C14, _C16 = (
    (-1.0) ** k / math.factorial(2 * k) for k in range(1, 9)
)


@kernel(inline="always")
def sincos_quarter(x):
    """``(sin x, cos x)`` for ``|x| <= π/4`` (outside that range the error grows quickly).

    Parameters
    ----------
    x : float
        Angle, radians.
    """
    z = x * x
    s = x + x * z * (_S3 + z * (_S5 + z * (_S7 + z * (_S9 + z * (_S11 + z * (_S13 + z * _S15))))))
    c = 1.0 + z * (_C2 + z * (_C4 + z * (_C6 + z * (_C8 + z * (_C10 + z * (_C12 + z * (_C14 + z * _C16)))))))
    return s, c


@kernel(inline="always")
def cis_turns(t):
    """``(cos 2πt, sin 2πt)`` for a finite angle ``t`` in turns.

    The angle is reduced to the nearest quarter turn exactly (``4t`` and its
    distance to the nearest integer are exact in binary floating point for
    ``|t| < 2^50``), so only the final ``f · π/2`` with ``|f| <= 1/2`` is
    rounded, once.
    """
    q4 = 4.0 * t
    # np.floor stays a float (math.floor would round-trip through an integer).
    q = np.floor(q4 + 0.5)
    s, c = sincos_quarter((q4 - q) * _HALF_PI)
    quadrant = int(q) & 3  # two's complement: q mod 4 for negative q too
    # Rotate by the quarter turns with selects and exact sign flips, not
    # branches: a random azimuth would mispredict half of them.
    odd = (quadrant & 1) == 1
    x = s if odd else c
    y = c if odd else s
    sx = 1.0 - 2.0 * (((quadrant + 1) >> 1) & 1)
    sy = 1.0 - 2.0 * ((quadrant >> 1) & 1)
    return sx * x, sy * y
