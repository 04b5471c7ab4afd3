"""The hand-over's bench (issue 14): ``python -m bench.handover`` measures both ways for a thread
to get the newest of 400 messages a second; here for a second each over a loopback endpoint, to
show that both receive, that each run ends at its deadline with no message coming (a blocking
``recv()`` is woken by a put that stays in the session), and that a bad mode is named."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest

from bench import handover
from twin.protocol.transport import free_tcp_endpoint

LINE = re.compile(r"^(cond|ring): (\d+) messages, [\d.]+ CPU s, (\d+) us a message$")


@pytest.fixture
def publisher():
    endpoint = free_tcp_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "bench.handover", "pub", endpoint])
    try:
        yield endpoint
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("how", ["cond", "ring"])
def test_both_ways_receive_the_publishers_messages(publisher, how):
    for _ in range(20):  # (the publisher's session takes a moment to listen)
        line = handover.subscribe(publisher, how, 1.0)
        if "messages" in line:
            break
        time.sleep(0.2)
    m = LINE.match(line)
    assert m and m.group(1) == how, line
    assert int(m.group(2)) > 100 and int(m.group(3)) > 0, line  # (400 a second are sent)


@pytest.mark.parametrize("how", ["cond", "ring"])
def test_with_no_publisher_a_run_ends_at_its_deadline(how):
    started = time.monotonic()
    line = handover.subscribe(free_tcp_endpoint(), how, 0.5)
    assert line.startswith(f"{how}: no message in 0.5 s"), line
    assert time.monotonic() - started < 10.0


def test_a_bad_mode_is_named():
    with pytest.raises(SystemExit, match="mode: must be cond or ring, got 'fast'"):
        handover.subscribe(free_tcp_endpoint(), "fast", 0.1)
