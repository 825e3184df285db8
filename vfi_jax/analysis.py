"""The analysis of an experiment (``vfi-jax analyse``): the paper's comparison of two planners
(§6: BEST on stance changes and planning time, per scenario) and a horizon study.

An experiment is a JSONL file, one plan per line (:func:`vfi_jax.stats.load_runs`). A record's
planner is its ``planner`` field ("rhcp-paper", "rhcp" or "cvbfp"; none: "rhcp"). The groups
compared are planner A at one horizon (RHCP; default 2, the paper's) and planner B (CVBFP has no
horizon), per scenario, on

- **stance changes**, over the plans that reached the goal only (a plan that failed has no
  path to count);
- **planning time** (s), by the rule of :func:`planning_time` (``pool_share_s`` when the record
  has one, else ``planning_time_s``), over the plans that reached the goal and the timeouts
  (status ``TIMEOUT``): once with the timeouts excluded, as the paper did, and once with them
  right-censored at their budget (:func:`censoring_point`). Plans that ended otherwise without
  a plan (``DEAD_END``, ``NO_PROGRESS``, ``STEP_LIMIT``, ``CALL_LIMIT``, ``ERROR``) are in
  neither and are counted.

:func:`analyse` checks all groups first (:class:`AnalysisError` names the file and what is
missing), then fits every comparison and checks its convergence (R̂ ≤ 1.01, ESS ≥ 400;
:class:`vfi_jax.stats.ConvergenceError` names the scenario and metric). :func:`write_report`
writes ``analysis.md``, ``analysis.json``, ``best.png`` and, with several horizons of one
planner, ``horizons.png``, all through temporary files renamed at the end.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfi_jax.stats import Best, best, hdi, load_runs

PLANNERS = ("rhcp-paper", "rhcp", "cvbfp")
HORIZONLESS = ("cvbfp",)  # a global planner: its records' horizon is null and not selected on

# The paper's results: Derwent, Watson, Adorno, "Multi-contact Posture Generation using Vector
# Field Inequalities", §6 and Fig. 2 (shared/paper.md; tabulated in shared/reference/corin.md,
# "The paper's results"): RHCP (horizon 2) − CVBFP, 130 plans per planner and scenario, CVBFP
# timeouts (over 2 h) excluded. The planning times are the text's round figures ("approximately
# 10 s", "5.5 minutes", "10 minutes").
PAPER_HORIZON, PAPER_PLANS, PAPER_TIMEOUT_S = 2, 130, 7200.0
PAPER: dict[str, dict[str, float]] = {
    "chimney_walking": {"stance_changes": -37.0, "planning_time_s": -330.0, "cvbfp_timeouts": 0},
    "wall_walking": {"stance_changes": -53.9, "planning_time_s": -600.0, "cvbfp_timeouts": 57},
    "chimney_climbing": {"stance_changes": 16.6, "planning_time_s": -10.0, "cvbfp_timeouts": 0},
    "stepping_stones": {"stance_changes": 23.4, "planning_time_s": -330.0, "cvbfp_timeouts": 1},
}

METRICS = {"stance_changes": "stance changes", "planning_time_s": "planning time (s)"}
TREATMENTS = {"reached": "plans that reached the goal", "excluded": "timeouts excluded",
              "censored": "timeouts censored at their budget"}


class AnalysisError(ValueError):
    """The experiment cannot be analysed as asked: the message names the file and what is missing."""


def planner_of(row: dict) -> str:
    """The planner of a record: its ``planner``, or "rhcp" for a record without one."""
    return row.get("planner") or "rhcp"


def planning_time(row: dict) -> float:
    """A plan's planning time (s): its ``pool_share_s`` (its share of a pool's time,
    docs/pool.md) when present and not null, else its ``planning_time_s``."""
    share = row.get("pool_share_s")
    return float(share if share is not None else row["planning_time_s"])


def censoring_point(row: dict) -> float:
    """Where a timed-out plan's planning time is censored: its budget ``timeout_s``, or its
    ``pool_share_s`` when it has one (a pooled plan's budget runs on its own clock, of which its
    share is a part: the share is what it is known to exceed)."""
    if row.get("pool_share_s") is not None:
        return float(row["pool_share_s"])
    if row.get("timeout_s") is None:
        raise KeyError("timeout_s")
    return float(row["timeout_s"])


@dataclass(frozen=True)
class Group:
    """The plans of one planner (at one horizon, None for any) in one scenario."""

    scenario: str
    planner: str
    horizon: int | None
    rows: tuple[dict, ...]

    @property
    def label(self) -> str:
        return self.planner if self.horizon is None else f"{self.planner} (horizon {self.horizon})"

    @property
    def reached(self) -> list[dict]:
        return [r for r in self.rows if r.get("reached_goal")]

    @property
    def timeouts(self) -> list[dict]:
        return [r for r in self.rows if r.get("status") == "TIMEOUT"]

    def counts(self) -> dict:
        """Plans, those that reached the goal, timeouts, and the other endings by status."""
        other: dict[str, int] = {}
        for r in self.rows:
            if not r.get("reached_goal") and r.get("status") != "TIMEOUT":
                other[str(r.get("status"))] = other.get(str(r.get("status")), 0) + 1
        return {"plans": len(self.rows), "reached_goal": len(self.reached), "timeouts": len(self.timeouts),
                "other_failures": dict(sorted(other.items()))}


@dataclass(frozen=True)
class Comparison:
    """One BEST fit: planner A − planner B in one scenario, on one metric and treatment of timeouts."""

    scenario: str
    metric: str  # a key of METRICS
    treatment: str  # a key of TREATMENTS
    a: Group
    b: Group
    fit: Best

    def record(self) -> dict:
        s = self.fit.summary()
        return {"scenario": self.scenario, "metric": self.metric, "treatment": self.treatment,
                "a": self.a.label, "b": self.b.label, "n_a": s["n1"], "n_b": s["n2"],
                "timeouts_a": len(self.a.timeouts), "timeouts_b": len(self.b.timeouts),
                "censored_a": s["n_censored1"], "censored_b": s["n_censored2"], **s}


def _data(group: Group, metric: str, treatment: str, source) -> tuple[np.ndarray, np.ndarray]:
    """(observed values, censoring points) of a group for one metric and treatment."""
    value: Callable[[dict], float] = planning_time if metric == "planning_time_s" else (
        lambda r: float(r["n_stance_changes"]))
    try:
        y = np.array([value(r) for r in group.reached], float)
        c = np.array([censoring_point(r) for r in group.timeouts] if treatment == "censored" else [], float)
    except (KeyError, TypeError, ValueError) as err:
        raise AnalysisError(f"{source}: {group.scenario}, {group.label}: a record lacks a number for "
                            f"{err} ({METRICS[metric]})") from None
    if len(y) < 2:
        raise AnalysisError(f"{source}: {group.scenario}, {group.label}: {len(y)} plans reached the goal of "
                            f"{len(group.rows)}; {METRICS[metric]} needs at least 2")
    return y, c


def parse_compare(text: str) -> tuple[str, str]:
    """``A:B`` of ``--compare``, two different planners of :data:`PLANNERS`."""
    a, sep, b = text.partition(":")
    if not sep or a not in PLANNERS or b not in PLANNERS or a == b:
        raise ValueError(f"expected two different planners A:B of {', '.join(PLANNERS)}, got {text!r}")
    return a, b


def _check_rows(rows: list[dict], source) -> None:
    for i, r in enumerate(rows, 1):
        if not isinstance(r, dict):
            raise AnalysisError(f"{source}: record {i} is not a JSON object")
        missing = [k for k in ("scenario", "status") if k not in r]
        if missing:
            raise AnalysisError(f"{source}: record {i} has no {', '.join(missing)}")
        if planner_of(r) not in PLANNERS:
            raise AnalysisError(f"{source}: record {i}: unknown planner {r['planner']!r} "
                                f"(expected one of {', '.join(PLANNERS)})")


def groups(rows: list[dict], planner: str, horizon: int | None, source) -> dict[str, Group]:
    """The plans of ``planner`` (at ``horizon`` unless it is horizonless) by scenario."""
    out: dict[str, list[dict]] = {}
    for r in rows:
        if planner_of(r) == planner and (planner in HORIZONLESS or r.get("horizon") == horizon):
            out.setdefault(r["scenario"], []).append(r)
    h = None if planner in HORIZONLESS else horizon
    return {name: Group(name, planner, h, tuple(rs)) for name, rs in sorted(out.items())}


def _pairs(rows, a: str, b: str, horizon: int, source) -> list[tuple[Group, Group]]:
    ga, gb = groups(rows, a, horizon, source), groups(rows, b, horizon, source)
    if not ga and not gb:
        have = sorted({planner_of(r) for r in rows})
        horizons = sorted({r.get("horizon") for r in rows if planner_of(r) == a and r.get("horizon") is not None})
        raise AnalysisError(f"{source}: no records of {a} at horizon {horizon} nor of {b} "
                            f"(planners there: {', '.join(have) or 'none'}; {a}'s horizons: {horizons or 'none'})")
    for name in sorted(set(ga) | set(gb)):
        if name not in ga or name not in gb:
            missing, h = (a, horizon) if name not in ga else (b, None)
            what = f"{missing} at horizon {h}" if missing not in HORIZONLESS else missing
            raise AnalysisError(f"{source}: scenario {name} has no records of {what}")
    return [(ga[name], gb[name]) for name in sorted(ga)]


@dataclass(frozen=True)
class Analysis:
    """Everything ``vfi-jax analyse`` reports."""

    source: str
    a: str
    b: str
    horizon: int
    settings: dict  # rope, samples, warmup, chains, seed
    pairs: tuple[tuple[Group, Group], ...]
    comparisons: tuple[Comparison, ...]
    horizon_study: tuple[dict, ...]


def analyse(path, a: str = "rhcp-paper", b: str = "cvbfp", *, horizon: int = 2, rope: float = 0.1,
            num_samples: int = 2000, num_warmup: int = 1000, num_chains: int = 2, seed: int = 0,
            check: bool = True, on_fit: Callable[[Comparison], None] | None = None) -> Analysis:
    """The comparison of ``a`` (at ``horizon``) with ``b`` in every scenario of the experiment
    ``path`` (module docstring), and its horizon study. Raises OSError for a file that cannot be
    read, :class:`AnalysisError` for records that cannot be analysed (before any fit), and, with
    ``check``, :class:`~vfi_jax.stats.ConvergenceError` for a fit that did not converge.
    ``on_fit`` sees each comparison as it is made."""
    source = str(path)
    if not Path(path).is_file():
        raise OSError(f"{source}: no such experiment file (expected a JSONL file, one plan per line)")
    try:
        rows = load_runs(path)
    except (ValueError, KeyError, TypeError) as err:
        raise AnalysisError(f"{source}: {err}" if source not in str(err) else str(err)) from None
    _check_rows(rows, source)
    pairs = _pairs(rows, a, b, horizon, source)
    todo = [(ga, gb, metric, treatment) for ga, gb in pairs
            for metric, treatment in (("stance_changes", "reached"), ("planning_time_s", "excluded"),
                                      ("planning_time_s", "censored"))]
    data = [(_data(ga, m, t, source), _data(gb, m, t, source)) for ga, gb, m, t in todo]  # all checked first
    out: list[Comparison] = []
    for (ga, gb, metric, treatment), ((y1, c1), (y2, c2)) in zip(todo, data):
        if treatment == "censored" and len(c1) == len(c2) == 0:  # nothing censored: the excluded fit
            fit = out[-1].fit
        else:
            fit = best(y1, y2, censored1=c1, censored2=c2, rope=rope, num_warmup=num_warmup,
                       num_samples=num_samples, num_chains=num_chains, seed=seed)
            if check:
                fit.check(f"{source}: {ga.scenario} / {METRICS[metric]}, {TREATMENTS[treatment]}")
        out.append(Comparison(ga.scenario, metric, treatment, ga, gb, fit))
        if on_fit is not None:
            on_fit(out[-1])
    settings = {"rope": rope, "samples": num_samples, "warmup": num_warmup, "chains": num_chains, "seed": seed,
                "checked": check}
    return Analysis(source, a, b, horizon, settings, tuple(pairs), tuple(out), tuple(horizon_study(rows)))


def _mean(x: list[float]) -> float | None:
    return float(np.mean(x)) if x else None


def horizon_study(rows: list[dict]) -> list[dict]:
    """Per planner with several horizons in ``rows``, per scenario and horizon: plans, success
    rate, mean stance changes and mean planning time of the plans that reached the goal, and
    timeouts."""
    out = []
    for planner in PLANNERS:
        mine = [r for r in rows if planner_of(r) == planner and r.get("horizon") is not None]
        if len({r["horizon"] for r in mine}) < 2:
            continue
        for scenario in sorted({r["scenario"] for r in mine}):
            for h in sorted({r["horizon"] for r in mine if r["scenario"] == scenario}):
                g = [r for r in mine if r["scenario"] == scenario and r["horizon"] == h]
                ok = [r for r in g if r.get("reached_goal")]
                out.append({"planner": planner, "scenario": scenario, "horizon": int(h), "plans": len(g),
                            "success_rate": len(ok) / len(g), "timeouts": sum(r.get("status") == "TIMEOUT" for r in g),
                            "mean_stance_changes": _mean([float(r["n_stance_changes"]) for r in ok]),
                            "mean_planning_time_s": _mean([planning_time(r) for r in ok])})
    return out


# ---------------------------------------------------------------- the report


def _num(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:.{digits}g}" if abs(x) < 10 ** digits else f"{x:.0f}"


def _interval(lo_hi) -> str:
    return f"[{_num(lo_hi[0])}, {_num(lo_hi[1])}]"


def _title(an: Analysis) -> str:
    return f"{an.pairs[0][0].label if an.pairs else an.a} − {an.b}"


def _paper_column(an: Analysis) -> bool:
    """The paper compared RHCP at horizon 2 with CVBFP, in that order."""
    return an.a.startswith("rhcp") and an.b == "cvbfp" and an.horizon == PAPER_HORIZON


def _paper_value(an: Analysis, c: Comparison) -> str:
    paper = PAPER.get(c.scenario)
    if not _paper_column(an) or paper is None or c.treatment == "censored":
        return "—"
    return _num(paper[c.metric])


def markdown(an: Analysis) -> str:
    """``analysis.md``: the comparisons beside the paper's numbers, the groups, the horizon study."""
    st = an.settings
    lines = [f"# Analysis of {Path(an.source).name}", "",
             f"**{_title(an)}**, per scenario: Kruschke's BEST (t-distributed groups, `vfi_jax.stats.best`), "
             f"ROPE ±{st['rope']:g} on the effect size, {st['chains']} chains × {st['samples']} draws after "
             f"{st['warmup']} warm-up, seed {st['seed']}; "
             + ("every fit checked: split R̂ ≤ 1.01 and ESS ≥ 400 for μ, σ, ν." if st["checked"] else
                "**convergence not enforced** (`--allow-unconverged`): read R̂ and ESS below."), "",
             "- Stance changes (lift + place = 2): plans that reached the goal only.",
             "- Planning time (s): `pool_share_s` where a record has one, else `planning_time_s`; plans that "
             "reached the goal, with the timeouts either excluded (as the paper did) or right-censored at their "
             "budget (`timeout_s`; a pooled plan's at its `pool_share_s`).",
             "- Plans that ended without a plan otherwise (dead end, no progress, limits, errors) are in neither "
             "(see the groups below).",
             "- Decision on the effect size's 95 % HDI: *different* outside the ROPE, *equivalent* inside, "
             "else *undecided*.", ""]
    if _paper_column(an):
        lines += [f"The paper's column: RHCP (horizon 2) − CVBFP, {PAPER_PLANS} plans each, CVBFP timeouts "
                  "(over 2 h) excluded (shared/reference/corin.md); its planning times are the text's round "
                  "figures.", ""]
    lines += ["| scenario | metric | timeouts | n A | n B | μ A | μ B | μ A − μ B | 95 % HDI | effect size | "
              "95 % HDI | decision | R̂ max | ESS min | paper A − B |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in an.comparisons:
        s = c.fit.summary()
        timeouts = "—" if c.treatment == "reached" else (
            f"{len(c.a.timeouts)} / {len(c.b.timeouts)} {'censored' if c.treatment == 'censored' else 'excluded'}")
        metric = METRICS[c.metric] + ("" if c.treatment == "reached" else f", {TREATMENTS[c.treatment]}")
        lines.append(f"| {c.scenario} | {metric} | {timeouts} | {s['n1']} | {s['n2']} | {_num(s['mu1_mean'])} | "
                     f"{_num(s['mu2_mean'])} | {_num(s['difference_mean'])} | {_interval(s['difference_hdi'])} | "
                     f"{_num(s['effect_size_mean'])} | {_interval(s['effect_size_hdi'])} | {s['decision']} | "
                     f"{s['r_hat_max']:.3f} | {s['ess_min']:.0f} | {_paper_value(an, c)} |")
    lines += ["", "## Groups", "", "| scenario | planner | plans | reached the goal | timeouts | other endings |",
              "|---|---|---|---|---|---|"]
    for ga, gb in an.pairs:
        for g in (ga, gb):
            n = g.counts()
            other = ", ".join(f"{k} {v}" for k, v in n["other_failures"].items()) or "—"
            lines.append(f"| {g.scenario} | {g.label} | {n['plans']} | {n['reached_goal']} | {n['timeouts']} | "
                         f"{other} |")
    if an.horizon_study:
        lines += ["", "## Horizon study", "",
                  "Means over the plans that reached the goal; planning time by the rule above.", "",
                  "| planner | scenario | horizon | plans | success rate | timeouts | mean stance changes | "
                  "mean planning time (s) |", "|---|---|---|---|---|---|---|---|"]
        for h in an.horizon_study:
            lines.append(f"| {h['planner']} | {h['scenario']} | {h['horizon']} | {h['plans']} | "
                         f"{h['success_rate']:.0%} | {h['timeouts']} | {_num(h['mean_stance_changes'])} | "
                         f"{_num(h['mean_planning_time_s'])} |")
    return "\n".join(lines) + "\n"


def as_json(an: Analysis) -> dict:
    """``analysis.json``: every number of the report."""
    return {"source": an.source, "a": an.a, "b": an.b, "horizon": an.horizon, "settings": an.settings,
            "planning_time_rule": "pool_share_s if present and not null, else planning_time_s",
            "groups": [{"scenario": g.scenario, "planner": g.planner, "horizon": g.horizon, **g.counts()}
                       for pair in an.pairs for g in pair],
            "comparisons": [c.record() for c in an.comparisons],
            "horizon_study": list(an.horizon_study),
            "paper": {"horizon": PAPER_HORIZON, "plans": PAPER_PLANS, "timeout_s": PAPER_TIMEOUT_S,
                      "scenarios": PAPER} if _paper_column(an) else None}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def best_figure(an: Analysis, path, fmt: str = "png") -> None:
    """``best.png``, after the paper's Fig. 2: a row per scenario; the posteriors of the
    difference of means and of the effect size, for stance changes and planning time (timeouts
    excluded in grey, censored outlined), 95 % HDIs dashed, the ROPE in red (on the difference: ±ROPE
    times the posterior mean of √((σ₁² + σ₂²)/2))."""
    plt = _pyplot()
    scenarios = [ga.scenario for ga, _ in an.pairs]
    fig, axes = plt.subplots(len(scenarios), 4, figsize=(16, 2.8 * len(scenarios) + 0.6), squeeze=False)
    by = {(c.scenario, c.metric, c.treatment): c for c in an.comparisons}
    rope = an.settings["rope"]
    for row, name in zip(axes, scenarios):
        panels = (("stance_changes", ("reached",)), ("planning_time_s", ("excluded", "censored")))
        for k, (metric, treatments) in enumerate(panels):
            for j, what in enumerate(("difference", "effect_size")):
                ax = row[2 * k + j]
                for t in treatments:
                    fit = by[(name, metric, t)].fit
                    x = fit.difference if what == "difference" else fit.effect_size
                    style = {"histtype": "step", "color": "C0", "lw": 1.2} if t == "censored" else {"color": "0.6"}
                    ax.hist(x, bins=80, density=True, label=TREATMENTS[t], **style)
                    lo, hi = hdi(x)
                    for v in (lo, hi):
                        ax.axvline(v, color="C0" if t == "censored" else "k", ls="--", lw=0.9)
                scale = rope if what == "effect_size" else rope * float(
                    np.mean(np.sqrt((fit.sigma1**2 + fit.sigma2**2) / 2)))
                ax.axvspan(-scale, scale, color="r", alpha=0.25, label="ROPE")
                label = "μ A − μ B" if what == "difference" else "effect size"
                ax.set_title(f"{name}: {METRICS[metric]}, {label}", fontsize=9)
                if len(treatments) > 1 and j == 0:
                    ax.legend(fontsize=7)
    fig.suptitle(f"{_title(an)}: posteriors (BEST), 95 % HDI dashed")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def horizons_figure(an: Analysis, path, fmt: str = "png") -> None:
    """``horizons.png``: mean planning time and mean stance changes against the horizon, a line
    per planner and scenario."""
    plt = _pyplot()
    fig, (t_ax, s_ax) = plt.subplots(1, 2, figsize=(11, 4.2))
    lines: dict[tuple[str, str], list[dict]] = {}
    for h in an.horizon_study:
        lines.setdefault((h["planner"], h["scenario"]), []).append(h)
    for (planner, scenario), hs in lines.items():
        k = [h["horizon"] for h in hs]
        for ax, key in ((t_ax, "mean_planning_time_s"), (s_ax, "mean_stance_changes")):
            y = [np.nan if h[key] is None else h[key] for h in hs]
            ax.plot(k, y, "o-", label=f"{scenario} ({planner})")
    t_ax.set(xlabel="horizon", ylabel="mean planning time (s)", title="planning time (plans that reached the goal)")
    s_ax.set(xlabel="horizon", ylabel="mean stance changes", title="stance changes (plans that reached the goal)")
    s_ax.legend(fontsize=7)
    for ax in (t_ax, s_ax):
        ax.set_xticks(sorted({h["horizon"] for h in an.horizon_study}))
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def write_report(an: Analysis, out) -> list[Path]:
    """Write the report's files into ``out`` (made if missing), each through a temporary file;
    the temporary files are renamed only once all are written, and removed on failure."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    writers: dict[str, Callable[[Path], object]] = {
        "analysis.md": lambda p: p.write_text(markdown(an)),
        "analysis.json": lambda p: p.write_text(json.dumps(as_json(an), indent=1) + "\n"),
        "best.png": lambda p: best_figure(an, p),
    }
    if an.horizon_study:
        writers["horizons.png"] = lambda p: horizons_figure(an, p)
    tmp = {name: out / f".{name}.partial" for name in writers}
    try:
        for name, write in writers.items():
            write(tmp[name])
    except BaseException:
        for p in tmp.values():
            p.unlink(missing_ok=True)
        raise
    for name, p in tmp.items():
        p.replace(out / name)
    return [out / name for name in writers]
