"""A replay's queryables (:class:`twin.launch.replay_queries.ReplayQueries`): once ``replay/cmd``
answers, the world's queryables answer too, however slowly the session declares them."""

from __future__ import annotations

import threading
import time

import zenoh

from tests.helpers import replay_status
from twin.launch.replay_queries import ReplayQueries
from twin.protocol import wire
from twin.protocol.transport import in_memory_config, undeclare_all


class _SlowSession:
    """A real session whose declarations take a while (a busy machine's), and a client on it
    that asks ``world/cmd/maintain`` the moment ``replay/cmd`` has answered."""

    def __init__(self, session: zenoh.Session, keys: wire.Keys):
        self.session, self.keys = session, keys
        self.maintain_answered: bool | None = None
        self._client: threading.Thread | None = None

    def declare_queryable(self, key: str) -> zenoh.Queryable:
        q = self.session.declare_queryable(key)
        if key == self.keys.replay_cmd:
            self._client = threading.Thread(target=self._ask, daemon=True)
            self._client.start()
        time.sleep(0.3)
        return q

    def _ask(self) -> None:
        status = wire.ReplayCommand("status", 1.0).to_msgpack()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            replies = self.session.get(self.keys.replay_cmd, payload=status, timeout=5.0)
            if any(r.ok is not None for r in replies):
                break
            time.sleep(0.01)
        maintain = wire.MaintainCommand(robot=1).to_msgpack()
        replies = self.session.get(self.keys.cmd_maintain, payload=maintain, timeout=5.0)
        self.maintain_answered = any(r.ok is not None for r in replies)

    def join(self) -> None:
        assert self._client is not None
        self._client.join(timeout=20)


class _Queries(ReplayQueries):
    def __init__(self, session: _SlowSession, keys: wire.Keys):
        self.session = session  # type: ignore[assignment]
        self.keys = keys
        self._stop = threading.Event()
        self._run_info = b""
        self._entities: list = []
        self._threads: list[threading.Thread] = []

    def command(self, cmd: wire.ReplayCommand) -> wire.ReplayStatus:
        return self.status()

    def status(self, reason: str = "") -> wire.ReplayStatus:
        return replay_status(reason=reason)


def test_world_queryables_answer_once_replay_cmd_does():
    keys = wire.Keys("slowdecl")
    session = zenoh.open(in_memory_config())
    slow = _SlowSession(session, keys)
    queries = _Queries(slow, keys)
    try:
        queries._declare()
        slow.join()
        assert slow.maintain_answered is True
    finally:
        queries._stop.set()
        for t in queries._threads:
            t.join(timeout=5)
        undeclare_all(queries._entities)
        session.close()
