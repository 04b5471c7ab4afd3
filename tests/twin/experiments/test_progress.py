"""Progress: a bar on a terminal, complete plain lines in a pipe or a log (issue 16)."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from twin.experiments.progress import Progress

ROOT = Path(__file__).resolve().parents[3]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_pipe_gets_one_complete_line_per_step_and_no_carriage_return():
    out = io.StringIO()
    p = Progress(4, already=1, stream=out)
    p.update(True)
    p.note("retrying run abc")
    p.update(False)
    p.update(True)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert lines[0].startswith("  2/4 runs  failed 0  elapsed ")
    assert lines[1] == "  retrying run abc"
    assert lines[-1].startswith("  4/4 runs  failed 1  elapsed ") and "ETA 0 s" in lines[-1]


def test_every_n_steps_in_a_pipe_and_always_the_last():
    out = io.StringIO()
    p = Progress(5, stream=out, every=2)
    for _ in range(5):
        p.update()
    assert [ln.split()[0] for ln in out.getvalue().splitlines()] == ["2/5", "4/5", "5/5"]


def test_a_terminal_gets_a_bar():
    out = _Terminal()
    p = Progress(3, stream=out)
    for _ in range(3):
        p.update()
    text = out.getvalue()
    assert "\r" in text and "3/3" in text and "100%" in text


def test_a_piped_campaign_and_run_write_no_carriage_return(tmp_path):
    (tmp_path / "c.toml").write_text(
        'name = "t"\n[base]\nduration = 0.5\n[grid]\npfddr = [true, false]\n'
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    camp = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "campaign",
            "c.toml",
            "--out",
            "out",
            "--workers",
            "1",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert camp.returncode == 0, camp.stderr
    assert "2/2 runs  failed 0" in camp.stderr and "\r" not in camp.stderr
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "run",
            "--in-process",
            "--transport",
            "direct",
            "--duration",
            "2",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert run.returncode == 0, run.stderr
    assert "100%" in run.stderr and "\r" not in run.stderr


def test_runs_still_going_get_a_line_of_their_own_now_and_then_in_a_pipe(monkeypatch):
    out = io.StringIO()
    clock = [100.0]
    monkeypatch.setattr("twin.experiments.progress.time.monotonic", lambda: clock[0])
    p = Progress(2, stream=out, running_every_s=60.0)
    p.running(["50 robots combined PFDDR seed 1 600/3600 s"])
    assert out.getvalue() == ""  # not at once: the first a minute in
    clock[0] += 61.0
    p.running(["50 robots combined PFDDR seed 1 1260/3600 s"])
    p.running(["50 robots combined PFDDR seed 1 1300/3600 s"])  # too soon after the last
    clock[0] += 61.0
    p.running([])  # nothing going: nothing to say
    assert out.getvalue() == "  running: 50 robots combined PFDDR seed 1 1260/3600 s\n"


def test_a_terminal_shows_the_runs_still_going_beside_the_bar():
    out = _Terminal()
    p = Progress(2, stream=out)
    p.running(["5 robots ideal no PFDDR seed 3 450/900 s"])
    p.update()
    assert "450/900 s" in out.getvalue()
