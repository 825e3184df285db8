"""An experiment on disk (``vfi_jax.runs``): one whole JSONL line per finished plan, written
after the plan's files; a short write leaves no partial line; records of plans and errors;
the plans a run holds; and a pooled ``vfi-jax plan`` killed mid-run leaves whole lines only,
each with its plan, and resumes where it stopped."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from vfi_jax import runs
from vfi_jax.plan import load_plan
from vfi_jax.pool import PlanError
from vfi_jax.stats import load_runs


def test_append_line_writes_whole_lines_and_takes_back_a_short_write(tmp_path, monkeypatch):
    path = tmp_path / "r.jsonl"
    runs.append_line(path, json.dumps({"a": 1}))
    runs.append_line(path, json.dumps({"a": 2}) + "\n")
    assert path.read_text() == '{"a": 1}\n{"a": 2}\n'
    real_write = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: real_write(fd, data[:5]))  # a full disk
    with pytest.raises(OSError, match="wrote 5 of"):
        runs.append_line(path, json.dumps({"a": 3}))
    monkeypatch.undo()
    assert path.read_text() == '{"a": 1}\n{"a": 2}\n'


def test_records_of_an_error_and_the_plans_a_run_holds(tmp_path):
    err = PlanError("flat_ground", 4, 2, "expand", "FloatingPointError: boom", "Traceback ...")
    w = runs.RunWriter(tmp_path / "sub" / "plans.jsonl", tmp_path / "sub", label="arm")
    row = w.write(err)
    assert row["status"] == "ERROR" and row["error"] == "FloatingPointError: boom" and row["error_stage"] == "expand"
    assert row["label"] == "arm" and row["machine"] and row["versions"]
    assert not (tmp_path / "sub" / "flat_ground-h2-s4").exists()  # an error has no files
    assert load_runs(w.jsonl) == [row]
    assert runs.done(w.jsonl) == {("flat_ground", "default", 2, 4, "arm")}
    assert runs.done(tmp_path / "none.jsonl") == set()
    w.write(PlanError("flat_ground", 4, 2, "expand", "FloatingPointError: boom", preset="paper"))
    assert ("flat_ground", "paper", 2, 4, "arm") in runs.done(w.jsonl)  # another preset is another plan


def test_a_plan_of_another_preset_has_its_own_directory_name():
    meta = {"scenario": "flat_ground", "horizon": 2, "seed": 4}
    assert runs.plan_name(meta) == runs.plan_name({**meta, "preset": "default"}) == "flat_ground-h2-s4"
    assert runs.plan_name({**meta, "preset": "paper"}) == "flat_ground-paper-h2-s4"


@pytest.mark.integration  # a pooled run in a subprocess, killed and resumed: ~1.5 min
def test_a_killed_pooled_run_leaves_whole_lines_and_resumes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "vfi_jax.cli", "plan", "flat_ground", "--seeds", "0-5", "--max-calls", "12",
           "--out", str(out), "-q", "--slots", "2", "--batches", "8,8,2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    jsonl = out / "plans.jsonl"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if jsonl.exists() and jsonl.read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    text = jsonl.read_text()
    assert text.endswith("\n")
    rows = load_runs(jsonl)  # every line is whole JSON
    assert 2 <= len(rows) < 6, (len(rows), proc.stderr.read() if proc.stderr else "")
    for r in rows:  # and each line's plan is on disk, whole
        assert load_plan(out / runs.plan_name(r)).meta["seed"] == r["seed"]
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "--resume" in again.stderr and jsonl.read_text() == text
    resumed = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert sorted(r["seed"] for r in load_runs(jsonl)) == [0, 1, 2, 3, 4, 5]
    assert f"({len(rows)} done before)" in resumed.stdout
