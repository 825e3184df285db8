"""Plans on disk: ``plan.npz`` (arrays) + ``plan.json`` (metadata), schema in
docs/plan_format.md. Writing is all-or-nothing: files go to a temporary directory beside
the target and are moved into place only when every one of them is complete."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vfi_jax.planner import Plan

SCHEMA_VERSION = 1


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
