"""The soak bench (issue 12): ``python -m bench.soak`` samples every process of ``up`` and
reports growth after its warm-up. Here a short one; the figures of a 30 min soak go in
docs/faults.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_soak_bench_samples_the_whole_of_up(tmp_path):
    out = tmp_path / "soak.json"
    r = subprocess.run([sys.executable, "-m", "bench.soak", "--minutes", "0.3", "--speed", "4",
                        "--sample-s", "4", "--warmup-min", "0.1", "--out", str(out)],
                       capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    samples = report["samples"]
    assert len(samples) >= 3
    assert samples[-1]["processes"] == 6  # up itself and one agent per robot
    assert all(s["rss_kb"] > 0 and s["threads"] > 5 and s["fds"] > 5 for s in samples)
    g = report["after_warmup"]
    assert {"rss_kb", "threads", "fds"} <= set(g) and g["real_time_factor"] > 0.5
    assert report["event_log_len"] > 0
    assert "resident memory" in r.stdout and "real-time factor" in r.stdout
