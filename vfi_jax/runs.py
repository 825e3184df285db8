"""An experiment on disk: one JSON line per finished plan, and each plan's own files.

A run's records are a JSONL file (the format :func:`vfi_jax.stats.load_runs` reads): one
object per plan, written the moment the plan ends (:class:`RunWriter`), with the plan's
outcome and counts (:func:`record`), the run's ``label`` and the machine, versions and
dtype. Each line is appended with a single ``write`` on a file opened for appending and
flushed to disk before the next plan's, so a run that is interrupted — Ctrl-C, a killed
job, a lost machine — leaves only whole lines, and those plans' files complete: a plan's
directory (``<scenario>-h<k>-s<seed>/``, :func:`vfi_jax.plan.save_plan`, itself atomic) is
written before its line. :func:`done` lists the plans a JSONL file already holds, so an
interrupted run can be resumed without redoing them.

A plan that raised (:class:`vfi_jax.pool.PlanError`) gets a line with ``status`` ``ERROR``
and the error, and no files.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from vfi_jax import machine as vm

# the fields of a plan's meta that its record keeps (plus those below)
FIELDS = ("scenario", "preset", "seed", "horizon", "status", "reached_goal", "n_steps", "deepening", "target",
          "balance_weight", "n_stance_changes", "n_backups", "n_sidesteps", "planning_time_s", "compile_time_s",
          "n_posture_calls", "n_qp_solves", "n_layers", "final_goal_error", "final_height_error", "pool_share_s")


def plan_name(meta: dict) -> str:
    """The directory name of a plan in a run: ``<scenario>-h<horizon>-s<seed>``, or
    ``<scenario>-<preset>-h<horizon>-s<seed>`` when planned with another planner file
    than ``default``."""
    preset = meta.get("preset", "default")
    return f"{meta['scenario']}{'' if preset == 'default' else '-' + preset}-h{meta['horizon']}-s{meta['seed']}"


def record(plan, label: str = "") -> dict:
    """The JSONL record of a finished plan (a :class:`~vfi_jax.plan.Plan` or a
    :class:`~vfi_jax.pool.PlanError`): ``label``, the :data:`FIELDS` of its meta, its budgets
    (``timeout_s``, ``max_posture_calls``), ``qp_backend``, machine, versions and dtype; an
    error's record has ``status`` ``ERROR``, ``error`` and ``error_stage`` instead of counts."""
    m = plan.meta
    row = {"label": label, **{k: m[k] for k in FIELDS if k in m}}
    if "search" in m:
        row.update({k: m["search"][k] for k in ("timeout_s", "max_posture_calls")})
    for k in ("error", "error_stage"):
        if k in m:
            row[k] = m[k]
    row["qp_backend"] = m.get("qp_backend")
    row.update({"machine": m.get("device") or vm.device(), "versions": m.get("versions") or vm.versions(),
                "dtype": m.get("dtype", "float64")})
    return row


def done(jsonl) -> set[tuple[str, str, int, int, str]]:
    """The (scenario, preset, horizon, seed, label) of every plan the JSONL file ``jsonl``
    holds (none if it does not exist; a record without ``preset`` is ``default``'s). Raises
    ``OSError`` on a file that is not a run's records."""
    from vfi_jax.stats import load_runs

    if not Path(jsonl).exists():
        return set()
    try:
        return {(r["scenario"], r.get("preset", "default"), int(r["horizon"]), int(r["seed"]), r.get("label", ""))
                for r in load_runs(jsonl)}
    except (ValueError, KeyError, TypeError) as err:
        raise OSError(f"{jsonl}: not the records of a run, cannot resume it ({type(err).__name__}: {err})") from None


class RunWriter:
    """Writes each finished plan of a run as it comes (module docstring): its directory
    under ``plans_dir`` (None: no files; with a ``label``, under ``plans_dir/label``, so that the
    arms of one run keep their own plans) with ``extra_files(plan)`` (name → writer, e.g.
    a figure; see :func:`vfi_jax.plan.save_plan`), then its line in ``jsonl``."""

    def __init__(self, jsonl, plans_dir=None, label: str = "",
                 extra_files: Callable[[object], dict] | None = None):
        self.jsonl = Path(jsonl)
        self.plans_dir = None if plans_dir is None else Path(plans_dir)
        self.label = label
        self.extra_files = extra_files
        self.jsonl.parent.mkdir(parents=True, exist_ok=True)

    def write(self, plan) -> dict:
        """Write ``plan`` (a Plan or a PlanError); returns its record."""
        from vfi_jax.plan import Plan, save_plan

        if self.plans_dir is not None and isinstance(plan, Plan):
            save_plan(plan, self.plans_dir / self.label / plan_name(plan.meta),
                      self.extra_files(plan) if self.extra_files else None)
        row = record(plan, self.label)
        append_line(self.jsonl, json.dumps(row))
        return row


def append_line(path, line: str) -> None:
    """Append ``line`` and a newline to ``path`` as one write, flushed to disk; a write
    that comes back short (a full disk) is cut off again, so the file holds whole lines only."""
    data = (line.rstrip("\n") + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        start = os.lseek(fd, 0, os.SEEK_END)
        n = os.write(fd, data)
        if n != len(data):
            os.ftruncate(fd, start)
            raise OSError(f"{path}: wrote {n} of {len(data)} bytes of a record (disk full?); the line was removed")
        os.fsync(fd)
    finally:
        os.close(fd)
