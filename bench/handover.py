"""The agent's hand-over of a frame, alone: what a subscriber process spends per message.

Two ways for a thread to get the newest of 400 messages a second (an agent at 4x): ``cond``, what
``robot_agent.node`` does (a zenoh callback queues, a condition variable wakes the thread), and
``ring``, zenoh's own ``RingChannel(1)`` read with a blocking ``recv()`` (no Python callback).
The step is a stand-in loop; the CPU is the subscriber process's, zenoh's threads included.

    python -m bench.handover pub tcp/127.0.0.1:47991 &     # the publisher: 400 Hz, 400 bytes
    python -m bench.handover sub tcp/127.0.0.1:47991 cond 10
    python -m bench.handover sub tcp/127.0.0.1:47991 ring 10
"""

from __future__ import annotations

import collections
import os
import sys
import threading
import time

import zenoh

KEY = "bench/handover/sense"
RATE_HZ = 400.0


def _session(endpoint: str, listen: bool) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints" if listen else "connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def publish(endpoint: str) -> None:
    session = _session(endpoint, True)  # (held: a session dropped is closed)
    pub = session.declare_publisher(KEY, express=True)
    payload = os.urandom(400)
    due = time.monotonic()
    while True:
        pub.put(payload)
        due += 1.0 / RATE_HZ
        time.sleep(max(0.0, due - time.monotonic()))


def _step(b: bytes) -> int:
    x = 0
    for i in range(200):  # (a stand-in for the agent's step)
        x += i
    return x + len(b)


def subscribe(endpoint: str, how: str, seconds: float) -> str:
    """Receive for ``seconds``; the CPU per message, as a line."""
    s = _session(endpoint, False)
    n, stop = 0, time.monotonic() + seconds
    if how == "cond":
        cond, queue = threading.Condition(), collections.deque[bytes](maxlen=64)

        def on_sample(sample: zenoh.Sample) -> None:
            b = sample.payload.to_bytes()
            with cond:
                queue.append(b)
                cond.notify_all()

        s.declare_subscriber(KEY, on_sample)
        t0 = time.process_time()
        while time.monotonic() < stop:
            with cond:
                while not queue and time.monotonic() < stop:
                    cond.wait(0.5)
                if not queue:
                    break
                b = queue[-1]
                queue.clear()
            _step(b)
            n += 1
    elif how == "ring":
        sub = s.declare_subscriber(KEY, zenoh.handlers.RingChannel(1))
        # recv() has no timeout: at the deadline a put that stays in this session wakes it
        wake = threading.Timer(
            seconds, s.put, (KEY, b""), {"allowed_destination": zenoh.Locality.SESSION_LOCAL}
        )
        wake.start()
        t0 = time.process_time()
        while time.monotonic() < stop:
            b = sub.recv().payload.to_bytes()
            if not b:
                break
            _step(b)
            n += 1
        wake.cancel()
    else:
        raise SystemExit(f"mode: must be cond or ring, got {how!r}")
    cpu = time.process_time() - t0
    if n == 0:
        return f"{how}: no message in {seconds:g} s (is the publisher at {endpoint}?)"
    return f"{how}: {n} messages, {cpu:.2f} CPU s, {1e6 * cpu / n:.0f} us a message"


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "pub":
        publish(sys.argv[2])
    elif len(sys.argv) == 5 and sys.argv[1] == "sub":
        print(subscribe(sys.argv[2], sys.argv[3], float(sys.argv[4])), flush=True)
        os._exit(0)  # (the session's threads need not wind down)
    else:
        raise SystemExit(__doc__)
