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

Experiments are JSONL files, one plan per line, as ``scripts/plan_all.py --jsonl``
writes them (:func:`load_runs`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Best:
    """Posterior samples of the BEST model (each (S,)) and the ROPE used."""

    mu1: np.ndarray
    mu2: np.ndarray
    sigma1: np.ndarray
    sigma2: np.ndarray
    nu: np.ndarray
    rope: float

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
        }


def _model(y1, y2, mean, sd):
    import numpyro
    import numpyro.distributions as dist

    mu = numpyro.sample("mu", dist.Normal(mean, 1000.0 * sd).expand([2]))
    sigma = numpyro.sample("sigma", dist.Uniform(sd / 1000.0, 1000.0 * sd).expand([2]))
    nu = numpyro.sample("nu_minus_one", dist.Exponential(1.0 / 29.0)) + 1.0
    numpyro.deterministic("nu", nu)
    numpyro.sample("y1", dist.StudentT(nu, mu[0], sigma[0]), obs=y1)
    numpyro.sample("y2", dist.StudentT(nu, mu[1], sigma[1]), obs=y2)


def best(y1, y2, *, rope: float = 0.1, num_warmup: int = 1000, num_samples: int = 2000,
         num_chains: int = 2, seed: int = 0) -> Best:
    """Sample the BEST posterior of two groups of observations y1 (N1,) and y2 (N2,)
    (≥ 2 finite values each; other shapes are flattened). Returns ``num_chains ·
    num_samples`` samples of each parameter. Raises ValueError on bad input. Same seed,
    same samples."""
    from numpyro.infer import MCMC, NUTS

    y1, y2 = (np.asarray(y, float).ravel() for y in (y1, y2))
    for name, y in (("y1", y1), ("y2", y2)):
        if len(y) < 2 or not np.all(np.isfinite(y)):
            raise ValueError(f"{name}: expected at least 2 finite values, got {y.tolist()}")
    pooled = np.r_[y1, y2]
    sd = float(np.std(pooled, ddof=1)) or 1.0
    mcmc = MCMC(NUTS(_model), num_warmup=num_warmup, num_samples=num_samples, num_chains=num_chains,
                chain_method="sequential", progress_bar=False)
    mcmc.run(jax.random.key(seed), jnp.asarray(y1), jnp.asarray(y2), float(np.mean(pooled)), sd)
    s = {k: np.asarray(v) for k, v in mcmc.get_samples().items()}
    return Best(mu1=s["mu"][:, 0], mu2=s["mu"][:, 1], sigma1=s["sigma"][:, 0], sigma2=s["sigma"][:, 1],
                nu=s["nu"], rope=rope)
