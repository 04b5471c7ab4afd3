"""`swarm-twin up --deploy` live: the supervisor restarts, stops and cleans up its processes
(moved from tests/twin/launch/test_supervisor.py, which keeps the deploy files' rules)."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from twin.protocol.transport import free_tcp_endpoint

ROOT = Path(__file__).resolve().parents[2]


# --- the supervisor, live ----------------------------------------------------------------------


class Up:
    """``swarm-twin up --deploy`` as a process; its stderr lines are read in the background."""

    def __init__(self, deploy: Path, cwd: Path = ROOT):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "twin.launch", "up", "--deploy", str(deploy)],
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
            cwd=cwd,
        )
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def drain(self, timeout: float = 30.0) -> None:
        """Every line the (ended) process wrote has been read: its summary is whole."""
        self._reader.join(timeout)

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line.rstrip())
            self._q.put(line.rstrip())

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match:
        """The first line (from now on, or already read) matching ``pattern``."""
        rx = re.compile(pattern)
        for line in list(self.lines):
            if m := rx.search(line):
                return m
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            if m := rx.search(line):
                return m
        raise AssertionError(f"no line matching {pattern!r} in:\n" + "\n".join(self.lines))

    def pids(self) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for line in self.lines:
            if m := re.search(r"(?:re)?started (\S+) \(pid (\d+)\)", line):
                out.setdefault(m.group(1), []).append(int(m.group(2)))
        return out

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"  # a zombie has exited
    except FileNotFoundError:
        return True


def _wait_gone(pids: list[int], timeout: float = 20.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not all(_gone(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if not _gone(p)]


def _deploy(
    tmp_path: Path, run_id: str, world_args: list[str], robots: int, extra: str = ""
) -> Path:
    endpoint = free_tcp_endpoint()
    text = f"""
[host]
run_id = "{run_id}"
zenoh = ["-e", "{endpoint}"]

[[process]]
kind = "world"
zenoh = ["-l", "{endpoint}"]
args = {json.dumps(world_args + ["--robots", str(robots)])}

[[process]]
kind = "agent"
robots = {robots}

[restart]
backoff_initial_s = 0.2
backoff_factor = 2
backoff_max_s = 2
reset_after_s = 30
stop_grace_s = 5
{extra}
"""
    f = tmp_path / "deploy.toml"
    f.write_text(text)
    return f


def test_a_killed_agent_is_restarted_and_sigterm_leaves_nothing_behind(tmp_path, run_id):
    f = _deploy(
        tmp_path,
        run_id,
        ["--scenario", "ideal", "--clock", "realtime", "--duration", "600", "--quiet"],
        robots=2,
    )
    up = Up(f)
    try:
        first = int(up.wait_for(r"started agent-2 \(pid (\d+)\)").group(1))
        up.wait_for(r"started agent-1 \(pid (\d+)\)")
        time.sleep(2.0)  # let it join the world
        killed_at = time.monotonic()
        os.kill(first, signal.SIGKILL)
        # what bounds the restart is the policy's initial back-off (not a grown or capped one),
        # announced here, and the one restart the summary counts below
        up.wait_for(rf"agent-2 \(pid {first}\) killed by SIGKILL after [\d.]+ s; restart in 0.20 s")
        second = int(up.wait_for(r"restarted agent-2 \(pid (\d+)\)").group(1))
        print(f"killed agent restarted after {time.monotonic() - killed_at:.2f} s (back-off 0.2 s)")
        assert second != first
        time.sleep(1.0)
        children = [p for ps in up.pids().values() for p in ps]
        up.proc.send_signal(signal.SIGTERM)
        assert up.proc.wait(timeout=30) == 0
        up.drain()
        up.wait_for(r"summary of run")
        assert _wait_gone(children) == [], "a child outlived the supervisor"
        summary = "\n".join(up.lines)
        assert re.search(r"agent-2\s+starts\s+2\s+restarts\s+1", summary), summary
        assert re.search(r"world\s+starts\s+1\s+restarts\s+0", summary), summary
    finally:
        up.close()


def test_a_run_that_ends_ends_the_supervisor(tmp_path, run_id):
    """Lockstep world: its run ends, the agents leave, nobody is restarted, exit code 0."""
    out = tmp_path / "result.json"
    f = _deploy(
        tmp_path,
        run_id,
        ["--scenario", "ideal", "--duration", "3", "--quiet", "--out", str(out)],
        robots=2,
    )
    up = Up(f)
    try:
        assert up.proc.wait(timeout=120) == 0
        up.drain()
        up.wait_for(r"summary of run")
        text = "\n".join(up.lines)
        assert "world (pid" in text and "exited normally" in text
        assert "restart in" not in text
        assert json.loads(out.read_text())["ticks"] == 300
    finally:
        up.close()


def test_children_die_with_a_sigkilled_supervisor(tmp_path, run_id):
    f = _deploy(
        tmp_path,
        run_id,
        ["--scenario", "ideal", "--clock", "realtime", "--duration", "600", "--quiet"],
        robots=2,
    )
    up = Up(f)
    try:
        up.wait_for(r"started agent-2 \(pid (\d+)\)")
        children = [p for ps in up.pids().values() for p in ps]
        assert len(children) == 3
        up.proc.kill()  # no clean-up code runs: PR_SET_PDEATHSIG must do it
        up.proc.wait()
        assert _wait_gone(children) == [], "children outlived a SIGKILLed supervisor"
    finally:
        up.close()


def test_router_world_and_agents_from_one_deploy_file(tmp_path, run_id):
    """The multi-host shape on one machine: a router process, the world and the agents as its
    clients; the run ends, the router stays until the supervisor is told to stop."""
    endpoint = free_tcp_endpoint()
    out = tmp_path / "result.json"
    f = tmp_path / "deploy.toml"
    f.write_text(f"""
[host]
run_id = "{run_id}"
zenoh = ["-m", "client", "-e", "{endpoint}"]

[[process]]
kind = "router"
zenoh = ["-l", "{endpoint}"]

[[process]]
kind = "world"
args = ["--scenario", "ideal", "--robots", "2", "--duration", "3", "--quiet", "--out", "{out}"]

[[process]]
kind = "agent"
robots = [1, 2]
""")
    up = Up(f)
    try:
        up.wait_for(r"world \(pid \d+\) exited normally", timeout=120)
        up.wait_for(r"agent-2 \(pid \d+\) exited normally", timeout=30)
        assert json.loads(out.read_text())["ticks"] == 300
        assert up.proc.poll() is None  # the router still serves
        children = [p for ps in up.pids().values() for p in ps]
        up.proc.send_signal(signal.SIGINT)  # Ctrl-C
        assert up.proc.wait(timeout=30) == 0
        assert _wait_gone(children) == []
        assert re.search(r"router\s+starts\s+1\s+restarts\s+0", "\n".join(up.lines))
    finally:
        up.close()


def test_a_killed_world_is_restarted_and_its_agents_carry_on(tmp_path, run_id):
    """kill -9 the world: the supervisor restarts it, the agents (which survive) start afresh
    on the new run, it completes and everyone leaves normally."""
    out = tmp_path / "result.json"
    f = _deploy(
        tmp_path,
        run_id,
        ["--scenario", "ideal", "--duration", "60", "--quiet", "--out", str(out)],
        robots=2,
    )
    up = Up(f)
    try:
        world = int(up.wait_for(r"started world \(pid (\d+)\)").group(1))
        up.wait_for(r"started agent-2")
        time.sleep(3.0)  # the run is under way (its 6000 ticks take longer than this)
        assert up.proc.poll() is None and not out.exists()
        os.kill(world, signal.SIGKILL)
        up.wait_for(rf"world \(pid {world}\) killed by SIGKILL after [\d.]+ s; restart in")
        up.wait_for(r"restarted world \(pid \d+\)")
        assert up.proc.wait(timeout=240) == 0
        text = "\n".join(up.lines)
        assert re.search(r"world\s+starts\s+2\s+restarts\s+1\s+last: exited normally", text), text
        assert re.search(r"agent-1\s+starts\s+1\s+restarts\s+0\s+last: exited normally", text)
        assert json.loads(out.read_text())["ticks"] == 6000
    finally:
        up.close()
