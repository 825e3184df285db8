"""The machine-readable half of benchmarks/README.md: what each data file says about itself.

    python scripts/index_benchmarks.py            # one markdown row per data file (a draft to edit)
    python scripts/index_benchmarks.py --check    # every data file indexed, with the commit that added it

For each ``.json``, ``.jsonl`` and ``.log`` under benchmarks/ it prints the fields a reader of the index
needs and that the file itself records: the machine (GPU kind, or CPU model, cores and JAX devices), the
date(s) of the run, the command where the file stores one (``command`` keys; for plan_all rows the
scenarios, seeds, horizons and budgets the rows record, which is the command's content but not its
spelling), and, from git, the commit and date that added the file (``git log --diff-filter=A``) and, where a
later commit changed it, that one.
The rest of the index (which script, what was measured, which file supersedes which) is written by hand in
benchmarks/README.md from docs/ and the commit messages. ``--check`` exits 1 if a data file is missing from
README.md, if README.md names a file that is not there (rows marked "moved" excepted), or if a row's
commit is not the one git says added the file.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"
KINDS = (".json", ".jsonl", ".log")


def data_files() -> list[Path]:
    return sorted(p for p in BENCH.rglob("*") if p.is_file() and p.name.endswith(KINDS))


def _git_log(path: Path, *args: str) -> list[str]:
    out = subprocess.run(["git", "log", "--format=%h %ad", "--date=short", *args, "--", str(path.relative_to(ROOT))],
                         cwd=ROOT, capture_output=True, text=True, check=False).stdout
    return [line for line in out.split("\n") if line]


def added(path: Path) -> tuple[str, str]:
    """(short hash, ISO date) of the commit that added ``path`` at its path (``git log --diff-filter=A``)."""
    lines = _git_log(path, "--diff-filter=A")
    return tuple(lines[-1].split()) if lines else ("?", "?")


def changed(path: Path) -> tuple[str, str] | None:
    """(short hash, ISO date) of the last commit that changed ``path``, if not the one that added it."""
    lines = _git_log(path, "-1")
    last = tuple(lines[0].split()) if lines else None
    return last if last and last != added(path) else None


def load(path: Path):
    """A dict for .json, a list of dicts for .jsonl, the first line for .log."""
    text = path.read_text()
    if path.suffix == ".log":
        return text.split("\n", 1)[0].lstrip("# ")
    if path.suffix == ".jsonl":
        return [json.loads(line) for line in text.splitlines() if line.strip()]
    return json.loads(text)


def machine(m: dict) -> str:
    kind = str(m.get("kind") or m.get("device") or "")
    if "NVIDIA" in kind or "H100" in kind or "H200" in kind:
        return kind.split(",")[0]
    cpu = m.get("processor") or m.get("cpu") or "x86-64"
    cpu = "x86-64" if cpu == "x86_64" else cpu
    cores = m.get("cpu_count") or m.get("cores")
    devs = m.get("devices")
    return f"{cores}-core {cpu}" + (f", {devs} JAX device{'s' * (devs != 1)}" if devs else "")


def describe(path: Path) -> dict:
    d = load(path)
    info = {"machine": "", "date": "", "command": "", "content": "", "note": ""}
    if isinstance(d, str):
        info["content"] = d[:160]
        return info
    rows = d if isinstance(d, list) else d.get("rows") or []
    head = d[0] if isinstance(d, list) and d else d
    if isinstance(head, dict):
        m = head.get("machine") or head.get("meta") or {}
        if isinstance(m, dict) and "meta" in m:  # qp_cuda_driver JSONL lines: {"meta": {...}, ...}
            m = m["meta"]
        info["machine"] = machine(m) if isinstance(m, dict) else str(m)
        date = (m.get("date") if isinstance(m, dict) else None) or head.get("date") or head.get("dates")
        dates = date if isinstance(date, list) else [date] if date else []
        info["date"] = ", ".join(sorted({str(x)[:10] for x in dates}))
        info["command"] = (m.get("command") if isinstance(m, dict) else None) or head.get("command") or ""
        info["note"] = str((m.get("note") if isinstance(m, dict) else None) or head.get("note") or "")[:200]
    if rows and isinstance(rows[0], dict) and "scenario" in rows[0] and "seed" in rows[0]:
        def values(key):
            return sorted({r[key] for r in rows if r.get(key) is not None}, key=str)
        parts = [f"--scenarios {' '.join(values('scenario'))}", f"--seeds {' '.join(map(str, values('seed')))}",
                 f"--horizons {' '.join(map(str, values('horizon')))}"]
        for key, flag in (("timeout_s", "--timeout"), ("max_posture_calls", "--max-calls"),
                          ("deepening", "--deepening"), ("target", "--target"),
                          ("balance_weight", "--balance-weight"), ("qp_backend", "--qp-backend")):
            if values(key):
                parts.append(f"{flag} {' '.join(map(str, values(key)))}")
        labels = values("label") if "label" in rows[0] else []
        info["content"] = f"{len(rows)} plans: " + " ".join(parts) + (f"; labels {labels}" if any(labels) else "")
        if not info["date"]:
            info["date"] = ", ".join(sorted({str(r["run_date"])[:10] for r in rows if r.get("run_date")}))
    elif isinstance(d, dict):
        info["content"] = "keys: " + ", ".join(k for k in d if k not in ("machine", "meta", "versions"))
    return info


def check(readme: Path) -> int:
    text = readme.read_text()
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*`([^`]+\.(?:json|jsonl|log))`", line)
        if m:
            rows[m.group(1)] = line
    bad = 0
    for path in data_files():
        name = str(path.relative_to(BENCH))
        if name not in rows:
            print(f"not indexed: benchmarks/{name}")
            bad += 1
            continue
        commit = added(path)[0]
        if commit != "?" and commit not in rows.pop(name):
            print(f"benchmarks/{name}: git says it was added by {commit}")
            bad += 1
    for name, line in rows.items():
        if "moved" not in line:
            print(f"indexed but not in benchmarks/: {name}")
            bad += 1
    print(f"{len(data_files())} data files, {bad} problem(s)")
    return int(bad > 0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="check benchmarks/README.md against the files")
    args = ap.parse_args()
    if args.check:
        sys.exit(check(BENCH / "README.md"))
    print("| file | machine | run date | added (changed) | recorded command / content | note |")
    print("|---|---|---|---|---|---|")
    for path in data_files():
        info = describe(path)
        commit, date = added(path)
        later = changed(path)
        when = f"{date}, {commit}" + (f" ({later[1]}, {later[0]})" if later else "")
        print(f"| `{path.relative_to(BENCH)}` | {info['machine']} | {info['date']} | {when} | "
              f"{info['command'] or info['content']} | {info['note']} |")


if __name__ == "__main__":
    main()
