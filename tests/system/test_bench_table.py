"""The speed table's bench (issue 14): ``python -m bench.table`` measures each row in a fresh
process and says, per row, the factor, the target and whether it is met. Here its cheapest row;
the figures of a whole run go in docs/performance.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_table_measures_a_row_and_estimates_the_campaign(tmp_path):
    out = tmp_path / "table.json"
    done = subprocess.run(
        [sys.executable, "-m", "bench.table", "--quick", "--rows", "direct", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    (row,) = json.loads(out.read_text())
    assert row["row"] == "direct" and row["factor"] > 0 and row["rss_mib"] > 10
    assert row["met"] == (row["factor"] >= 100.0)
    lines = done.stdout.splitlines()
    assert any(line.startswith("direct (one thread") and "target 100" in line for line in lines)
    assert any(
        "the paper campaign" in line and "estimate from the direct row" in line for line in lines
    )
    bad = subprocess.run(
        [sys.executable, "-m", "bench.table", "--rows", "warp"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert bad.returncode == 2 and "--rows: 'warp' is not one of direct" in bad.stderr
