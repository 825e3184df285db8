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
    from vfi_jax.sim.report import step_table, validate_plan, write_report
    from vfi_jax.sim.scene import load_sim_config

    plan = _load_plan_arg(args.plan)
    sc = load_scenario(args.scenario) if args.scenario else None
    report = validate_plan(plan, sc, load_sim_config(args.config), physics=not args.no_physics, name=str(args.plan))
    out = write_report(report, args.report or _plan_dir(args.plan) / "validation.json")
    if not args.quiet:
        for c in report["checks"]:
            print(f"  {'ok  ' if c['passed'] else 'FAIL'} {c['name']:20s} worst {c['worst']:.4g} {c['unit']} "
                  f"(tolerance {c['tolerance']:.4g})")
        if args.steps:
            print(step_table(report))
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
    if len(args.scenario) > 1 or args.seeds is not None:
        return _plan_pooled(args)
    from vfi_jax.config.scenario import load_scenario
    from vfi_jax.plan import save_plan
    from vfi_jax.planner import plan
    from vfi_jax.plot import plot_plan

    sc = load_scenario(args.scenario[0], planner=args.planner)
    out = Path(args.out)
    progress = _Progress(not args.quiet)
    try:
        result = plan(sc, seed=args.seed, horizon=args.horizon, progress=progress, **_budgets(args))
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


def _budgets(args: argparse.Namespace) -> dict:
    """The ``SearchSettings`` overrides of ``--max-calls`` and ``--timeout``."""
    return {k: v for k, v in (("max_posture_calls", args.max_calls), ("timeout_s", args.timeout)) if v is not None}


def seed_list(text: str) -> list[int]:
    """The seeds of ``--seeds``: comma-separated numbers and inclusive ranges, e.g.
    ``0-129`` or ``0,3,10-19``. Raises ``argparse.ArgumentTypeError`` on anything else."""
    out: list[int] = []
    for part in text.split(","):
        a, dash, b = part.strip().partition("-")
        if not a.isdigit() or (dash and not b.isdigit()) or (dash and int(b) < int(a)):
            raise argparse.ArgumentTypeError(f"expected seeds like 0-129 or 0,3,10-19, got {text!r}")
        out += list(range(int(a), int(b) + 1)) if dash else [int(a)]
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"seeds repeat in {text!r}")
    return out


def batch_sizes(text: str):
    """The ``vfi_jax.pool.Buckets`` of ``--batches MIN,MAX,RATIO``. Raises
    ``argparse.ArgumentTypeError`` on anything else."""
    from vfi_jax.pool import Buckets

    parts = text.split(",")
    if len(parts) != 3 or not all(x.strip().isdigit() for x in parts):
        raise argparse.ArgumentTypeError(f"expected MIN,MAX,RATIO such as 8,1024,2, got {text!r}")
    try:
        return Buckets(*(int(x) for x in parts))
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def draws(text: str) -> list[int]:
    """The seeds of ``--draws N``: 0 to N − 1. Raises ``argparse.ArgumentTypeError`` unless N ≥ 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a number of start draws ≥ 1, got {text!r}")
    return list(range(int(text)))


class _PoolProgress:
    """A progress bar on stderr for a pool: plans done of all, active and queued plans,
    posture calls per second (compiling excluded) and plans that raised."""

    def __init__(self, total: int, enabled: bool):
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="plans", unit="plan", file=sys.stderr)
        self.calls, self.seconds, self.errors = 0, 0.0, 0

    def __call__(self, info) -> None:
        self.calls += info.calls
        self.seconds += info.seconds - info.compile_s
        if self.bar is not None:
            self.bar.n = info.done
            rate = self.calls / self.seconds if self.seconds > 0 else 0.0
            self.bar.set_postfix_str(f"active {info.active} queued {info.queued} {rate:.0f} calls/s "
                                     f"errors {self.errors}")

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _figure(plan, sc, path) -> None:
    """plan.png of a pooled plan; a figure that fails is reported, and the plan kept without it."""
    from vfi_jax.plot import plot_plan

    try:
        plot_plan(plan, sc, path)
    except Exception as err:  # noqa: BLE001 — a figure is not worth a run
        print(f"vfi-jax: warning: no plan.png for {plan.meta['scenario']} seed {plan.meta['seed']}: {err}",
              file=sys.stderr)


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return int(text)


def _plan_pooled(args: argparse.Namespace) -> int:
    """``vfi-jax plan`` of several scenarios or seeds: one pool (vfi_jax.pool), each plan
    written as it ends (vfi_jax.runs): ``<out>/plans.jsonl`` and ``<out>/[<label>/]<scenario>-h<k>-s<seed>/``.
    Plans recorded before (``--resume``), errors included, are not made again."""
    import time

    from vfi_jax.api import jobs
    from vfi_jax.pool import pooled
    from vfi_jax.runs import RunWriter, done

    out = Path(args.out)
    jsonl = out / "plans.jsonl"
    if jsonl.exists() and not args.resume:
        raise OSError(f"{jsonl} exists: pass --resume to go on with its run, or choose another --out")
    todo = jobs(args.scenario, args.seeds if args.seeds is not None else [args.seed], args.horizon, pad=args.pad,
                planner=args.planner, **_budgets(args))
    keys = [(j.scenario.name, j.scenario.preset, j.scenario.search.horizon, j.seed, args.label) for j in todo]
    if len(set(keys)) != len(keys):
        twice = sorted({f"{k[0]} (horizon {k[2]}, seed {k[3]})" for k in keys if keys.count(k) > 1})
        print(f"vfi-jax: error: two plans of one name, horizon and seed would share a record: {', '.join(twice)} "
              "(give each scenario file its own name)", file=sys.stderr)
        return EXIT_BAD_INPUT
    have = done(jsonl) if args.resume else set()
    todo = [j for j, key in zip(todo, keys) if key not in have]
    skipped = len(keys) - len(todo)
    extra = None
    if args.figures:
        scenarios = {j.scenario.name: j.scenario for j in todo}
        extra = lambda p: {"plan.png": lambda path: _figure(p, scenarios[p.meta["scenario"]], path)}  # noqa: E731
    writer = RunWriter(jsonl, out, args.label, extra)
    bar = _PoolProgress(len(todo), not args.quiet)
    rows, t = [], time.perf_counter()
    try:
        for _, result in pooled(todo, slots=args.slots, sizes=args.batches, on_round=bar, mix=args.pad):
            rows.append(writer.write(result))
            bar.errors += rows[-1]["status"] == "ERROR"
    finally:
        bar.close()
    took = time.perf_counter() - t
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["horizon"]), []).append(r)
    for (name, k), rs in groups.items():
        ok = [r for r in rs if r["reached_goal"]]
        err = sum(r["status"] == "ERROR" for r in rs)
        changes = f"{sum(r['n_stance_changes'] for r in ok) / len(ok):.1f}" if ok else "-"
        print(f"{name} (horizon {k}): {len(ok)}/{len(rs)} reached the goal, mean stance changes {changes}"
              + (f", {err} raised (see {jsonl})" if err else ""))
    calls = sum(r.get("n_posture_calls", 0) for r in rows)
    print(f"  {len(rows)} plans in {took:.0f} s ({skipped} done before), {calls} posture calls; wrote {jsonl}")
    return EXIT_PLAN_FAILED if any(r["status"] == "ERROR" for r in rows) else 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    """``vfi-jax experiment``: the paper's comparison into one JSONL (vfi_jax.experiment)."""
    from vfi_jax import experiment

    bar: Any = None
    counts: dict = {}

    def start(todo: int, skipped: int) -> None:
        nonlocal bar
        print(f"{todo} plans to make, {skipped} in {args.out} already", file=sys.stderr)
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=todo, desc="plans", unit="plan", file=sys.stderr)

    def on_row(line: dict) -> None:
        key = (line["planner"], "goal" if line.get("reached_goal") else line["status"].lower())
        counts[key] = counts.get(key, 0) + 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(" ".join(f"{p}:{s} {c}" for (p, s), c in sorted(counts.items())))

    try:
        scenarios = args.scenarios or experiment.PAPER_SCENARIOS
        rows = experiment.run(args.out, scenarios, args.planners, args.horizons, args.n, args.seed,
                              timeout_s=args.timeout, max_calls=args.max_calls, slots=args.slots,
                              sizes=args.batches, pad=args.pad, ray=args.ray, on_row=on_row, on_start=start)
    except ValueError as err:
        print(f"vfi-jax: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if bar is not None:
            bar.close()
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["planner"], r["horizon"]), []).append(r)
    for (name, planner, k), rs in sorted(groups.items(), key=lambda kv: str(kv[0])):
        ok = [r for r in rs if r["reached_goal"]]
        changes = f"{sum(r['n_stance_changes'] for r in ok) / len(ok):.1f}" if ok else "-"
        print(f"{name} {planner}" + (f" (horizon {k})" if k is not None else "")
              + f": {len(ok)}/{len(rs)} reached the goal, mean stance changes {changes}")
    print(f"  wrote {len(rows)} lines to {args.out}")
    return EXIT_PLAN_FAILED if any(r["status"] == "ERROR" for r in rows) else 0


def _planner_names(text: str) -> str:
    from vfi_jax.experiment import PLANNERS

    if text not in PLANNERS:
        raise argparse.ArgumentTypeError(f"unknown planner {text!r} (planners: {', '.join(PLANNERS)})")
    return text
def _compare(text: str) -> tuple[str, str]:
    from vfi_jax.analysis import parse_compare

    try:
        return parse_compare(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _rope(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a ROPE half-width > 0, got {text!r}")
    return value


def _at_least_two(text: str) -> int:
    if not text.isdigit() or int(text) < 2:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 2 (R-hat compares chains), got {text!r}")
    return int(text)


def _cmd_analyse(args: argparse.Namespace) -> int:
    """``vfi-jax analyse``: BEST of two planners per scenario (vfi_jax.analysis), the report
    beside the experiment or in --out. Bad records exit 2 before any fit; a fit that did not
    converge exits 1 and writes nothing, unless --allow-unconverged."""
    from vfi_jax.analysis import METRICS, TREATMENTS, AnalysisError, analyse, write_report
    from vfi_jax.stats import ConvergenceError

    def show(c) -> None:
        s = c.fit.summary()
        lo, hi = s["difference_hdi"]
        print(f"{c.scenario}: {METRICS[c.metric]}, {TREATMENTS[c.treatment]}: A − B {s['difference_mean']:.3g} "
              f"[{lo:.3g}, {hi:.3g}], effect size {s['effect_size_mean']:.2f}, {s['decision']} "
              f"(n {s['n1']} / {s['n2']}, R-hat {s['r_hat_max']:.3f}, ESS {s['ess_min']:.0f})")
        for p in c.fit.convergence_problems():
            print(f"vfi-jax: warning: {c.scenario} / {METRICS[c.metric]}: not converged: {p}", file=sys.stderr)

    a, b = args.compare
    try:
        result = analyse(args.results, a, b, horizon=args.horizon, rope=args.rope, num_samples=args.samples,
                         num_warmup=args.warmup, num_chains=args.chains, seed=args.seed,
                         check=not args.allow_unconverged, on_fit=None if args.quiet else show)
    except AnalysisError as err:
        print(f"vfi-jax: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ConvergenceError as err:
        print(f"vfi-jax: error: {err} (nothing written; --allow-unconverged writes it anyway)", file=sys.stderr)
        return EXIT_PLAN_FAILED
    out = Path(args.out) if args.out else Path(args.results).parent
    files = write_report(result, out)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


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

    p = sub.add_parser("plan", help="plan scenarios with RHCP: one plan (plan.npz, plan.json, plan.png) or many "
                       "searched together (--seeds / --draws: plans.jsonl and a directory per plan)")
    p.add_argument("scenario", nargs="*", default=["flat_ground"],
                   help="built-in scenario names (see `vfi-jax scenarios`) or scenario YAMLs (default: flat_ground)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=0, help="seed of the start-pose draw (default 0)")
    seeds.add_argument("--seeds", type=seed_list, default=None, metavar="SPEC",
                       help="many start draws searched together, e.g. 0-129 or 0,3,10-19")
    seeds.add_argument("--draws", type=draws, dest="seeds", metavar="N",
                       help="start draws 0 to N-1 searched together (--seeds 0-(N-1))")
    p.add_argument("--horizon", type=int, choices=range(1, MAX_HORIZON + 1), default=None, metavar="K",
                   help=f"RHCP horizon 1-{MAX_HORIZON} (default: the scenario's, or the planner preset's)")
    p.add_argument("--planner", default=None, metavar="NAME",
                   help="planner file: a built-in name (default, paper: docs/presets.md) or a YAML path "
                        "(default: the scenario's own)")
    p.add_argument("--max-calls", type=int, default=None, metavar="N",
                   help="posture-call budget of each plan, search.max_posture_calls (default: the scenario's)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of each plan (s), search.timeout_s (default: the scenario's)")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--no-figure", action="store_true", help="skip plan.png (one plan)")
    p.add_argument("--figures", action="store_true", help="draw plan.png of every plan (many plans)")
    p.add_argument("--resume", action="store_true",
                   help="go on with the run in --out: skip the plans its plans.jsonl holds (many plans)")
    p.add_argument("--pad", action="store_true",
                   help="pad the scenarios to common shapes, so that their calls share batches and compiles "
                        "(many plans; larger QPs, plans that differ by round-off: docs/pool.md)")
    p.add_argument("--label", default="", help="label of the run, in each plans.jsonl line (many plans)")
    p.add_argument("--slots", type=_positive, default=256, help="plans searched at once (many plans; default 256)")
    p.add_argument("--batches", type=batch_sizes, default="8,1024,2", metavar="MIN,MAX,RATIO",
                   help="batch sizes of posture calls, MIN·RATIO^k up to MAX (many plans; default 8,1024,2; "
                        "on a GPU 64,1024,4 compiles less)")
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
    p.add_argument("--steps", action="store_true", help="print each step's worst values and failed checks")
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

    p = sub.add_parser("experiment", help="the paper's experiment: scenarios x planners x horizons x N start draws, "
                       "one JSON line per plan, resumable (docs/experiment.md)")
    p.add_argument("--scenarios", nargs="+", default=None, metavar="SCENARIO",
                   help="scenario names or YAMLs (default: the paper's four, vfi_jax.experiment.PAPER_SCENARIOS)")
    p.add_argument("--planners", nargs="+", type=_planner_names, default=["rhcp-paper", "rhcp", "cvbfp"],
                   metavar="PLANNER", help="rhcp-paper (the paper preset), rhcp (ours), cvbfp (default: all three)")
    p.add_argument("--horizons", nargs="+", type=int, choices=range(1, MAX_HORIZON + 1), default=[2], metavar="K",
                   help="RHCP horizons (default: 2, the paper's; the horizon study: 1 2 3 4)")
    p.add_argument("--n", type=_positive, default=130, help="start draws per scenario (default 130, the paper's)")
    p.add_argument("--seed", type=int, default=20261224,
                   help="experiment seed: the start draws (default 20261224; never used for tuning)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of each plan (s; default: the scenario's)")
    p.add_argument("--max-calls", type=int, default=None, metavar="N",
                   help="posture-call budget of each plan (default: the scenario's)")
    p.add_argument("--out", default="RESULTS.jsonl", help="the experiment's JSONL: appended to, resumed from")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on a Ray cluster: auto, local (a local instance) or host:port "
                        "(pip install 'vfi_jax[ray]')")
    p.add_argument("--pad", action="store_true", help="pad the scenarios alike: shared batches (docs/pool.md)")
    p.add_argument("--slots", type=_positive, default=256, help="RHCP plans searched at once (default 256)")
    p.add_argument("--batches", type=batch_sizes, default="8,1024,2", metavar="MIN,MAX,RATIO",
                   help="RHCP batch sizes (as vfi-jax plan --batches)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_experiment)
    p = sub.add_parser("analyse", help="compare two planners per scenario with BEST (the paper's §6): "
                       "analysis.md, analysis.json, best.png (and horizons.png)")
    p.add_argument("results", help="the experiment: a JSONL file, one plan per line")
    p.add_argument("--out", default=None, help="output directory (default: beside RESULTS)")
    p.add_argument("--compare", type=_compare, default=("rhcp-paper", "cvbfp"), metavar="A:B",
                   help="the planners compared, A − B (default rhcp-paper:cvbfp)")
    p.add_argument("--horizon", type=int, choices=range(1, MAX_HORIZON + 1), default=2, metavar="K",
                   help="the RHCP planners' horizon compared (default 2, the paper's)")
    p.add_argument("--rope", type=_rope, default=0.1, help="ROPE half-width on the effect size (default 0.1)")
    p.add_argument("--samples", type=_positive, default=2000, metavar="N", help="draws per chain (default 2000)")
    p.add_argument("--warmup", type=_positive, default=1000, metavar="N", help="warm-up per chain (default 1000)")
    p.add_argument("--chains", type=_at_least_two, default=2, metavar="C", help="chains, ≥ 2 (default 2)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--allow-unconverged", action="store_true",
                   help="write the report even if a fit has R-hat > 1.01 or ESS < 400 (warned, marked)")
    p.add_argument("-q", "--quiet", action="store_true", help="no line per fit")
    p.set_defaults(func=_cmd_analyse)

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
