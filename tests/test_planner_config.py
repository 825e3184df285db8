"""The planner YAML: defaults, and bad input named by file and key."""

from __future__ import annotations

import pytest
import yaml

from vfi_jax import posture as pm
from vfi_jax.config import ConfigError
from vfi_jax.config.planner import DEFAULT_PLANNER, load_posture_params


def test_default_file_equals_the_documented_defaults():
    assert load_posture_params() == pm.PostureParams()


def _write(tmp_path, mutate):
    data = yaml.safe_load(DEFAULT_PLANNER.read_text())
    mutate(data)
    path = tmp_path / "planner.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "mutate, key, expected",
    [
        (lambda d: d["posture"].update(eta=1.0), "posture.eta", "unknown key"),
        (lambda d: d["posture"].update(eta_d="fast"), "posture.eta_d", "expected a finite number"),
        (lambda d: d["posture"].update(eta_d=-1.0), "posture.eta_d", "positive"),
        (lambda d: d["posture"].update(tau_eta=2.0), "posture.tau_eta", "≤ 1.0"),
        (lambda d: d["posture"].update(tau_min=0.5), "posture.tau_min", "τ_min ≤ τ_max"),
        (lambda d: d["posture"]["blocking"].update(L2="L9"), "posture.blocking", "unknown leg 'L9'"),
        (lambda d: d["posture"].update(contact_rows="cubic"), "posture.contact_rows", "expected one of"),
        (lambda d: d["qp"].update(backend="cvxpy"), "qp.backend", "expected one of"),
        (lambda d: d["qp"].update(linalg="qr"), "qp.linalg", "expected one of"),
        (lambda d: d["qp"].update(compact="yes"), "qp.compact", "expected"),
        (lambda d: d["qp"].update(restart=1), "qp.restart", "expected"),
        (lambda d: d["qp"].update(backend="cuda", restart=True), "qp.restart", "runs without restart"),
        (lambda d: d.pop("posture"), "posture", "missing key"),
    ],
)
def test_bad_planner_files_name_the_key(tmp_path, mutate, key, expected):
    path = _write(tmp_path, mutate)
    with pytest.raises(ConfigError) as err:
        load_posture_params(path)
    assert err.value.path == key
    assert expected in err.value.message
    assert str(path) in str(err.value)


def test_values_are_read(tmp_path):
    path = _write(tmp_path, lambda d: (d["posture"].update(eta_d=2.5), d["support"].update(max_normal_force=None),
                                       d["qp"].update(linalg="columns", compact=False, restart=True)))
    p = load_posture_params(path)
    assert p.eta_d == 2.5 and p.support.max_normal_force == float("inf") and p.qp_linalg == "columns"
    assert p.qp_compact is False and p.qp_restart is True
    assert load_posture_params(_write(tmp_path, lambda d: d["qp"].update(backend="cuda"))).qp_backend == "cuda"


# ---- base files and presets (configs/planner/paper.yaml, docs/presets.md) ----

PAPER = DEFAULT_PLANNER.parent / "paper.yaml"


def test_paper_preset_is_default_with_only_its_listed_changes():
    """paper.yaml is default.yaml with exactly the keys it sets changed: every other
    posture parameter is the default's, and each key it sets is listed in docs/presets.md."""
    import dataclasses
    from pathlib import Path

    own = yaml.safe_load(PAPER.read_text())
    paper, default = load_posture_params(PAPER), load_posture_params()
    changed = {f.name for f in dataclasses.fields(pm.PostureParams)
               if getattr(paper, f.name) != getattr(default, f.name)}
    assert changed == set(own["posture"]), "paper.yaml's posture keys are what differs from default"
    assert paper.shift_steps == 0 and paper.task_speed == float("inf") and paper.balance_margin == 0.0
    doc = (Path(__file__).resolve().parents[1] / "docs" / "presets.md").read_text()
    for section in ("posture", "search"):
        for key in own[section]:
            assert f"`{section}.{key}`" in doc, f"docs/presets.md does not list {section}.{key}"


def test_a_preset_overrides_the_scenario_and_an_ordinary_file_does_not():
    from vfi_jax.config.scenario import load_scenario

    stones = load_scenario("stepping_stones")  # its own posture: balance_margin 0.02 over default's 0.005
    assert stones.preset == "default" and stones.params.balance_margin == 0.02 and stones.search.horizon == 1
    paper = load_scenario("stepping_stones", planner="paper")
    assert paper.preset == "paper" and paper.params.balance_margin == 0.0
    assert paper.search.horizon == 2 and paper.search.reach == float("inf") and paper.search.torso_weight == 0.0
    assert paper.search.max_steps == stones.search.max_steps  # a key the preset leaves alone stays the scenario's
    chimney = load_scenario("chimney_walking", planner="paper")
    assert chimney.search.balance_weight == 0.0 and load_scenario("chimney_walking").search.balance_weight == 5.0


def test_a_base_file_is_read_first_and_its_errors_are_named(tmp_path):
    child = tmp_path / "mine.yaml"
    child.write_text("base: default\nposture: {eta_d: 2.0}\nsearch: {horizon: 3}\n")
    p = load_posture_params(child)
    assert p.eta_d == 2.0 and p.lam == pm.PostureParams().lam
    loop = tmp_path / "loop.yaml"
    loop.write_text("base: loop.yaml\nposture: {eta_d: 2.0}\n")
    with pytest.raises(ConfigError, match="cycle") as err:
        load_posture_params(loop)
    assert err.value.path == "base"
    missing = tmp_path / "missing.yaml"
    missing.write_text("base: nowhere\n")
    with pytest.raises(ConfigError, match="no planner file 'nowhere'"):
        load_posture_params(missing)
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: default\nsearch: {reach: -1}\n")
    with pytest.raises(ConfigError) as err:
        load_posture_params(bad)
    assert err.value.path == "search.reach"


def test_infinity_only_where_it_means_no_limit(tmp_path):
    assert load_posture_params(_write(tmp_path, lambda d: d["posture"].update(task_speed=float("inf")))).task_speed \
        == float("inf")
    with pytest.raises(ConfigError) as err:
        load_posture_params(_write(tmp_path, lambda d: d["posture"].update(eta_d=float("inf"))))
    assert err.value.path == "posture.eta_d" and "finite" in err.value.message


def test_an_uncapped_task_is_the_papers_error_and_never_nan():
    import jax.numpy as jnp

    from vfi_jax.posture.stages import _capped

    e = jnp.array([-3.0, 0.0, 2.5])
    grad = jnp.array([0.0, 0.0, 1.0])
    assert jnp.array_equal(_capped(e, grad, jnp.inf), e)
    assert jnp.array_equal(_capped(e, grad, 0.2), jnp.array([-0.0, 0.0, 0.2]))


def test_a_preset_imposes_only_the_keys_it_sets(tmp_path):
    """A one-key preset over default changes that key in every scenario and leaves the
    scenario's own other values (stepping_stones' 2 cm balance margin) alone."""
    from vfi_jax.config.scenario import load_scenario

    one = tmp_path / "torso0.yaml"
    one.write_text("base: default\npreset: true\nsearch: {torso_weight: 0.0}\n")
    sc = load_scenario("stepping_stones", planner=str(one))
    assert sc.preset == "torso0" and sc.search.torso_weight == 0.0
    assert sc.params.balance_margin == 0.02 and sc.search.horizon == 1
