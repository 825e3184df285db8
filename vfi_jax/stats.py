"""Bayesian comparison of two groups of plans, as in the paper's §6 (Kruschke's BEST).

The paper compares RHCP with CVBFP on stance changes and planning time "assuming that
both metrics can be modelled by t-distributions [9]", and reports the posterior of the
difference of means and of the effect size, with a region of practical equivalence
(ROPE) of ±0.1 on the effect size. :func:`best` is that model (Kruschke 2013,
"Bayesian estimation supersedes the t test"), sampled with NumPyro's NUTS:

    y₁ ~ StudentT(ν, μ₁, σ₁),   y₂ ~ StudentT(ν, μ₂, σ₂)
    μⱼ ~ Normal(ȳ, 1000 s),     σⱼ ~ Uniform(s / 1000, 1000 s),   ν − 1 ~ Exponential(1/29)

with ȳ and s the mean and standard deviation of the pooled data. Derived: the difference
of means μ₁ − μ₂ and the effect size (μ₁ − μ₂) / √((σ₁² + σ₂²) / 2). The decision rule
on the effect size's 95 % HDI: "different" if it lies outside the ROPE, "equivalent" if
inside, else "undecided".

Censored observations (a plan that timed out: its time is known only to exceed its budget)
enter as right-censored values cⱼ: each adds log P(y > c) = log(1 − F(c)) of its group's
t-distribution (:func:`student_t_logsf`). The priors' ȳ and s then pool the censoring points
with the observed values.

Every fit carries its convergence diagnostics (split R̂ and the effective sample size of
μ₁, μ₂, σ₁, σ₂ and ν, from ``numpyro.diagnostics``); :meth:`Best.check` raises
:class:`ConvergenceError` when R̂ > 1.01 or ESS < 400 for any of them.

Experiments are JSONL files, one plan per line, as ``scripts/plan_all.py --jsonl``
writes them (:func:`load_runs`).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def load_runs(path) -> list[dict]:
    """The records of an experiment: a JSONL file (one JSON object per line; blank lines
    skipped) or a ``plan_all`` JSON (its ``rows``). A malformed line raises ValueError
    naming the file and line."""
    p = Path(path)
    text = p.read_text()
    if p.suffix == ".json":
        return list(json.loads(text)["rows"])
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise ValueError(f"{p}: line {i}: not JSON ({err.msg})") from None
    return out


def hdi(samples, prob: float = 0.95) -> tuple[float, float]:
    """The narrowest interval (lo, hi) holding ``prob`` of the samples (S,) (any shape is
    flattened): the highest density interval of a unimodal posterior."""
    x = np.sort(np.asarray(samples, float).ravel())
    n = len(x)
    k = max(1, int(np.floor(prob * n)))
    widths = x[k:] - x[:n - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


R_HAT_MAX = 1.01  # split R̂ above this: the chains disagree
ESS_MIN = 400.0  # effective sample size below this: too few independent draws for a 95 % HDI
PARAMETERS = ("mu1", "mu2", "sigma1", "sigma2", "nu")


class ConvergenceError(RuntimeError):
    """The sampler of a BEST fit did not converge (:meth:`Best.check`)."""


@jax.custom_jvp
def _t_sf(t, df):
    """The survival function P(T > t) of the standard Student t with ``df`` degrees of
    freedom: ½ I_{df/(df+t²)}(df/2, ½) for t > 0, 1 − that for t ≤ 0 (I: the regularised
    incomplete beta function)."""
    half = 0.5 * jax.scipy.special.betainc(0.5 * df, 0.5, df / (df + t * t))
    return jnp.where(t > 0, half, 1.0 - half)


@_t_sf.defjvp
def _t_sf_jvp(primals, tangents):
    # JAX differentiates betainc in x only, and NUTS needs d/d(df): the t-derivative is
    # −pdf(t) exactly, the df-derivative a central difference (step 1e-6·max(df, 1): error
    # O(h²) plus rounding O(ε/h), about 1e-10 of the value in float64). An inexact gradient
    # costs NUTS acceptance only, not correctness: its accept step uses the exact density.
    t, df = primals
    dt, ddf = tangents
    h = 1e-6 * jnp.maximum(df, 1.0)
    d_df = (_t_sf(t, df + h) - _t_sf(t, df - h)) / (2.0 * h)
    log_pdf = (jax.scipy.special.gammaln(0.5 * (df + 1.0)) - jax.scipy.special.gammaln(0.5 * df)
               - 0.5 * jnp.log(df * jnp.pi) - 0.5 * (df + 1.0) * jnp.log1p(t * t / df))
    return _t_sf(t, df), -jnp.exp(log_pdf) * dt + d_df * ddf


def student_t_logsf(x, df, loc, scale):
    """log P(X > x) for X ~ StudentT(df, loc, scale) (broadcasting; differentiable in all
    arguments): the log-likelihood of a value right-censored at x."""
    return jnp.log(_t_sf((x - loc) / scale, df))


@dataclass(frozen=True)
class Best:
    """Posterior samples of the BEST model (each (S,), all chains one after the other),
    the ROPE used, the number of observed and censored values of each group, and the
    convergence diagnostics: split R̂ and effective sample size of each of
    :data:`PARAMETERS`."""

    mu1: np.ndarray
    mu2: np.ndarray
    sigma1: np.ndarray
    sigma2: np.ndarray
    nu: np.ndarray
    rope: float
    n1: int = 0
    n2: int = 0
    n_censored1: int = 0
    n_censored2: int = 0
    r_hat: dict[str, float] = field(default_factory=dict)
    ess: dict[str, float] = field(default_factory=dict)

    @property
    def difference(self) -> np.ndarray:
        return self.mu1 - self.mu2

    @property
    def effect_size(self) -> np.ndarray:
        return self.difference / np.sqrt((self.sigma1**2 + self.sigma2**2) / 2)

    def summary(self, prob: float = 0.95) -> dict:
        """Posterior means and HDIs of the difference and effect size, the probability
        mass below / inside / above the ROPE, and the decision."""
        es = self.effect_size
        lo, hi = hdi(es, prob)
        decision = "different" if (lo > self.rope or hi < -self.rope) else (
            "equivalent" if (lo >= -self.rope and hi <= self.rope) else "undecided")
        return {
            "difference_mean": float(np.mean(self.difference)), "difference_hdi": hdi(self.difference, prob),
            "effect_size_mean": float(np.mean(es)), "effect_size_hdi": (lo, hi),
            "p_below_rope": float(np.mean(es < -self.rope)), "p_in_rope": float(np.mean(np.abs(es) <= self.rope)),
            "p_above_rope": float(np.mean(es > self.rope)), "decision": decision, "rope": self.rope,
            "mu1_mean": float(np.mean(self.mu1)), "mu2_mean": float(np.mean(self.mu2)),
            "nu_mean": float(np.mean(self.nu)),
            "n1": self.n1, "n2": self.n2, "n_censored1": self.n_censored1, "n_censored2": self.n_censored2,
            "r_hat": dict(self.r_hat), "ess": dict(self.ess),
            "r_hat_max": max(self.r_hat.values(), default=float("nan")),
            "ess_min": min(self.ess.values(), default=float("nan")),
        }

    def convergence_problems(self, r_hat_max: float = R_HAT_MAX, ess_min: float = ESS_MIN) -> list[str]:
        """Each parameter whose split R̂ exceeds ``r_hat_max`` or whose effective sample
        size is below ``ess_min``, as ``"nu: R-hat 1.034 > 1.01"`` (none: converged)."""
        out = [f"{k}: R-hat {v:.3f} > {r_hat_max:g}" for k, v in self.r_hat.items() if not v <= r_hat_max]
        out += [f"{k}: ESS {v:.0f} < {ess_min:g}" for k, v in self.ess.items() if not v >= ess_min]
        return out

    def check(self, what: str = "BEST", r_hat_max: float = R_HAT_MAX, ess_min: float = ESS_MIN) -> Best:
        """This fit, if it converged; else raise :class:`ConvergenceError` naming ``what``
        (e.g. the scenario and metric) and the failing values."""
        problems = self.convergence_problems(r_hat_max, ess_min)
        if problems:
            raise ConvergenceError(f"{what}: the sampler did not converge ({'; '.join(problems)}); "
                                   "draw more samples or warm-up")
        return self


def _model(y1, y2, c1, c2, masks, mean, sd):
    """BEST with right-censored values c1, c2; ``masks`` (four boolean arrays like y1, y2,
    c1, c2) leave out the padding (:func:`_padded`)."""
    import numpyro
    import numpyro.distributions as dist

    mu = numpyro.sample("mu", dist.Normal(mean, 1000.0 * sd).expand([2]))
    sigma = numpyro.sample("sigma", dist.Uniform(sd / 1000.0, 1000.0 * sd).expand([2]))
    nu = numpyro.sample("nu_minus_one", dist.Exponential(1.0 / 29.0)) + 1.0
    numpyro.deterministic("nu", nu)
    numpyro.sample("y1", dist.StudentT(nu, mu[0], sigma[0]).mask(masks[0]), obs=y1)
    numpyro.sample("y2", dist.StudentT(nu, mu[1], sigma[1]).mask(masks[1]), obs=y2)
    for j, c in enumerate((c1, c2)):
        if c.shape[0]:  # static: a group without censored values adds no term
            logsf = student_t_logsf(c, nu, mu[j], sigma[j])
            numpyro.factor(f"c{j + 1}", jnp.sum(jnp.where(masks[2 + j], logsf, 0.0)))


def _padded(y: np.ndarray) -> tuple[jax.Array, jax.Array]:
    """``y`` (N,) padded with its first value to 0 or a power of two ≥ 8, and the mask of
    its own values: data sets of similar sizes share one compiled sampler."""
    size = 0 if len(y) == 0 else max(8, 1 << (len(y) - 1).bit_length())
    return jnp.asarray(np.resize(y, size) if len(y) else y), jnp.arange(size) < len(y)


@functools.lru_cache(maxsize=8)
def _sampler(num_warmup: int, num_samples: int, num_chains: int):
    """One NUTS sampler per setting, kept: it compiles once per padded data shape
    (``jit_model_args``), where a new one compiles for every data set (seconds each)."""
    from numpyro.infer import MCMC, NUTS

    return MCMC(NUTS(_model), num_warmup=num_warmup, num_samples=num_samples, num_chains=num_chains,
                chain_method="sequential", progress_bar=False, jit_model_args=True)


def _values(name: str, y, at_least: int) -> np.ndarray:
    y = np.asarray(y, float).ravel()
    if len(y) < at_least or not np.all(np.isfinite(y)):
        raise ValueError(f"{name}: expected at least {at_least} finite values, got {y.tolist()}")
    return y


def best(y1, y2, *, censored1=(), censored2=(), rope: float = 0.1, num_warmup: int = 1000,
         num_samples: int = 2000, num_chains: int = 2, seed: int = 0) -> Best:
    """Sample the BEST posterior of two groups of observations y1 (N1,) and y2 (N2,)
    (≥ 2 finite values each; other shapes are flattened), each with optional values
    right-censored at ``censored1`` (C1,) and ``censored2`` (C2,) (the true value is
    above; finite). Returns ``num_chains · num_samples`` samples of each parameter and
    the diagnostics of the chains (R̂ needs ≥ 2 chains to compare chains; with one, it
    compares its two halves). Raises ValueError on bad input. Same seed, same samples."""
    from numpyro.diagnostics import effective_sample_size, split_gelman_rubin

    y1, y2 = _values("y1", y1, 2), _values("y2", y2, 2)
    c1, c2 = _values("censored1", censored1, 0), _values("censored2", censored2, 0)
    pooled = np.r_[y1, y2, c1, c2]
    sd = float(np.std(pooled, ddof=1)) or 1.0
    (y1p, m1), (y2p, m2), (c1p, mc1), (c2p, mc2) = (_padded(v) for v in (y1, y2, c1, c2))
    mcmc = _sampler(num_warmup, num_samples, num_chains)
    mcmc.run(jax.random.key(seed), y1p, y2p, c1p, c2p, (m1, m2, mc1, mc2), jnp.asarray(np.mean(pooled)),
             jnp.asarray(sd))
    chains = {k: np.asarray(v) for k, v in mcmc.get_samples(group_by_chain=True).items()}  # (C, S, ...)
    by_name = {"mu1": chains["mu"][..., 0], "mu2": chains["mu"][..., 1], "sigma1": chains["sigma"][..., 0],
               "sigma2": chains["sigma"][..., 1], "nu": chains["nu"]}
    flat = {k: v.reshape(-1) for k, v in by_name.items()}
    return Best(**flat, rope=rope, n1=len(y1), n2=len(y2), n_censored1=len(c1), n_censored2=len(c2),
                r_hat={k: float(split_gelman_rubin(v)) for k, v in by_name.items()},
                ess={k: float(effective_sample_size(v)) for k, v in by_name.items()})
