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
