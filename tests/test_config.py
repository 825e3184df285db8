"""The schema validator and YAML loader (vfi_jax.config.schema), and bad robot files: every
problem raises ConfigError naming the file, the key path and what was expected."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from vfi_jax.config import (
    Array,
    Bool,
    ConfigError,
    Field,
    Float,
    Int,
    List,
    Nullable,
    Record,
    Str,
    Table,
    Vector,
    load,
    load_yaml,
    validate,
)
from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot

CORIN = Path(str(DEFAULT_ROBOT))


def _error(data, schema) -> str:
    with pytest.raises(ConfigError) as info:
        validate(data, schema, source="f.yaml")
    return str(info.value)


# ----------------------------------------------------------------------------------
# Generic validators
# ----------------------------------------------------------------------------------


def test_scalars():
    assert Float()(3, "x") == 3.0 and isinstance(Float()(3, "x"), float)
    assert _error(True, Float()) == "f.yaml: expected a finite number, got boolean True"
    assert _error("1", Float()) == "f.yaml: expected a finite number, got string '1'"
    assert _error(math.nan, Float()) == "f.yaml: expected a finite number, got nan"
    assert _error(-math.inf, Float()) == "f.yaml: expected a finite number, got -inf"
    assert _error(0.0, Float(positive=True)) == "f.yaml: expected a positive number, got 0.0"
    assert _error(-1, Float(min=0.0)) == "f.yaml: expected a number ≥ 0.0, got -1.0"
    assert _error(2, Float(max=1.0)) == "f.yaml: expected a number ≤ 1.0, got 2.0"
    assert Int(min=1)(3, "") == 3
    assert _error(1.5, Int()) == "f.yaml: expected an integer, got float 1.5"
    assert _error(0, Int(min=1)) == "f.yaml: expected an integer ≥ 1, got 0"
    assert Bool()(False, "") is False
    assert _error(1, Bool()) == "f.yaml: expected true or false, got int 1"
    assert _error("c", Str(choices=("a", "b"))) == "f.yaml: expected one of a, b, got 'c'"


def test_arrays():
    v = Vector(3)([1, 2.5, -3], "v")
    assert v.dtype == np.float64 and v.shape == (3,)
    assert _error([1, 2], Vector(3)) == "f.yaml: expected 3 finite numbers, got 2"
    assert _error(1.0, Vector(3)) == "f.yaml: expected 3 finite numbers, got float 1.0"
    assert _error([1, math.inf, 2], Vector(3)) == (
        "f.yaml: expected 3 finite numbers, got float inf at index 1"
    )
    assert _error([1, 0, 2], Vector(3, positive=True)) == (
        "f.yaml: expected 3 positive finite numbers, got int 0 at index 1"
    )
    m = Array((None, 3))([[1, 2, 3], [4, 5, 6]], "m")
    assert m.shape == (2, 3)
    assert Array((None, 3))([], "m").shape == (0, 3)
    assert _error([[1, 2, 3], [4, 5]], Array((None, 3))) == (
        "f.yaml: [1]: expected 3 finite numbers, got 2"
    )
    assert _error([1, 2], Array((2, 2))) == (
        "f.yaml: [0]: expected 2 finite numbers, got int 1"
    )


def test_containers_and_paths():
    schema = Record(
        {
            "a": Float(),
            "b": Field(Str(), "dflt"),
            "items": Field(List(Record({"x": Vector(2)})), ()),
            "named": Field(Table(Record({"k": Int()})), {}),
            "maybe": Field(Nullable(Float()), None),
        }
    )
    out = validate({"a": 1, "items": [{"x": [1, 2]}], "named": {"p": {"k": 1}}}, schema)
    assert out["a"] == 1.0 and out["b"] == "dflt" and out["maybe"] is None
    assert out["items"][0]["x"].tolist() == [1.0, 2.0] and out["named"] == {"p": {"k": 1}}
    assert _error({}, schema) == "f.yaml: a: missing key"
    assert _error({"a": 1, "c": 2}, schema) == (
        "f.yaml: c: unknown key (expected one of: a, b, items, named, maybe)"
    )
    assert _error({"a": 1, "items": [{"x": [1, 2]}, {"x": [1]}]}, schema) == (
        "f.yaml: items[1].x: expected 2 finite numbers, got 1"
    )
    assert _error({"a": 1, "named": {"p": {"k": "one"}}}, schema) == (
        "f.yaml: named.p.k: expected an integer, got string 'one'"
    )
    assert _error([], schema) == "f.yaml: expected a mapping, got a list of 0"
    assert _error({"a": 1, "items": {}}, schema) == "f.yaml: items: expected a list, got a mapping"
    assert _error({}, Table(Int(), min_len=1)) == "f.yaml: expected at least 1 entries, got 0"


# ----------------------------------------------------------------------------------
# YAML loading
# ----------------------------------------------------------------------------------


def test_packaged_finds_configs_installed_and_from_a_checkout(monkeypatch):
    """``packaged`` reads ``vfi_jax.configs`` where it is importable, else the repository's
    ``configs/`` beside the package (three levels above ``vfi_jax/config/schema.py``)."""
    from vfi_jax.config import schema

    assert schema.packaged("robots", "corin.yaml").is_file()

    def missing(name):
        raise ModuleNotFoundError(name)

    monkeypatch.setattr(schema.importlib.resources, "files", missing)
    path = schema.packaged("robots", "corin.yaml")
    assert path == Path(schema.__file__).resolve().parents[2] / "configs" / "robots" / "corin.yaml"
    assert path.is_file()


def test_the_config_package_is_the_ground_floor():
    """``import vfi_jax.config`` loads the schema only: no loader, robot, posture or scenario."""
    import subprocess
    import sys

    code = "import sys, vfi_jax.config; print(' '.join(sorted(m for m in sys.modules if m.startswith('vfi_jax'))))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert {"vfi_jax.config", "vfi_jax.config.schema"} <= set(out)
    assert not {"vfi_jax.config.robot", "vfi_jax.config.planner", "vfi_jax.config.scenario", "vfi_jax.robot",
                "vfi_jax.posture", "vfi_jax.scenario"} & set(out), out



def test_yaml_numbers_anchors_and_merges(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text("a: 1e-5\nb: -2E+3\nc: .inf\nd: 1_000.5\nbase: &b {x: 1, y: 2}\n")
    f.write_text(f.read_text() + "m: {<<: *b, y: 3}\n")
    data = load_yaml(f)
    assert (data["a"], data["b"], data["c"], data["d"]) == (1e-5, -2000.0, math.inf, 1000.5)
    assert data["m"] == {"x": 1, "y": 3}  # merged keys may be overridden


def test_yaml_duplicate_keys_and_syntax_errors(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("a: 1\nb:\n  c: 2\n  c: 3\n")
    with pytest.raises(ConfigError) as info:
        load_yaml(f)
    assert str(info.value) == f"{f}: invalid YAML: line 4, column 3: duplicate key 'c'"
    f.write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match=rf"^{f}: invalid YAML: line 2, column 1: "):
        load_yaml(f)
    with pytest.raises(OSError):
        load_yaml(tmp_path / "missing.yaml")
    f.write_text("a: 1\n")
    with pytest.raises(ConfigError, match=rf"^{f}: a: expected a string"):
        load(f, Record({"a": Str()}))


# ----------------------------------------------------------------------------------
# Bad robot files
# ----------------------------------------------------------------------------------

BAD_ROBOTS = {
    "missing key": (
        ("  mass: 1.58\n", ""),
        "torso.mass: missing key",
    ),
    "unknown key": (
        ("name: corin\n", "name: corin\nversion: 2\n"),
        "version: unknown key (expected one of: name, torso, legs, actuator, self_collision)",
    ),
    "torque limit": (
        ("torque_limit: 6.0", "torque_limit: -1.0"),
        "actuator.torque_limit: expected a positive number, got -1.0",
    ),
    "unknown nested key": (
        ("    bodies: *bodies\n  L3:", "    colour: red\n    bodies: *bodies\n  L3:"),
        "legs.L2.colour: unknown key (expected one of: hip, dh, limits, home, bodies)",
    ),
    "wrong shape": (
        ("a: [0.06, 0.15, 0.134]", "a: [0.06, 0.15]"),
        "legs.L1.dh.a: expected 3 finite numbers, got 2",
    ),
    "wrong nested shape": (
        ("to: [0.15, 0.0, 0.0]", "to: [0.15, 0.0]"),
        "legs.L1.bodies.femur.collision.segments[0].to: expected 3 finite numbers, got 2",
    ),
    "non-finite number": (
        ("mass: 0.35", "mass: .nan"),
        "legs.L1.bodies.femur.mass: expected a finite number, got nan",
    ),
    "non-finite entry": (
        ("position: [0.0, -0.09, 0.0]", "position: [0.0, -.inf, 0.0]"),
        "legs.R2.hip.position: expected 3 finite numbers, got float -inf at index 1",
    ),
    "wrong type": (
        ("yaw: 1.5707963267948966}", "yaw: ninety}"),
        "legs.L2.hip.yaw: expected a finite number, got string 'ninety'",
    ),
    "negative radius": (
        ("radius: 0.016", "radius: -0.016"),
        "legs.L1.bodies.foot.radius: expected a positive number, got -0.016",
    ),
    "limits in the wrong order": (
        ("upper: [0.84, 2.22, 2.79]", "upper: [-0.9, 2.22, 2.79]"),
        "legs.L2.limits: expected lower < upper",
    ),
    "home outside the limits": (
        ("home: &home [0.0, 0.34, -1.85]", "home: &home [0.0, 0.34, -2.85]"),
        "legs.L1.home: expected joint angles within limits",
    ),
    "impossible inertia": (
        ("inertia: [1.4e-5, 4.7e-5, 5.1e-5]", "inertia: [1.4e-5, 4.7e-5, 9.1e-5]"),
        "legs.L1.bodies.femur.inertia: "
        "expected principal moments satisfying the triangle inequality",
    ),
}


@pytest.mark.parametrize("case", list(BAD_ROBOTS))
def test_bad_robot_files(tmp_path, case):
    (old, new), expected = BAD_ROBOTS[case]
    text = CORIN.read_text()
    assert text.count(old) >= 1, "the edit must apply to corin.yaml"
    f = tmp_path / "bad.yaml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_robot(f)
    assert str(info.value) == f"{f}: {expected}"
    assert info.value.source == str(f)


def test_the_actuator_rating_reaches_the_scene_and_is_optional(tmp_path):
    """Corin's MX-64 limit (6 N m) is every MuJoCo servo's force range; a robot file without
    ``actuator`` has no limit, and its servos are not force-limited."""
    import mujoco

    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf, torque_limits

    sc = load_scenario("flat_ground")
    assert sc.robot.torque_limit == 6.0
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, load_sim_config()))
    assert model.nu == 18 and np.all(torque_limits(model) == 6.0)
    f = tmp_path / "unrated.yaml"
    text = CORIN.read_text()
    f.write_text(text[: text.index("actuator:")] + text[text.index("torso:"):])
    unrated = load_robot(f)
    assert unrated.torque_limit == np.inf
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(dataclasses.replace(sc, robot=unrated), load_sim_config()))
    assert np.all(torque_limits(model) == np.inf)


def test_robot_needs_legs(tmp_path):
    f = tmp_path / "legless.yaml"
    text = CORIN.read_text()
    f.write_text(text[: text.index("legs:")] + "legs: {}\n")
    with pytest.raises(ConfigError, match=r": legs: expected at least 1 entries, got 0$"):
        load_robot(f)


def test_duplicate_primitive_names(tmp_path):
    f = tmp_path / "dup.yaml"
    text = CORIN.read_text().replace("name: corner_fru", "name: corner_flu")
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robot(f)
    assert str(info.value) == f"{f}: torso.collision: duplicate primitive name corner_flu"
