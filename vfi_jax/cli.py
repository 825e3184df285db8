"""The ``vfi-jax`` command line.

Every sub-command turns library errors into a one-paragraph message on stderr and a
non-zero exit status: 2 for bad input (a config file, a path, an argument), 1 for a
check that ran and failed. Nothing is written when the input is bad.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vfi_jax.config import ConfigError

EXIT_BAD_INPUT = 2
EXIT_PLAN_FAILED = 1


def _cmd_export_mjcf(args: argparse.Namespace) -> int:
    from vfi_jax.config.robot import DEFAULT_ROBOT, load_robot
    from vfi_jax.sim.mjcf import robot_to_mjcf

    robot = load_robot(args.robot or DEFAULT_ROBOT)
    out = Path(args.output)
    _write_atomic(out, robot_to_mjcf(robot))
    print(f"wrote {out} ({robot.name}: {robot.n_joints} hinge joints, {len(robot.leg_names)} feet)")
    return 0


def _cmd_export_scene(args: argparse.Namespace) -> int:
    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf

    sc = load_scenario(args.scenario)
    out = Path(args.output or f"{sc.name}.xml")
    _write_atomic(out, scene_to_mjcf(sc, load_sim_config(args.config)))
    print(f"wrote {out} ({sc.name}: {len(sc.surfaces)} contact patches, the robot with 18 position servos)")
    return 0


def _plan_dir(path) -> Path:
    """The directory of a plan given as its directory or one of its files."""
    return Path(path) if Path(path).is_dir() else Path(path).parent


def _write_atomic(out: Path, text: str):
    """Write ``text`` to ``out`` through a temporary file: no half-written file on failure."""
    tmp = out.with_name(out.name + ".partial")
    tmp.write_text(text)
    tmp.replace(out)


def _load_plan_arg(path):
    """A plan directory or file; missing files are bad input (OSError → exit 2)."""
    from vfi_jax.plan import load_plan

    p = Path(path)
    if not p.exists():
        raise OSError(f"{path}: no such plan (expected a directory holding plan.npz and plan.json, or one of them)")
    try:
        return load_plan(path)
    except ValueError as err:  # an npz without the schema's arrays
        raise OSError(str(err)) from None


def _cmd_validate(args: argparse.Namespace) -> int:
    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.sim.report import validate_plan, write_report
    from vfi_jax.sim.scene import load_sim_config

    plan = _load_plan_arg(args.plan)
    sc = load_scenario(args.scenario) if args.scenario else None
    report = validate_plan(plan, sc, load_sim_config(args.config), physics=not args.no_physics, name=str(args.plan))
    out = write_report(report, args.report or _plan_dir(args.plan) / "validation.json")
    if not args.quiet:
        for c in report["checks"]:
            print(f"  {'ok  ' if c['passed'] else 'FAIL'} {c['name']:20s} worst {c['worst']:.4g} {c['unit']} "
                  f"(tolerance {c['tolerance']:.4g})")
        print(f"  wrote {out}")
    print(report["summary"])
    return 0 if report["verdict"] == "PASS" else EXIT_PLAN_FAILED


def _cmd_render(args: argparse.Namespace) -> int:
    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.sim.report import plan_scenario
    from vfi_jax.sim.scene import load_sim_config, scene_to_mjcf

    plan = _load_plan_arg(args.plan)
    if args.width % 2 or args.height % 2 or args.width < 16 or args.height < 16:
        print(f"vfi-jax: error: --width and --height must be even and ≥ 16, got {args.width}x{args.height}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    import mujoco

    from vfi_jax.sim.render import render_plan

    sc = load_scenario(args.scenario) if args.scenario else plan_scenario(plan)
    sim = load_sim_config(args.config)
    model = mujoco.MjModel.from_xml_string(scene_to_mjcf(sc, sim))
    out = Path(args.out) if args.out else _plan_dir(args.plan) / "render"
    files = render_plan(plan, model, sc, sim, out, width=args.width, height=args.height, fps=args.fps,
                        speed=args.speed, overlay=args.overlay, video=not args.no_video)
    print(f"wrote {len(files)} files to {out} ({sum(f.suffix == '.png' for f in files)} keyframes"
          + ("" if args.no_video else ", plan.mp4") + ")")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from vfi_jax.config.scenario import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        sc = load_scenario(name)
        first = sc.description.split(". ")[0].rstrip(".")
        print(f"{name:18s} {first}.")
    return 0


class _Progress:
    """A progress bar on stderr: the fraction of the start potential Φ₀ removed so far."""

    def __init__(self, enabled: bool):
        self.bar: Any = None  # a tqdm bar once the first step is reported
        self.enabled = enabled

    def __call__(self, info: dict):
        if not self.enabled:
            return
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(total=1000, desc="planning", unit="‰", file=sys.stderr,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}|{postfix}")
        done = 1.0 - info["potential"] / max(info["root_potential"], 1e-12)
        self.bar.n = int(1000 * min(max(done, 0.0), 1.0))
        self.bar.set_postfix_str(f"step {info['step']} {info['move'].lower()} Φ={info['potential']:.3f} m "
                                 f"calls {info['posture_calls']} {info['elapsed_s']:.0f} s")

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _cmd_plan(args: argparse.Namespace) -> int:
    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.plan import save_plan
    from vfi_jax.planner import plan
    from vfi_jax.plot import plot_plan

    sc = load_scenario(args.scenario)
    out = Path(args.out)
    progress = _Progress(not args.quiet)
    try:
        result = plan(sc, seed=args.seed, horizon=args.horizon, progress=progress)
    finally:
        progress.close()
    files = {} if args.no_figure else {"plan.png": lambda p: plot_plan(result, sc, p)}
    save_plan(result, out, files)
    m = result.meta
    print(f"{m['scenario']} (seed {m['seed']}, horizon {m['horizon']}): {m['status']}")
    print(f"  steps {m['n_steps']} ({m['n_sidesteps']} sidesteps, {m['n_backups']} back-ups), "
          f"stance changes {m['n_stance_changes']}, goal error {m['final_goal_error']:.3f} m")
    print(f"  planning {m['planning_time_s']:.1f} s (compile {m['compile_time_s']:.1f} s), "
          f"posture calls {m['n_posture_calls']}, QP solves {m['n_qp_solves']}")
    print(f"  wrote {out / 'plan.npz'}, {out / 'plan.json'}" + ("" if args.no_figure else f", {out / 'plan.png'}"))
    return 0 if result.reached_goal else EXIT_PLAN_FAILED


def build_parser() -> argparse.ArgumentParser:
    from vfi_jax.search import MAX_HORIZON  # imports nothing heavy: --help stays fast

    parser = argparse.ArgumentParser(
        prog="vfi-jax", description="Multi-contact posture generation with vector-field inequalities."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("export-mjcf", help="export a robot YAML as a MuJoCo MJCF model")
    p.add_argument("robot", nargs="?", help="robot YAML (default: the built-in Corin model)")
    p.add_argument("-o", "--output", default="corin.xml", help="output MJCF path")
    p.set_defaults(func=_cmd_export_mjcf)

    p = sub.add_parser("plan", help="plan a scenario with RHCP; writes plan.npz, plan.json, plan.png")
    p.add_argument("scenario", nargs="?", default="flat_ground",
                   help="built-in scenario name (see `vfi-jax scenarios`) or a scenario YAML (default: flat_ground)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start-pose draw (default 0)")
    p.add_argument("--horizon", type=int, choices=range(1, MAX_HORIZON + 1), default=None, metavar="K",
                   help=f"RHCP horizon 1-{MAX_HORIZON} (default: the scenario's)")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--no-figure", action="store_true", help="skip plan.png")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("export-scene", help="export a scenario (robot, patches, obstacles, servos) as MJCF")
    p.add_argument("scenario", nargs="?", default="flat_ground", help="built-in scenario name or YAML")
    p.add_argument("-o", "--output", default=None, help="output MJCF path (default: <scenario>.xml)")
    p.add_argument("--config", default=None, help="simulation settings YAML (default: configs/sim/default.yaml)")
    p.set_defaults(func=_cmd_export_scene)

    p = sub.add_parser("validate", help="check a saved plan with MuJoCo: kinematics, contacts, balance, physics")
    p.add_argument("plan", help="a plan directory, or its plan.npz / plan.json")
    p.add_argument("--scenario", default=None, help="scenario name or YAML (default: the plan's own)")
    p.add_argument("--config", default=None, help="simulation settings YAML (default: configs/sim/default.yaml)")
    p.add_argument("--no-physics", action="store_true", help="kinematic checks only, no physics replay")
    p.add_argument("--report", default=None, help="JSON report path (default: <plan dir>/validation.json)")
    p.add_argument("-q", "--quiet", action="store_true", help="print the verdict line only")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("render", help="render a saved plan offscreen: keyframe PNGs and an MP4")
    p.add_argument("plan", help="a plan directory, or its plan.npz / plan.json")
    p.add_argument("--out", default=None, help="output directory (default: <plan dir>/render)")
    p.add_argument("--scenario", default=None, help="scenario name or YAML (default: the plan's own)")
    p.add_argument("--config", default=None, help="simulation settings YAML (default: configs/sim/default.yaml)")
    p.add_argument("--width", type=int, default=640, help="image width in pixels, even (default 640)")
    p.add_argument("--height", type=int, default=480, help="image height in pixels, even (default 480)")
    p.add_argument("--fps", type=int, default=30, help="video frame rate (default 30)")
    p.add_argument("--speed", type=float, default=4.0, help="video speed-up over the replay timing (default 4)")
    p.add_argument("--overlay", action="store_true", help="draw contact points and support regions")
    p.add_argument("--no-video", action="store_true", help="keyframes only")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=_cmd_scenarios)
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
