"""Bayesian inference of BRDF parameters from measurement tables, with emcee.

The generative model of a table row j with directions (wo_j, wi_j) is the
reading y_j = s_j f_r(wo_j, wi_j; θ) plus noise, s_j the table's scale
(1 for f_r, the irradiance for radiance, the expected counts per unit f_r
for counts; :meth:`radiometry.measurements.MeasurementTable.scale`). The
likelihood follows from the table:

==========================  ===============================================
table                       likelihood of y_j given m_j = s_j f_r(θ)
==========================  ===============================================
``sigma`` column            Gaussian, known σ_j ("gaussian")
no ``sigma``, not counts    Gaussian with relative noise σ_rel m_j and the
                            extra parameter ``log_sigma`` = ln σ_rel
                            ("gaussian-relative"; needs m_j > 0)
``counts``                  Poisson with mean m_j ("poisson")
==========================  ===============================================

Priors are uniform or log-uniform boxes. The sampler works in coordinates
x in which every prior is uniform (x = ln v for log-uniform parameters), so
the log-posterior is the log-likelihood inside the box and -inf outside;
the maximum a posteriori point in x is therefore the maximum-likelihood
point within the prior support, which the information criteria use. Cross-
parameter constraints of a model (kd + ks <= 1) truncate the prior: the
log-posterior is -inf where the model refuses its parameters.

:func:`fit` finds that point by several Nelder-Mead starts (the best of a
batch of prior draws), starts the walkers in a small ball around it and
runs the affine-invariant ensemble sampler (Goodman & Weare 2010, emcee:
Foreman-Mackey et al. 2013). Burn-in (2 τ_max) and thinning (τ_min / 2)
come from the integrated autocorrelation time τ (Sokal 1997, the windowed
estimator of :func:`emcee.autocorr.integrated_time`); a chain shorter than
50 τ raises :class:`ConvergenceWarning` and is flagged in the result.

Every fit checks its model against the data: the chi-square
Σ ((y_j − m_j) / sd_j)² at the maximum a posteriori point under the noise
model (sd_j = σ_j, σ_rel m_j or sqrt(m_j)) per degree of freedom N − K, and
the posterior predictive p-value of that discrepancy (Gelman, Meng & Stern
1996); p < :data:`MISFIT_P` raises :class:`MisspecificationWarning` and is
flagged in the result. Parameters neither fitted nor fixed are held at the
model's defaults and listed (:attr:`FitModel.held`).

The likelihood is evaluated one walker at a time over blocks of
:data:`EVAL_ROWS` rows, and many-draw computations over blocks of
:data:`BLOCK_ELEMENTS` predictions, so memory does not grow with walkers ×
rows; a table that fits in one block gives the bits of a single pass.

Models are compared (:func:`compare`) by WAIC (Watanabe 2010), computed
from the pointwise log-likelihood over posterior draws, with the standard
error of the difference (Vehtari, Gelman & Gabry 2017); BIC and AIC from the
maximum log-likelihood are reported alongside and may be chosen instead.

References
----------
Goodman & Weare (2010), "Ensemble samplers with affine invariance", Comm.
App. Math. Comp. Sci. 5(1).
Foreman-Mackey, Hogg, Lang, Goodman (2013), "emcee: The MCMC Hammer",
PASP 125(925).
Sokal (1997), "Monte Carlo Methods in Statistical Mechanics: Foundations
and New Algorithms", in *Functional Integration*, Springer (autocorrelation
time and its automatic window).
Watanabe (2010), "Asymptotic Equivalence of Bayes Cross Validation and
Widely Applicable Information Criterion in Singular Learning Theory", JMLR 11.
Gelman, Hwang, Vehtari (2014), "Understanding predictive information
criteria for Bayesian models", Stat. Comput. 24 (lppd, p_WAIC).
Gelman, Meng, Stern (1996), "Posterior predictive assessment of model
fitness via realized discrepancies", Statistica Sinica 6(4).
Vehtari, Gelman, Gabry (2017), "Practical Bayesian model evaluation using
leave-one-out cross-validation and WAIC", Stat. Comput. 27 (se of ΔWAIC).
Schwarz (1978), "Estimating the Dimension of a Model", Ann. Stat. 6(2) (BIC).
Akaike (1974), IEEE Trans. Autom. Control 19(6) (AIC).
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.special import gammaln, logsumexp, xlogy

from .brdfs import MODELS
from .brdfs.base import _validate_param
from .io import atomic_path
from .measurements import MeasurementTable

__all__ = [
    "ConvergenceWarning",
    "MisspecificationWarning",
    "PRIOR_KINDS",
    "CRITERIA",
    "Prior",
    "FitModel",
    "Posterior",
    "FitResult",
    "Comparison",
    "fit",
    "compare",
]

PRIOR_KINDS = ("uniform", "log-uniform")
CRITERIA = ("waic", "bic", "aic")
#: emcee's rule of thumb: trust τ, and the chain, beyond 50 τ.
MIN_TAU_MULTIPLE = 50.0
# A log-uniform prior cannot reach 0: where a parameter's range starts at 0
# it starts here instead (the lab's smallest microfacet roughness).
LOG_FLOOR = 1e-4
# Stand-in for an infinite bound of a parameter's range (the largest Phong
# exponent the lab supports).
INFINITE_CLIP = 1e6
#: Default prior of the relative noise: σ_rel from 1e-4 to 1, log-uniform.
LOG_SIGMA_PRIOR = ("uniform", math.log(1e-4), 0.0)
#: Rows per BRDF evaluation of one walker: bounds the likelihood's working
#: memory (a few arrays of this many floats per walker) for any table size.
EVAL_ROWS = 2**15
#: Predictions (draws × rows) per block of a many-draw computation (WAIC,
#: predictive check, predictive bands): 8 MB per float64 array.
BLOCK_ELEMENTS = 2**20
#: A posterior predictive p-value below this flags the model as unable to
#: explain the data (:class:`MisspecificationWarning`).
MISFIT_P = 0.01
# Walkers start this fraction of the prior width (in x) around the optimum.
_BALL = 1e-4
# A walker accepting fewer proposals than this is stuck.
_STUCK_ACCEPTANCE = 0.05
_LEVELS = {0.68: ("p16", "p84"), 0.95: ("p2.5", "p97.5")}
_PERCENTILES = {"p2.5": 2.5, "p16": 16.0, "median": 50.0, "p84": 84.0, "p97.5": 97.5}


class ConvergenceWarning(UserWarning):
    """The chain is too short for its autocorrelation time, or walkers are stuck."""


class MisspecificationWarning(UserWarning):
    """The posterior predictive check rejects the model: it cannot explain the data."""


_NOISE_MODELS = {
    "gaussian": "Gaussian, sd sigma_j from the table's sigma column",
    "gaussian-relative": "Gaussian, sd sigma_rel * m_j with sigma_rel = exp(log_sigma) fitted",
    "poisson": "Poisson, variance m_j (Pearson chi-square)",
}


@dataclass(frozen=True)
class Prior:
    """A uniform or log-uniform prior on [low, high].

    Parameters
    ----------
    kind : {"uniform", "log-uniform"}
    low, high : float
        Finite bounds, low < high; low > 0 for log-uniform.
    """

    kind: str
    low: float
    high: float

    def __post_init__(self):
        if self.kind not in PRIOR_KINDS:
            raise ValueError(f"prior kind must be one of {', '.join(PRIOR_KINDS)}, got {self.kind!r}")
        lo, hi = float(self.low), float(self.high)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"prior bounds must be finite with low < high, got [{self.low!r}, {self.high!r}]")
        if self.kind == "log-uniform" and lo <= 0:
            raise ValueError(f"a log-uniform prior needs low > 0, got {self.low!r}")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    @property
    def log(self) -> bool:
        return self.kind == "log-uniform"

    def bounds_x(self) -> tuple[float, float]:
        """The box in sampling coordinates (ln for log-uniform)."""
        return (math.log(self.low), math.log(self.high)) if self.log else (self.low, self.high)

    def to_tuple(self) -> tuple[str, float, float]:
        return (self.kind, self.low, self.high)


def _as_prior(name, value) -> Prior:
    if isinstance(value, Prior):
        return value
    try:
        kind, low, high = value
    except (TypeError, ValueError):
        raise ValueError(f"prior for {name} must be (kind, low, high), got {value!r}") from None
    try:
        return Prior(kind, low, high)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"prior for {name}: {exc}") from None


class FitModel:
    """Which model, which of its parameters to infer, and their priors.

    Parameters
    ----------
    model_name : str
        A key of :data:`radiometry.brdfs.MODELS`.
    fit : list of str, optional
        Parameters to infer; default every numeric parameter not in
        ``fixed``. RGB-capable parameters are inferred as grey scalars.
    fixed : dict, optional
        Values of the other parameters (numeric or choice). A parameter
        neither fitted nor fixed is held at the model's default and listed
        in :attr:`held`.
    priors : dict, optional
        ``name -> ("uniform", lo, hi) | ("log-uniform", lo, hi)`` for fitted
        parameters and ``log_sigma`` (sampled only for a table without
        sigma; building the posterior of any other table with it given is
        an error, :attr:`log_sigma_prior_given`). Default: the parameter's
        range, log-uniform where its spec says ``log``; bounds a prior
        cannot take (0 for log-uniform, infinite) are replaced and the
        replacement is recorded in :attr:`notes`.

    Attributes
    ----------
    names : list of str
        The fitted BRDF parameters, in order.
    fixed : dict
        The validated fixed values.
    held : dict
        ``name -> default`` of every parameter neither fitted nor fixed
        (choice parameters included): the values the fit holds them at
        without being told to.
    priors : dict of str to Prior
        Including ``log_sigma``.
    notes : list of str
        Prior bounds that differ from the parameter ranges, and why.

    Raises
    ------
    ValueError
        For an unknown model or parameter, a parameter both fitted and
        fixed, a choice parameter to fit, a bad prior or fixed value.
    """

    def __init__(self, model_name: str, fit=None, fixed=None, priors=None):
        if model_name not in MODELS:
            raise ValueError(f"unknown BRDF {model_name!r}; allowed: {', '.join(MODELS)}")
        self.model_name = model_name
        self.cls = MODELS[model_name]
        specs = self.cls.param_specs()
        fixed = dict(fixed or {})
        for name, value in fixed.items():
            if name not in specs:
                raise ValueError(f"{model_name}: unknown parameter {name!r} in fixed; allowed: {', '.join(specs)}")
            value = _validate_param(model_name, specs[name], value)
            if isinstance(value, np.ndarray):
                raise ValueError(f"{model_name}: fixed {name} must be grey (one number): tables are grey")
            fixed[name] = value
        numeric = [n for n, s in specs.items() if s.choices is None]
        if isinstance(fit, str):
            fit = [fit]
        names = list(fit) if fit is not None else [n for n in numeric if n not in fixed]
        if not names:
            raise ValueError(f"{model_name}: nothing to fit (every numeric parameter is fixed)")
        for name in names:
            if name not in specs:
                raise ValueError(f"{model_name}: unknown parameter {name!r} to fit; allowed: {', '.join(numeric)}")
            if specs[name].choices is not None:
                raise ValueError(f"{model_name}: {name} is a choice ({specs[name].interval()}); fix it, do not fit it")
            if name in fixed:
                raise ValueError(f"{model_name}: {name} is both fitted and fixed")
        if len(set(names)) != len(names):
            raise ValueError(f"{model_name}: a parameter is listed twice in fit: {names}")
        self.names = names
        self.fixed = fixed
        self.held = {n: s.default for n, s in specs.items() if n not in names and n not in fixed}
        self.notes: list[str] = []
        priors = dict(priors or {})
        extra = set(priors) - set(names) - {"log_sigma"}
        if extra:
            raise ValueError(f"{model_name}: prior for {sorted(extra)[0]!r}, which is not fitted")
        self.priors = {}
        for name in names:
            spec = specs[name]
            if name in priors:
                prior = _as_prior(name, priors[name])
                if prior.low < spec.low or prior.high > spec.high:
                    raise ValueError(f"{model_name}: prior for {name} [{prior.low:g}, {prior.high:g}] "
                                     f"leaves the parameter's range {spec.interval()}")
            else:
                prior = self._default_prior(spec)
            self.priors[name] = prior
        self.priors["log_sigma"] = _as_prior("log_sigma", priors.get("log_sigma", LOG_SIGMA_PRIOR))
        self.log_sigma_prior_given = "log_sigma" in priors

    def _default_prior(self, spec) -> Prior:
        kind = "log-uniform" if spec.log else "uniform"
        low, high = spec.low, spec.high
        if not np.isfinite(high):
            self.notes.append(f"{spec.name}: upper bound inf clipped to {INFINITE_CLIP:g}")
            high = INFINITE_CLIP
        if spec.log and low <= 0:
            self.notes.append(f"{spec.name}: log-uniform prior starts at {LOG_FLOOR:g}, not {low:g} "
                              "(a log-uniform prior cannot reach 0)")
            low = LOG_FLOOR
        elif not np.isfinite(low):
            self.notes.append(f"{spec.name}: lower bound -inf clipped to {-INFINITE_CLIP:g}")
            low = -INFINITE_CLIP
        return Prior(kind, low, high)

    def posterior(self, table: MeasurementTable) -> "Posterior":
        """The log-posterior of this model for ``table``."""
        return Posterior(self, table)

    def held_notes(self) -> list[str]:
        """One line per held parameter, naming its value and how to choose another."""
        specs = self.cls.param_specs()
        how = {n: f"fix it to {specs[n].interval()}" if specs[n].choices else "fix it or fit it" for n in self.held}
        return [f"{self.model_name}: {n} is neither fitted nor fixed: held at its default {v!r} ({how[n]})"
                for n, v in self.held.items()]

    def to_dict(self) -> dict:
        return {
            "model": self.model_name,
            "fit": list(self.names),
            "fixed": dict(self.fixed),
            "held": dict(self.held),
            "priors": {k: list(p.to_tuple()) for k, p in self.priors.items()},
            "notes": list(self.notes),
        }


class Posterior:
    """Vectorized log-posterior of a :class:`FitModel` for one table.

    Callable on ``X (W, K)`` in sampling coordinates (emcee's
    ``vectorize=True``), returning ``(W,)``. Each walker builds its model
    (a validated frozen dataclass, so one construction per walker) and
    evaluates it on blocks of rows (:meth:`blocks`).

    Attributes
    ----------
    names : list of str
        Sampled parameters: the fitted ones, then ``log_sigma`` for the
        relative-noise likelihood.
    likelihood : {"gaussian", "gaussian-relative", "poisson"}
    lower, upper : (K,) float
        The prior box in sampling coordinates.
    log_scale : (K,) bool
        Which coordinates are logarithms of the parameter.
    evaluations : int
        Walker evaluations so far; ``seconds`` their total time and
        ``construct_seconds`` the part spent building models.
    """

    def __init__(self, fit_model: FitModel, table: MeasurementTable):
        if not isinstance(table, MeasurementTable):
            raise ValueError(f"table must be a MeasurementTable, got {type(table).__name__}")
        self.fit_model = fit_model
        if table.kind == "counts":
            self.likelihood = "poisson"
        elif table.sigma is not None:
            self.likelihood = "gaussian"
        else:
            self.likelihood = "gaussian-relative"
        if fit_model.log_sigma_prior_given and self.likelihood != "gaussian-relative":
            raise ValueError(f"{fit_model.model_name}: a prior for log_sigma was given, but the table's noise is "
                             f"known ({'Poisson counts' if self.likelihood == 'poisson' else 'its sigma column'}): "
                             "log_sigma is sampled only for tables without sigma; drop that prior")
        self.names = list(fit_model.names) + (["log_sigma"] if self.likelihood == "gaussian-relative" else [])
        priors = [fit_model.priors[n] for n in self.names]
        self.priors = dict(zip(self.names, priors))
        self.log_scale = np.array([p.log for p in priors])
        box = np.array([p.bounds_x() for p in priors])
        self.lower, self.upper = box[:, 0], box[:, 1]
        self._nb = len(fit_model.names)
        self._wo, self._wi = table.wo, table.wi
        self._y = table.value
        self._s = table.scale()
        if self.likelihood == "gaussian":
            self._sigma = table.sigma
            self._const = -np.log(table.sigma) - 0.5 * math.log(2.0 * math.pi)
        elif self.likelihood == "poisson":
            self._const = -gammaln(self._y + 1.0)
        else:
            self._const = np.full(len(table), -0.5 * math.log(2.0 * math.pi))
        self.evaluations = 0
        self.seconds = 0.0
        self.construct_seconds = 0.0

    @property
    def ndim(self) -> int:
        return len(self.names)

    def to_natural(self, X) -> np.ndarray:
        """Sampling coordinates ``(..., K)`` -> parameter values ``(..., K)``."""
        X = np.asarray(X, dtype=np.float64)
        return np.where(self.log_scale, np.exp(np.where(self.log_scale, X, 0.0)), X)

    def to_x(self, V) -> np.ndarray:
        """Parameter values ``(..., K)`` -> sampling coordinates."""
        V = np.asarray(V, dtype=np.float64)
        with np.errstate(divide="ignore"):
            return np.where(self.log_scale, np.log(np.where(self.log_scale, V, 1.0)), V)

    def inside(self, X) -> np.ndarray:
        """``(W,) bool``: inside the prior box."""
        X = np.atleast_2d(X)
        return np.all((X >= self.lower) & (X <= self.upper), axis=1)

    def models(self, X) -> list:
        """One BRDF per walker of ``X (W, K)``; None outside the box or where the model refuses.

        Each is a validated frozen dataclass, built once and evaluated on
        every block of rows.
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        V = self.to_natural(X)
        out = [None] * len(X)
        fixed, names, cls = self.fit_model.fixed, self.fit_model.names, self.fit_model.cls
        for w in np.flatnonzero(self.inside(X)):
            t0 = time.perf_counter()
            try:
                out[w] = cls(**fixed, **{n: float(v) for n, v in zip(names, V[w, : self._nb])})
            except ValueError:  # a cross-parameter constraint (kd + ks <= 1)
                continue
            self.construct_seconds += time.perf_counter() - t0
        return out

    def blocks(self, models):
        """Predicted readings m = s f_r of ``models``, one block of rows at a time.

        A block holds at most :data:`BLOCK_ELEMENTS` predictions and
        :data:`EVAL_ROWS` rows, so the working memory does not grow with
        the table; its size depends only on ``len(models)``, so equal
        inputs give equal bits.

        Yields
        ------
        rows : slice
            The block's rows of the table.
        m : (S, n) float
            Predictions of each model; NaN for a model that is None.
        """
        n = len(self._y)
        step = max(1, min(EVAL_ROWS, BLOCK_ELEMENTS // max(len(models), 1)))
        for start in range(0, n, step):
            rows = slice(start, min(start + step, n))
            m = np.full((len(models), rows.stop - start), np.nan)
            for w, model in enumerate(models):
                if model is not None:
                    m[w] = self._s[rows] * model.eval(self._wo[rows], self._wi[rows])
            yield rows, m

    def block_log_likelihood(self, m, X, rows) -> np.ndarray:
        """Pointwise log-likelihood ``(S, n)`` of predictions ``m (S, n)`` for ``rows``.

        ``X (S, K)`` supplies ``log_sigma`` for the relative-noise
        likelihood. NaN predictions (no model) and every non-finite value
        become -inf.
        """
        y, const = self._y[rows], self._const[rows]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            if self.likelihood == "gaussian":
                ll = -0.5 * ((y - m) / self._sigma[rows]) ** 2 + const
            elif self.likelihood == "poisson":
                good = m >= 0
                mm = np.where(good, m, 0.0)
                ll = np.where(good, xlogy(y, mm) - mm + const, -np.inf)
            else:
                sigma = np.exp(X[:, -1:]) * m
                good = sigma > 0
                safe = np.where(good, sigma, 1.0)
                ll = np.where(good, -0.5 * ((y - m) / safe) ** 2 - np.log(safe) + const, -np.inf)
        return np.where(np.isfinite(ll) | (ll == -np.inf), ll, -np.inf)

    def log_likelihood_rows(self, X) -> np.ndarray:
        """Pointwise log-likelihood ``(W, N)``; rows of -inf for invalid walkers.

        The result itself is W × N floats: for large tables use
        :meth:`blocks` and :meth:`block_log_likelihood`.
        """
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        parts = [self.block_log_likelihood(m, X, rows) for rows, m in self.blocks(self.models(X))]
        return np.concatenate(parts, axis=1)

    def __call__(self, X) -> np.ndarray:
        """Log-posterior ``(W,)`` of walkers ``X (W, K)`` (unnormalized: 0 + log L in the box).

        Each walker is summed on its own over blocks of :data:`EVAL_ROWS`
        rows, in row order: its value does not depend on the other walkers
        of the call, and memory does not grow with the table.
        """
        t0 = time.perf_counter()
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        out = np.full(len(X), -np.inf)
        for w, model in enumerate(self.models(X)):
            if model is None:
                continue
            total = 0.0
            for rows, m in self.blocks([model]):
                total += np.sum(self.block_log_likelihood(m, X[w : w + 1], rows))
                if total == -np.inf:
                    break
            out[w] = total
        self.evaluations += len(X)
        self.seconds += time.perf_counter() - t0
        return out

    def noise_sd(self, m, X, rows) -> np.ndarray:
        """Standard deviation ``(S, n)`` of a reading with mean ``m (S, n)``: the noise model.

        σ_j (gaussian), σ_rel m_j with σ_rel = exp(log_sigma) of ``X (S, K)``
        (gaussian-relative) or sqrt(m_j) (poisson).
        """
        if self.likelihood == "gaussian":
            return np.broadcast_to(self._sigma[rows], m.shape)
        if self.likelihood == "poisson":
            return np.sqrt(m)
        return np.exp(np.asarray(X)[:, -1:]) * m

    def replicate(self, m, X, rows, rng) -> np.ndarray:
        """Replicated readings ``(S, n)`` drawn from the likelihood at predictions ``m (S, n)``.

        Gaussian with σ_j or σ_rel m_j, or Poisson (posterior predictive
        when ``m`` comes from posterior draws ``X (S, K)``).
        """
        if self.likelihood == "poisson":
            return rng.poisson(m).astype(np.float64)
        return m + self.noise_sd(m, X, rows) * rng.standard_normal(m.shape)

    def chi_square(self, y, m, X, rows) -> np.ndarray:
        """Σ_j ((y_j − m_j) / sd_j)² over the block, per draw: ``(S,)``.

        The discrepancy of Gelman, Meng & Stern (1996), with sd from
        :meth:`noise_sd`; a row with sd = 0 (a Poisson mean of 0) adds 0
        when it reads exactly its mean and inf otherwise.
        """
        sd = self.noise_sd(m, X, rows)
        with np.errstate(invalid="ignore", divide="ignore"):
            z2 = np.where(sd > 0, ((y - m) / np.where(sd > 0, sd, 1.0)) ** 2, np.where(y == m, 0.0, np.inf))
        return np.sum(z2, axis=1)


@dataclass(eq=False)
class FitResult:
    """Posterior summaries, diagnostics and samples of one :func:`fit`.

    Attributes
    ----------
    fit_model : FitModel
    names : list of str
        Sampled parameters (with ``log_sigma`` for the relative-noise
        likelihood).
    likelihood : str
    samples : (S, K) float
        Flat chain after burn-in and thinning, parameter units.
    log_prob : (S,) float
        Log-posterior of each sample.
    summary : dict of str to dict
        Per parameter: ``mean``, ``sd``, ``median``, ``p2.5``, ``p16``,
        ``p84``, ``p97.5`` (the 68 % and 95 % equal-tailed credible
        intervals), parameter units.
    map : dict of str to float
        The maximum a posteriori (= maximum-likelihood in the box) point.
    max_log_likelihood : float
    corr : (K, K) float
        Posterior correlation in sampling coordinates (ln for log-uniform
        parameters), where the posterior is closest to Gaussian.
    criteria : dict
        ``waic``, ``waic_se``, ``lppd``, ``p_waic``, ``bic``, ``aic``,
        ``n_data``, ``n_params``.
    diagnostics : dict
        Acceptance fractions, τ per parameter, burn-in, thinning, chain
        length / τ_max, ``converged``, ``stuck_walkers``.
    timing : dict
        Seconds for the optimum, the sampler and the whole fit, seconds per
        1000 log-probability evaluations and the fraction of it spent
        building models.
    pointwise_waic : (N,) float
        Each row's WAIC contribution (for :func:`compare`).
    data_id : str
        Fingerprint of the fitted table (``compare`` requires equal ones).
    seed : int or None
    chain_settings : dict
    goodness_of_fit : dict
        ``chi2`` Σ ((y − m) / sd)² at the maximum a posteriori point under
        ``noise_model``, ``dof`` = N − K, ``chi2_per_dof``; the posterior
        predictive p-value ``ppc_p_value`` of that discrepancy over
        ``ppc_draws`` draws (Gelman, Meng & Stern 1996), ``threshold``,
        ``misspecified`` (p below it), ``warning`` (its text or None) and
        ``note`` (what the check cannot see, or None).
    """

    fit_model: FitModel
    names: list
    likelihood: str
    samples: np.ndarray
    log_prob: np.ndarray
    summary: dict
    map: dict
    max_log_likelihood: float
    corr: np.ndarray
    criteria: dict
    diagnostics: dict
    timing: dict
    pointwise_waic: np.ndarray
    data_id: str
    seed: int | None = None
    chain_settings: dict = field(default_factory=dict)
    goodness_of_fit: dict = field(default_factory=dict)

    @property
    def model_name(self) -> str:
        return self.fit_model.model_name

    def interval(self, name: str, level: float = 0.95) -> tuple[float, float]:
        """Equal-tailed credible interval of ``name`` at ``level`` 0.68 or 0.95."""
        if level not in _LEVELS:
            raise ValueError(f"level must be one of {', '.join(map(str, _LEVELS))}, got {level!r}")
        lo, hi = _LEVELS[level]
        return self.summary[name][lo], self.summary[name][hi]

    def to_dict(self, include_chain: bool = False) -> dict:
        """JSON-ready summary (non-finite numbers as None); the chain on request."""
        out = {
            **self.fit_model.to_dict(),
            "sampled": list(self.names),
            "likelihood": self.likelihood,
            "seed": self.seed,
            **self.chain_settings,
            "map": self.map,
            "max_log_likelihood": self.max_log_likelihood,
            "summary": self.summary,
            "corr": self.corr.tolist(),
            "criteria": self.criteria,
            "diagnostics": self.diagnostics,
            "timing": self.timing,
            "goodness_of_fit": self.goodness_of_fit,
            "data_id": self.data_id,
        }
        if include_chain:
            out["samples"] = self.samples.tolist()
            out["log_prob"] = self.log_prob.tolist()
        return _finite_or_none(out)

    # -- figures ----------------------------------------------------------------
    def _display(self):
        """Samples and labels for plots: log10 of log-uniform parameters."""
        post_log = np.array([self.fit_model.priors[n].log for n in self.names])
        shown = np.where(post_log, np.log10(np.where(post_log, self.samples, 1.0)), self.samples)
        labels = [f"log10 {n}" if lg else n for n, lg in zip(self.names, post_log)]
        return shown, labels, post_log

    def corner_figure(self, truths: dict | None = None):
        """A corner plot (``corner`` if importable, else a pair plot) as a Figure.

        Parameters
        ----------
        truths : dict, optional
            True parameter values (parameter units) to mark.
        """
        from matplotlib.figure import Figure

        shown, labels, post_log = self._display()
        marks = None
        if truths:
            marks = [
                (math.log10(truths[n]) if lg else truths[n]) if n in truths else None
                for n, lg in zip(self.names, post_log)
            ]
        k = len(self.names)
        fig = Figure(figsize=(2.2 * k + 1.0, 2.2 * k + 1.0))
        try:
            import corner
        except ImportError:
            _pair_plot(fig, shown, labels, marks)
        else:
            # Contours at 1 and 2 sigma of a 2-D Gaussian, 1 - exp(-k²/2).
            corner.corner(shown, fig=fig, labels=labels, truths=marks, quantiles=[0.16, 0.5, 0.84],
                          show_titles=True, title_fmt=".3g", levels=(0.393, 0.865))
        return fig

    def corner_plot(self, path, truths: dict | None = None) -> None:
        """Write :meth:`corner_figure` to ``path`` (PNG) atomically."""
        _save(self.corner_figure(truths), path)

    def predict(self, table: MeasurementTable, *, draws: int = 200, seed=0) -> dict:
        """Posterior-predictive summaries of ``table``'s rows, in f_r units (1/sr).

        Parameters
        ----------
        table : MeasurementTable
            The fitted table, or one with the same likelihood structure.
        draws : int
            Posterior samples used (evenly spaced through the chain).
        seed : int or Generator
            For the replicated noise.

        Returns
        -------
        dict of (N,) arrays
            ``data`` (the readings as f_r), ``median``, ``lo68``, ``hi68``
            (of the noise-free model), ``pred_lo95``, ``pred_lo68``,
            ``pred_hi68``, ``pred_hi95`` (of replicated readings) and
            ``residual``, the standardized residual (y − mean y_rep) / sd y_rep.
        """
        post = self.fit_model.posterior(table)
        if post.names != self.names:
            raise ValueError(f"table needs the parameters {post.names}, the fit sampled {self.names}")
        idx = _spread(len(self.samples), draws)
        # Clipped: exp then log may round a draw an ulp past a bound of the box.
        x = np.clip(post.to_x(self.samples[idx]), post.lower, post.upper)
        models = post.models(x)
        if any(model is None for model in models):
            raise ValueError("posterior draws must lie inside the prior and satisfy the model's constraints")
        rng = np.random.default_rng(seed)
        scale = table.scale()
        out = {"data": table.f_r()}
        q = np.percentile
        for rows, m in post.blocks(models):
            rep = post.replicate(m, x, rows, rng)
            f, frep = m / scale[rows], rep / scale[rows]
            sd = np.std(rep, axis=0, ddof=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                residual = np.where(sd > 0, (table.value[rows] - rep.mean(axis=0)) / np.where(sd > 0, sd, 1.0), 0.0)
            block = {
                "median": np.median(f, axis=0),
                "lo68": q(f, 16, axis=0), "hi68": q(f, 84, axis=0),
                "pred_lo95": q(frep, 2.5, axis=0), "pred_lo68": q(frep, 16, axis=0),
                "pred_hi68": q(frep, 84, axis=0), "pred_hi95": q(frep, 97.5, axis=0),
                "residual": residual,
            }
            for k, v in block.items():
                out.setdefault(k, np.empty(len(table)))[rows] = v
        return out

    def predictive_figure(self, table: MeasurementTable, *, draws: int = 200, seed=0):
        """Fitted lobes against the data in the plane of incidence, and residuals.

        Top: for each incident azimuth, the readings (as f_r) of rows in the
        plane of incidence against the signed exitant angle (positive on the
        specular side, φo = φi + 180°), with the posterior median of the
        model and 68 % / 95 % posterior-predictive bands, one colour per θi.
        Bottom: standardized residuals of every row against θo and θi, with
        their binned RMS, so misfit at grazing angles stands out.
        """
        from matplotlib.figure import Figure

        pred = self.predict(table, draws=draws, seed=seed)
        ang = table.angles_deg()
        theta_o, phi_o, theta_i, phi_i = ang.T
        dphi = np.mod(phi_o - phi_i, 360.0)
        tol = 1e-6
        forward = np.abs(dphi - 180.0) < tol
        backward = (dphi < tol) | (dphi > 360.0 - tol)
        normal = theta_o < tol  # φo is meaningless at the pole
        in_plane = forward | backward | normal
        signed = np.where(backward & ~normal, -theta_o, theta_o)
        phis = sorted(set(np.round(phi_i[in_plane], 6)))[:3]
        fig = Figure(figsize=(5.2 * max(len(phis), 2), 8.0), layout="constrained")
        top, bottom = fig.subfigures(2, 1, height_ratios=[1.3, 1.0])
        axes = np.atleast_1d(top.subplots(1, max(len(phis), 1), squeeze=False)[0])
        cmap = _colormap()
        thetas_i = sorted(set(np.round(theta_i, 6)))
        colour = {t: cmap(k / max(len(thetas_i) - 1, 1)) for k, t in enumerate(thetas_i)}
        if not phis:
            axes[0].text(0.5, 0.5, "no rows in the plane of incidence", ha="center", transform=axes[0].transAxes)
        for ax, phi in zip(axes, phis):
            plane = in_plane & (np.round(phi_i, 6) == phi)
            # Only the θi of this plane's rows: a table of scattered directions
            # has as many distinct θi as rows.
            for t in sorted(set(np.round(theta_i[plane], 6))):
                rows = np.flatnonzero(plane & (np.round(theta_i, 6) == t))
                rows = rows[np.argsort(signed[rows], kind="stable")]
                x, c = signed[rows], colour[t]
                ax.fill_between(x, pred["pred_lo95"][rows], pred["pred_hi95"][rows], color=c, alpha=0.15, lw=0)
                ax.fill_between(x, pred["pred_lo68"][rows], pred["pred_hi68"][rows], color=c, alpha=0.3, lw=0)
                ax.plot(x, pred["median"][rows], color=c, lw=1.2)
                ax.plot(x, pred["data"][rows], "o", color=c, ms=3, label=f"θi = {t:g}°")
            ax.set_yscale("log")
            ax.set_xlabel("signed θo (deg; + on the specular side)")
            ax.set_ylabel("f_r (1/sr)")
            ax.set_title(f"{self.model_name}, plane of incidence φi = {phi:g}°")
            ax.legend(fontsize=7)
        res_axes = bottom.subplots(1, 2, sharey=True)
        for ax, theta, label in ((res_axes[0], theta_o, "θo"), (res_axes[1], theta_i, "θi")):
            ax.scatter(theta, pred["residual"], s=6, c=[colour[t] for t in np.round(theta_i, 6)], alpha=0.6)
            # One pass over the rows, grouped by angle in their table order: a
            # mask per distinct angle would cost rows × angles.
            bins, which = np.unique(np.round(theta, 6), return_inverse=True)
            order = np.argsort(which, kind="stable")
            groups = np.split(pred["residual"][order], np.flatnonzero(np.diff(which[order])) + 1)
            rms = [np.sqrt(np.mean(g**2)) for g in groups]
            ax.plot(bins, rms, "k-", lw=1.5, label="binned RMS")
            for level in (-2.0, 2.0):
                ax.axhline(level, color="grey", ls="--", lw=0.8)
            ax.set_xlabel(f"{label} (deg)")
            ax.legend(fontsize=7)
        res_axes[0].set_ylabel("standardized residual")
        bottom.suptitle("residuals (y − E[y_rep]) / sd(y_rep) of every row", fontsize=10)
        return fig

    def predictive_plot(self, table: MeasurementTable, path, *, draws: int = 200, seed=0) -> None:
        """Write :meth:`predictive_figure` to ``path`` (PNG) atomically."""
        _save(self.predictive_figure(table, draws=draws, seed=seed), path)


def fit(
    table: MeasurementTable,
    fit_model: FitModel,
    *,
    walkers: int = 32,
    steps: int = 2000,
    seed=None,
    backend: str | None = None,
    progress: bool = False,
    map_starts: int = 6,
    waic_draws: int = 1000,
    ppc_draws: int = 1000,
) -> FitResult:
    """Infer the parameters of ``fit_model`` from ``table`` with emcee.

    Parameters
    ----------
    table : MeasurementTable
    fit_model : FitModel
    walkers : int
        Ensemble size, >= 2 K (K sampled parameters).
    steps : int
        Steps per walker; >= 50 τ for a trustworthy chain.
    seed : int or numpy.random.Generator, optional
        Drives the optimizer starts, the initial ball and emcee (through a
        ``RandomState`` handed to emcee as its initial ``State``); the same
        seed gives bit-identical chains.
    backend : str, optional
        Path of an HDF5 file for :class:`emcee.backends.HDFBackend` (needs
        h5py); the file is reset.
    progress : bool
        emcee's progress bar.
    map_starts : int
        Nelder-Mead starts (the best of 32 K prior draws).
    waic_draws : int
        Posterior samples for WAIC.
    ppc_draws : int
        Posterior samples for the posterior predictive check (>= 100, so
        that a p-value below :data:`MISFIT_P` can be resolved).

    Returns
    -------
    FitResult

    Warns
    -----
    ConvergenceWarning
        When the chain is shorter than 50 τ_max or a walker is stuck.
    MisspecificationWarning
        When the posterior predictive p-value is below :data:`MISFIT_P`:
        the intervals are then conditional on a model the data reject.

    Raises
    ------
    ValueError
        For bad settings, an h5py-less HDF5 backend, or a posterior that is
        -inf everywhere the optimizer looked.
    """
    import emcee

    for name, value, least in (("walkers", walkers, 2), ("steps", steps, 10), ("map_starts", map_starts, 1),
                               ("waic_draws", waic_draws, 10), ("ppc_draws", ppc_draws, 100)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    post = fit_model.posterior(table)
    k = post.ndim
    if walkers < 2 * k:
        raise ValueError(f"walkers must be >= 2 × {k} parameters = {2 * k}, got {walkers}")
    hdf = _hdf_backend(backend, walkers, k)
    rng = np.random.default_rng(seed)
    # A third child leaves the first two, and so the chain, as they were.
    map_rng, ball_rng, ppc_rng = rng.spawn(3)
    emcee_state = np.random.RandomState(np.random.MT19937(int(rng.integers(2**63))))
    t_start = time.perf_counter()

    x_map, lp_map = _optimum(post, map_rng, map_starts)
    t_map = time.perf_counter()
    p0 = _ball(post, x_map, walkers, ball_rng)

    evals0, secs0, build0 = post.evaluations, post.seconds, post.construct_seconds
    # emcee 3.1 copies numpy's global RandomState when it is constructed; the
    # random_state of the initial State replaces that copy when run_mcmc
    # starts, so the chain depends on ``seed`` alone and the global
    # generator is neither used nor changed.
    sampler = emcee.EnsembleSampler(walkers, k, post, vectorize=True, backend=hdf)
    sampler.run_mcmc(emcee.State(p0, random_state=emcee_state.get_state()), steps, progress=progress)
    t_mcmc = time.perf_counter()
    n_evals = post.evaluations - evals0

    chain = sampler.get_chain()
    tau = _autocorr_time(chain)
    tau_max = float(np.max(tau))
    burn = int(min(math.ceil(2.0 * tau_max), steps // 2)) if np.isfinite(tau_max) else steps // 2
    thin = max(1, int(0.5 * np.min(tau))) if np.all(np.isfinite(tau)) else 1
    x_flat = sampler.get_chain(discard=burn, thin=thin, flat=True)
    lp_flat = sampler.get_log_prob(discard=burn, thin=thin, flat=True)
    acceptance = sampler.acceptance_fraction
    stuck = int(np.sum(acceptance < _STUCK_ACCEPTANCE))
    multiple = steps / tau_max if tau_max > 0 else float("inf")
    converged = bool(multiple >= MIN_TAU_MULTIPLE and stuck == 0)
    if not converged:
        why = []
        if multiple < MIN_TAU_MULTIPLE:
            need = math.ceil(MIN_TAU_MULTIPLE * tau_max) if np.isfinite(tau_max) else "many more"
            why.append(f"the chain is {multiple:.1f} τ long (< {MIN_TAU_MULTIPLE:g} τ; "
                       f"τ = {', '.join(f'{n} {t:.3g}' for n, t in zip(post.names, tau))}); "
                       f"run steps >= {need}")
        if stuck:
            why.append(f"{stuck} of {walkers} walkers accept < {_STUCK_ACCEPTANCE:g} of their proposals")
        warnings.warn(ConvergenceWarning(f"{fit_model.model_name}: " + "; ".join(why)), stacklevel=2)

    # The best point seen, optimizer or chain, is the maximum likelihood.
    all_lp = sampler.get_log_prob()
    if np.max(all_lp) > lp_map:
        w = np.unravel_index(np.argmax(all_lp), all_lp.shape)
        x_map, lp_map = chain[w], float(all_lp[w])
    samples = post.to_natural(x_flat)
    criteria, pointwise = _criteria(post, x_flat, lp_map, waic_draws)
    gof = _goodness_of_fit(post, x_map, x_flat, ppc_draws, ppc_rng)
    if gof["misspecified"]:
        warnings.warn(MisspecificationWarning(gof["warning"]), stacklevel=2)
    t_end = time.perf_counter()

    return FitResult(
        fit_model=fit_model,
        names=list(post.names),
        likelihood=post.likelihood,
        samples=samples,
        log_prob=lp_flat,
        summary=_summaries(post.names, samples),
        map=dict(zip(post.names, post.to_natural(x_map).tolist())),
        max_log_likelihood=float(lp_map),
        corr=np.atleast_2d(np.corrcoef(x_flat, rowvar=False)) if k > 1 else np.ones((1, 1)),
        criteria=criteria,
        diagnostics={
            "acceptance_mean": float(np.mean(acceptance)),
            "acceptance_min": float(np.min(acceptance)),
            "acceptance_max": float(np.max(acceptance)),
            "tau": dict(zip(post.names, tau.tolist())),
            "burn": burn,
            "thin": thin,
            "chain_over_tau": float(multiple),
            "min_chain_over_tau": MIN_TAU_MULTIPLE,
            "converged": converged,
            "stuck_walkers": stuck,
            "flat_samples": int(len(samples)),
        },
        timing={
            "map_seconds": t_map - t_start,
            "mcmc_seconds": t_mcmc - t_map,
            "total_seconds": t_end - t_start,
            "seconds_per_1000_evals": 1000.0 * (post.seconds - secs0) / max(n_evals, 1),
            "construct_fraction": (post.construct_seconds - build0) / max(post.seconds - secs0, 1e-300),
            "evaluations": int(post.evaluations),
        },
        pointwise_waic=pointwise,
        data_id=_fingerprint(table),
        seed=seed if isinstance(seed, (int, np.integer)) else None,
        chain_settings={"walkers": walkers, "steps": steps, "backend": None if backend is None else str(backend)},
        goodness_of_fit=gof,
    )


@dataclass(frozen=True)
class Comparison:
    """Models ranked by an information criterion (lower is better).

    Attributes
    ----------
    criterion : {"waic", "bic", "aic"}
    rows : list of dict
        Best first: ``model``, ``fit`` (names), the three criteria,
        ``delta`` (criterion − best), ``delta_se`` (standard error of the
        WAIC difference from the pointwise contributions; None for BIC/AIC
        and the best row), ``n_params``, ``max_log_likelihood``.
    """

    criterion: str
    rows: list

    def to_dict(self) -> dict:
        return _finite_or_none({"criterion": self.criterion, "rows": self.rows})

    def __str__(self) -> str:
        head = f"{'model':24s} {'k':>3s} {self.criterion.upper():>12s} {'Δ':>10s} {'se(Δ)':>8s}"
        lines = [head]
        for r in self.rows:
            se = "" if r["delta_se"] is None else f"{r['delta_se']:8.2f}"
            lines.append(f"{r['model']:24s} {r['n_params']:3d} {r[self.criterion]:12.2f} {r['delta']:10.2f} {se:>8s}")
        return "\n".join(lines)


def compare(*results: FitResult, criterion: str = "waic") -> Comparison:
    """Rank fits of the same table by ``criterion`` (WAIC by default).

    Raises
    ------
    ValueError
        For an unknown criterion, fewer than one result, or fits of
        different tables.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    if not results:
        raise ValueError("compare needs at least one FitResult")
    if len({r.data_id for r in results}) > 1:
        raise ValueError("compare fits of the same measurement table (their data fingerprints differ)")
    ranked = sorted(results, key=lambda r: r.criteria[criterion])
    best = ranked[0]
    rows = []
    for r in ranked:
        se = None
        if criterion == "waic" and r is not best:
            d = r.pointwise_waic - best.pointwise_waic
            se = float(math.sqrt(len(d) * np.var(d, ddof=1)))
        rows.append({
            "model": r.model_name,
            "fit": list(r.names),
            "waic": r.criteria["waic"], "bic": r.criteria["bic"], "aic": r.criteria["aic"],
            "delta": r.criteria[criterion] - best.criteria[criterion],
            "delta_se": se,
            "n_params": r.criteria["n_params"],
            "max_log_likelihood": r.max_log_likelihood,
        })
    return Comparison(criterion, rows)


# -- internals --------------------------------------------------------------------

def _hdf_backend(path, walkers, k):
    if path is None:
        return None
    if importlib.util.find_spec("h5py") is None:
        raise ValueError("the HDF5 backend needs h5py (pip install h5py); leave backend=None to keep the chain in memory")
    import emcee

    hdf = emcee.backends.HDFBackend(str(path))
    hdf.reset(walkers, k)
    return hdf


def _optimum(post: Posterior, rng, starts: int) -> tuple[np.ndarray, float]:
    """Best Nelder-Mead optimum from the best ``starts`` of 32 K prior draws."""
    k = post.ndim
    width = post.upper - post.lower
    candidates = post.lower + width * rng.random((32 * k, k))
    lp = post(candidates)
    if not np.any(np.isfinite(lp)):
        raise ValueError(f"{post.fit_model.model_name}: the log-posterior is -inf at all {len(lp)} prior draws; "
                         "check the priors and the fixed parameters against the data")
    order = np.argsort(-lp, kind="stable")[:starts]
    bounds = list(zip(post.lower, post.upper))

    def objective(x):
        v = post(x[None, :])[0]
        return -v if np.isfinite(v) else np.inf

    best_x, best_lp = candidates[order[0]], float(lp[order[0]])
    for i in order:
        if not np.isfinite(lp[i]):
            continue
        x0 = candidates[i]
        # The initial simplex spans 5 % of the prior in each direction,
        # stepping inward from a bound.
        step = 0.05 * width
        toward = np.where(x0 + step <= post.upper, step, -step)
        simplex = np.vstack([x0, x0 + np.diag(toward)])
        res = minimize(objective, x0, method="Nelder-Mead", bounds=bounds,
                       options={"initial_simplex": simplex, "xatol": 1e-7, "fatol": 1e-7,
                                "maxfev": 400 * (k + 1)})
        if np.isfinite(res.fun) and -res.fun > best_lp:
            best_x, best_lp = np.clip(res.x, post.lower, post.upper), float(-res.fun)
    return best_x, best_lp


def _ball(post: Posterior, x0, walkers, rng) -> np.ndarray:
    """Walkers in a small Gaussian ball around ``x0``, reflected into the prior, all finite."""
    outside = np.flatnonzero((x0 < post.lower) | (x0 > post.upper))
    if len(outside):
        j = outside[0]
        raise ValueError(f"{post.fit_model.model_name}: the walkers' start {post.names[j]} = "
                         f"{post.to_natural(x0)[j]:g} lies outside its prior {post.priors[post.names[j]].to_tuple()}")
    width = post.upper - post.lower
    p = np.empty((walkers, post.ndim))
    todo = np.arange(walkers)
    for _ in range(100):
        trial = x0 + _BALL * width * rng.standard_normal((len(todo), post.ndim))
        trial = np.where(trial < post.lower, 2 * post.lower - trial, trial)
        trial = np.where(trial > post.upper, 2 * post.upper - trial, trial)
        good = np.isfinite(post(trial))
        p[todo[good]] = trial[good]
        todo = todo[~good]
        if not len(todo):
            return p
    raise ValueError(f"{post.fit_model.model_name}: cannot place {walkers} walkers with finite posterior "
                     "around the optimum (it sits on a constraint); loosen the priors")


def _autocorr_time(chain) -> np.ndarray:
    """τ per parameter (Sokal's window, emcee's estimator); inf for a constant parameter."""
    from emcee.autocorr import integrated_time

    spread = np.ptp(chain, axis=(0, 1))
    tau = np.full(chain.shape[2], np.inf)
    live = spread > 0
    if live.any():
        # tol=0: estimate whatever the length; the 50 τ check is ours, with a warning.
        tau[live] = integrated_time(chain[:, :, live], c=5, tol=0, quiet=True)
    return tau


def _criteria(post: Posterior, x_flat, max_ll, draws) -> tuple[dict, np.ndarray]:
    """WAIC (with its pointwise terms) from posterior draws; BIC and AIC from ``max_ll``.

    lppd_j = log mean_s p(y_j | θ_s), p_WAIC,j = var_s log p(y_j | θ_s) and
    WAIC = −2 Σ_j (lppd_j − p_WAIC,j), on the deviance scale of BIC and AIC
    (Gelman, Hwang & Vehtari 2014, eqs. 5, 11, 13).
    """
    X = x_flat[_spread(len(x_flat), draws)]
    s, n = len(X), len(post._y)
    lppd, p_waic = np.empty(n), np.empty(n)
    for rows, m in post.blocks(post.models(X)):
        ll = post.block_log_likelihood(m, X, rows)  # (S, rows)
        lppd[rows] = logsumexp(ll, axis=0) - math.log(s)
        p_waic[rows] = np.var(ll, axis=0, ddof=1)
    pointwise = -2.0 * (lppd - p_waic)
    k = post.ndim
    criteria = {
        "waic": float(np.sum(pointwise)),
        "waic_se": float(math.sqrt(n * np.var(pointwise, ddof=1))) if n > 1 else float("nan"),
        "lppd": float(np.sum(lppd)),
        "p_waic": float(np.sum(p_waic)),
        "bic": float(k * math.log(n) - 2.0 * max_ll),
        "aic": float(2.0 * k - 2.0 * max_ll),
        "n_data": int(n),
        "n_params": int(k),
        "waic_draws": int(s),
    }
    return criteria, pointwise


def _goodness_of_fit(post: Posterior, x_map, x_flat, draws, rng) -> dict:
    """Chi-square at the optimum and its posterior predictive p-value.

    For each of ``draws`` posterior draws θ_s, a replicated table y_rep is
    drawn from the noise model and p = Pr(T(y_rep, θ) >= T(y, θ) | y) is
    estimated with the discrepancy T = Σ_j ((y_j − m_j(θ)) / sd_j(θ))²
    (Gelman, Meng & Stern 1996, the realized-discrepancy p-value). Under
    the true model p is not small (the check is conservative); a model
    that cannot follow the data gives p near 0.
    """
    n, k = len(post._y), post.ndim
    X_map = np.atleast_2d(x_map)
    chi2 = 0.0
    for rows, m in post.blocks(post.models(X_map)):
        chi2 += float(post.chi_square(post._y[rows], m, X_map, rows)[0])
    X = x_flat[_spread(len(x_flat), draws)]
    t_obs, t_rep = np.zeros(len(X)), np.zeros(len(X))
    for rows, m in post.blocks(post.models(X)):
        t_obs += post.chi_square(post._y[rows], m, X, rows)
        t_rep += post.chi_square(post.replicate(m, X, rows, rng), m, X, rows)
    p = float(np.mean(t_rep >= t_obs))
    dof = n - k
    per_dof = chi2 / dof if dof > 0 else float("nan")
    misspecified = p < MISFIT_P
    warning = None
    if misspecified:
        warning = (f"{post.fit_model.model_name}: the model does not explain the data: posterior predictive "
                   f"p = {p:.3g} < {MISFIT_P:g} (chi-square discrepancy, {len(X)} draws; chi2/dof = {per_dof:.3g} "
                   f"at the optimum over {dof} dof, noise model: {_NOISE_MODELS[post.likelihood]}); "
                   "its intervals hold only if the model were right")
    notes = []
    if dof <= 0:
        notes.append(f"{n} rows for {k} sampled parameters: no degrees of freedom are left, chi2/dof is undefined")
    if post.likelihood == "gaussian-relative":
        notes.append("the noise level sigma_rel is fitted, so a misfit of the same relative size on every row is "
                     "absorbed into it and not detected; compare the fitted sigma_rel with the instrument's, or "
                     "give the table a sigma column")
    note = "; ".join(notes) or None
    return {
        "statistic": "chi-square", "at": "map", "noise_model": _NOISE_MODELS[post.likelihood],
        "chi2": chi2, "dof": dof, "chi2_per_dof": per_dof,
        "ppc_p_value": p, "ppc_draws": len(X), "threshold": MISFIT_P,
        "misspecified": bool(misspecified), "warning": warning, "note": note,
    }


def _summaries(names, samples) -> dict:
    out = {}
    for j, name in enumerate(names):
        col = samples[:, j]
        qs = np.percentile(col, list(_PERCENTILES.values()))
        entry = {"mean": float(np.mean(col)), "sd": float(np.std(col, ddof=1))}
        entry.update({key: float(v) for key, v in zip(_PERCENTILES, qs)})
        out[name] = entry
    return out


def _spread(n, count) -> np.ndarray:
    """``min(n, count)`` indices evenly spread over ``range(n)``."""
    return np.unique(np.linspace(0, n - 1, min(n, count)).round().astype(int))


def _fingerprint(table: MeasurementTable) -> str:
    h = hashlib.sha256()
    for arr in (table.wo, table.wi, table.value, table.scale()):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(table.kind.encode())
    if table.sigma is not None:
        h.update(table.sigma.tobytes())
    return h.hexdigest()[:16]


def _finite_or_none(obj):
    """Replace non-finite floats by None and numpy scalars by Python ones (JSON)."""
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _colormap():
    from matplotlib import colormaps

    return colormaps["viridis"]


def _pair_plot(fig, samples, labels, truths):
    """A corner-style pair plot without the ``corner`` package.

    Diagonal: marginal histograms with the 16/50/84 % quantiles; below it:
    2-D histograms of each pair; above: empty.
    """
    k = samples.shape[1]
    axes = np.atleast_2d(fig.subplots(k, k, squeeze=False))
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                ax.hist(samples[:, i], bins=40, histtype="step", color="k")
                for q in np.percentile(samples[:, i], [16, 50, 84]):
                    ax.axvline(q, color="k", ls="--", lw=0.8)
                ax.set_yticks([])
            else:
                ax.hist2d(samples[:, j], samples[:, i], bins=40, cmap="Greys")
                if truths and truths[i] is not None:
                    ax.axhline(truths[i], color="tab:blue")
            if truths and truths[j] is not None:
                ax.axvline(truths[j], color="tab:blue")
            if i == k - 1:
                ax.set_xlabel(labels[j])
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(labels[i])
    return fig


def _save(fig, path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
