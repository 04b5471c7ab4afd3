"""``swarm-twin up`` is one unit, live: an agent process that dies for good stops every part,
with one line saying which and why, and a non-zero exit (issue 12)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from twin.protocol.transport import free_tcp_endpoint

CLI = [sys.executable, "-m", "twin.launch"]


def _children(pid: int) -> dict[int, list[str]]:
    """The live child processes of ``pid``: their command lines."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid and stat.rsplit(")", 1)[1].split()[0] != "Z":
                out[int(d.name)] = (d / "cmdline").read_bytes().decode().split("\0")
        except (OSError, ValueError, IndexError):
            continue
    return out


def _wait_for_line(path: Path, proc: subprocess.Popen, start: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        for line in path.read_text().splitlines():
            if line.startswith(start):
                return line
        time.sleep(0.2)
    raise AssertionError(f"no line starting {start!r} within {timeout} s: {path.read_text()}")


def test_an_agent_killed_for_good_stops_every_part_of_up(tmp_path):
    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    out, err_path = tmp_path / "out.txt", tmp_path / "err.txt"
    with out.open("w") as o, err_path.open("w") as e:
        proc = subprocess.Popen(
            [*CLI, "up", "--port", str(port), "--listen", free_tcp_endpoint()],
            stdout=o,
            stderr=e,
            start_new_session=True,
        )
    try:
        _wait_for_line(out, proc, "dashboard:", 120)
        agents = {
            int(cmd[cmd.index("--id") + 1]): pid
            for pid, cmd in _children(proc.pid).items()
            if "--id" in cmd
        }
        assert sorted(agents) == [1, 2, 3, 4, 5], agents
        killed = time.monotonic()
        os.kill(agents[3], signal.SIGKILL)
        rc = proc.wait(timeout=60)
        print(f"\nup stopped {time.monotonic() - killed:.2f} s after its agent 3 was killed")
        err = err_path.read_text()
        assert rc == 1, err
        assert (
            "swarm-twin up: agent 3 killed by SIGKILL before the run ended; every part "
            "stopped" in err
        ), err
        assert "Traceback" not in err, err
        for pid in agents.values():  # every agent stopped with it
            assert (
                not Path(f"/proc/{pid}").exists()
                or Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
            )
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
