"""The numbered examples run as a user runs them (``python examples/NN_*.py``, a fresh process
each, in an empty working folder) and print what their docstrings promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(name: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name)], cwd=cwd, capture_output=True, text=True,
                          timeout=400)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_the_examples_are_numbered_and_listed_in_the_readme():
    names = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert names and all(n[:2].isdigit() and n[2] == "_" for n in names)
    readme = (EXAMPLES.parent / "README.md").read_text()
    assert [n for n in names if f"examples/{n}" not in readme] == []


@pytest.mark.integration  # a fresh process each, ~3.5 min on 2 cores (most of it compiling)
@pytest.mark.slow  # out of CI for its 20-minute budget (pytest -m slow runs it); each example's pieces are tested
def test_the_examples_run(tmp_path):
    assert "max |J - finite difference|" in _run("01_kinematics.py", tmp_path)
    assert "onto the wall: SUCCESS" in _run("02_posture_call.py", tmp_path)
    assert "REACHED_GOAL" in _run("03_plan.py", tmp_path)
    assert (tmp_path / "out" / "examples" / "flat_ground" / "plan.npz").exists()
    assert "PASS out/examples/flat_ground" in _run("04_validate.py", tmp_path)  # kinematic checks and the replay
    assert "stance changes: A" in _run("05_compare_variants.py", tmp_path)
