"""The soak bench (issue 12): ``python -m bench.soak`` samples every process of ``up`` and
reports growth after its warm-up. Here a short one; the figures of a 30 min soak go in
docs/faults.md."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_soak_bench_samples_the_whole_of_up(tmp_path):
    """Sampled until stopped: a SIGTERM (or Ctrl-C) after a few samples still writes them all
    and stops ``up`` with every agent."""
    out = tmp_path / "soak.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bench.soak",
            "--minutes",
            "5",
            "--speed",
            "4",
            "--sample-s",
            "3",
            "--warmup-min",
            "0.05",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        lines = [proc.stdout.readline() for _ in range(4)]  # four samples, the last at ~9 s
        proc.send_signal(signal.SIGTERM)
        rest, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    report = json.loads(out.read_text())
    samples = report["samples"]
    assert len(samples) >= 4, lines
    assert samples[-1]["processes"] == 6  # up itself and one agent per robot
    assert all(s["rss_kb"] > 0 and s["threads"] > 5 and s["fds"] > 5 for s in samples)
    g = report["after_warmup"]
    assert {"rss_kb", "threads", "fds"} <= set(g) and g["real_time_factor"] > 0.5
    assert report["event_log_len"] > 0
    assert "stopped after" in rest and "resident memory" in rest and "real-time factor" in rest
    left = subprocess.run(["pgrep", "-f", f"--out {out}"], capture_output=True, text=True)
    assert left.stdout.strip() == "", "the bench left a process behind"
