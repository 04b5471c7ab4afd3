"""Record and replay: a run's bus into MCAP and back onto a real zenoh bus, metrics unchanged."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

import twin.launch.replay
from tests.json_schema_check import violations
from twin.experiments.files import dumps_result
from twin.launch.record_channels import FOXGLOVE, LIVELINESS, wire_class
from twin.launch.recording import Recording, ReplayError
from twin.launch.replay import Replay
from twin.protocol import wire
from twin.protocol.json_schema import incomplete
from twin.protocol.transport import free_tcp_endpoint, zenoh_config

# one worker runs the whole module: its tests share module fixtures
pytestmark = pytest.mark.xdist_group("record")

CLI = [sys.executable, "-m", "twin.launch"]
ROBOTS = 3
DURATION = 10.0


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def _normal(d: dict) -> dict:
    """The results as the results file holds them (tuples as lists, canonical floats)."""
    return json.loads(dumps_result(d))


def _summary(path: Path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary()


def _bus_messages(path: Path) -> int:
    summary = _summary(path)
    counts = summary.statistics.channel_message_counts
    return sum(
        counts.get(cid, 0)
        for cid, c in summary.channels.items()
        if c.metadata.get("kind") != FOXGLOVE
    )


def _recorded(path: Path) -> tuple[dict[str, list[bytes]], list[tuple[str, int, str]]]:
    """Payloads per data topic in order (as they were on the bus: JSON back to msgpack), and
    the liveliness records (topic, time, data); the Foxglove scene's channels left out."""
    data: dict[str, list[bytes]] = defaultdict(list)
    alive = []
    with open(path, "rb") as f:
        for _s, channel, message in make_reader(f).iter_messages(log_time_order=False):
            kind = channel.metadata.get("kind")
            if kind == LIVELINESS:
                alive.append((channel.topic, message.log_time, message.data.decode()))
            elif kind != FOXGLOVE:
                data[channel.topic].append(Recording.payload(channel, message.data))
    return data, alive


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A short lockstep run in one process, recorded: (mcap path, results, run id)."""
    d = tmp_path_factory.mktemp("rec")
    run_id = f"rec{os.getpid()}"
    mcap, out = d / "run.mcap", d / "run.json"
    r = _cli(
        "run",
        "--in-process",
        "--robots",
        str(ROBOTS),
        "--duration",
        str(DURATION),
        "--seed",
        "3",
        "--scenario",
        "combined",
        "--run-id",
        run_id,
        "--record",
        str(mcap),
        "--out",
        str(out),
        "-q",
    )
    assert r.returncode == 0, r.stderr
    assert not [p for p in d.iterdir() if p.name.endswith(".tmp")], "temporary file left"
    return mcap, json.loads(out.read_text()), run_id


class Listener:
    """A client on the replay's router: every sample and liveliness change under a root."""

    def __init__(self, endpoint: str, root: str):
        self.session = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        self.lock = threading.Lock()
        self.samples: list[tuple[str, bytes]] = []
        self.alive: list[tuple[str, bool]] = []
        self.root = root
        self._subs = [
            self.session.declare_subscriber(f"{root}/world/**", self._on),
            self.session.declare_subscriber(f"{root}/robot/**", self._on),
            self.session.liveliness().declare_subscriber(f"{root}/alive/**", self._on_alive),
        ]

    def _on(self, s: zenoh.Sample) -> None:
        with self.lock:
            self.samples.append((str(s.key_expr), s.payload.to_bytes()))

    def _on_alive(self, s: zenoh.Sample) -> None:
        with self.lock:
            self.alive.append((str(s.key_expr), s.kind == zenoh.SampleKind.PUT))

    def count(self) -> int:
        with self.lock:
            return len(self.samples)

    def command(
        self, action: str, speed: float = 1.0, payload: bytes | None = None, timeout: float = 30.0
    ) -> wire.ReplayStatus:
        """Send a ReplayCommand, retrying until the replay answers (the link may be coming up)."""
        body = payload if payload is not None else wire.ReplayCommand(action, speed).to_msgpack()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for reply in self.session.get(f"{self.root}/replay/cmd", payload=body, timeout=5.0):
                if reply.ok is not None:
                    return wire.decode(wire.ReplayStatus, reply.ok.payload.to_bytes())
            time.sleep(0.1)
        raise AssertionError("the replay never answered on replay/cmd")

    def get(self, leaf: str, payload: bytes | None = None) -> bytes:
        for reply in self.session.get(f"{self.root}/{leaf}", payload=payload, timeout=10.0):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        raise AssertionError(f"no reply on {leaf}")

    def wait_for(self, n: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.count() < n and time.monotonic() < deadline:
            time.sleep(0.05)

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.session.close()


def test_recording_has_every_channel_and_the_results(recorded):
    mcap, results, run_id = recorded
    root = wire.Keys(run_id).root
    summary = _summary(mcap)
    topics = {c.topic: c for c in summary.channels.values()}
    counts = {
        summary.channels[cid].topic: n
        for cid, n in summary.statistics.channel_message_counts.items()
    }
    for r in range(1, ROBOTS + 1):
        for leaf, cls in (
            ("sense", "SenseFrame"),
            ("act", "Act"),
            ("peer", "Peer"),
            ("state", "AgentState"),
        ):
            c = topics[f"{root}/robot/{r}/{leaf}"]
            assert c.message_encoding == "json"
            assert summary.schemas[c.schema_id].name == cls
            assert summary.schemas[c.schema_id].encoding == "jsonschema"
        assert topics[f"{root}/alive/robot/{r}"].metadata["kind"] == LIVELINESS
    for leaf, cls in (
        ("world/state", "WorldState"),
        ("world/events", "Event"),
        ("world/run", "RunInfo"),
        ("world/results", "RunResults"),
    ):
        assert summary.schemas[topics[f"{root}/{leaf}"].schema_id].name == cls
    assert counts[f"{root}/world/results"] == 1
    assert counts[f"{root}/world/state"] == results["ticks"] // 10

    data, alive = _recorded(mcap)
    for r in range(1, ROBOTS + 1):
        # lockstep: a frame and an answer for every tick (a frame an agent was slow to answer
        # is sent again after 0.1 s, and answered again: node_lockstep's resend)
        for leaf, cls in (("sense", wire.SenseFrame), ("act", wire.Act)):
            ticks = [wire.decode(cls, p).tick for p in data[f"{root}/robot/{r}/{leaf}"]]
            assert set(ticks) == set(range(results["ticks"])) and ticks == sorted(ticks), leaf
    got = wire.decode(wire.RunResults, data[f"{root}/world/results"][0])
    assert _normal(got.results) == results
    for payload in data[f"{root}/robot/2/sense"][:50]:  # the payloads are the wire's own
        assert wire.decode(wire.SenseFrame, payload, robot=2).robot == 2
    assert (f"{root}/alive/world", json.dumps({"alive": True})) in [(k, d) for k, _, d in alive]
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        times = defaultdict(list)
        for _s, c, m in reader.iter_messages(log_time_order=False):
            times[c.topic].append(m.log_time)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    for topic, ts in times.items():  # each topic's messages in simulated time, never back
        assert ts == sorted(ts), topic
    assert meta["swarm-twin"]["root"] == root and meta["swarm-twin"]["run"] == run_id


def test_foxglove_opens_and_decodes_the_recording(recorded):
    """Issue 16: every channel JSON with a complete JSON Schema, times in simulated time, the
    scene in Foxglove's schemas; a generic reader (no decoder of ours) decodes every message,
    and each satisfies its channel's schema (strictly: no field the schema leaves out)."""
    mcap, results, run_id = recorded
    summary = _summary(mcap)
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}
    schemas = {}
    for sid, schema in summary.schemas.items():
        assert schema.encoding == "jsonschema"
        schemas[sid] = json.loads(schema.data)
        assert incomplete(schemas[sid]) == [], schema.name
        assert schemas[sid]["title"] == schema.name
    stats = summary.statistics
    assert stats.message_end_time - stats.message_start_time >= 9.9e9  # 10 simulated s
    assert stats.message_end_time == round(results["sim_time_s"] * 1e9)
    names = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert names["/scene/robots"] == names["/scene/soil"] == names["/scene/site"]
    assert names["/scene/robots"] == "foxglove.SceneUpdate"
    assert names["/tf"] == "foxglove.FrameTransforms" and names["/log"] == "foxglove.Log"
    seen: dict[str, int] = defaultdict(int)
    bad: list[str] = []
    with open(mcap, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            value = json.loads(message.data)
            seen[channel.topic] += 1
            if seen[channel.topic] <= 50:  # (the strict check is slow; 50 of each topic)
                bad += violations(value, schemas[schema.id], channel.topic)
    assert bad == []
    assert sum(seen.values()) == stats.message_count
    root = wire.Keys(run_id).root
    assert seen["/scene/robots"] == seen["/tf"] == seen[f"{root}/world/state"]
    assert seen["/log"] == seen[f"{root}/world/events"]


def test_a_msgpack_recording_of_before_json_still_replays_exactly():
    """A recording made before Foxglove-readable ones (msgpack channels, wall-clock times)
    replays as it did: every payload on its key, byte for byte, and the recorded results."""
    old = Path(__file__).parents[1] / "twin" / "launch" / "data" / "msgpack-recording.mcap"
    results = json.loads(old.with_suffix(".json").read_text())
    summary = _summary(old)
    assert {c.message_encoding for c in summary.channels.values()} == {"msgpack", "json"}
    data, _ = _recorded(old)
    with _replaying(old, speed=0.0, paused=True) as (recording, _, replay, thread, listener):
        assert recording.total == summary.statistics.message_count
        listener.command("status")  # answered: our subscriptions are in place
        listener.command("resume")
        thread.join(timeout=120)
        expected = sum(len(v) for v in data.values())
        listener.wait_for(expected, timeout=60)
        with listener.lock:
            got: dict[str, list[bytes]] = defaultdict(list)
            for key, payload in listener.samples:
                got[key].append(payload)
    assert replay.sent == recording.total
    assert {k: got[k] for k in data} == dict(data)
    root = wire.Keys("oldrec").root
    replayed = wire.decode(wire.RunResults, got[f"{root}/world/results"][-1]).results
    assert _normal(replayed) == results


def test_replayed_run_has_the_recorded_final_metrics(recorded):
    """The CLI replays the file onto a loopback router; a client rebuilds the final metrics."""
    mcap, results, run_id = recorded
    root = wire.Keys(run_id).root
    data, _ = _recorded(mcap)
    expected = sum(len(v) for v in data.values())
    endpoint = free_tcp_endpoint()
    # --linger: a slow subscriber still gets the tail after the replay's end; stop ends it
    proc = subprocess.Popen(
        [
            *CLI,
            "replay",
            str(mcap),
            "--as-fast-as-possible",
            "--paused",
            "--linger",
            "300",
            "-l",
            endpoint,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    listener = None
    err = ""
    try:
        listener = Listener(endpoint, root)
        status = listener.command("status")  # answered: our subscriptions are in place
        assert status.paused and status.messages == 0
        assert status.total == _bus_messages(mcap)  # (the Foxglove scene's are not replayed)
        time.sleep(0.3)
        assert listener.count() == 0, "a paused replay published"
        assert not listener.command("resume").paused
        listener.wait_for(expected, timeout=180)
        stop = wire.ReplayCommand("stop").to_msgpack()
        list(listener.session.get(f"{root}/replay/cmd", payload=stop, timeout=5.0))
        out, err = proc.communicate(timeout=120)  # well before the 300 s linger
        assert proc.returncode == 0, err
        assert f"replayed {status.total} of {status.total} messages" in out
        assert "replay" in err and "done" in err  # progress on stderr
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    got: dict[str, list[bytes]] = defaultdict(list)
    with listener.lock:
        for key, payload in listener.samples:
            if not key.endswith("/replay/status"):
                got[key].append(payload)
        alive = list(listener.alive)
    listener.close()
    # every message, on its key, in its order, byte for byte
    counts = {k: (len(got.get(k, ())), len(v)) for k, v in data.items()}
    short = {k: c for k, c in counts.items() if c[0] != c[1]}
    assert not short, f"(received, recorded) per key: {short}; replay said: {err}"
    assert set(got) == set(data)
    for key in data:
        assert (
            hashlib.sha256(b"".join(got[key])).digest()
            == hashlib.sha256(b"".join(data[key])).digest()
        ), key
    # the final metrics: the replayed RunResults and the last ground truth
    replayed = wire.decode(wire.RunResults, got[f"{root}/world/results"][-1]).results
    assert _normal(replayed) == results
    last = wire.decode(wire.WorldState, got[f"{root}/world/state"][-1])
    assert last.metrics["blocks_excavated"] == results["blocks_excavated"]
    # the recorded processes came up, and went away when the replay ended
    assert (f"{root}/alive/world", True) in alive and (f"{root}/alive/world", False) in alive


class HandClock:
    """``twin.launch.replay``'s clock (``monotonic``, ``monotonic_ns``), moved only by the test."""

    def __init__(self):
        self.now_ns = time.monotonic_ns()

    def monotonic_ns(self) -> int:
        return self.now_ns

    def monotonic(self) -> float:
        return self.now_ns / 1e9

    def advance(self, seconds: float) -> None:
        self.now_ns += round(seconds * 1e9)


@contextmanager
def _replaying(mcap: Path, listen: bool = True, **replay_kw):
    """A replay of ``mcap`` stepping in a thread on a router of its own, and (``listen``) a
    :class:`Listener` on its key space; all of it stopped and closed on the way out."""
    recording = Recording(mcap)
    endpoint = free_tcp_endpoint()
    router = zenoh.open(zenoh_config(mode="router", listen=[endpoint]))
    replay = Replay(router, recording, **replay_kw)
    thread = threading.Thread(target=replay.run, daemon=True)
    thread.start()
    listener = Listener(endpoint, replay.keys.root) if listen else None
    try:
        yield recording, endpoint, replay, thread, listener
    finally:
        replay.stop()
        thread.join(timeout=10)
        if listener is not None:
            listener.close()
        router.close()
        recording.close()


def test_pause_resume_and_speed_over_the_control_key(recorded, monkeypatch):
    mcap, results, run_id = recorded
    with _replaying(mcap, speed=0.02, paused=True) as replaying:
        recording, _, replay, thread, listener = replaying
        s = listener.command("status")
        assert s.paused and s.speed == pytest.approx(0.02) and s.position_s == 0.0
        assert s.duration_s == pytest.approx(recording.duration_s)
        time.sleep(0.5)
        assert listener.count() == 0

        assert not listener.command("resume").paused
        listener.wait_for(1, timeout=30)
        assert listener.count() > 0

        paused = listener.command("toggle")
        assert paused.paused
        time.sleep(0.3)  # what was in flight arrives
        n = listener.count()
        time.sleep(1.0)
        assert listener.count() == n, "messages kept coming while paused"
        still = listener.command("status")
        assert still.paused and still.position_s == paused.position_s
        assert still.messages - paused.messages <= 1  # the one being sent when it paused

        # speed: the recording's clock runs at speed x the wall clock; the replay's wall clock
        # is moved by hand here, so that the machine's load cannot stretch or squeeze it
        clock = HandClock()
        monkeypatch.setattr(twin.launch.replay, "time", clock)
        listener.command("speed", speed=0.5)
        a = listener.command("resume")
        clock.advance(1.0)
        b = listener.command("status")
        assert b.speed == 0.5 and not b.paused
        assert b.position_s - a.position_s == pytest.approx(0.5, abs=1e-6)
        deadline = time.monotonic() + 30  # (only stops a hung replay)
        while b.messages == a.messages and time.monotonic() < deadline:
            time.sleep(0.05)
            b = listener.command("status")
        assert b.messages > a.messages  # it sends what those 0.5 s of recording hold
        assert b.position_s - a.position_s == pytest.approx(0.5, abs=1e-6)  # (still 0.5 s)
        listener.command("pause")
        monkeypatch.setattr(twin.launch.replay, "time", time)

        listener.command("speed", speed=0.0)  # as fast as possible to the end
        listener.command("resume")
        thread.join(timeout=180)
        assert not thread.is_alive()
        assert replay.sent == recording.total


def test_bad_commands_are_answered_not_obeyed(recorded):
    mcap, _, _ = recorded
    with _replaying(mcap, speed=1.0, paused=True) as replaying:
        recording, _, replay, thread, listener = replaying
        listener.command("status")
        for payload in (
            b"\xc1",
            wire.MaintainCommand(robot=1).to_msgpack(),
            msgpack_packb({"v": 1, "action": "rewind"}),
        ):
            s = listener.command("status", payload=payload)
            assert s.reason and s.paused
            if payload != b"\xc1":
                assert s.reason.startswith("ReplayCommand"), s.reason
        s = listener.command(
            "status", payload=msgpack_packb({"v": 1, "action": "speed", "speed": 5000.0})
        )
        assert "speed" in s.reason and s.speed == 1.0


def msgpack_packb(d: dict) -> bytes:
    import msgpack

    return msgpack.packb(d, use_bin_type=True)


def test_replay_under_another_run_id_answers_config_and_refuses_maintenance(recorded):
    mcap, results, run_id = recorded
    other = f"{run_id}-again"
    with _replaying(mcap, run_id=other, speed=0.0, paused=True) as replaying:
        recording, _, replay, thread, listener = replaying
        listener.command("status")
        info = wire.decode(wire.RunInfo, listener.get("world/config"))
        assert info.status == "waiting" and info.config["run_id"] == other
        assert info.config["robots"] == ROBOTS and info.config["seed"] == 3
        reply = wire.decode(
            wire.CommandReply,
            listener.get("world/cmd/maintain", wire.MaintainCommand(robot=1).to_msgpack()),
        )
        assert not reply.ok and "replay" in reply.reason
        # the world's run controls (a dashboard's pause and speed buttons) steer the replay
        for cmd, ok in (
            (wire.ControlCommand(action="speed", value=4.0), True),
            (wire.ControlCommand(action="speed", value=99.0), False),
            (wire.ControlCommand(action="reset"), False),
        ):
            reply = wire.decode(
                wire.CommandReply, listener.get("world/cmd/control", cmd.to_msgpack())
            )
            assert reply.ok == ok, reply.reason
        s = listener.command("status")
        assert s.speed == 4.0 and s.paused
        reply = wire.decode(
            wire.CommandReply,
            listener.get("world/cmd/control", wire.ControlCommand(action="resume").to_msgpack()),
        )
        assert reply.ok and not listener.command("status").paused
        listener.command("speed", speed=0.0)
        thread.join(timeout=180)
        assert not thread.is_alive()
        done = f"{wire.Keys(other).root}/world/results"
        deadline = time.monotonic() + 60  # the last messages may still be on their way
        while time.monotonic() < deadline and done not in {k for k, _ in listener.samples}:
            time.sleep(0.05)
        with listener.lock:
            keys = {k for k, _ in listener.samples}
        assert done in keys
        assert not any(k.startswith(wire.Keys(run_id).root + "/") for k in keys)
        runs = [
            wire.decode(wire.RunInfo, p) for k, p in listener.samples if k.endswith("/world/run")
        ]
        assert runs and all(r.config["run_id"] == other for r in runs)
        assert runs[-1].status == "ended"


def _start_long_recording(tmp_path: Path, name: str, run_id: str):
    target = tmp_path / name
    proc = subprocess.Popen(
        [
            *CLI,
            "run",
            "--in-process",
            "--robots",
            "3",
            "--duration",
            "3000",
            "--run-id",
            run_id,
            "--record",
            str(target),
            "-q",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    tmp = None
    while time.monotonic() < deadline and proc.poll() is None:
        tmps = list(tmp_path.glob(f".{name}.*.tmp"))
        if tmps and tmps[0].stat().st_size > 20_000:  # chunks are on disk: mid-run
            tmp = tmps[0]
            break
        time.sleep(0.1)
    assert tmp is not None, f"the recording never grew: {proc.poll()} {proc.stderr.read()}"
    assert not target.exists()
    return proc, target, tmp


def test_killed_recorder_leaves_no_partial_file(tmp_path, run_id):
    proc, target, tmp = _start_long_recording(tmp_path, "killed.mcap", run_id)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert not target.exists(), "a killed recorder left a file at the final path"
    assert tmp.exists()  # only its temporary file, which a replay refuses
    r = _cli("replay", str(tmp), "-q")
    assert r.returncode == 2
    assert str(tmp) in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_interrupted_run_leaves_a_complete_shorter_recording(tmp_path, run_id):
    proc, target, tmp = _start_long_recording(tmp_path, "stopped.mcap", run_id)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    # interrupted (and no abort at exit: twin.launch.commands.entry)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert target.exists() and not tmp.exists()
    summary = _summary(target)
    topics = {c.topic for c in summary.channels.values()}
    root = wire.Keys(run_id).root
    assert f"{root}/robot/1/sense" in topics
    assert f"{root}/world/results" not in topics  # the run did not end: no final metrics
    Recording(target).close()  # and a replay opens it


def test_multiprocess_run_records_the_agents_too(tmp_path, run_id):
    mcap, out = tmp_path / "mp.mcap", tmp_path / "mp.json"
    r = _cli(
        "run",
        "--robots",
        "2",
        "--duration",
        "5",
        "--seed",
        "1",
        "--run-id",
        run_id,
        "--record",
        str(mcap),
        "--out",
        str(out),
        "-q",
    )
    assert r.returncode == 0, r.stderr
    results = json.loads(out.read_text())
    data, _ = _recorded(mcap)
    root = wire.Keys(run_id).root
    for robot in (1, 2):  # published by the agent processes, heard on the world's router
        acts = [wire.decode(wire.Act, p).tick for p in data[f"{root}/robot/{robot}/act"]]
        assert set(acts) == set(range(results["ticks"]))  # (a resent frame: answered twice)
        assert len(data[f"{root}/robot/{robot}/peer"]) > 0
    got = wire.decode(wire.RunResults, data[f"{root}/world/results"][0]).results
    assert _normal(got) == results


def test_record_needs_a_bus(tmp_path):
    r = _cli(
        "run",
        "--in-process",
        "--transport",
        "direct",
        "--duration",
        "1",
        "--record",
        str(tmp_path / "x.mcap"),
    )
    assert r.returncode == 2 and "--record" in r.stderr and "direct" in r.stderr
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize(
    "content, why",
    [
        (None, "no such file"),
        (b"not an mcap file at all\n", "not a readable MCAP file"),
        ("half", "MCAP"),
        ("foreign", "not a swarm-twin recording"),
    ],
)
def test_replay_refuses_bad_files_in_one_line(tmp_path, recorded, content, why):
    path = tmp_path / "bad.mcap"
    if content == "half":
        whole = recorded[0].read_bytes()
        path.write_bytes(whole[: len(whole) // 2])
    elif content == "foreign":
        from mcap.writer import Writer

        with open(path, "wb") as f:
            w = Writer(f)
            w.start()
            ch = w.register_channel("/x", "json", 0)
            w.add_message(ch, log_time=1, data=b"{}", publish_time=1)
            w.finish()
    elif content is not None:
        path.write_bytes(content)
    r = _cli("replay", str(path), "-q", "-l", free_tcp_endpoint())
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and why in lines[0] and str(path) in lines[0], r.stderr
    with pytest.raises(ReplayError):
        Recording(path)


def test_wire_class_of_each_key():
    root = wire.Keys("r").root
    assert wire_class(root, f"{root}/robot/7/sense") is wire.SenseFrame
    assert wire_class(root, f"{root}/robot/7/state") is wire.AgentState
    assert wire_class(root, f"{root}/world/results") is wire.RunResults
    assert wire_class(root, f"{root}/world/nothing") is None
    assert wire_class(root, "elsewhere/robot/1/act") is None


def test_a_dashboard_bus_attaches_to_a_replay_and_pauses_it(recorded):
    """The dashboard's own bus client, on a replay: config, ground truth, agents, run controls."""
    from dashboard.bus import Bus

    mcap, results, run_id = recorded
    with _replaying(mcap, speed=0.05, paused=True, listen=False) as (
        recording,
        endpoint,
        replay,
        thread,
        _,
    ):
        client = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        bus = Bus(client, run_id)
        try:
            info = None
            deadline = time.monotonic() + 30
            while info is None and time.monotonic() < deadline:
                info = bus.fetch_run_info(timeout_s=2.0)
            assert info is not None and info.config["robots"] == ROBOTS
            assert bus.control(wire.ControlCommand(action="resume")).ok
            assert bus.wait_for(lambda s: s.world is not None and len(s.agents) == ROBOTS, 60)
            assert bus.control(wire.ControlCommand(action="pause")).ok
            assert replay.status().paused
            assert bus.control(wire.ControlCommand(action="speed", value=50.0)).ok
            assert bus.control(wire.ControlCommand(action="resume")).ok
            assert bus.wait_for(lambda s: s.run is not None and s.run.status == "ended", 120)
            snap = bus.store.snapshot()
            assert snap.world.metrics["blocks_excavated"] == results["blocks_excavated"]
        finally:
            bus.close()
            client.close()


@pytest.mark.parametrize("mode", ["in-memory", "router"])
def test_recorder_gets_every_message_put_before_it_closes(tmp_path, mode):
    """Zenoh hands samples to callbacks on its own threads, even on the publishing session:
    whatever was put before close() must still be in the file (the world's RunResults is)."""
    import msgpack

    from twin.launch.record import Recorder
    from twin.protocol.transport import in_memory_config

    keys = wire.Keys(f"flush{os.getpid()}")
    path = tmp_path / "burst.mcap"
    conf = (
        in_memory_config()
        if mode == "in-memory"
        else zenoh_config(mode="router", listen=[free_tcp_endpoint()])
    )
    sent = []
    with zenoh.open(conf) as session:
        rec = Recorder(session, path, keys)
        for i in range(3000):
            ev = wire.Event(tick=i, t=i * 0.01, kind="block_excavated", robot=1, detail="")
            sent.append(ev.to_msgpack())
            session.put(keys.world_events, sent[-1])
        # a payload JSON cannot give back exactly (a float32) is kept as it came
        results = wire.RunResults(results={"n": 3000}).to_msgpack()
        odd32 = msgpack.packb({"v": 1, "results": {"x": 0.5}}, use_single_float=True)
        session.put(keys.world_results, results)
        session.put(keys.world_results, odd32)
        rec.close()
    data, _ = _recorded(path)
    assert data[keys.world_events] == sent  # byte for byte, from JSON
    assert data[keys.world_results] == [results, odd32]
    summary = _summary(path)
    encodings = {
        c.message_encoding for c in summary.channels.values() if c.topic == keys.world_results
    }
    assert encodings == {"json", "msgpack"}
    assert f"{keys.root}/record/flush" not in data
