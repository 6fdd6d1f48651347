"""Ashikhmin-Shirley against the paper's formula, written out here independently.

Ashikhmin & Shirley (2000), "An Anisotropic Phong BRDF Model", eqs. 3-5:

    ρs = sqrt((nu + 1)(nv + 1)) / (8π) · (n·h)^(nu cos²φh + nv sin²φh)
         / ((k·h) max(n·k1, n·k2)) · F(k·h),   F = Rs + (1 − Rs)(1 − k·h)^5
    ρd = 28 Rd / (23π) (1 − Rs) (1 − (1 − n·k1 / 2)^5) (1 − (1 − n·k2 / 2)^5)

A seed-1 mutation run of ``brdfs/ashikhmin_shirley.py`` found that the
lobe's normalization could lose its ``+ 1`` (a 0.5 % change at nu = 100)
with every test passing.
"""

import math

import numpy as np
import pytest

from radiometry.brdfs import MODELS


def paper(wo, wi, nu, nv, rs, rd):
    h = wo + wi
    h = h / math.sqrt(h @ h)
    nh, kh = h[2], wo @ h
    cos2_phi = h[0] ** 2 / (h[0] ** 2 + h[1] ** 2)
    exponent = nu * cos2_phi + nv * (1.0 - cos2_phi)
    fresnel = rs + (1.0 - rs) * (1.0 - kh) ** 5
    spec = math.sqrt((nu + 1.0) * (nv + 1.0)) / (8.0 * math.pi) * nh**exponent / (kh * max(wo[2], wi[2])) * fresnel
    diff = 28.0 * rd / (23.0 * math.pi) * (1.0 - rs) * (1.0 - (1.0 - wo[2] / 2) ** 5) * (1.0 - (1.0 - wi[2] / 2) ** 5)
    return spec + diff


def unit(theta_deg, phi_deg):
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])


@pytest.mark.parametrize("nu, nv", [(100.0, 100.0), (10.0, 1000.0), (1.0, 7.0)])
@pytest.mark.parametrize("angles", [(30, 0, 40, 170), (60, 20, 10, 250), (5, 90, 80, 300), (45, 135, 45, 320)])
def test_eval_is_the_papers_formula(nu, nv, angles):
    rs, rd = 0.3, 0.6
    wo, wi = unit(*angles[:2]), unit(*angles[2:])
    brdf = MODELS["ashikhmin-shirley"](nu=nu, nv=nv, Rs=rs, Rd=rd)
    got = float(brdf.eval(wo[None], wi[None])[0])
    assert got == pytest.approx(paper(wo, wi, nu, nv, rs, rd), rel=1e-12)
