"""Multi-host for real: router and world in one network namespace, the agents in another.

Two namespaces joined by a veth pair on a random 10.x.y.0/30 subnet stand for two machines;
the processes are the shipped ``swarm-twin`` commands with the shipped multi-host configs
(user/password login, access control on). A short lockstep run there must give the same results
file, bit for bit, as the same run on one host with ``swarm-twin run``. Needs root (``ip netns``);
skips otherwise. :func:`deployed_run` is also used by tests/system/test_deploy.py on plain loopback.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MULTI = ROOT / "deploy" / "multi-host"
CLI = [sys.executable, "-m", "twin.launch"]
#: 3 robots, 30 simulated seconds, lockstep: about 10 s of wall time on an idle machine.
RUN_ARGS = [
    "--robots",
    "3",
    "--duration",
    "30",
    "--clock",
    "lockstep",
    "--seed",
    "3",
    "--scenario",
    "combined",
    "--run-id",
    "netns",
]
RUN_TIMEOUT_S = 240.0


def sh(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=30)


def credentials(tmp: Path, robots: int) -> tuple[Path, dict[str, Path]]:
    """The shipped script's credentials: the router's list and one password file per user."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl not installed: make-credentials.sh needs it")
    out = tmp / "credentials.d"
    p = subprocess.run(
        ["sh", str(MULTI / "make-credentials.sh"), str(out), str(robots)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    users = ["world", "dashboard", "operator", *[f"robot{r}" for r in range(1, robots + 1)]]
    return out / "credentials", {u: out / u for u in users}


class Processes:
    """Started processes, each in its own process group; all killed on close."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "w")
        p = subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        log.close()
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def logs(self) -> str:
        return "\n".join(
            f"--- {n} (rc {p.poll()}):\n{self.log(n)[-3000:]}" for n, p in self.procs.items()
        )

    def wait_for_line(self, name: str, text: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log(name):
                return
            if self.procs[name].poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{name} never printed {text!r}\n{self.logs()}")

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for p in self.procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


def deployed_run(
    tmp: Path,
    host: str,
    port: int,
    robots: int = 3,
    router_ns: list[str] = (),
    agents_ns: list[str] = (),
) -> dict:
    """Router and world (prefixed by ``router_ns``), agents (``agents_ns``), shipped configs."""
    creds, passwords = credentials(tmp, robots)
    endpoint = f"tcp/{host}:{port}"
    out = tmp / "deployed.json"
    procs = Processes(tmp)
    try:
        router = procs.start(
            "router",
            [
                *router_ns,
                *CLI,
                "router",
                "-c",
                str(MULTI / "router.json5"),
                "--credentials",
                str(creds),
                "-l",
                endpoint,
            ],
        )
        procs.wait_for_line("router", "listening on")
        for r in range(1, robots + 1):
            procs.start(
                f"agent{r}",
                [
                    *agents_ns,
                    *CLI,
                    "agent",
                    "--id",
                    str(r),
                    "--run-id",
                    "netns",
                    "-c",
                    str(MULTI / "agent.json5"),
                    "-e",
                    endpoint,
                    "--user",
                    f"robot{r}",
                    "--password-file",
                    str(passwords[f"robot{r}"]),
                ],
            )
        world = procs.start(
            "world",
            [
                *router_ns,
                *CLI,
                "world",
                *RUN_ARGS,
                "-q",
                "--out",
                str(out),
                "-c",
                str(MULTI / "world.json5"),
                "-e",
                endpoint,
                "--user",
                "world",
                "--password-file",
                str(passwords["world"]),
            ],
        )
        try:
            rc = world.wait(timeout=RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"the world did not finish in {RUN_TIMEOUT_S} s\n{procs.logs()}"
            ) from None
        assert rc == 0, procs.logs()
        assert "starting without agents" not in procs.log("world"), procs.logs()
        for r in range(1, robots + 1):  # agents leave once they hear the run ended
            agent = procs.procs[f"agent{r}"]
            try:
                agent.wait(timeout=30)
            except subprocess.TimeoutExpired:
                raise AssertionError(f"agent {r} did not leave\n{procs.logs()}") from None
        router.send_signal(signal.SIGTERM)
        assert router.wait(timeout=15) == 0, procs.logs()
        return json.loads(out.read_text())
    finally:
        procs.close()


def single_host_run(tmp: Path) -> dict:
    out = tmp / "single.json"
    p = subprocess.run(
        [*CLI, "run", *RUN_ARGS, "-q", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    assert p.returncode == 0, p.stderr
    return json.loads(out.read_text())


class Namespaces:
    """Two network namespaces joined by a veth pair; deleted (with the pair) on close."""

    def __init__(self):
        tag = f"{os.getpid() % 100000}{random.randrange(1000):03d}"
        self.a, self.b = f"sta{tag}", f"stb{tag}"
        net = f"10.{random.randrange(256)}.{random.randrange(256)}"
        host = random.randrange(64) * 4  # a /30: network, A, B, broadcast
        self.addr_a, self.addr_b = f"{net}.{host + 1}", f"{net}.{host + 2}"
        self.created: list[str] = []

    def setup(self) -> None:
        for ns in (self.a, self.b):
            self._ok(sh("ip", "netns", "add", ns))
            self.created.append(ns)
        va, vb = f"v{self.a}", f"v{self.b}"
        self._ok(sh("ip", "link", "add", va, "type", "veth", "peer", "name", vb))
        for ns, dev, addr in ((self.a, va, self.addr_a), (self.b, vb, self.addr_b)):
            self._ok(sh("ip", "link", "set", dev, "netns", ns))
            self._ok(sh("ip", "-n", ns, "addr", "add", f"{addr}/30", "dev", dev))
            self._ok(sh("ip", "-n", ns, "link", "set", dev, "up"))
            self._ok(sh("ip", "-n", ns, "link", "set", "lo", "up"))

    def exec(self, ns: str) -> list[str]:
        return ["ip", "netns", "exec", ns]

    @staticmethod
    def _ok(p: subprocess.CompletedProcess) -> None:
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(p.args)}: {p.stderr.strip()}")

    def close(self) -> None:
        for ns in self.created:  # deleting a namespace deletes its end of the pair, and so both
            sh("ip", "netns", "del", ns)


def namespaces_or_skip() -> Namespaces:
    if sys.platform != "linux" or shutil.which("ip") is None:
        pytest.skip("multi-namespace test needs Linux with iproute2 (`ip netns`)")
    if os.geteuid() != 0:
        pytest.skip(
            "multi-namespace test needs root to create network namespaces "
            "(`sudo .venv/bin/python -m pytest tests/system/test_netns.py`)"
        )
    ns = Namespaces()
    try:
        ns.setup()
    except RuntimeError as e:
        ns.close()
        pytest.skip(f"cannot create network namespaces here: {e}")
    return ns


def test_router_and_world_in_one_namespace_agents_in_another_equal_one_host(tmp_path):
    ns = namespaces_or_skip()
    try:
        if shutil.which("ping"):
            reach = sh(*ns.exec(ns.b), "ping", "-c", "1", "-W", "5", ns.addr_a)
            assert reach.returncode == 0, reach.stdout + reach.stderr
        deployed = deployed_run(
            tmp_path, ns.addr_a, 7447, router_ns=ns.exec(ns.a), agents_ns=ns.exec(ns.b)
        )
    finally:
        ns.close()
    single = single_host_run(tmp_path)
    print(
        f"namespaces {ns.a} ({ns.addr_a}: router, world) / {ns.b} ({ns.addr_b}: agents): "
        f"blocks {deployed['blocks_excavated']}, power {deployed['power_consumed_pct']:.3f} %, "
        f"ticks {deployed['ticks']}"
    )
    assert deployed["ticks"] > 0
    assert json.dumps(deployed, sort_keys=True) == json.dumps(single, sort_keys=True)
    listed = sh("ip", "netns", "list").stdout
    assert ns.a not in listed and ns.b not in listed
