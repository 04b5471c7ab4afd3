"""A replay's run loop against its commands (:class:`twin.launch.replay.Replay`), on a real
in-memory session and a stored recording: what a command is sure of once it has answered."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import zenoh

from twin.launch.recording import Recording
from twin.launch.replay import Replay
from twin.protocol import wire
from twin.protocol.transport import in_memory_config

RECORDING = Path(__file__).parent / "data" / "msgpack-recording.mcap"


def test_no_message_goes_out_after_a_pause_that_came_while_one_was_on_its_way():
    """The loop checks for a seek, then publishes; a pause that comes between the two (the
    loop's thread held up, as on a loaded machine: here, 0.2 s) must still be wholly before
    the message or wholly after it, never answered with the message still to go out (a seek
    test once got a state of before the seek after it)."""
    events: list[str] = []
    with zenoh.open(in_memory_config()) as session:
        recording = Recording(RECORDING)
        replay = Replay(session, recording, speed=0.0)
        publish, publish_status, take_seek = (
            replay._publish,
            replay._publish_status,
            replay._take_seek,
        )
        calls = [0]
        pauser: list[threading.Thread] = []

        def _publish(channel, data):
            events.append("message")
            publish(channel, data)

        def _publish_status(status: wire.ReplayStatus):
            events.append("paused" if status.paused else "status")
            publish_status(status)

        def _take_seek():
            at = take_seek()
            calls[0] += 1
            if calls[0] == 5:  # a pause comes while this message is on its way
                t = threading.Thread(target=replay.pause)
                t.start()
                pauser.append(t)  # (started: the test's thread may join it from now on)
                t.join(0.2)
            return at

        replay._publish, replay._publish_status, replay._take_seek = (
            _publish,
            _publish_status,
            _take_seek,
        )
        thread = threading.Thread(target=replay.run, daemon=True)
        thread.start()
        try:
            deadline = time.monotonic() + 30.0
            while not pauser:
                assert time.monotonic() < deadline, "the replay never reached its 5th message"
                time.sleep(0.01)
            pauser[0].join(10.0)
            assert not pauser[0].is_alive(), "the pause was never answered"
            after = events[events.index("paused") + 1 :]
            assert "message" not in after, events
            # the one on its way went out before the pause (and, as fast as possible, a few more
            # may: the pause waits for the loop to let go of the lock between two messages)
            assert events[: events.index("paused")].count("message") >= 5
        finally:
            replay.stop()
            thread.join(10.0)
            recording.close()
    assert not thread.is_alive()


def test_a_command_after_a_seek_answers_once_the_seek_has_made_the_bus_as_it_was_there():
    """What a seek sends (the state there) goes out from the loop's thread: a command that
    comes while it is still being gathered (held up here 0.3 s, as on a loaded machine) answers
    only once it is out. A seek test once paused, found the bus quiet, and seeked again, and got
    the first seek's state after the second's command."""
    events: list[str] = []
    with zenoh.open(in_memory_config()) as session:
        recording = Recording(RECORDING)
        replay = Replay(session, recording, speed=0.0, paused=True)
        publish, jump = replay._publish, replay._jump
        jumping = threading.Event()

        def _publish(channel, data):
            events.append("message")
            publish(channel, data)

        def _jump(at_ns):
            jumping.set()
            time.sleep(0.3)
            jump(at_ns)
            events.append("jumped")

        replay._publish, replay._jump = _publish, _jump
        thread = threading.Thread(target=replay.run, daemon=True)
        thread.start()
        try:
            replay.seek(0.5 * recording.duration_s)
            assert jumping.wait(10.0), "the seek never reached the loop"
            replay.command(wire.ReplayCommand(action="status"))
            events.append("answered")
            assert "jumped" in events and events.index("jumped") < events.index("answered")
            assert events.count("message") > 0
        finally:
            replay.stop()
            thread.join(10.0)
            recording.close()
    assert not thread.is_alive()
