"""The ``vfi-jax`` command line.

Every sub-command turns library errors into a one-paragraph message on stderr and a
non-zero exit status: 2 for bad input (a config file, a path, an argument), 1 for a
check that ran and failed. Nothing is written when the input is bad.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vfi_jax.config import ConfigError

EXIT_BAD_INPUT = 2


def _cmd_export_mjcf(args: argparse.Namespace) -> int:
    from vfi_jax.robot import DEFAULT_ROBOT, load_robot
    from vfi_jax.sim.mjcf import robot_to_mjcf

    robot = load_robot(args.robot or DEFAULT_ROBOT)
    xml = robot_to_mjcf(robot)
    out = Path(args.output)
    tmp = out.with_name(out.name + ".partial")
    tmp.write_text(xml)
    tmp.replace(out)  # atomic: no half-written model on failure
    print(f"wrote {out} ({robot.name}: {robot.n_joints} hinge joints, {len(robot.leg_names)} feet)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vfi-jax", description="Multi-contact posture generation with vector-field inequalities."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("export-mjcf", help="export a robot YAML as a MuJoCo MJCF model")
    p.add_argument("robot", nargs="?", help="robot YAML (default: the built-in Corin model)")
    p.add_argument("-o", "--output", default="corin.xml", help="output MJCF path")
    p.set_defaults(func=_cmd_export_mjcf)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as err:
        print(f"vfi-jax: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        print(f"vfi-jax: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
