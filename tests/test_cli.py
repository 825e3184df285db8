"""The ``vfi-jax`` command line: export-mjcf, good and bad input."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

from vfi_jax.cli import main
from vfi_jax.config.robot import DEFAULT_ROBOT

CORIN = Path(str(DEFAULT_ROBOT))


@pytest.fixture
def bad_yaml(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(CORIN.read_text().replace("a: [0.06, 0.15, 0.134]", "a: [0.06, 0.15]"))
    return f


def test_export_mjcf(tmp_path, capsys):
    out = tmp_path / "corin.xml"
    assert main(["export-mjcf", str(CORIN), "-o", str(out)]) == 0
    assert "corin: 18 hinge joints, 6 feet" in capsys.readouterr().out
    model = mujoco.MjModel.from_xml_path(str(out))
    assert (model.nq, model.njnt) == (25, 19)
    assert [p.name for p in tmp_path.iterdir()] == ["corin.xml"]


def test_export_mjcf_default_robot(tmp_path):
    """Without a path the packaged Corin model is exported."""
    default, explicit = tmp_path / "default.xml", tmp_path / "explicit.xml"
    assert main(["export-mjcf", "-o", str(default)]) == 0
    assert main(["export-mjcf", str(CORIN), "-o", str(explicit)]) == 0
    assert default.read_text() == explicit.read_text()


def test_bad_robot_exits_2_and_writes_nothing(tmp_path, bad_yaml, capsys):
    out = tmp_path / "x.xml"
    assert main(["export-mjcf", str(bad_yaml), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    expected = f"vfi-jax: error: {bad_yaml}: legs.L1.dh.a: expected 3 finite numbers, got 2"
    assert err.strip() == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def test_missing_robot_file_exits_2(tmp_path, capsys):
    assert main(["export-mjcf", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "x.xml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    assert not (tmp_path / "x.xml").exists()


def _console_script() -> str:
    script = Path(sys.executable).with_name("vfi-jax")
    return str(script) if script.exists() else shutil.which("vfi-jax")


def test_console_script(tmp_path, bad_yaml):
    """The installed ``vfi-jax`` entry point, in a fresh process."""
    script = _console_script()
    assert script, "vfi-jax console script not installed"
    good = subprocess.run(
        [script, "export-mjcf", str(CORIN), "-o", "corin.xml"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )
    assert good.returncode == 0, good.stderr
    mujoco.MjModel.from_xml_path(str(tmp_path / "corin.xml"))
    bad = subprocess.run(
        [script, "export-mjcf", str(bad_yaml), "-o", "x.xml"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )
    assert bad.returncode == 2
    assert "legs.L1.dh.a: expected 3 finite numbers, got 2" in bad.stderr
    assert not (tmp_path / "x.xml").exists()


@pytest.mark.parametrize("pooled", [[], ["--seeds", "0-1"]], ids=["one plan", "pooled"])
@pytest.mark.parametrize(
    "argv, words",
    [
        (["plan", "moon_walk"], "unknown scenario 'moon_walk'"),
        (["plan", "missing/scenario.yaml"], "No such file"),
        (["plan", "{bad}"], "planner: expected"),
        (["plan", "{offstart}"], "start: foot L1"),
    ],
)
def test_plan_bad_input(tmp_path, capsys, argv, words, pooled):
    """Bad scenarios exit 2 with the file and key named, and write nothing, planned alone or
    pooled."""
    import yaml

    from vfi_jax.config.scenario import _resolve

    flat = yaml.safe_load(_resolve("flat_ground", "scenarios").read_text())
    bad = dict(flat, planner=3)
    off = dict(flat, start=dict(flat["start"], xy=[0.0, 0.9]))
    files = {"{bad}": bad, "{offstart}": off}
    for key, data in files.items():
        (tmp_path / f"{key[1:-1]}.yaml").write_text(yaml.safe_dump(data))
    argv = [str(tmp_path / f"{a[1:-1]}.yaml") if a in files else a for a in argv]
    out = tmp_path / "out"
    assert main(argv + pooled + ["--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "vfi-jax: error:" in err and words in err, err
    assert not out.exists()


def test_seeds_draws_and_batch_sizes_are_parsed_or_refused(capsys):
    import argparse

    from vfi_jax.cli import batch_sizes, draws, seed_list

    assert seed_list("0-3,7,10-11") == [0, 1, 2, 3, 7, 10, 11] and draws("3") == [0, 1, 2]
    assert batch_sizes("64,1024,4").sizes == [64, 256, 1024]
    for bad, parse in (("3-1", seed_list), ("0-2,2", seed_list), ("a", seed_list), ("0", draws),
                       ("8,1000,2", batch_sizes), ("8,64", batch_sizes)):
        with pytest.raises(argparse.ArgumentTypeError):
            parse(bad)
    with pytest.raises(SystemExit) as exit_:
        main(["plan", "--seeds", "5-2"])
    assert exit_.value.code == 2 and "expected seeds like 0-129" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", "--seed", "1", "--draws", "3"])  # one or the other
    assert "not allowed with" in capsys.readouterr().err


def test_pooled_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["plan", "flat_ground", "flat_ground", "--out", str(out), "-q"]) == 2  # two plans, one record
    assert "share a record: flat_ground (horizon 1, seed 0)" in capsys.readouterr().err and not out.exists()
    with pytest.raises(SystemExit) as exit_:
        main(["plan", "--draws", "2", "--slots", "0", "--out", str(out)])
    assert exit_.value.code == 2 and "≥ 1" in capsys.readouterr().err and not out.exists()
    out.mkdir()
    (out / "plans.jsonl").write_text("not json\n")
    assert main(["plan", "--draws", "2", "--out", str(out), "--resume", "-q"]) == 2
    assert "cannot resume" in capsys.readouterr().err
    assert (out / "plans.jsonl").read_text() == "not json\n"
    assert sorted(p.name for p in out.iterdir()) == ["plans.jsonl"]


def test_a_pooled_run_never_appends_to_an_old_one_by_accident(tmp_path, capsys):
    (tmp_path / "plans.jsonl").write_text('{"scenario": "flat_ground"}\n')
    assert main(["plan", "--draws", "2", "--out", str(tmp_path), "-q"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert (tmp_path / "plans.jsonl").read_text() == '{"scenario": "flat_ground"}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plans.jsonl"]


def test_scenarios_lists_the_builtins(capsys):
    from vfi_jax.config.scenario import builtin_scenarios

    assert main(["scenarios"]) == 0
    text = capsys.readouterr().out
    assert [line.split()[0] for line in text.splitlines()] == builtin_scenarios()
