"""Validation reports (``vfi_jax.sim.report``) tabled by scripts/validate_all.py."""

from __future__ import annotations

import mujoco
import pytest

from sim_helpers import KNOWN_FAILURES, failed
from vfi_jax.plan import save_plan


@pytest.mark.integration  # plans and replays a folder, ~15 s
def test_validate_all_script_tables_every_plan_under_a_folder(short, tmp_path, capsys):
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "validate_all.py"
    spec = importlib.util.spec_from_file_location("validate_all", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main([str(tmp_path / "none"), "--out", str(tmp_path / "x.json")]) == 2
    _, p = short
    for name in ("b-plan", "a-plan"):
        save_plan(p, tmp_path / "plans" / name)
    out = tmp_path / "v.json"
    assert script.main([str(tmp_path / "plans"), "--no-physics", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [Path(r["plan"]).name for r in d["reports"]] == ["a-plan", "b-plan"]
    assert all(failed(r) == KNOWN_FAILURES and not r["physics"] for r in d["reports"])
    assert all(type(c["passed"]) is bool for r in d["reports"] for c in r["checks"])  # JSON booleans, not "True"
    assert d["versions"]["mujoco"] == mujoco.__version__ and d["dtypes"] == [p.meta["dtype"]]
    out_lines = capsys.readouterr().out.splitlines()
    rows = [line for line in out_lines if line.startswith("| a-plan")]
    assert len(rows) == 1 and rows[0].startswith("| a-plan | — | pass |")
    # a broken plan is an ERROR row; the others are still validated
    (tmp_path / "plans" / "b-plan" / "plan.npz").write_bytes(b"not a plan")
    assert script.main([str(tmp_path / "plans"), "--no-physics", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [r["verdict"] for r in d["reports"]] == ["PASS", "ERROR"]
    assert any(line.startswith("| b-plan | — | ERROR |") for line in capsys.readouterr().out.splitlines())
    # both replay controllers, one report each
    assert script.main([str(tmp_path / "plans" / "a-plan"), "--controllers", "force", "servo", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [(r["controller"], r["physics"]) for r in d["reports"]] == [("force", True), ("servo", True)]
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| . |")]
    assert [row[1] for row in rows] == ["force", "servo"]  # the plan folder itself: named "."


def test_a_plan_made_with_a_planner_file_of_ones_own_is_checked_under_that_file(tmp_path):
    """``plan_scenario`` (what ``vfi-jax validate`` checks a plan against) reloads the
    planner file a plan recorded, not only the built-in presets: here one that turns the
    capsule self-collision rows on; the built-in of the recorded name where the file is gone."""
    from types import SimpleNamespace

    from vfi_jax.sim.report import plan_scenario

    path = tmp_path / "capsules.yaml"
    path.write_text("base: default\npreset: true\nposture:\n  self_collision: capsules\n")
    meta = {"scenario": "flat_ground", "preset": "capsules", "preset_source": str(path)}
    sc = plan_scenario(SimpleNamespace(meta=meta))
    assert sc.params.self_collision == "capsules" and sc.preset_source == str(path)
    gone = plan_scenario(SimpleNamespace(meta={**meta, "preset": "paper", "preset_source": str(tmp_path / "x.yaml")}))
    assert gone.preset == "paper" and gone.params.self_collision == "feet"
