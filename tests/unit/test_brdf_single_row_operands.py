"""A single direction broadcast against many is read as that one direction, by every model.

The BRDF kernels take a one-row operand ``(1, 3)`` and reuse its row for
every output row (``validation.as_rows``) instead of copying it. A kernel
that strides through it anyway reads past its end; that memory is usually
garbage that happens to pass (mutation testing found ``so = 1 if ... else 0``
turned into ``... else 1`` surviving the whole suite). Here the one row is a
view of the first row of a larger array whose other rows are different
directions, so reading past it is deterministic and visible. The reference
is the same directions given as M explicit rows (the other kernel path).

Also here: the closed-form albedo at exactly grazing incidence agrees with
the model's own eval, which is zero there.
"""

import numpy as np
import pytest

from radiometry.brdfs import MODELS

CASES = [(name, i, params) for name, cls in MODELS.items() for i, params in enumerate(cls.examples())]
IDS = [f"{name}-{i}" for name, i, _ in CASES]
M = 64


def _directions(rng, m, upper=True):
    v = rng.normal(size=(m, 3))
    v[:, 2] = np.abs(v[:, 2]) if upper else -np.abs(v[:, 2])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.fixture(params=CASES, ids=IDS)
def brdf(request):
    name, _, params = request.param
    return MODELS[name](**params)


@pytest.fixture
def arrays():
    """A first row above the horizon followed by rows below it (seed 7), and upper directions."""
    rng = np.random.default_rng(7)
    big = np.concatenate([[[0.3, -0.2, 0.93]], _directions(rng, M - 1, upper=False)])
    big /= np.linalg.norm(big, axis=1, keepdims=True)
    return big, _directions(rng, M)


def test_eval_and_pdf_reuse_a_single_wo(brdf, arrays):
    big, wi = arrays
    one, tiled = big[:1], np.repeat(big[:1], M, axis=0)
    np.testing.assert_array_equal(brdf.eval(one, wi), brdf.eval(tiled, wi))
    np.testing.assert_array_equal(brdf.pdf(one, wi), brdf.pdf(tiled, wi))


def test_eval_and_pdf_reuse_a_single_wi(brdf, arrays):
    big, wo = arrays
    one, tiled = big[:1], np.repeat(big[:1], M, axis=0)
    np.testing.assert_array_equal(brdf.eval(wo, one), brdf.eval(wo, tiled))
    np.testing.assert_array_equal(brdf.pdf(wo, one), brdf.pdf(wo, tiled))


@pytest.mark.parametrize("single", ["wo", "u"])
def test_sample_reuses_a_single_wo_or_u(brdf, arrays, single):
    big, wo = arrays
    u = np.random.default_rng(8).random((M, 3))
    if single == "wo":
        one, tiled = big[:1], np.repeat(big[:1], M, axis=0)
        a, b = brdf.sample(one, u), brdf.sample(tiled, u)
    else:
        # Rows after the first would pick the other lobe and other directions.
        big_u = np.concatenate([[[0.2, 0.3, 0.6]], u[1:]])
        one, tiled = big_u[:1], np.repeat(big_u[:1], M, axis=0)
        a, b = brdf.sample(wo, one), brdf.sample(wo, tiled)
    for field in ("wi", "value", "pdf", "weight", "delta"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


# The models with a closed-form albedo (the others return None).
ALBEDO_CASES = [c for c in CASES if MODELS[c[0]](**c[2]).albedo(np.array([0.0, 0.0, 1.0])) is not None]


@pytest.mark.parametrize("name, i, params", ALBEDO_CASES, ids=[f"{n}-{i}" for n, i, _ in ALBEDO_CASES])
def test_closed_form_albedo_is_zero_at_exactly_grazing_incidence(name, i, params, arrays):
    """eval(wo, wi) = 0 for every wi when cos θo = 0, so ρ(wo) = ∫ f cos θi dωi = 0 there."""
    brdf = MODELS[name](**params)
    _, wi = arrays
    grazing = np.array([1.0, 0.0, 0.0])
    np.testing.assert_array_equal(brdf.eval(grazing, wi), 0.0)
    np.testing.assert_array_equal(brdf.albedo(grazing), 0.0)
