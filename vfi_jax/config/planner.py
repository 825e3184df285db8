"""Planner YAML (``configs/planner/*.yaml``, reference: docs/posture.md, docs/presets.md) →
validated :class:`vfi_jax.posture.PostureParams` and search settings.

A planner file has a ``posture:`` section (the generator's gains, limits and tolerances;
any key left out keeps the dataclass default), ``support:`` (``support.SupportParams``: the
support polygons' directions, generators, normal-force cap and box), ``qp:`` (the QP
backend, the IPM's factorisation, compaction and restart) and, optionally, ``search:``
(``scenario.SearchSettings`` fields). ``base: NAME`` reads another planner file first and
changes only the keys this one sets, so a variant is its list of differences.

A scenario's ``posture:`` and ``search:`` sections override an ordinary planner file's
values. A **preset** (``preset: true``, e.g. ``paper``) is a method: its values override
the scenario's, so every scenario planned with it runs the same method; keys it leaves
unset stay the scenario's (:func:`merge_sections`).
"""

from __future__ import annotations

import typing
from pathlib import Path

from vfi_jax import config as cfg
from vfi_jax.posture import PostureParams
from vfi_jax.qp import Backend, cholesky
from vfi_jax.search import SEARCH_TARGETS
from vfi_jax.support import SupportParams

DEFAULT_PLANNER = cfg.packaged("planner", "default.yaml")
SECTIONS = ("posture", "support", "qp", "search")

_P, _I = cfg.Float(positive=True), cfg.Int(min=1)
_POSTURE_FIELDS = {
    "eta_d": _P, "b_d": _P, "d_safe": cfg.Float(min=0.0), "r_sphere": _P,
    "foot_clearance": cfg.Float(min=0.0), "balance_margin": cfg.Float(min=0.0),
    "friction_margin": cfg.Float(positive=True, max=1.0),
    "tilt_max": cfg.Float(positive=True, max=3.14159), "tilt_buffer": _P, "contact_height": _P,
    "tau_max": _P, "tau_min": _P, "delta_tau": _P, "tau_eta": cfg.Float(positive=True, max=1.0),
    "task_speed": cfg.Float(positive=True, infinite=True),
    "lam": cfg.Float(min=0.0), "alpha": cfg.Float(min=0.0), "beta": cfg.Float(min=0.0),
    "gamma": cfg.Float(min=0.0), "waypoint_handover": cfg.Float(min=0.0), "lift_steps": _I,
    "shift_steps": cfg.Int(min=0), "shift_tol": _P,
    "transition_steps": _I, "place_steps": _I,
    "max_attempts": _I, "place_tol": cfg.Float(min=0.0), "place_stall": _I,
    "trajectory_length": cfg.Int(min=2), "contact_rows": cfg.Str(choices=("linear", "squared")),
    "collision_rows": cfg.Int(min=0), "collision": cfg.Str(choices=("points", "capsules")),
    "self_collision": cfg.Str(choices=("feet", "capsules")),
    "self_collision_rows": cfg.Int(min=0), "torque_ratio": cfg.Float(positive=True, infinite=True),
    "blocking": cfg.Table(cfg.Nullable(cfg.Str())),
}
POSTURE_SCHEMA = cfg.Record({k: cfg.Field(v, None) for k, v in _POSTURE_FIELDS.items()})
_SEARCH_FIELDS = {
    "horizon": cfg.Int(min=1), "max_steps": cfg.Int(min=1), "timeout_s": cfg.Float(positive=True),
    "max_posture_calls": cfg.Nullable(cfg.Int(min=1)), "reach": cfg.Float(positive=True, infinite=True),
    "progress_tol": cfg.Float(min=0.0), "torso_weight": cfg.Float(min=0.0), "max_backups": cfg.Int(min=0),
    "deepening": cfg.Int(min=0), "target": cfg.Str(choices=SEARCH_TARGETS), "balance_weight": cfg.Float(min=0.0),
    "batch_size": cfg.Int(min=1),
}
# every key optional (None: not set here); ``reach: .inf``: no reach pruning (any distance)
SEARCH_SCHEMA = cfg.Record({k: cfg.Field(v, None) for k, v in _SEARCH_FIELDS.items()})
PLANNER_SCHEMA = cfg.Record({
    "base": cfg.Field(cfg.Nullable(cfg.Str()), None),
    "preset": cfg.Field(cfg.Bool(), False),
    "description": cfg.Field(cfg.Str(), ""),
    "posture": cfg.Field(POSTURE_SCHEMA, {}),
    "support": cfg.Field(cfg.Record({
        "n_directions": cfg.Field(cfg.Int(min=3), None), "n_generators": cfg.Field(cfg.Int(min=3), None),
        "max_normal_force": cfg.Field(cfg.Nullable(_P), None), "box": cfg.Field(_P, None),
    }), {}),
    "qp": cfg.Field(cfg.Record({
        "backend": cfg.Field(cfg.Str(choices=typing.get_args(Backend)), None),
        "linalg": cfg.Field(cfg.Str(choices=("auto",) + cholesky.METHODS), None),
        "compact": cfg.Field(cfg.Bool(), None),
        "restart": cfg.Field(cfg.Bool(), None),
    }), {}),
    "search": cfg.Field(SEARCH_SCHEMA, {}),
})


def load_planner(path=DEFAULT_PLANNER, _seen=()) -> dict:
    """A planner file (``PLANNER_SCHEMA``) with its ``base`` chain resolved: the base's
    sections, with every key this file sets (not None) replaced. ``preset`` and
    ``description`` are this file's own, and ``own`` names the keys of each section that
    this file itself sets (those a preset imposes on a scenario). ``base`` is a built-in planner name or a path
    (relative to this file). A missing section is empty; a ``posture:`` section must
    exist somewhere in the chain. Raises ``ConfigError`` naming the file and key."""
    path = Path(str(path))
    data = cfg.load(path, PLANNER_SCHEMA)
    data["own"] = {k: {n for n, v in data[k].items() if v is not None} for k in SECTIONS}  # set in this file
    if data["base"] is None:
        if "posture" not in (cfg.load_yaml(path) or {}):
            raise cfg.ConfigError(str(path), "posture", "missing key (a planner file without base: needs posture:)")
        return data
    name = data["base"]
    base_path = (path.parent / name if name.endswith((".yaml", ".yml")) else cfg.packaged("planner", name + ".yaml"))
    if not Path(str(base_path)).is_file():
        raise cfg.ConfigError(str(path), "base", f"no planner file {name!r} ({base_path})")
    if str(base_path) in _seen or str(base_path) == str(path):
        raise cfg.ConfigError(str(path), "base", f"{name!r} is based on this file again (a cycle)")
    base = load_planner(base_path, (*_seen, str(path)))
    return {**data, **{k: {**base[k], **{n: v for n, v in data[k].items() if v is not None}} for k in SECTIONS}}


def merge_sections(planner: dict, scenario: dict) -> dict:
    """The values a scenario is planned with, per section (``posture``, ``search``): an
    ordinary planner file's values with the scenario's (``scenario``, e.g. ``{"posture":
    {...}}``; None: not set) over them; for a preset, the keys the preset file itself sets
    over the scenario's in turn. Returns a planner dict like :func:`load_planner`'s."""
    out = dict(planner)
    for k, given in scenario.items():
        given = {n: v for n, v in (given or {}).items() if v is not None}
        values = planner.get(k, {})
        imposed = {n: values[n] for n in planner.get("own", {}).get(k, ())} if planner.get("preset") else {}
        out[k] = {**values, **given, **imposed}
    return out


def posture_params_from_dict(data: dict, leg_names, source="<dict>") -> PostureParams:
    """PostureParams from a validated planner config (``PLANNER_SCHEMA``); missing keys
    keep the dataclass defaults; ``blocking`` names legs of ``leg_names``."""
    post = {k: v for k, v in data["posture"].items() if v is not None}
    if "blocking" in post:
        blocking = post.pop("blocking")
        unknown = [k for k in list(blocking) + [v for v in blocking.values() if v] if k not in leg_names]
        if unknown:
            raise cfg.ConfigError(source, "posture.blocking",
                                  f"unknown leg {unknown[0]!r} (legs: {', '.join(leg_names)})")
        post["blocking"] = tuple(leg_names.index(blocking[n]) if blocking.get(n) else -1 for n in leg_names)
    sup = {k: v for k, v in data.get("support", {}).items() if v is not None}
    if "max_normal_force" in data.get("support", {}) and data["support"]["max_normal_force"] is None:
        sup["max_normal_force"] = float("inf")
    for key in ("backend", "linalg", "compact", "restart"):
        if data.get("qp", {}).get(key) is not None:
            post[f"qp_{key}"] = data["qp"][key]
    if post.get("qp_restart") and post.get("qp_backend") in ("pallas", "cuda"):
        raise cfg.ConfigError(source, "qp.restart", f"the '{post['qp_backend']}' backend runs without restart; "
                              "expected false (or the ipm backend)")
    params = PostureParams(**post, support=SupportParams(**sup))
    # the witness must be a valid start for the next call, whose no-sliding rows (11)
    # centre the placed foot on its projection onto π_con: so h must fit inside them
    h_max = params.r_sphere / 3**0.5 if params.contact_rows == "linear" else params.r_sphere
    if params.contact_height > h_max:
        raise cfg.ConfigError(source, "posture.contact_height",
                              f"expected ≤ {h_max:.6g} m "
                              f"(R_sphere{'/√3' if params.contact_rows == 'linear' else ''}, "
                              f"so a placed foot satisfies (11) of the next call), got {params.contact_height}")
    if params.tau_min > params.tau_max:
        raise cfg.ConfigError(source, "posture.tau_min",
                              f"expected τ_min ≤ τ_max = {params.tau_max}, got {params.tau_min}")
    return params


def load_posture_params(path=DEFAULT_PLANNER, leg_names=("L1", "L2", "L3", "R1", "R2", "R3"),
                        overrides=None, overrides_source=None) -> PostureParams:
    """Read a planner YAML (``configs/planner/default.yaml``, its ``base`` chain resolved)
    into :class:`PostureParams`; a bad file raises :class:`vfi_jax.config.ConfigError`
    naming the key. ``overrides`` (a ``POSTURE_SCHEMA``-validated dict, e.g. a scenario's
    ``posture:`` section, read from ``overrides_source``) replaces the values it sets, or,
    for a preset, those the preset leaves unset (:func:`merge_sections`)."""
    data = load_planner(path)
    if not any(v is not None for v in (overrides or {}).values()):
        return posture_params_from_dict(data, tuple(leg_names), str(path))
    data = merge_sections(data, {"posture": overrides})
    return posture_params_from_dict(data, tuple(leg_names), f"{overrides_source} (over {path})")
