"""Scenario YAML (``configs/scenarios/*.yaml``) → a validated :class:`vfi_jax.scenario.Scenario`
(environment, guide path, start distribution, goal, search settings).

A scenario file (full reference: docs/scenarios.md)::

    name: flat_ground
    description: ...
    robot: corin                 # built-in robot (configs/robots/NAME.yaml) or a path
    planner: default             # built-in planner config (configs/planner/NAME.yaml) or a path
    friction: 0.7                # μ of every surface that gives none
    surfaces:                    # contact patches (rectangles or convex polygons)
      floor: {centre: [0.4, 0, 0], normal: [0, 0, 1], u_axis: [1, 0, 0], half_extents: [0.8, 0.5]}
    obstacles:                   # boxes [lower, upper] and single faces (half-spaces)
      boxes: {}
      faces: {}
    start: {xy: [0, 0], yaw: 0, std: {xy: 0.01, yaw: 0.02}}
    goal: {torso: [0.3, 0, 0.1], tolerance: 0.05}   # horizontal; height_tolerance: optional
    guide: {torso: [[0, 0, 0.1], [0.3, 0, 0.1]]}   # feet: generated unless given
    search: {horizon: 1, max_steps: 60, ...}

Conventions: metres, radians (the start distribution: ``vfi_jax.scenario``). Every start
foot of the mean start must rest on a contact surface (within ``contact_height`` of its
plane, inside its boundary), else the scenario is rejected with a ``ConfigError``.

Generated foot guides: at each torso waypoint the home foot position is carried along
with the torso pose and projected onto the nearest contact patch (its closest point, one
foot radius off the surface along the normal). So a foot whose floor ends beside a wall is
guided onto the wall — the design of the wall scenarios. With ``guide.patch_margin`` m > 0
the point is the closest one at least m inside the patch's boundary (default 0: on the
boundary where the home position lies beyond it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vfi_jax import config as cfg
from vfi_jax import environment as envm
from vfi_jax import guide as gm
from vfi_jax.config.planner import POSTURE_SCHEMA, SEARCH_SCHEMA, load_planner, merge_sections, posture_params_from_dict
from vfi_jax.config.robot import load_robot
from vfi_jax.robot import forward_kinematics_jit, home_configuration
from vfi_jax.scenario import (
    MAX_HORIZON,
    Scenario,
    SearchSettings,
    foot_on_nearest_surface,
    start_configuration,
    start_stance,
    with_problem,
    yaw_quaternion,
)

DEFAULT_SCENARIO = "flat_ground"
SCENARIO_DIR = ("scenarios",)

_V3 = cfg.Vector(3)
_SURFACE = cfg.Record({
    "centre": cfg.Field(_V3, None), "normal": _V3, "u_axis": cfg.Field(_V3, None),
    "half_extents": cfg.Field(cfg.Vector(2, positive=True), None),
    "vertices": cfg.Field(cfg.Array((None, 3)), None),
    "friction": cfg.Field(cfg.Float(positive=True), None),
})
_PLANE = cfg.Record({"normal": _V3, "point": _V3})
_FACE = cfg.Record({"normal": _V3, "point": _V3, "activation": cfg.Field(cfg.List(_PLANE), ())})
_BOX = cfg.Record({"lower": _V3, "upper": _V3})
SCENARIO_SCHEMA = cfg.Record({
    "name": cfg.Str(),
    "description": cfg.Field(cfg.Str(), ""),
    "robot": cfg.Field(cfg.Str(), "corin"),
    "planner": cfg.Field(cfg.Str(), "default"),
    "posture": cfg.Field(POSTURE_SCHEMA, {}),
    "friction": cfg.Field(cfg.Float(positive=True), 0.7),
    "surfaces": cfg.Table(_SURFACE, min_len=1),
    "obstacles": cfg.Field(cfg.Record({
        "boxes": cfg.Field(cfg.Table(_BOX), {}), "faces": cfg.Field(cfg.Table(_FACE), {}),
    }), {"boxes": {}, "faces": {}}),
    "start": cfg.Record({
        "xy": cfg.Field(cfg.Vector(2), np.zeros(2)),
        "yaw": cfg.Field(cfg.Float(), 0.0),
        "std": cfg.Field(cfg.Record({
            "xy": cfg.Field(cfg.Float(min=0.0), 0.0), "yaw": cfg.Field(cfg.Float(min=0.0), 0.0),
        }), {"xy": 0.0, "yaw": 0.0}),
    }),
    "goal": cfg.Record({
        "torso": _V3, "tolerance": cfg.Field(cfg.Float(positive=True), 0.05),
        "height_tolerance": cfg.Field(cfg.Nullable(cfg.Float(positive=True)), None),
    }),
    "guide": cfg.Record({
        "torso": cfg.Array((None, 3)),
        "yaw": cfg.Field(cfg.Nullable(cfg.Array((None,))), None),
        "feet": cfg.Field(cfg.Nullable(cfg.Table(cfg.Array((None, 3)))), None),
        "patch_margin": cfg.Field(cfg.Float(min=0.0), 0.0),
    }),
    "search": cfg.Field(SEARCH_SCHEMA, {}),  # unset keys: the planner file's, else SearchSettings' defaults
})


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``configs/scenarios``."""
    root = cfg.packaged(*SCENARIO_DIR)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def _resolve(name_or_path, kind: str, source: str | None = None, key: str = ""):
    """A built-in config name (``configs/<kind>/<name>.yaml``) or a path; an unknown name
    raises ``ConfigError`` naming ``source`` and ``key`` (where the name was given)."""
    s = str(name_or_path)
    if s.endswith((".yaml", ".yml")) or "/" in s or Path(s).exists():
        return Path(s)
    path = cfg.packaged(kind, s + ".yaml")
    if not path.is_file():
        known = sorted(p.name[:-5] for p in cfg.packaged(kind).iterdir() if p.name.endswith(".yaml"))
        raise cfg.ConfigError(source or s, key, f"unknown {kind.rstrip('s')} {s!r} (built-in: {', '.join(known)})")
    return path


def _surface(name, d, default_mu, source):
    mu = d["friction"] if d["friction"] is not None else default_mu
    try:
        if d["vertices"] is not None:
            return envm.Surface(envm._unit(d["normal"], name), d["vertices"], mu, name)
        if d["centre"] is None or d["half_extents"] is None:
            raise ValueError("expected either vertices, or centre and half_extents")
        u = d["u_axis"] if d["u_axis"] is not None else np.array([1.0, 0, 0])
        return envm.rectangle_surface(d["centre"], d["normal"], u, d["half_extents"], mu, name)
    except ValueError as err:
        raise cfg.ConfigError(source, f"surfaces.{name}", str(err)) from None


def _home_feet(robot):
    """Home foot centres in the torso frame (6, 3), the torso at the origin."""
    q = np.asarray(home_configuration(robot))
    feet = np.asarray(forward_kinematics_jit(robot, q).feet)
    return feet - q[4:7]


def _guide(d, robot, surfaces, leg_names, source):
    torso = np.asarray(d["torso"])
    if torso.shape[0] < 1:
        raise cfg.ConfigError(source, "guide.torso", "expected at least one waypoint")
    yaw = np.zeros(len(torso)) if d["yaw"] is None else np.asarray(d["yaw"])
    if yaw.shape[0] != torso.shape[0]:
        raise cfg.ConfigError(source, "guide.yaw",
                              f"expected {len(torso)} angles (one per torso waypoint), got {yaw.shape[0]}")
    rot = np.stack([yaw_quaternion(y) for y in yaw])  # desired torso orientations (14)
    given = d["feet"] or {}
    for name in given:
        if name not in leg_names:
            raise cfg.ConfigError(source, f"guide.feet.{name}", f"unknown leg (legs: {', '.join(leg_names)})")
    home = _home_feet(robot)
    radius = np.asarray(robot.foot_radius)
    try:
        inset = [envm.inset_surface(sf, d["patch_margin"]) for sf in surfaces]
    except ValueError as err:
        raise cfg.ConfigError(source, "guide.patch_margin", str(err)) from None
    feet = []
    for i, name in enumerate(leg_names):
        if name in given:
            feet.append(np.asarray(given[name]))
            continue
        pts = []
        for t, y in zip(torso, yaw):
            c, s_ = np.cos(y), np.sin(y)  # the home offset turned by the waypoint's yaw
            p = t + np.array([c * home[i, 0] - s_ * home[i, 1], s_ * home[i, 0] + c * home[i, 1], home[i, 2]])
            pts.append(foot_on_nearest_surface(p, surfaces, radius[i], inset)[0])
        feet.append(np.stack(pts))
    return gm.make_guide(feet, torso, rot)


def load_scenario(name_or_path=DEFAULT_SCENARIO, planner: str | None = None) -> Scenario:
    """Read and validate a scenario (a built-in name or a YAML path), planned with the
    scenario's own ``planner:`` file or with ``planner`` (a built-in planner name such as
    ``"paper"``, or a path), which replaces it (``config.planner``: a preset's values
    override the scenario's ``posture:`` and ``search:``). Raises ``ConfigError`` naming
    the file and key on any problem, ``OSError`` if a file cannot be read."""
    path = _resolve(name_or_path, "scenarios")
    source = str(path)
    d = cfg.load(path, SCENARIO_SCHEMA)
    robot = load_robot(_resolve(d["robot"], "robots", source, "robot"))
    planner_path = _resolve(planner, "planner") if planner is not None else _resolve(d["planner"], "planner", source,
                                                                                     "planner")
    plan_cfg = merge_sections(load_planner(planner_path), {"posture": d["posture"], "search": d["search"]})
    params = posture_params_from_dict(plan_cfg, robot.leg_names, f"{source} (over {planner_path})")
    surfaces = tuple(_surface(n, s, d["friction"], source) for n, s in d["surfaces"].items())
    faces = []
    for n, b in d["obstacles"]["boxes"].items():
        if np.any(b["upper"] <= b["lower"]):
            raise cfg.ConfigError(source, f"obstacles.boxes.{n}", "expected upper > lower in every coordinate")
        faces += envm.box_obstacle(b["lower"], b["upper"], n)
    for n, f in d["obstacles"]["faces"].items():
        try:
            act = tuple((envm._unit(a["normal"], n), a["point"]) for a in f["activation"])
            faces.append(envm.Face(envm._unit(f["normal"], n), f["point"], act, n))
        except ValueError as err:
            raise cfg.ConfigError(source, f"obstacles.faces.{n}", str(err)) from None
    try:
        env = envm.make_environment(faces, surfaces)
    except ValueError as err:
        raise cfg.ConfigError(source, "surfaces", str(err)) from None
    search = SearchSettings(**{k: v for k, v in plan_cfg["search"].items() if v is not None})
    if search.horizon > MAX_HORIZON:
        raise cfg.ConfigError(source, "search.horizon", f"expected 1–{MAX_HORIZON}, got {search.horizon}")
    guide = _guide(d["guide"], robot, surfaces, robot.leg_names, source)
    sc = Scenario(
        name=d["name"], description=d["description"].strip(), source=source, robot=robot, params=params,
        surfaces=surfaces, faces=tuple(faces), surface_names=tuple(d["surfaces"]), env=env, guide=guide,
        start_xy=d["start"]["xy"], start_yaw=d["start"]["yaw"], start_std_xy=d["start"]["std"]["xy"],
        start_std_yaw=d["start"]["std"]["yaw"], goal=d["goal"]["torso"], goal_tolerance=d["goal"]["tolerance"],
        goal_height_tolerance=d["goal"]["height_tolerance"],
        search=search, friction=d["friction"], preset=Path(str(planner_path)).stem,
        preset_source=str(planner_path),
    )
    sc = with_problem(sc)
    start_stance(sc, start_configuration(sc, seed=None))  # the mean start must be valid
    return sc
