"""The motion plan: the :class:`Plan` schema and its files ``plan.npz`` (arrays) +
``plan.json`` (metadata), docs/plan_format.md — the contract that the planner, saving
and loading, plotting, validation and statistics share.

Writing is all-or-nothing: files go to a temporary directory beside the target and are
moved into place only when every one of them is complete.

Import the names of this module from it (``from vfi_jax.plan import Plan, load_plan``):
the package attribute ``vfi_jax.plan`` is the planning function of the public API.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfi_jax.search import PlanStatus

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Plan:
    """A motion plan (NumPy arrays; the schema of plan.npz / plan.json, docs/plan_format.md).

    Per trajectory sample (T): ``q`` (T, 25), ``step`` (T,) index of the executed step the
    sample belongs to (the start sample: 0), ``stage`` (T,) posture stage (0 lift,
    1 shift, 2 transition, 3 place), ``foot_positions`` (T, 6, 3) foot centres (m), ``com`` (T, 3).
    Per executed step (K): ``witness_q`` (K, 25), ``foot_of_interest`` (K,),
    ``surface_of_interest`` (K,), ``move`` (K,) a :class:`~vfi_jax.search.Move`. Per stance (K + 1, the
    start first): ``stance_points`` (K+1, 6, 3) contact points on the surfaces (m),
    ``stance_in_contact`` (K+1, 6), ``stance_surface`` (K+1, 6) (index into ``surface_names``, -1 none),
    ``stance_normals`` (K+1, 6, 3) outward unit normals of the contact surfaces.
    ``meta`` holds the plan.json fields.
    """

    q: np.ndarray
    step: np.ndarray
    stage: np.ndarray
    foot_positions: np.ndarray
    com: np.ndarray
    witness_q: np.ndarray
    foot_of_interest: np.ndarray
    surface_of_interest: np.ndarray
    move: np.ndarray
    stance_points: np.ndarray
    stance_in_contact: np.ndarray
    stance_surface: np.ndarray
    stance_normals: np.ndarray
    meta: dict

    ARRAYS = ("q", "step", "stage", "foot_positions", "com", "witness_q", "foot_of_interest",
              "surface_of_interest", "move", "stance_points", "stance_in_contact", "stance_surface",
              "stance_normals")

    @property
    def status(self) -> PlanStatus:
        """How the plan ended (``meta["status"]``)."""
        return PlanStatus[self.meta["status"]]

    @property
    def reached_goal(self) -> bool:
        """Whether the plan ended at the goal (``meta["reached_goal"]``)."""
        return bool(self.meta["reached_goal"])

    def first_steps(self, k: int) -> Plan:
        """The plan cut after its first ``k`` executed steps (1 ≤ k ≤ K): their samples, k
        witnesses and moves, k + 1 stances — itself a valid plan, e.g. to replay the start
        of a long one in physics. ``meta`` is copied with ``first_steps: k`` added; its
        counts and status still describe the whole plan."""
        K = len(self.witness_q)
        if not 1 <= k <= K:
            raise ValueError(f"first_steps: expected 1 ≤ k ≤ {K} (the plan's steps), got {k}")
        rows = self.step < k
        per_sample = ("q", "step", "stage", "foot_positions", "com")
        per_step = ("witness_q", "foot_of_interest", "surface_of_interest", "move")
        cut = {n: getattr(self, n)[rows] for n in per_sample}
        cut.update({n: getattr(self, n)[:k] for n in per_step})
        cut.update({n: getattr(self, n)[:k + 1] for n in self.ARRAYS if n not in cut})
        return Plan(**cut, meta=dict(self.meta, first_steps=k))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def save_plan(plan: Plan, out_dir, extra_files: dict | None = None) -> Path:
    """Write ``plan.npz`` and ``plan.json`` (and ``extra_files``: name → callable(path)
    that writes it, e.g. the figure) into ``out_dir``. Returns the directory.

    Nothing is left behind if any writer fails: existing files of the same names are
    replaced only after all new ones are written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".plan-", dir=out))
    try:
        np.savez_compressed(tmp / "plan.npz", **{k: getattr(plan, k) for k in Plan.ARRAYS})
        meta = dict(plan.meta, schema_version=SCHEMA_VERSION)
        (tmp / "plan.json").write_text(json.dumps(meta, indent=2, default=_json_default) + "\n")
        for name, write in (extra_files or {}).items():
            write(tmp / name)
        names = ["plan.npz", "plan.json", *(extra_files or {})]
        for name in names:
            os.replace(tmp / name, out / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def load_plan(path) -> Plan:
    """Read a plan back: ``path`` is the directory, its ``plan.npz`` or its ``plan.json``.
    Raises ``OSError`` if a file is missing and ``ValueError`` if an array is missing."""
    p = Path(path)
    d = p if p.is_dir() else p.parent
    meta = json.loads((d / "plan.json").read_text())
    with np.load(d / "plan.npz") as z:
        missing = [k for k in Plan.ARRAYS if k not in z.files]
        if missing:
            raise ValueError(f"{d / 'plan.npz'}: missing arrays {', '.join(missing)}")
        arrays = {k: z[k] for k in Plan.ARRAYS}
    return Plan(**arrays, meta=meta)
