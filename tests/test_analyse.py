"""``vfi-jax analyse`` (vfi_jax.analysis) end to end on a small synthetic experiment: two
scenarios, two planners, a few timeouts and a second horizon; bad input exits 2 naming what is
missing and writes nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vfi_jax.analysis import censoring_point, planner_of, planning_time
from vfi_jax.cli import main

SMALL = ["--samples", "1000", "--warmup", "500", "--chains", "2", "--seed", "0", "-q"]


def _rows(rng, scenario: str, planner: str, horizon, n: int, changes: float, seconds: float, timeouts: int = 0,
          failures: int = 0) -> list[dict]:
    """``n`` synthetic records: the first ``timeouts`` timed out at 600 s, the next ``failures``
    ended NO_PROGRESS, the rest reached the goal with t-distributed stance changes and times."""
    rows = []
    for i in range(n):
        status = "TIMEOUT" if i < timeouts else "NO_PROGRESS" if i < timeouts + failures else "REACHED_GOAL"
        rows.append({"scenario": scenario, "planner": planner, "horizon": horizon, "draw": i, "status": status,
                     "reached_goal": status == "REACHED_GOAL",
                     "n_stance_changes": int(max(2, round(changes + 0.15 * changes * rng.standard_t(6)))),
                     "planning_time_s": 600.0 if status == "TIMEOUT" else float(seconds * np.exp(0.2 * rng.normal())),
                     "timeout_s": 600.0, "n_posture_calls": 100, "n_qp_solves": 1000,
                     "machine": {"processor": "test"}, "versions": {}, "commit": "0"})
    return rows


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    rng = np.random.default_rng(360)
    rows = (_rows(rng, "chimney_walking", "rhcp-paper", 2, 40, 60, 20, failures=2)
            + _rows(rng, "chimney_walking", "cvbfp", None, 40, 90, 300)
            + _rows(rng, "wall_walking", "rhcp-paper", 2, 40, 80, 30)
            + _rows(rng, "wall_walking", "cvbfp", None, 40, 130, 400, timeouts=6)
            + _rows(rng, "chimney_walking", "rhcp-paper", 1, 12, 70, 8)
            + _rows(rng, "wall_walking", "rhcp-paper", 1, 12, 95, 12))
    rows[0]["pool_share_s"] = 3.0  # a pooled plan: its share is its planning time
    for r in rows[-5:]:
        del r["planner"]  # a record without a planner is "rhcp": not in this comparison
    path = tmp_path_factory.mktemp("exp") / "results.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path, rows


def test_the_planning_time_rule_and_the_censoring_point():
    assert planning_time({"planning_time_s": 9.0, "pool_share_s": 2.0}) == 2.0
    assert planning_time({"planning_time_s": 9.0, "pool_share_s": None}) == 9.0
    assert planning_time({"planning_time_s": 9.0}) == 9.0
    assert censoring_point({"planning_time_s": 601.0, "timeout_s": 600.0}) == 600.0
    assert censoring_point({"planning_time_s": 650.0, "pool_share_s": 80.0, "timeout_s": 600.0}) == 80.0
    assert planner_of({}) == "rhcp" and planner_of({"planner": "cvbfp"}) == "cvbfp"


def test_analyse_end_to_end(experiment, tmp_path, capsys):
    path, rows = experiment
    out = tmp_path / "report"
    assert main(["analyse", str(path), "--out", str(out), *SMALL]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json", "analysis.md", "best.png", "horizons.png"]
    md = (out / "analysis.md").read_text()
    table = [line for line in md.splitlines() if line.startswith("| chimney_walking |") or
             line.startswith("| wall_walking |")]
    assert any("planning time (s), timeouts censored" in line and "0 / 6 censored" in line for line in table)
    assert any("| wall_walking | stance changes |" in line and "| -53.9 |" in line for line in table)  # the paper's
    report = json.loads((out / "analysis.json").read_text())
    by = {(c["scenario"], c["metric"], c["treatment"]): c for c in report["comparisons"]}
    assert len(by) == 6
    # the groups: stance changes over the plans that reached the goal, timeouts excluded or censored
    wall = by[("wall_walking", "planning_time_s", "censored")]
    assert (wall["n_a"], wall["n_b"], wall["censored_b"]) == (40, 34, 6)
    assert by[("wall_walking", "planning_time_s", "excluded")]["censored_b"] == 0
    assert by[("chimney_walking", "stance_changes", "reached")]["n_a"] == 38  # two NO_PROGRESS left out
    # the synthetic RHCP makes fewer stance changes and is faster; censoring the slowest CVBFP
    # plans at their budget can only move CVBFP's mean up, so the difference grows
    for c in report["comparisons"]:
        assert c["decision"] == "different" and c["difference_mean"] < 0
        assert c["r_hat_max"] <= 1.01 and c["ess_min"] >= 400
    assert wall["difference_mean"] < by[("wall_walking", "planning_time_s", "excluded")]["difference_mean"]
    study = {(h["scenario"], h["horizon"]): h for h in report["horizon_study"]}
    assert set(study) == {(s, k) for s in ("chimney_walking", "wall_walking") for k in (1, 2)}
    assert study[("chimney_walking", 2)]["success_rate"] == pytest.approx(38 / 40)
    assert "## Horizon study" in md


def test_analyse_names_a_missing_planner_group_and_writes_nothing(experiment, tmp_path, capsys):
    path, rows = experiment
    bad = tmp_path / "bad.jsonl"
    bad.write_text("".join(json.dumps(r) + "\n" for r in rows
                           if not (r["scenario"] == "wall_walking" and r.get("planner") == "cvbfp")))
    assert main(["analyse", str(bad), *SMALL]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: scenario wall_walking has no records of cvbfp" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.jsonl"]


def test_analyse_bad_input_exits_2(experiment, tmp_path, capsys):
    path, rows = experiment
    assert main(["analyse", str(tmp_path / "nope.jsonl")]) == 2
    assert "nope.jsonl: no such experiment file" in capsys.readouterr().err
    # a group with fewer than two plans that reached the goal
    few = tmp_path / "few.jsonl"
    keep = [r for r in rows if not (r["scenario"] == "chimney_walking" and r.get("planner") == "cvbfp")]
    keep += [dict(r, reached_goal=False, status="DEAD_END") for r in rows[40:79]] + [rows[79]]
    few.write_text("".join(json.dumps(r) + "\n" for r in keep))
    assert main(["analyse", str(few), *SMALL]) == 2
    assert f"{few}: chimney_walking, cvbfp: 1 plans reached the goal of 40" in capsys.readouterr().err
    # no RHCP at the horizon asked for
    assert main(["analyse", str(path), "--horizon", "3", *SMALL]) == 2
    assert "has no records of rhcp-paper at horizon 3" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["analyse", str(path), "--compare", "rhcp-paper:astar"])
    assert exit_.value.code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["few.jsonl"]


def test_analyse_exits_1_naming_a_fit_that_did_not_converge(experiment, tmp_path, capsys):
    path, _ = experiment
    out = tmp_path / "report"
    assert main(["analyse", str(path), "--out", str(out), "--samples", "20", "--warmup", "5", "-q"]) == 1
    err = capsys.readouterr().err
    assert "chimney_walking / stance changes, plans that reached the goal: the sampler did not converge" in err
    assert "ESS" in err and not out.exists()
