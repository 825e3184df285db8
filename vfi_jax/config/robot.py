"""Robot YAML (``configs/robots/*.yaml``, reference: docs/robot.md) → a validated
:class:`vfi_jax.robot.Robot`.

``ROBOT_SCHEMA`` checks the file's structure and types (``vfi_jax.config.schema``); the
builder then checks what a schema cannot (joint limits ordered, the home posture within
them, inertias satisfying the triangle inequality, collision primitive names unique per
body) and packs the legs and bodies into the pytree's arrays: lengths m, angles rad,
masses kg, inertias kg m². Every problem raises ``ConfigError`` naming the file and key path.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from vfi_jax.config.schema import (
    ConfigError,
    Field,
    Float,
    List,
    Record,
    Str,
    Table,
    Vector,
    load,
    packaged,
)
from vfi_jax.robot import LEG_BODIES, TORSO_BOX, Robot

DEFAULT_ROBOT = packaged("robots", "corin.yaml")

# ----------------------------------------------------------------------------------
# YAML schema
# ----------------------------------------------------------------------------------

_POINT = Record({"name": Str(), "position": Vector(3), "radius": Float(min=0.0)})
_SEGMENT = Record(
    {"name": Str(), "from": Vector(3), "to": Vector(3), "radius": Float(min=0.0)}
)
_COLLISION = Record(
    {"points": Field(List(_POINT), ()), "segments": Field(List(_SEGMENT), ())}
)
_NO_COLLISION = {"points": (), "segments": ()}
_BODY = {
    "mass": Float(positive=True),
    "com": Vector(3),
    "inertia": Vector(3, positive=True),
    "collision": Field(_COLLISION, _NO_COLLISION),
}
_LEG = Record(
    {
        "hip": Record({"position": Vector(3), "yaw": Float()}),
        "dh": Record(
            {"theta_offset": Vector(3), "d": Vector(3), "a": Vector(3), "alpha": Vector(3)}
        ),
        "limits": Record({"lower": Vector(3), "upper": Vector(3)}),
        "home": Vector(3),
        "bodies": Record(
            {
                "coxa": Record(_BODY),
                "femur": Record(_BODY),
                "tibia": Record(_BODY),
                "foot": Record({**_BODY, "radius": Float(positive=True)}),
            }
        ),
    }
)
_ACTUATOR = Record({"name": Str(), "torque_limit": Float(positive=True)})
ROBOT_SCHEMA = Record(
    {
        "name": Str(),
        "torso": Record({**_BODY, "box": Vector(3, positive=True)}),
        "legs": Table(_LEG, min_len=1),
        "actuator": Field(_ACTUATOR, None),  # absent: no torque limit
        # capsule pairs kept apart by (9) beside the feet's (scripts/self_collision_pairs.py); absent: none
        "self_collision": Field(Record({"pairs": Field(List(List(Str())), ())}), {"pairs": ()}),
    }
)


# ----------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------


def load_robot(path=DEFAULT_ROBOT) -> Robot:
    """Read and validate a robot YAML (schema: ``ROBOT_SCHEMA``, docs/robot.md).

    Raises ``ConfigError`` naming the file and key path on any problem, ``OSError`` if
    the file cannot be read.
    """
    data = load(path, ROBOT_SCHEMA)
    return _build(data, str(path))


def _check(ok: bool, source: str, path: str, message: str):
    if not ok:
        raise ConfigError(source, path, message)


def _check_body(body: dict, source: str, path: str):
    i = np.sort(body["inertia"])
    _check(
        i[0] + i[1] >= i[2],
        source,
        f"{path}.inertia",
        "expected principal moments satisfying the triangle inequality",
    )
    names = [p["name"] for p in body["collision"]["points"]]
    names += [s["name"] for s in body["collision"]["segments"]]
    dup = sorted({n for n in names if names.count(n) > 1})
    _check(not dup, source, f"{path}.collision", f"duplicate primitive name {', '.join(dup)}")


def _build(data: dict, source: str) -> Robot:
    legs = data["legs"]
    bodies = [("torso", "torso", data["torso"])]  # (name, key path, validated body)
    for leg_name, leg in legs.items():
        lo, hi, home = leg["limits"]["lower"], leg["limits"]["upper"], leg["home"]
        _check(bool(np.all(lo < hi)), source, f"legs.{leg_name}.limits", "expected lower < upper")
        _check(
            bool(np.all((lo <= home) & (home <= hi))),
            source,
            f"legs.{leg_name}.home",
            "expected joint angles within limits",
        )
        bodies += [
            (f"{leg_name}_{b}", f"legs.{leg_name}.bodies.{b}", leg["bodies"][b])
            for b in LEG_BODIES
        ]
    for _, path, body in bodies:
        _check_body(body, source, path)

    points, segments = [], []  # (name, body index, geometry, radius)
    for b, (name, _, body) in enumerate(bodies):
        for p in body["collision"]["points"]:
            points.append((f"{name}_{p['name']}", b, p["position"], p["radius"]))
        for s in body["collision"]["segments"]:
            segments.append((f"{name}_{s['name']}", b, np.stack([s["from"], s["to"]]), s["radius"]))
        if "radius" in body:  # the foot sphere
            points.append((name, b, np.zeros(3), body["radius"]))

    def arr(values, trailing=()):
        """float64 leaf; ``trailing`` gives the shape of one entry for empty lists."""
        return jnp.asarray(np.asarray(values, dtype=np.float64).reshape((-1, *trailing)))

    def per_leg(get):
        return arr([get(leg) for leg in legs.values()], (3,))

    dh = {k: per_leg(lambda leg, k=k: leg["dh"][k]) for k in ("theta_offset", "d", "a", "alpha")}
    return Robot(
        hip_position=per_leg(lambda leg: leg["hip"]["position"]),
        hip_yaw=arr([leg["hip"]["yaw"] for leg in legs.values()]),
        dh_theta=dh["theta_offset"],
        dh_d=dh["d"],
        dh_a=dh["a"],
        dh_alpha=dh["alpha"],
        joint_lower=per_leg(lambda leg: leg["limits"]["lower"]).reshape(-1),
        joint_upper=per_leg(lambda leg: leg["limits"]["upper"]).reshape(-1),
        home_joints=per_leg(lambda leg: leg["home"]).reshape(-1),
        body_mass=arr([b["mass"] for _, _, b in bodies]),
        body_com=arr([b["com"] for _, _, b in bodies], (3,)),
        body_inertia=arr([b["inertia"] for _, _, b in bodies], (3,)),
        torso_box=jnp.asarray(data["torso"]["box"]),
        foot_radius=arr([leg["bodies"]["foot"]["radius"] for leg in legs.values()]),
        point_position=arr([p[2] for p in points], (3,)),
        point_radius=arr([p[3] for p in points]),
        segment_endpoints=arr([s[2] for s in segments], (2, 3)),
        segment_radius=arr([s[3] for s in segments]),
        name=data["name"],
        torque_limit=float("inf") if data["actuator"] is None else data["actuator"]["torque_limit"],
        leg_names=tuple(legs),
        body_names=tuple(name for name, _, _ in bodies),
        point_names=tuple(p[0] for p in points),
        point_body=tuple(p[1] for p in points),
        segment_names=tuple(s[0] for s in segments),
        segment_body=tuple(s[1] for s in segments),
        self_collision_pairs=_pairs(data["self_collision"]["pairs"], [s[0] for s in segments]
                                    + [f"{leg}_foot" for leg in legs], source),
    )


def _pairs(pairs, names, source: str) -> tuple[tuple[int, int], ...]:
    """``self_collision.pairs`` (lists of two capsule names, or ``torso`` for the trunk box)
    → capsule index pairs (robot.TORSO_BOX for the trunk)."""
    index = {n: i for i, n in enumerate(names)} | {"torso": TORSO_BOX}
    out = []
    for k, pair in enumerate(pairs):
        _check(len(pair) == 2 and pair[0] != pair[1], source, f"self_collision.pairs[{k}]",
               "expected two different capsule names")
        for name in pair:
            _check(name in index, source, f"self_collision.pairs[{k}]",
                   f"unknown capsule {name!r}; expected torso or one of {', '.join(names)}")
        out.append((index[pair[0]], index[pair[1]]))
    return tuple(out)
