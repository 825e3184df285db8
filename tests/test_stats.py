"""The BEST comparison (vfi_jax.stats) against analytic facts: the HDI of a normal
sample, the posterior of a mean under (nearly) normal data, robustness to an outlier,
known differences recovered from synthetic t-distributed data, right-censoring against
excluding, the convergence diagnostics, and the JSONL loader."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats as sps

from vfi_jax.stats import PARAMETERS, ConvergenceError, best, hdi, load_runs, student_t_logsf

FAST = {"num_warmup": 500, "num_samples": 1500, "num_chains": 1}
CHAINS = {"num_warmup": 500, "num_samples": 1000, "num_chains": 2}  # enough for R̂ and ESS ≥ 400


def test_hdi_of_a_normal_sample_is_the_central_interval(rng):
    x = rng.normal(3.0, 2.0, 200_000)
    lo, hi = hdi(x, 0.95)
    z = sps.norm.ppf(0.975)
    # the width is what the HDI minimises (its location is flat to first order: abs 0.06)
    assert hi - lo == pytest.approx(2 * 2.0 * z, abs=0.02) and (lo + hi) / 2 == pytest.approx(3.0, abs=0.06)
    # a skewed sample: the HDI is narrower than the central interval
    e = rng.exponential(1.0, 200_000)
    lo, hi = hdi(e, 0.9)
    assert lo == pytest.approx(0.0, abs=0.01) and hi - lo < np.quantile(e, 0.95) - np.quantile(e, 0.05)


def test_best_recovers_the_mean_and_its_uncertainty_on_normal_data(rng):
    y1, y2 = rng.normal(10.0, 2.0, 80), rng.normal(12.0, 2.0, 80)
    b = best(y1, y2, **FAST)
    # nearly normal data and vague priors: μ₁'s posterior is the t posterior of the mean,
    # centred on the sample mean with scale s / √n
    se = np.std(y1, ddof=1) / np.sqrt(len(y1))
    assert np.mean(b.mu1) == pytest.approx(np.mean(y1), abs=0.25 * se)
    assert np.std(b.mu1) == pytest.approx(se, rel=0.2)
    s = b.summary()
    lo, hi = s["difference_hdi"]
    assert lo < -2.0 < hi and s["decision"] == "different" and s["p_below_rope"] > 0.99
    es_lo, es_hi = s["effect_size_hdi"]
    assert es_lo < -1.0 < es_hi


def test_best_is_robust_to_an_outlier_and_equivalent_groups_are_not_called_different(rng):
    y1 = np.r_[rng.normal(0.0, 1.0, 60), 60.0]
    y2 = rng.normal(0.0, 1.0, 60)
    b = best(y1, y2, **FAST)
    assert abs(np.mean(y1)) > 0.8  # the sample mean is dragged by the outlier
    assert abs(np.mean(b.mu1)) < 0.4  # the t likelihood is not
    assert np.mean(b.nu) < 10  # and it sees heavy tails
    assert b.summary()["decision"] != "different"


def test_best_is_reproducible_and_rejects_bad_input():
    a, c = [1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 4.0, 5.5]
    b1 = best(a, c, num_warmup=100, num_samples=200, num_chains=1)
    b2 = best(a, c, num_warmup=100, num_samples=200, num_chains=1)
    np.testing.assert_array_equal(b1.mu1, b2.mu1)
    with pytest.raises(ValueError, match="y1"):
        best([1.0], c)
    with pytest.raises(ValueError, match="y2"):
        best(a, [1.0, np.nan])


def test_student_t_logsf_is_scipys_and_so_is_its_gradient():
    """The censored likelihood's log(1 − F): values against scipy.stats.t.logsf from deep in
    the left tail to far in the right one, and the gradient (d/d df by our finite difference,
    d/d loc and d/d scale through −pdf) against central differences of scipy's."""
    x = np.linspace(-40.0, 80.0, 241)
    for df in (1.0, 2.5, 10.0, 100.0):
        ours = np.asarray(student_t_logsf(jnp.asarray(x), df, 3.0, 2.0))
        np.testing.assert_allclose(ours, sps.t.logsf(x, df, 3.0, 2.0), rtol=1e-11, atol=1e-13)
    grad = jax.grad(lambda d, loc, s: student_t_logsf(7.0, d, loc, s), argnums=(0, 1, 2))
    for point in ((4.0, 3.0, 2.0), (1.5, 9.0, 0.5), (40.0, -2.0, 3.0)):
        h = 1e-5
        fd = [(sps.t.logsf(7.0, *np.add(point, e)) - sps.t.logsf(7.0, *np.subtract(point, e))) / (2 * h)
              for e in h * np.eye(3)]
        np.testing.assert_allclose(np.asarray(grad(*point)), fd, rtol=1e-6)


@pytest.fixture(scope="module")
def known_difference():
    """Two groups of 100 t-distributed values (ν = 5), μ₁ − μ₂ = 3, σ = 2 and 3, and their fit."""
    rng = np.random.default_rng(36)
    y1, y2 = 10.0 + 2.0 * rng.standard_t(5, 100), 7.0 + 3.0 * rng.standard_t(5, 100)
    return y1, y2, best(y1, y2, **CHAINS, seed=1)


def test_best_recovers_a_known_difference(known_difference):
    *_, b = known_difference
    s = b.summary()
    lo, hi = s["difference_hdi"]
    assert lo < 3.0 < hi
    es_lo, es_hi = s["effect_size_hdi"]
    assert es_lo < 3.0 / np.sqrt((2.0**2 + 3.0**2) / 2) < es_hi  # the true effect size
    assert s["decision"] == "different" and (s["n1"], s["n2"]) == (100, 100)


def test_best_calls_a_zero_difference_equivalent():
    """Equal groups: the effect size's HDI inside the ROPE ±0.1. Its half-width is about
    1.96·√(2/n), 0.044 at n = 4000 per group, so the decision is not left to chance
    (at n = 400 it would be 0.14, wider than the ROPE)."""
    rng = np.random.default_rng(37)
    y1, y2 = 5.0 + rng.standard_t(8, 4000), 5.0 + rng.standard_t(8, 4000)
    s = best(y1, y2, **CHAINS, seed=2).summary()
    lo, hi = s["effect_size_hdi"]
    assert -0.1 <= lo < 0.0 < hi <= 0.1 and s["decision"] == "equivalent"
    assert s["difference_hdi"][0] < 0.0 < s["difference_hdi"][1]


def test_censoring_recovers_the_mean_that_excluding_underestimates():
    """Values above 11 are censored (a timeout at 11 s): ~30 % of N(10, 2²)-like data.
    Leaving them out biases μ down by about 1 (the mean of the rest); counting them as
    'more than 11' does not."""
    rng = np.random.default_rng(38)
    y = 10.0 + 2.0 * rng.standard_t(30, 180)
    observed, censored = y[y <= 11.0], np.full(int(np.sum(y > 11.0)), 11.0)
    other = 7.0 + 2.0 * rng.standard_t(30, 100)
    assert 40 < len(censored) < 70
    excluded = best(observed, other, **CHAINS, seed=3)
    with_censored = best(observed, other, censored1=censored, **CHAINS, seed=3)
    assert with_censored.n_censored1 == len(censored) and excluded.n_censored1 == 0
    assert abs(np.mean(with_censored.mu1) - 10.0) < abs(np.mean(excluded.mu1) - 10.0)
    lo, hi = hdi(with_censored.mu1)
    assert lo < 10.0 < hi
    assert hdi(excluded.mu1)[1] < 10.0
    assert with_censored.convergence_problems() == []


def test_diagnostics_pass_a_converged_fit_and_fail_a_short_one(known_difference):
    y1, y2, b = known_difference
    assert set(b.r_hat) == set(b.ess) == set(PARAMETERS)
    assert b.convergence_problems() == [] and b.check("known difference") is b
    short = best(y1, y2, num_warmup=5, num_samples=20, num_chains=2, seed=1)  # no warm-up to speak of
    problems = short.convergence_problems()
    assert any("ESS" in p for p in problems) and any("R-hat" in p for p in problems)
    failing = r"^wall_walking / stance changes: the sampler did not converge \(.*ESS \d+ < 400"
    with pytest.raises(ConvergenceError, match=failing):
        short.check("wall_walking / stance changes")


def test_load_runs_reads_jsonl_and_plan_all_json(tmp_path):
    rows = [{"scenario": "flat_ground", "seed": s, "n_stance_changes": 10 + s} for s in range(3)]
    p = tmp_path / "e.jsonl"
    p.write_text("\n".join(json.dumps(r) for r in rows) + "\n\n")
    assert load_runs(p) == rows
    q = tmp_path / "e.json"
    q.write_text(json.dumps({"rows": rows}))
    assert load_runs(q) == rows
    p.write_text(json.dumps(rows[0]) + "\n{oops\n")
    with pytest.raises(ValueError, match="line 2"):
        load_runs(p)
