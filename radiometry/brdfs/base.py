"""The BRDF protocol every reflectance model of the lab follows.

Conventions (pbrt-v4 ``BxDF``, Mitsuba 3 ``BSDF``):

* Directions ``wo`` and ``wi`` are float64 ``(..., 3)`` unit vectors in the
  local shading frame (z = normal, x = tangent, y = bitangent), both pointing
  away from the surface. Methods do not validate them (they are the inner
  loop); the lab's boundaries (scenes, CLI, checks) do.
* ``eval(wo, wi)`` is f_r in 1/sr *without* the cosine, shape ``(...)`` or
  ``(..., 3)`` when a colour parameter is RGB.
* ``pdf(wo, wi)`` is the solid-angle density of ``sample`` (1/sr).
* ``sample(wo, u)`` takes ``u`` of shape ``(..., SAMPLE_DIMS)`` in [0, 1):
  ``u[..., 0]`` chooses a lobe, ``u[..., 1:3]`` drives the direction warp.
  Random numbers never come from inside a model, so any point set can drive
  any sampler.
* Invalid samples are masks, not exceptions: ``pdf = 0`` and ``weight = 0``.
  Either direction below the horizon gives ``eval = pdf = 0``.
* Delta lobes (the mirror) return 0 from ``eval`` and ``pdf``; their samples
  carry ``delta = True``, ``pdf`` = the discrete probability of the lobe and
  ``value`` = the lobe's coefficient / cos θi, so ``weight`` is still
  ``value cos θi / pdf``. A glossy lobe narrower than float64 resolves a
  direction (Ward below α = 1e-10) is sampled the same way, with
  ``delta = True``, while ``eval`` and ``pdf`` keep its representable values.
* Parameters are dataclass fields declared with :func:`param`; they are
  validated on construction and a bad one raises ``ValueError`` naming the
  parameter, its value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from typing import Any, ClassVar

import math

import numpy as np

from ..jit import kernel
from ..validation import as_array, as_rows, check_range, describe
from ..warps import split_unit

__all__ = [
    "SAMPLE_DIMS",
    "DIFFUSE_LOBE_WIDTH",
    "Flags",
    "Sample",
    "ParamSpec",
    "param",
    "BRDF",
    "make_sample",
    "split_lobe",
    "colour_sum",
    "mean_colour",
]

SAMPLE_DIMS = 3

#: Lobe width (radians) of a diffuse-only model: see :meth:`BRDF.lobe_width`.
DIFFUSE_LOBE_WIDTH = 1.0


class Flags(enum.Flag):
    """What a model is and which properties it claims.

    ``RECIPROCAL`` and ``ENERGY_CONSERVING`` are *claims*: the checks module
    tests them numerically, and models known to violate them (the classic
    Phong lobe, Ward's original normalization, ...) do not set them.
    """

    NONE = 0
    DIFFUSE = enum.auto()
    GLOSSY = enum.auto()
    DELTA = enum.auto()
    ANISOTROPIC = enum.auto()
    RECIPROCAL = enum.auto()
    ENERGY_CONSERVING = enum.auto()


@dataclass(frozen=True, eq=False)
class Sample:
    """The result of ``BRDF.sample``.

    Attributes
    ----------
    wi : (..., 3) float
        Sampled incident direction, local frame.
    value : (...) or (..., 3) float
        f_r(wo, wi) in 1/sr (for delta samples, the lobe coefficient / cos θi).
    pdf : (...) float
        Solid-angle density of ``wi`` in 1/sr (for delta samples, the
        probability of the delta lobe). 0 marks an invalid sample.
    weight : (...) or (..., 3) float
        ``value * cos θi / pdf``, 0 where ``pdf == 0``.
    delta : (...) bool
        Whether the sample came from a delta lobe.
    """

    wi: np.ndarray
    value: np.ndarray
    pdf: np.ndarray
    weight: np.ndarray
    delta: np.ndarray


@dataclass(frozen=True)
class ParamSpec:
    """Metadata of one BRDF parameter: its range, scale and whether it may be RGB."""

    name: str
    default: Any
    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    log: bool = False
    rgb: bool = False
    choices: tuple[str, ...] | None = None
    doc: str = ""

    def interval(self) -> str:
        """The allowed range in interval notation, e.g. ``(0, 1]``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"{lo}{self.low:g}, {self.high:g}{hi}"


def param(
    default,
    low: float = -np.inf,
    high: float = np.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    log: bool = False,
    rgb: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
):
    """Declare a BRDF parameter as a dataclass field with its valid range.

    ``log=True`` marks scale parameters (roughness, exponents) whose natural
    prior is log-uniform; ``rgb=True`` allows a scalar or an RGB triple;
    ``choices`` makes a string parameter an enumeration.
    """
    meta = dict(
        low=low, high=high, low_open=low_open, high_open=high_open,
        log=log, rgb=rgb, choices=choices, doc=doc,
    )
    return dataclasses.field(default=default, metadata={"radiometry": meta})


def make_sample(wi, value, pdf, cos_i, delta=None) -> Sample:
    """Assemble a :class:`Sample`, computing the weight without 0/0.

    Parameters
    ----------
    wi : (..., 3) float
    value : (...) or (..., 3) float
    pdf : (...) float
    cos_i : (...) float
        cos θi of the sample (the weight's cosine).
    delta : (...) bool, optional
    """
    ok = (pdf > 0) & (cos_i > 0) & np.isfinite(pdf)
    scale = np.where(ok, np.maximum(cos_i, 0.0) / np.where(ok, pdf, 1.0), 0.0)
    value = np.where(_expand(ok, value), value, 0.0)
    weight = value * _expand(scale, value)
    pdf = np.where(ok, pdf, 0.0)
    if delta is None:
        delta = np.zeros(pdf.shape, dtype=bool)
    return Sample(wi=wi, value=value, pdf=pdf, weight=weight, delta=delta)


@kernel(inline="always")
def finish_sample(value, weight, pdf, r, p, cos_i):
    """Row ``r`` of a sample's ``pdf`` and ``weight`` from its density ``p`` and cos θi.

    The per-row form of :func:`make_sample` for sampling kernels: weight = value cos θi / pdf,
    and an invalid sample (pdf not positive and finite, or cos θi <= 0) has
    value = pdf = weight = 0. ``value`` and ``weight`` are (M, channels).
    """
    # Branch-free: with the loops inside branches, numba's inlining made this 5x slower.
    ok = p > 0 and cos_i > 0 and math.isfinite(p)
    scale = cos_i / p if ok else 0.0
    pdf[r] = p if ok else 0.0
    for k in range(value.shape[1]):
        v = value[r, k] if ok else 0.0
        value[r, k] = v
        weight[r, k] = v * scale


def sample_rows(wo, u):
    """``(lead, wo (M, 3), u (M, 3))``: the kernel operands of ``BRDF.sample(wo, u)``.

    Raises
    ------
    ValueError
        When ``u`` has fewer than 3 random numbers per sample (lobe, warp,
        warp); further ones are ignored.
    """
    shape = np.shape(u)
    if len(shape) == 0 or shape[-1] < 3:
        raise ValueError(f"u must have shape (..., 3) (lobe choice, then a 2-D warp point), got shape {shape}")
    lead, (wo, u) = as_rows(wo, np.asarray(u)[..., :3], dims=(3, 3))
    return lead, wo, u


def _expand(a: np.ndarray, like: np.ndarray) -> np.ndarray:
    """Give a ``(...)`` array a trailing axis when ``like`` is RGB ``(..., 3)``."""
    return a[..., None] if np.ndim(like) == np.ndim(a) + 1 else a


def split_lobe(u0: np.ndarray, p_first) -> tuple[np.ndarray, np.ndarray]:
    """Choose the first of two lobes with probability ``p_first``; see :func:`radiometry.warps.split_unit`."""
    return split_unit(u0, p_first)


def colour_sum(*terms) -> np.ndarray:
    """Sum of ``coef * colour`` pairs, RGB ``(..., 3)`` if any colour is RGB.

    ``terms`` alternate ``coef (...)`` and ``colour`` (float or ``(3,)``).
    """
    coefs, colours = terms[0::2], terms[1::2]
    if any(np.ndim(c) for c in colours):
        return sum(np.asarray(a)[..., None] * np.broadcast_to(c, (3,)) for a, c in zip(coefs, colours))
    return sum(a * c for a, c in zip(coefs, colours))


def mean_colour(c) -> float:
    """Scalar weight of a colour parameter: its mean over channels."""
    return float(np.mean(c))


class BRDF:
    """Base class of every reflectance model.

    Subclasses are ``@dataclass(frozen=True, eq=False)`` with fields declared
    by :func:`param`, set the class attribute ``name`` (the name scene files
    and the CLI use) and implement ``eval``, ``pdf``, ``sample`` and
    ``flags``. They may override ``albedo`` with a closed form.
    """

    name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for spec in self.param_specs().values():
            value = getattr(self, spec.name)
            object.__setattr__(self, spec.name, _validate_param(type(self).name, spec, value))
        self._check()

    def _check(self) -> None:
        """Cross-parameter constraints (e.g. kd + ks <= 1); override when needed."""

    # -- parameters -------------------------------------------------------
    @classmethod
    def param_specs(cls) -> dict[str, ParamSpec]:
        """Name -> :class:`ParamSpec` for every parameter, in declaration order."""
        out = {}
        for f in dataclasses.fields(cls):
            meta = f.metadata.get("radiometry")
            if meta is not None:
                out[f.name] = ParamSpec(name=f.name, default=f.default, **meta)
        return out

    def params(self) -> dict[str, Any]:
        """Current parameter values (RGB as lists, so the dict serializes to JSON)."""
        out = {}
        for name in self.param_specs():
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    def replace(self, **changes) -> "BRDF":
        """A copy with some parameters changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # -- protocol ---------------------------------------------------------
    @property
    def flags(self) -> Flags:
        raise NotImplementedError

    @property
    def is_delta(self) -> bool:
        return bool(self.flags & Flags.DELTA)

    @property
    def is_rgb(self) -> bool:
        """Whether ``eval`` returns RGB ``(..., 3)``."""
        return any(isinstance(getattr(self, n), np.ndarray) for n in self.param_specs())

    def eval(self, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def pdf(self, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def sample(self, wo: np.ndarray, u: np.ndarray) -> Sample:
        raise NotImplementedError

    @classmethod
    def examples(cls) -> list[dict[str, Any]]:
        """Parameter sets for tests and the hard-case grid: typical values and
        the edges of every range (override to add a model's hard cases)."""
        return [{}]

    def albedo(self, wo: np.ndarray) -> np.ndarray | None:
        """Closed-form directional albedo ρ(wo), or None where none is known."""
        return None

    def lobe_width(self) -> float:
        """Angular scale of the model's sharpest lobe, radians (small = sharp).

        The half-angle of a cone about the lobe's peak that holds a
        substantial part of its mass: what ``auto`` estimator planning and
        the unseen-lobe check (:mod:`radiometry.coverage`) need. A glossy
        lobe's peak is the mirror direction of wo, a diffuse one's the normal.

        The default serves diffuse-only models (flags without ``GLOSSY`` or
        ``DELTA``): the cosine lobe about the normal, width
        :data:`DIFFUSE_LOBE_WIDTH` = 1 rad, whose cone holds sin²(1) ≈ 71 %
        of the cosine-weighted mass. Every other model must override it.

        Raises
        ------
        NotImplementedError
            For a model with a glossy or delta lobe that defines no width.
        """
        if self.flags & (Flags.GLOSSY | Flags.DELTA):
            raise NotImplementedError(
                f"{type(self).name or type(self).__name__}: a glossy or delta model must define "
                "lobe_width(); the diffuse default of 1 rad would hide its lobe"
            )
        return DIFFUSE_LOBE_WIDTH

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def _validate_param(model: str, spec: ParamSpec, value):
    label = f"{model}: {spec.name}" if model else spec.name
    if spec.choices is not None:
        if value not in spec.choices:
            raise ValueError(f"{label} must be {spec.interval()}, got {value!r}")
        return value
    if isinstance(value, (bool, np.bool_)) or isinstance(value, str):
        raise ValueError(f"{label} must be a number in {spec.interval()}, got {value!r}")
    arr = as_array(label, value)
    if arr.ndim == 1 and arr.shape == (3,) and spec.rgb:
        pass
    elif arr.ndim != 0:
        allowed = "a number or an RGB triple" if spec.rgb else "a number"
        raise ValueError(f"{label} must be {allowed}, got {describe(value)}")
    check_range(label, arr, spec.low, spec.high, low_open=spec.low_open, high_open=spec.high_open)
    if arr.ndim == 1:
        out = arr.copy()
        out.flags.writeable = False
        return out
    return float(arr)
