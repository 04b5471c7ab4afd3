"""A replay's seek (issue 17's timeline): from any instant, the bus as a subscriber had it there,
then the recording from there on, paused or playing; after the end too; a bad seek refused."""

from __future__ import annotations

import math
import os
import threading
import time

import pytest
import zenoh

from tests.system.test_record import ROBOTS, _cli, _replaying
from twin.launch.recording import Recording
from twin.launch.replay import Replay
from twin.protocol import wire
from twin.protocol.transport import zenoh_config

pytestmark = pytest.mark.xdist_group("replay-seek")

DURATION = 12.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A short lockstep run in one process, recorded: (mcap path, run id)."""
    d = tmp_path_factory.mktemp("seek")
    run_id = f"seek{os.getpid()}"
    mcap = d / "run.mcap"
    r = _cli(
        "run", "--in-process", "--robots", str(ROBOTS), "--duration", str(DURATION),
        "--seed", "5", "--scenario", "combined", "--run-id", run_id, "--record", str(mcap),
        "--out", str(d / "run.json"), "-q",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return mcap, run_id


def _after(listener, n: int) -> list[tuple[str, bytes]]:
    with listener.lock:
        return list(listener.samples[n:])


def _settle(listener, since: int, quiet_s: float = 0.5, timeout: float = 60.0) -> int:
    """Wait for samples after the first ``since``, then until none has come for ``quiet_s``;
    the number of samples then."""
    deadline = time.monotonic() + timeout
    while listener.count() == since:
        assert time.monotonic() < deadline, "nothing came"
        time.sleep(0.05)
    return _quiet(listener, quiet_s, deadline - time.monotonic())


def _quiet(listener, quiet_s: float = 1.0, timeout: float = 60.0) -> int:
    """Wait until no sample has come for ``quiet_s``; the number of samples then."""
    deadline = time.monotonic() + timeout
    n = listener.count()
    while time.monotonic() < deadline:
        time.sleep(quiet_s)
        if listener.count() == n:
            return n
        n = listener.count()
    raise AssertionError("the bus never went quiet")


def _world_ts(samples, root: str) -> list[float]:
    return [wire.decode(wire.WorldState, p).t for k, p in samples if k == f"{root}/world/state"]


def test_a_paused_seek_sends_the_bus_as_it_was_there_and_nothing_more(recorded):
    mcap, run_id = recorded
    root = wire.Keys(run_id).root
    with _replaying(mcap, paused=True) as (recording, _, replay, _thread, listener):
        assert listener.command("status").seeks == 0
        n = listener.count()
        s = listener.command("seek", payload=_seek(7.0))
        assert s.paused and s.position_s == pytest.approx(7.0) and s.reason == ""
        _settle(listener, n)
        got = _after(listener, n)
        keys = [k for k, _ in got]
        # the newest state of each topic there: the world's, each agent's, the run's
        assert keys.count(f"{root}/world/state") == 1
        assert _world_ts(got, root)[0] == pytest.approx(6.9)  # the last one before 7.0 s
        for r in range(1, ROBOTS + 1):
            state = [p for k, p in got if k == f"{root}/robot/{r}/state"]
            assert len(state) == 1 and 6.0 < wire.decode(wire.AgentState, state[0], robot=r).t
        assert keys.count(f"{root}/world/run") == 1
        # the events before it, as they were recorded
        events = [wire.decode(wire.Event, p) for k, p in got if k == f"{root}/world/events"]
        assert events == [e for e in _recorded_events(recording, root) if e.t < 7.0]
        # and nothing of what comes after, while paused
        assert not any(k.endswith(("/sense", "/act", "/peer")) for k in keys)
        time.sleep(1.0)
        assert listener.count() == n + len(got)
        # the recorded processes are up at 7 s
        assert (f"{root}/alive/world", True) in listener.alive
        s = listener.command("status")
        assert s.seeks == 1 and s.t == pytest.approx(6.9)


def test_a_seek_back_while_playing_plays_the_recording_again_from_there(recorded):
    mcap, run_id = recorded
    root = wire.Keys(run_id).root
    with _replaying(mcap, paused=True, speed=4.0) as (recording, _, replay, _thread, listener):
        listener.command("seek", payload=_seek(9.0))
        listener.command("resume")
        deadline = time.monotonic() + 60
        while replay.status().position_s < 10.0 and time.monotonic() < deadline:
            time.sleep(0.05)
        listener.command("pause")
        n = _quiet(listener)  # (what was in flight: on a loaded machine, more than a second)
        s = listener.command("seek", payload=_seek(2.0))
        assert s.position_s == pytest.approx(2.0) and s.seeks == 2
        listener.command("resume")
        _wait(lambda: max(_world_ts(_after(listener, n), root), default=0.0) >= 4.0, "stuck")
        listener.command("pause")
        _settle(listener, n)
        ts = _world_ts(_after(listener, n), root)
        assert ts[0] == pytest.approx(1.9)  # the state at 2.0 s, then on from there
        assert ts == sorted(ts) and ts[1] == pytest.approx(2.0) and ts[-1] >= 4.0
        assert all(round(b - a, 6) == 0.1 for a, b in zip(ts[1:], ts[2:], strict=False)), ts


def test_a_seek_after_the_end_plays_it_again_and_past_the_end_is_the_end(recorded):
    """While a replay lingers at the end (``--stay``: for ever), a seek plays it again."""
    mcap, _ = recorded
    recording = Recording(mcap)
    with zenoh.open(zenoh_config(mode="peer")) as session:
        replay = Replay(session, recording, speed=0.0)
        done: list[wire.ReplayStatus] = []
        thread = threading.Thread(target=lambda: done.append(replay.run(linger_s=math.inf)))
        thread.start()
        try:
            _wait(lambda: replay.status().done, "the replay did not reach the end")
            end = replay.status()
            assert end.position_s == pytest.approx(recording.duration_s)
            sent = replay.sent
            again = replay.command(wire.ReplayCommand(action="seek", position_s=8.0))
            assert not again.done and again.position_s == pytest.approx(8.0)
            _wait(lambda: replay.sent > sent and replay.status().done, "it did not play again")
            past = replay.command(wire.ReplayCommand(action="seek", position_s=1e6))
            assert past.position_s == pytest.approx(recording.duration_s)  # clamped
            time.sleep(0.5)
            assert thread.is_alive(), "a replay told to stay went away"
        finally:
            replay.stop()
            thread.join(timeout=30)
            recording.close()
    assert not thread.is_alive() and done and done[0].seeks == 2


def _wait(predicate, why: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, why
        time.sleep(0.05)


def test_a_bad_seek_is_refused_with_the_field_named(recorded):
    mcap, _ = recorded
    with _replaying(mcap, paused=True) as (recording, _, replay, _thread, listener):
        for bad in (-1.0, float("nan"), "ten"):
            payload = _packb({"v": 1, "action": "seek", "position_s": bad})
            s = listener.command("status", payload=payload)
            assert s.reason.startswith("ReplayCommand.position_s"), s.reason
            assert s.seeks == 0 and s.position_s == 0.0


def _seek(position_s: float) -> bytes:
    return wire.ReplayCommand(action="seek", position_s=position_s).to_msgpack()


def _packb(d: dict) -> bytes:
    import msgpack

    return msgpack.packb(d, use_bin_type=True)


def _recorded_events(recording: Recording, root: str) -> list[wire.Event]:
    out = []
    for channel, message in recording.messages([f"{root}/world/events"]):
        out.append(wire.decode(wire.Event, recording.payload(channel, message.data)))
    return out
