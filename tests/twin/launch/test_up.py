"""``swarm-twin up`` is one unit: a part that cannot start is refused before anything starts,
and the watch names the first part that failed (:func:`twin.launch.up._watch`)."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading

import pytest

from twin.launch.up import PartFailed, _watch

CLI = [sys.executable, "-m", "twin.launch"]


def test_a_dashboard_port_in_use_fails_before_anything_starts():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = subprocess.run(
            [*CLI, "up", "--port", str(port)], capture_output=True, text=True, timeout=60
        )
    assert r.returncode == 2, r.stderr
    assert f"--port {port}" in r.stderr and "in use" in r.stderr, r.stderr
    assert "dashboard:" not in r.stdout  # nothing started


def test_a_listen_endpoint_in_use_fails_before_anything_starts():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        endpoint = f"tcp/127.0.0.1:{held.getsockname()[1]}"
        r = subprocess.run(
            [*CLI, "up", "--listen", endpoint], capture_output=True, text=True, timeout=60
        )
    assert r.returncode == 2 and f"--listen {endpoint}" in r.stderr, r.stderr


class _Node:
    agent_wait_s = 120.0

    def __init__(self, status="running", never=()):
        self.status, self._never = status, list(never)

    def never_joined(self):
        return self._never


class _Proc:
    def __init__(self, rc=None):
        self.rc = rc

    def poll(self):
        return self.rc


def _each(*procs) -> list:
    """A process per robot, as ``up`` pairs them: ([robot], process)."""
    return [([i], p) for i, p in enumerate(procs, 1)]


def _thread(alive: bool) -> threading.Thread:
    gate = threading.Event()
    t = threading.Thread(target=gate.wait, daemon=True)
    t.start()
    if not alive:
        gate.set()
        t.join()
    else:
        t.gate = gate  # type: ignore[attr-defined]
    return t


@pytest.mark.parametrize(
    "rc, why",
    [
        (1, "agent 2 exited with code 1"),
        (-9, "agent 2 killed by SIGKILL"),
        (0, "agent 2 exited normally"),
    ],
)
def test_an_agent_that_exits_before_the_run_ended_fails_the_whole(rc, why):
    world = _thread(alive=True)
    with pytest.raises(PartFailed, match=why + " before the run ended"):
        _watch(world, [], _Node(), _each(_Proc(), _Proc(rc), _Proc()))
    world.gate.set()


def test_a_process_of_several_agents_that_exits_names_them_all():
    world = _thread(alive=True)
    agents = [([1, 2, 3], _Proc()), ([4, 5], _Proc(-9))]
    with pytest.raises(PartFailed, match="the agents 4-5 killed by SIGKILL before the run ended"):
        _watch(world, [], _Node(), agents)
    world.gate.set()


def test_agents_that_end_with_their_run_are_no_failure():
    world = _thread(alive=False)
    _watch(world, [], _Node(status="ended"), _each(_Proc(0), _Proc(0)))  # returns: the run ended


def test_an_agent_that_never_joined_fails_the_whole_once_the_world_starts_without_it():
    world = _thread(alive=True)
    with pytest.raises(PartFailed, match="agents 1, 3 did not join within 120 s"):
        _watch(world, [], _Node(never=[1, 3]), _each(_Proc(), _Proc(), _Proc()))
    world.gate.set()
    # while the world still waits for it, it is not late yet: the watch goes on to the end
    waiting = _thread(alive=True)
    threading.Timer(0.6, waiting.gate.set).start()
    _watch(waiting, [], _Node(status="waiting", never=[1]), _each(_Proc()))
    assert not waiting.is_alive()


def test_a_world_loop_that_raised_fails_the_whole():
    world = _thread(alive=False)
    with pytest.raises(PartFailed, match="the world stopped: RuntimeError: bus gone"):
        _watch(world, [RuntimeError("bus gone")], _Node(), _each(_Proc()))
