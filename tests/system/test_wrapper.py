"""The ``./swarm-twin`` wrapper: paths on its command line are the caller's, not the checkout's."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_wrapper_writes_out_where_the_user_stands(tmp_path):
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "tiny.toml").write_text('name = "t"\n[base]\nduration = 0.5\n')
    run = [
        str(ROOT / "swarm-twin"),
        "run",
        "--in-process",
        "--transport",
        "direct",
        "--duration",
        "0.5",
        "--quiet",
        "--out",
        "rel.json",
    ]
    subprocess.run(run, cwd=tmp_path, check=True, capture_output=True, timeout=300)
    assert json.loads((tmp_path / "rel.json").read_text())["sim_time_s"] > 0.0
    assert not (ROOT / "rel.json").exists()
    camp = [str(ROOT / "swarm-twin"), "campaign", "c/tiny.toml", "--out", "c/out", "--workers", "1"]
    subprocess.run(camp, cwd=tmp_path, check=True, capture_output=True, timeout=300)
    assert (tmp_path / "c" / "out" / "runs.csv").exists()
