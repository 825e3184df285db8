"""benchmarks/README.md indexes every data file in benchmarks/, and names none that is gone
(rows marked "moved" excepted). The commits in its rows are checked by
``scripts/index_benchmarks.py --check``, which needs the git history."""

from __future__ import annotations

import re
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def test_every_data_file_is_indexed_and_every_indexed_file_exists():
    index = (BENCH / "README.md").read_text()
    files = {p.name for p in BENCH.iterdir() if p.suffix in (".json", ".jsonl", ".log")}
    named = set(re.findall(r"`([\w.-]+\.(?:jsonl|json|log))`", index))
    moved = {n for n in named if re.search(rf"`{re.escape(n)}`[^\n]*moved", index)}
    assert files - named == set(), "add these to benchmarks/README.md"
    assert named - files - moved == set(), "benchmarks/README.md names files that are not there"
