"""Make the behaviour-preservation reference plans (issue 34) with today's main:
``python tests/data/golden/make_golden.py [SCENARIO ...]`` (default: both)."""
import json
import subprocess
import sys

import numpy as np

from vfi_jax import Plan, plan

commit = subprocess.check_output(["git", "rev-parse", "HEAD"], text=True).strip()
for name in sys.argv[1:] or ("flat_ground", "stepping_stones"):
    p = plan(name, seed=0, horizon=1)
    out = f"tests/data/golden/{name}_s0_h1"
    np.savez_compressed(out + ".npz", **{k: getattr(p, k) for k in Plan.ARRAYS})
    meta = {k: p.meta[k] for k in ("scenario", "seed", "horizon", "status", "n_steps", "n_stance_changes",
                                   "n_backups", "n_sidesteps", "n_posture_calls", "n_qp_solves", "n_layers")}
    meta["commit"] = commit
    json.dump(meta, open(out + ".json", "w"), indent=1)
    print(name, meta, p.meta["planning_time_s"], flush=True)
