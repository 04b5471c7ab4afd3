"""Helpers the tests share: synthetic sensor frames and peers for the agent's unit tests, an agent
placed by hand, short world runs, a world node's clock moved by the test, a busy machine
(``cpu_load``) and a faulty network link (``FaultyLink``)."""

from __future__ import annotations

import contextlib
import fcntl
import math
import queue
import socket
import subprocess
import sys
import threading
import time

import pytest

import twin.world.node
from robot_agent import RobotAgent
from twin.launch.runner import _die_with_parent  # a hog dies with the test process
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Act, Peer, ReplayStatus, SenseFrame
from twin.world.world import World

# --- synthetic frames: a robot that senses nothing unless told ---------------------------------


def sense_frame(tick: int = 0, **fields) -> SenseFrame:
    """Robot 1's frame at ``tick``: alive, idle, full battery, no contact, nobody heard;
    ``fields`` override any of it."""
    d = dict(
        tick=tick,
        t=tick * P.DT,
        robot=1,
        alive=True,
        proximity_m=[1.0] * 7,
        heading_rad=0.0,
        wheel_mps=[0.0, 0.0],
        battery=1.0,
        payload=0.0,
        tool_contact=False,
        excavating=False,
        power=[0.0, 0.0, P.SENSING_POWER, 0.0],
        rb=[],
        charging=False,
        maintenance=[],
        serviced=[],
        waiting_operator=False,
        recall=False,
        peers_expected=[],
    )
    d.update(fields)
    return SenseFrame(**d)


# --- an agent on synthetic frames --------------------------------------------------------------

CFG = RunConfig()


def frame_at(tick: int, xy, heading: float = 0.0, others=None, **kw) -> SenseFrame:
    """Robot 1 at ``xy``: hears the beacon (within range) and ``others`` ({id: (x, y)}) exactly;
    the beacon hears it back (equal ranges) unless ``beacon_heard`` says otherwise."""
    rb = []
    near_beacon = math.hypot(*xy) < P.D_MAX
    kw.setdefault("beacon_heard", near_beacon)
    emitters = ([(0, P.BEACON_XY)] if near_beacon else []) + sorted((others or {}).items())
    for j, (ox, oy) in emitters:
        dx, dy = ox - xy[0], oy - xy[1]
        b = math.atan2(dy, dx) - heading
        rb.append([j, math.hypot(dx, dy), (b + math.pi) % (2.0 * math.pi) - math.pi])
    return sense_frame(tick, heading_rad=heading, rb=rb, **kw)


def peer_at(robot: int, xy, state: str = "to_face", hops: int = 1) -> Peer:
    return Peer(0, robot, xy[0], xy[1], 0.0, True, hops, [1], state, [], 1.0)


def heard_peer(robot: int, heard: list, tick: int = 0, state: str = "to_face") -> Peer:
    return Peer(tick, robot, 1.0, 0.0, 0.0, True, 1, heard, state, [], 1.0)


def agent_at(xy, heading: float = 0.0, config: RunConfig = CFG) -> RobotAgent:
    """Robot 1, believing (correctly) that it is at ``xy``."""
    a = RobotAgent(1, config)
    a.localisation.reset_pose(*xy)
    return a


def run_at(a: RobotAgent, xy, steps: int, tick0: int = 0, heading=0.0, peers=None, **kw):
    out = None
    for k in range(steps):
        out = a.step(frame_at(tick0 + k, xy, heading, **kw), peers or {})
    return out


def forward(act: Act) -> float:
    return 0.5 * (act.wheel_mps[0] + act.wheel_mps[1])


# --- the world, stepped by hand ----------------------------------------------------------------


def act(
    robot,
    wl=0.0,
    wr=None,
    *,
    excavate=False,
    deposit=False,
    charge=False,
    request=(),
    localised=True,
):
    return Act(
        tick=0,
        robot=robot,
        wheel_mps=[float(wl), float(wl if wr is None else wr)],
        excavate=excavate,
        deposit=deposit,
        charge=charge,
        maintenance_request=list(request),
        localised=localised,
        state="test",
    )


def world(**kw) -> World:
    w = World(RunConfig(**kw))
    w.reset()
    return w


def run_world(w, acts, steps):
    frames = None
    for _ in range(steps):
        frames = w.step(acts)
    return frames


def stand(world: World, frames, seconds: float, wheels, state: str) -> dict:
    """Robot 1 commands ``wheels`` in ``state``; the others stand at their slots depositing."""
    for _ in range(round(seconds / P.DT)):
        acts = {
            r: Act(
                f.tick,
                r,
                list(wheels) if r == 1 else [0.0, 0.0],
                False,
                False,
                False,
                [],
                True,
                state if r == 1 else "deposit",
            )
            for r, f in frames.items()
        }
        frames = world.step(acts)
    return world.results()


# --- a world node's clock ----------------------------------------------------------------------


class WorldClock:
    """The world node's clock, moved only by the node's own pacing sleeps (and by the test).

    Installed as ``twin.world.node.time``. Once started, the time the node computes between two
    sleeps costs nothing on this clock, so what the node does per second of its clock (ticks
    stepped, sleeps taken) is the same on an idle machine and on a loaded one. The sleeps still
    take their time for real, so agents on the bus keep up as with the real clock. Until
    :meth:`start` (``started=False``) it is the real clock.
    """

    def __init__(self, monkeypatch: pytest.MonkeyPatch, *, started: bool = True):
        self._lock = threading.Lock()
        self.now = time.monotonic()
        self.started = started
        self.sleeps: list[float] = []  # the node's pacing sleeps since the start
        monkeypatch.setattr(twin.world.node, "time", self)

    def start(self) -> None:
        with self._lock:
            self.now, self.started = time.monotonic(), True

    def monotonic(self) -> float:
        if not self.started:
            return time.monotonic()
        with self._lock:
            return self.now

    def sleep(self, seconds: float) -> None:
        if self.started:
            with self._lock:
                self.now += seconds
                self.sleeps.append(seconds)
        time.sleep(seconds)

    def advance(self, seconds: float) -> None:
        """Time passes on the node's clock without the node (e.g. a long pause)."""
        with self._lock:
            self.now += seconds


# --- a busy machine: bounded CPU hogs for the length of one test --------------------------------

_HOG = "import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end:\n    pass\n"


#: the test process's share of the machine (tests/conftest.py): ``(machine, turnstile)``, two
#: lock files; every running test holds ``machine`` shared, one that loads the machine holds
#: it exclusively, and ``turnstile`` gives that one its turn (below)
MACHINE_LOCK: list[tuple[int, int] | None] = [None]


@contextlib.contextmanager
def open_machine_locks(base):
    """The two lock files under ``base`` (a directory every test process of a run shares), as
    the ``(machine, turnstile)`` descriptors of ``MACHINE_LOCK``; closed on leaving."""
    with open(base / "machine.lock", "a") as m, open(base / "machine.turnstile", "a") as t:
        yield m.fileno(), t.fileno()


def share_machine(locks: tuple[int, int]) -> None:
    """A test's shared hold on the machine, taken through the turnstile. ``flock`` prefers no
    one: a test waiting to hold the machine alone waited while the other workers' tests kept
    taking it shared, once for 100 s of a 370 s run, its worker idle. Through the turnstile,
    which the waiting test holds, no new test starts until it has had its turn."""
    machine, turnstile = locks
    fcntl.flock(turnstile, fcntl.LOCK_EX)
    try:
        fcntl.flock(machine, fcntl.LOCK_SH)
    finally:
        fcntl.flock(turnstile, fcntl.LOCK_UN)


@contextlib.contextmanager
def machine_alone():
    """The machine for this test alone: the running tests of other workers end first, and no
    new one starts until the block is left. (Our own shared hold is let go first: two tests
    wanting the machine alone would otherwise each wait for the other's.)"""
    locks = MACHINE_LOCK[0]
    if locks is None:
        yield
        return
    machine, turnstile = locks
    fcntl.flock(machine, fcntl.LOCK_UN)
    fcntl.flock(turnstile, fcntl.LOCK_EX)
    try:
        fcntl.flock(machine, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(machine, fcntl.LOCK_SH)  # (shared again: the rest of our test)
    finally:
        fcntl.flock(turnstile, fcntl.LOCK_UN)


@contextlib.contextmanager
def cpu_load(hogs: int = 8, seconds: float = 240.0):
    """``hogs`` busy processes at the tests' own priority (a load average of about ``hogs``
    beside whatever runs), for the block; each also ends by itself after ``seconds`` and dies
    with the test process, so a crashed test leaves no hog behind. The block first waits until
    the tests of other workers are done, and holds theirs off (only the loaded test is
    measured under load)."""
    with machine_alone(), cpu_hogs(hogs, seconds) as procs:
        yield procs


@contextlib.contextmanager
def cpu_hogs(hogs: int, seconds: float):
    """The hogs alone (``cpu_load`` without taking the machine)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _HOG.format(s=seconds)],
            stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent,
        )
        for _ in range(hogs)
    ]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


# --- a faulty network: a TCP proxy that delays, or cuts, what passes through ---------------------


class FaultyLink:
    """A loopback TCP proxy to ``target`` (``tcp/HOST:PORT``) whose clients connect to
    :attr:`endpoint`. Every chunk is forwarded ``delay_s`` late (each direction); while
    :meth:`partition` holds, nothing passes either way (bytes wait, as on a cut cable with TCP
    retrying, and zenoh's lease runs out on both sides). Without netem (this kernel has none),
    the faults a userspace proxy can make: delay and partition, not packet loss."""

    def __init__(self, target: str, delay_s: float = 0.0):
        import socket

        self.target = target.removeprefix("tcp/").rsplit(":", 1)
        self.delay_s = delay_s
        self._open = threading.Event()
        self._open.set()
        self._closed = False
        self._server = socket.create_server(("127.0.0.1", 0))
        self.endpoint = f"tcp/127.0.0.1:{self._server.getsockname()[1]}"
        self._socks: list = []
        threading.Thread(target=self._accept, daemon=True).start()

    def partition(self, seconds: float) -> None:
        """Cut the link for ``seconds`` (blocks), then heal it."""
        self._open.clear()
        time.sleep(seconds)
        self._open.set()

    def close(self) -> None:
        self._closed = True
        self._open.set()
        for s in [self._server, *self._socks]:
            with contextlib.suppress(OSError):
                s.close()

    def _accept(self) -> None:
        import socket

        while not self._closed:
            try:
                client, _ = self._server.accept()
            except OSError:
                return  # closed
            try:
                upstream = socket.create_connection((self.target[0], int(self.target[1])))
            except OSError:
                # the router is not up yet (agents start first): this client retries, and the
                # link must still be here for it (it once stopped accepting, and the agents of
                # a whole run never joined)
                client.close()
                continue
            self._socks += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                q: queue.Queue = queue.Queue()
                threading.Thread(target=self._read, args=(a, q), daemon=True).start()
                threading.Thread(target=self._write, args=(b, q), daemon=True).start()

    def _read(self, sock, q) -> None:
        while True:
            try:
                data = sock.recv(65536)
            except OSError:
                data = b""
            q.put((time.monotonic() + self.delay_s, data))
            if not data:
                return

    def _write(self, sock, q) -> None:
        import socket

        while True:
            due, data = q.get()
            if (wait := due - time.monotonic()) > 0:
                time.sleep(wait)
            self._open.wait()  # a partition holds everything until it heals
            try:
                if not data:
                    sock.shutdown(socket.SHUT_WR)
                    return
                sock.sendall(data)
            except OSError:
                return


class LossyUdpLink:
    """A loopback UDP relay to ``target`` (``udp/HOST:PORT``) whose clients connect to
    :attr:`endpoint`, dropping each datagram with probability ``loss`` (each direction, drawn
    from ``seed``). Zenoh's UDP link is best effort, so what is dropped is lost to the
    application, as over a lossy radio: the userspace stand-in for ``tc netem loss``, which
    this kernel lacks. :attr:`dropped` and :attr:`passed` count datagrams."""

    def __init__(self, target: str, loss: float, seed: int = 0):
        import random
        import socket

        host, port = target.removeprefix("udp/").rsplit(":", 1)
        self.target = (host, int(port))
        self.loss = loss
        self.dropped = self.passed = 0
        self._random = random.Random(seed)
        self._lock = threading.Lock()
        self._closed = False
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", 0))
        self._front.settimeout(0.2)
        self.endpoint = f"udp/127.0.0.1:{self._front.getsockname()[1]}"
        self._upstream: dict[tuple, socket.socket] = {}  # one relay socket per client address
        threading.Thread(target=self._from_clients, daemon=True).start()

    def close(self) -> None:
        self._closed = True
        for s in [self._front, *self._upstream.values()]:
            with contextlib.suppress(OSError):
                s.close()

    def _keep(self) -> bool:
        with self._lock:
            keep = self._random.random() >= self.loss
            if keep:
                self.passed += 1
            else:
                self.dropped += 1
            return keep

    def _from_clients(self) -> None:
        import socket

        while not self._closed:
            try:
                data, client = self._front.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            up = self._upstream.get(client)
            if up is None:
                up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                up.bind(("127.0.0.1", 0))
                up.settimeout(0.2)
                self._upstream[client] = up
                threading.Thread(target=self._to_client, args=(up, client), daemon=True).start()
            if self._keep():
                with contextlib.suppress(OSError):
                    up.sendto(data, self.target)

    def _to_client(self, up, client) -> None:
        while not self._closed:
            try:
                data, _ = up.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if self._keep():
                with contextlib.suppress(OSError):
                    self._front.sendto(data, client)


# --- messages ------------------------------------------------------------------------------------


def replay_status(**fields) -> ReplayStatus:
    """A valid ``ReplayStatus`` (a replay 10 s into 60 s, playing at 2x), ``fields`` changed."""
    d = dict(paused=False, speed=2.0, position_s=10.0, duration_s=60.0, t=10.0, messages=5,
             total=100, loop=False, done=False)  # fmt: skip
    return ReplayStatus(**{**d, **fields})
