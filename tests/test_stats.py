"""The BEST comparison (vfi_jax.stats) against analytic facts: the HDI of a normal
sample, the posterior of a mean under (nearly) normal data, robustness to an outlier,
and the JSONL loader."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats as sps

from vfi_jax.stats import best, hdi, load_runs

FAST = {"num_warmup": 500, "num_samples": 1500, "num_chains": 1}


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
