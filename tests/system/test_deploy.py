"""The shipped deployment configs (deploy/), over real zenoh sessions on loopback.

Every router here loads a config from deploy/ as shipped; only what cannot be shipped is
rewritten: the listen port (a free one), the credentials file and certificate paths (in tmp).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from twin.protocol.transport import free_tcp_endpoint, zenoh_config
from twin.protocol.wire import MAX_PAYLOAD_BYTES, Keys

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
MULTI = DEPLOY / "multi-host"
TLS = DEPLOY / "multi-host-tls"
IDENTITIES = [
    "world",
    "robot1",
    "robot2",
    "robot3",
    "robot4",
    "robot5",
    "dashboard",
    "operator",
    "recorder",
    "replay",
]
#: After a probe went through: time for anything else in flight (e.g. a denied put sent on
#: another session) to have arrived. Readiness itself is never a fixed sleep: see ``until``.
SETTLE_S = 1.0
PROBE = b"probe"


def _load_generator():
    spec = importlib.util.spec_from_file_location(
        "make_router_config", DEPLOY / "make-router-config.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write_credentials(tmp_path: Path) -> tuple[Path, dict[str, Path]]:
    """A router credentials file and one password file per identity."""
    lines, files = [], {}
    for user in IDENTITIES:
        password = f"pw-{user}-{os.urandom(4).hex()}"
        lines.append(f"{user}:{password}")
        files[user] = tmp_path / f"{user}.password"
        files[user].write_text(password + "\n")
    creds = tmp_path / "credentials"
    creds.write_text("\n".join(lines) + "\n")
    return creds, files


def router_conf(path: Path, endpoint: str, creds: Path | None = None) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(path))
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    if creds is not None:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(creds)))
    return conf


def client_conf(
    path: Path,
    endpoint: str,
    user: str | None = None,
    password_file: Path | None = None,
    timeout_ms: int = 10_000,
) -> zenoh.Config:
    return zenoh_config(
        config_file=path,
        connect=[endpoint],
        user=user,
        password_file=password_file,
        connect_timeout_ms=timeout_ms,
    )


class Deployment:
    """A router from deploy/multi-host/router.json5 and clients logged in as its identities."""

    def __init__(self, tmp_path: Path, router_file: Path = MULTI / "router.json5"):
        self.endpoint = free_tcp_endpoint()
        self.creds, self.passwords = write_credentials(tmp_path)
        self.router = zenoh.open(router_conf(router_file, self.endpoint, self.creds))
        self.sessions: list[zenoh.Session] = []
        self.entities: list = []

    def login(self, user: str, file: str = "agent.json5") -> zenoh.Session:
        s = zenoh.open(client_conf(MULTI / file, self.endpoint, user, self.passwords[user]))
        self.sessions.append(s)
        return s

    def close(self) -> None:
        for e in self.entities:
            try:
                e.undeclare()
            except Exception:
                pass
        for s in self.sessions:
            s.close()
        self.router.close()


@pytest.fixture
def deployment(tmp_path):
    d = Deployment(tmp_path)
    yield d
    d.close()


class Inbox:
    """Samples received by a subscriber: keys and sizes, probes counted apart."""

    def __init__(self):
        self.lock = threading.Lock()
        self.keys: list[str] = []
        self.sizes: list[int] = []
        self.probes: list[str] = []

    def __call__(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        with self.lock:
            if payload == PROBE:
                self.probes.append(str(sample.key_expr))
                return
            self.keys.append(str(sample.key_expr))
            self.sizes.append(len(payload))

    def count(self, key: str) -> int:
        with self.lock:
            return self.keys.count(key)

    def probed(self, key: str) -> bool:
        with self.lock:
            return key in self.probes


def wait_for(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def until(send, done, timeout: float = 60.0, what: str = "probe") -> None:
    """Send until ``done()``: declarations have reached the router (however loaded the machine)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        send()
        if wait_for(done, 0.5):
            return
    raise AssertionError(f"{what} never went through in {timeout:.0f} s")


def put(session: zenoh.Session, key: str, payload: bytes) -> None:
    """Blocking congestion control: a loaded machine delays a test's put, never drops it."""
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def probe(session: zenoh.Session, key: str, inbox: Inbox) -> None:
    until(lambda: put(session, key, PROBE), lambda: inbox.probed(key), what=f"probe on {key}")


# --- access control ------------------------------------------------------------------------


def test_robot_cannot_put_on_another_robots_keys(deployment, run_id):
    """robot1 puts on robot 2's act, peer and state keys: none is delivered; its own are."""
    keys = Keys(run_id)
    world = deployment.login("world", "world.json5")
    viewer = deployment.login("dashboard", "dashboard.json5")
    robot2 = deployment.login("robot2")
    robot1 = deployment.login("robot1")
    inbox = Inbox()
    deployment.entities += [
        world.declare_subscriber(keys.all_robots("act"), inbox),
        robot2.declare_subscriber(keys.all_robots("peer"), inbox),
        viewer.declare_subscriber(keys.all_robots("state"), inbox),
    ]
    for leaf in ("act", "peer", "state"):
        probe(robot1, f"{keys.root}/robot/1/{leaf}", inbox)
    n = 20
    for _ in range(n):
        for leaf in ("act", "peer", "state"):
            put(robot1, f"{keys.root}/robot/2/{leaf}", b"spoofed")
            put(robot1, f"{keys.root}/robot/1/{leaf}", b"own")
    own = [f"{keys.root}/robot/1/{leaf}" for leaf in ("act", "peer", "state")]
    assert wait_for(lambda: all(inbox.count(k) == n for k in own), 60.0), inbox.keys
    time.sleep(SETTLE_S)  # sent before the own puts on the same link: already here if ever
    spoofed = sum(inbox.count(f"{keys.root}/robot/2/{leaf}") for leaf in ("act", "peer", "state"))
    print(
        f"spoofed puts delivered: {spoofed} of {3 * n}; own puts delivered: "
        f"{sum(inbox.count(k) for k in own)} of {3 * n}"
    )
    assert spoofed == 0


def test_robot_cannot_hear_another_robots_sense_or_fake_its_liveliness(deployment, run_id):
    keys = Keys(run_id)
    world = deployment.login("world", "world.json5")
    robot1 = deployment.login("robot1")
    inbox = Inbox()
    alive: list[str] = []
    wildcard = Inbox()
    deployment.entities += [
        robot1.declare_subscriber(keys.sense(1), inbox),
        robot1.declare_subscriber(keys.sense(2), inbox),
        robot1.declare_subscriber(keys.all_robots("sense"), wildcard),
        # history: the tokens below are seen even if they reach the router before this
        # subscriber does (on a busy machine they did, and robot 1's own never showed up)
        world.liveliness().declare_subscriber(
            keys.alive_robots, lambda s: alive.append(str(s.key_expr)), history=True
        ),
    ]
    deployment.entities += [
        robot1.liveliness().declare_token(keys.alive_robot(2)),
        robot1.liveliness().declare_token(keys.alive_robot(1)),
    ]
    probe(world, keys.sense(1), inbox)

    def frames() -> None:  # robot 2's first: had it been let through, it would be in by now
        put(world, keys.sense(2), b"frame")
        put(world, keys.sense(1), b"frame")

    until(frames, lambda: inbox.count(keys.sense(1)) >= 1, what="frames on robot/*/sense")
    assert wait_for(lambda: keys.alive_robot(1) in alive, 60.0)
    time.sleep(SETTLE_S)
    assert inbox.count(keys.sense(2)) == 0
    assert wildcard.count(keys.sense(2)) == 0
    assert keys.alive_robot(2) not in alive


class Queryable:
    def __init__(self, session: zenoh.Session, key: str):
        self.received = 0
        self.q = session.declare_queryable(key, self._on)

    def _on(self, query: zenoh.Query) -> None:
        self.received += 1
        query.reply(query.key_expr, b"done")


def ask(session: zenoh.Session, key: str, timeout: float = 3.0) -> list[bytes]:
    return [
        r.ok.payload.to_bytes()
        for r in session.get(key, payload=b"cmd", timeout=timeout)
        if r.ok is not None
    ]


def test_only_the_operator_may_command(deployment, run_id):
    keys = Keys(run_id)
    world = deployment.login("world", "world.json5")
    maintain = Queryable(world, keys.cmd_maintain)
    control = Queryable(world, f"{keys.root}/world/cmd/control")  # any later command key too
    config = Queryable(world, keys.world_config)
    deployment.entities += [maintain.q, control.q, config.q]
    viewer = deployment.login("dashboard", "dashboard.json5")
    robot1 = deployment.login("robot1")
    operator = deployment.login("operator", "operator.json5")
    for s in (viewer, robot1, operator):  # everyone may read the run's configuration
        until(
            lambda s=s: None,
            lambda s=s: ask(s, keys.world_config, 1.0) == [b"done"],
            what="world/config query",
        )
    until(
        lambda: None,
        lambda: ask(operator, keys.cmd_maintain, 1.0) == [b"done"],
        what="operator's maintain",
    )
    assert ask(operator, f"{keys.root}/world/cmd/control") == [b"done"]
    seen = (maintain.received, control.received)
    for s in (viewer, robot1):
        assert ask(s, keys.cmd_maintain) == []
        assert ask(s, f"{keys.root}/world/cmd/control") == []
    assert (maintain.received, control.received) == seen


def test_a_robot_cannot_serve_the_worlds_queries(deployment, run_id):
    """A robot declaring a queryable on world/cmd/maintain never sees the operator's command."""
    keys = Keys(run_id)
    world = deployment.login("world", "world.json5")
    inbox = Inbox()
    deployment.entities.append(world.declare_subscriber(keys.act(1), inbox))
    robot1 = deployment.login("robot1")
    fake = Queryable(robot1, keys.cmd_maintain)
    deployment.entities.append(fake.q)
    operator = deployment.login("operator", "operator.json5")
    probe(robot1, keys.act(1), inbox)  # robot1's link is up and its declarations were sent
    time.sleep(SETTLE_S)
    assert ask(operator, keys.cmd_maintain) == []
    assert fake.received == 0


def test_the_recorder_hears_everything_a_robot_only_its_share(deployment, run_id):
    keys = Keys(run_id)
    world = deployment.login("world", "world.json5")
    robot1 = deployment.login("robot1")
    recorder = deployment.login("recorder", "dashboard.json5")
    everything, nosy, alive = Inbox(), Inbox(), []
    deployment.entities += [
        recorder.declare_subscriber(f"{keys.root}/**", everything),
        recorder.liveliness().declare_subscriber(
            f"{keys.root}/**", lambda s: alive.append(str(s.key_expr)), history=True
        ),
        robot1.declare_subscriber(f"{keys.root}/**", nosy),
    ]
    probe(robot1, keys.act(1), everything)
    probe(world, keys.world_state, everything)
    deployment.entities.append(robot1.liveliness().declare_token(keys.alive_robot(1)))
    assert wait_for(lambda: keys.alive_robot(1) in alive, 60.0)
    put(world, keys.sense(2), b"frame")
    put(world, keys.world_state, b"truth")
    assert wait_for(lambda: everything.count(keys.world_state) == 1, 60.0)
    assert everything.count(keys.sense(2)) == 1
    time.sleep(SETTLE_S)
    # `**` is not among a robot's grants: it gets only its own puts, delivered within its session
    foreign = [k for k in nosy.keys + nosy.probes if not k.startswith(f"{keys.root}/robot/1/")]
    assert foreign == []


def test_replay_may_publish_the_recorded_run(deployment, run_id):
    keys = Keys(run_id)
    replay = deployment.login("replay", "world.json5")
    viewer = deployment.login("dashboard", "dashboard.json5")
    inbox = Inbox()
    deployment.entities.append(viewer.declare_subscriber(keys.all_robots("state"), inbox))
    probe(replay, keys.state(3), inbox)
    config = Queryable(replay, keys.world_config)
    deployment.entities.append(config.q)
    until(
        lambda: None,
        lambda: ask(viewer, keys.world_config, 1.0) == [b"done"],
        what="world/config answered by the replay",
    )


def test_wrong_password_is_refused_at_connect(deployment, tmp_path):
    bad = tmp_path / "bad.password"
    bad.write_text("not-the-password\n")
    t0 = time.monotonic()
    with pytest.raises(zenoh.ZError):
        zenoh.open(
            client_conf(MULTI / "agent.json5", deployment.endpoint, "robot1", bad, timeout_ms=2000)
        )
    with pytest.raises(zenoh.ZError):  # nor without credentials at all
        zenoh.open(client_conf(MULTI / "agent.json5", deployment.endpoint, timeout_ms=2000))
    print(f"two refused logins took {time.monotonic() - t0:.1f} s")
    deployment.login("robot1").close()  # the right one still gets in


def test_an_unknown_identity_may_do_nothing(deployment, tmp_path, run_id):
    """A user in the credentials file but in no policy: default deny."""
    keys = Keys(run_id)
    creds = deployment.creds
    creds.write_text(creds.read_text() + "guest:guest-pw\n")
    d2 = Deployment.__new__(Deployment)  # a second router that reads the extended file
    d2.endpoint, d2.creds, d2.passwords = free_tcp_endpoint(), creds, dict(deployment.passwords)
    d2.router = zenoh.open(router_conf(MULTI / "router.json5", d2.endpoint, creds))
    d2.sessions, d2.entities = [], []
    try:
        (tmp_path / "guest.password").write_text("guest-pw\n")
        d2.passwords["guest"] = tmp_path / "guest.password"
        world = d2.login("world", "world.json5")
        inbox = Inbox()
        d2.entities.append(world.declare_subscriber(keys.all_robots("act"), inbox))
        config = Queryable(world, keys.world_config)
        d2.entities.append(config.q)
        robot1 = d2.login("robot1")
        probe(robot1, keys.act(1), inbox)
        until(
            lambda: None,
            lambda: ask(robot1, keys.world_config, 1.0) == [b"done"],
            what="world/config query",
        )
        seen = config.received
        guest = d2.login("guest")
        put(guest, keys.act(1), b"x")
        assert ask(guest, keys.world_config) == []
        time.sleep(SETTLE_S)
        assert inbox.keys == [] and config.received == seen
    finally:
        d2.close()


def test_the_spoofing_check_can_fail_without_access_control(tmp_path, run_id):
    """The same spoofed puts through the same router with access control off are delivered:
    the zero above is the ACL's doing, not the test's."""
    d = Deployment.__new__(Deployment)
    d.endpoint = free_tcp_endpoint()
    d.creds, d.passwords = write_credentials(tmp_path)
    conf = router_conf(MULTI / "router.json5", d.endpoint, d.creds)
    conf.insert_json5("access_control/enabled", "false")
    d.router, d.sessions, d.entities = zenoh.open(conf), [], []
    try:
        keys = Keys(run_id)
        world = d.login("world", "world.json5")
        inbox = Inbox()
        d.entities.append(world.declare_subscriber(keys.all_robots("act"), inbox))
        robot1 = d.login("robot1")
        until(
            lambda: put(robot1, keys.act(2), b"spoofed"),
            lambda: inbox.count(keys.act(2)) > 0,
            what="spoofed put without access control",
        )
    finally:
        d.close()


# --- payload size: zenoh's low_pass_filter in every shipped config --------------------------


def _size_check(
    router: zenoh.Config, publisher: zenoh.Config, subscriber: zenoh.Config, key: str
) -> list[int]:
    """Put MAX_PAYLOAD_BYTES + 1, then MAX_PAYLOAD_BYTES; the sizes that arrived."""
    with zenoh.open(router), zenoh.open(subscriber) as sub_s, zenoh.open(publisher) as pub_s:
        inbox = Inbox()
        sub = sub_s.declare_subscriber(key, inbox)
        try:
            probe(pub_s, key, inbox)
            put(pub_s, key, b"x" * (MAX_PAYLOAD_BYTES + 1))
            put(pub_s, key, b"y" * MAX_PAYLOAD_BYTES)
            put(pub_s, key, b"end")  # same link, same key: arrives after the two above
            assert wait_for(lambda: 3 in inbox.sizes, 60.0), inbox.sizes
            return [n for n in inbox.sizes if n != 3]
        finally:
            sub.undeclare()


def _plain_client(endpoint: str) -> zenoh.Config:
    return zenoh_config(mode="client", connect=[endpoint], connect_timeout_ms=10_000)


def test_router_configs_refuse_oversized_payloads(tmp_path, run_id):
    """Clients without a filter of their own; each shipped router drops the oversized put."""
    key = Keys(run_id).world_state
    ep = free_tcp_endpoint()
    sizes = _size_check(
        router_conf(DEPLOY / "single-host" / "world.json5", ep),
        _plain_client(ep),
        _plain_client(ep),
        key,
    )
    assert sizes == [MAX_PAYLOAD_BYTES], "single-host world.json5"

    creds, pw = write_credentials(tmp_path)
    ep = free_tcp_endpoint()

    def login(user):
        c = _plain_client(ep)
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(pw[user].read_text().strip()))
        return c

    sizes = _size_check(
        router_conf(MULTI / "router.json5", ep, creds), login("world"), login("dashboard"), key
    )
    assert sizes == [MAX_PAYLOAD_BYTES], "multi-host router.json5"


@pytest.mark.parametrize(
    "client_file",
    [
        DEPLOY / "single-host" / "client.json5",
        MULTI / "agent.json5",
        MULTI / "world.json5",
        MULTI / "dashboard.json5",
        MULTI / "operator.json5",
    ],
)
def test_client_configs_refuse_to_send_oversized_payloads(client_file, run_id):
    """A router without a filter: the publisher's own shipped config drops the oversized put."""
    key = Keys(run_id).world_state
    ep = free_tcp_endpoint()
    router = zenoh_config(mode="router", listen=[ep])
    publisher = zenoh_config(config_file=client_file, connect=[ep], connect_timeout_ms=10_000)
    assert _size_check(router, publisher, _plain_client(ep), key) == [MAX_PAYLOAD_BYTES]


# --- every shipped config ------------------------------------------------------------------


def shipped_configs() -> list[Path]:
    return sorted(DEPLOY.rglob("*.json5"))


def test_every_shipped_config_parses_and_filters_payloads():
    files = shipped_configs()
    assert len(files) >= 12, files
    for f in files:
        conf = zenoh.Config.from_file(str(f))  # raises on any key zenoh does not know
        filters = json.loads(conf.get_json("low_pass_filter"))
        assert any(
            lp["size_limit"] == MAX_PAYLOAD_BYTES
            and "swarm/@v1/**" in lp["key_exprs"]
            and {"put", "query", "reply"} <= set(lp["messages"])
            for lp in filters
        ), f
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f


def test_shipped_router_configs_are_the_generators_output():
    gen = _load_generator()
    assert (MULTI / "router.json5").read_text() == gen.render(5, tls=False)
    assert (TLS / "router.json5").read_text() == gen.render(5, tls=True)
    for tls in (False, True):
        conf = zenoh.Config.from_json5(gen.render(50, tls))  # the largest swarm still loads
        assert len(json.loads(conf.get_json("access_control/subjects"))) == 55


def test_every_shipped_tcp_config_opens_a_session(tmp_path):
    """Routers on a free port, each client config against its directory's router."""
    creds, pw = write_credentials(tmp_path)
    single = DEPLOY / "single-host"
    ep = free_tcp_endpoint()
    with zenoh.open(router_conf(single / "world.json5", ep)):
        zenoh.open(client_conf(single / "client.json5", ep)).close()
    ep = free_tcp_endpoint()
    with zenoh.open(router_conf(MULTI / "router.json5", ep, creds)):
        for name, user in (
            ("world", "world"),
            ("agent", "robot3"),
            ("dashboard", "dashboard"),
            ("operator", "operator"),
        ):
            zenoh.open(client_conf(MULTI / f"{name}.json5", ep, user, pw[user])).close()


# --- TLS -----------------------------------------------------------------------------------


@pytest.fixture
def dev_certs(tmp_path) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl not installed: cannot make development certificates")
    out = tmp_path / "tls"
    p = subprocess.run(
        ["sh", str(TLS / "make-dev-certs.sh"), str(out), "swarm-router", "127.0.0.1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stderr
    assert (out / "router-key.pem").stat().st_mode & 0o077 == 0  # the key is private
    return out


def tls_router(certs: Path, endpoint: str, creds: Path) -> zenoh.Config:
    conf = router_conf(TLS / "router.json5", endpoint, creds)
    conf.insert_json5(
        "transport/link/tls/listen_certificate", json.dumps(str(certs / "router.pem"))
    )
    conf.insert_json5(
        "transport/link/tls/listen_private_key", json.dumps(str(certs / "router-key.pem"))
    )
    return conf


def tls_client(file: str, endpoint: str, user: str, pw: Path, ca: Path | None) -> zenoh.Config:
    conf = client_conf(TLS / file, endpoint, user, pw, timeout_ms=3000)
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca) if ca else None))
    return conf


def test_tls_with_the_swarms_ca_and_a_password(tmp_path, dev_certs, run_id):
    keys = Keys(run_id)
    creds, pw = write_credentials(tmp_path)
    port = free_tcp_endpoint().rsplit(":", 1)[1]
    ep = f"tls/127.0.0.1:{port}"
    ca = dev_certs / "ca.pem"
    with zenoh.open(tls_router(dev_certs, ep, creds)):
        with (
            zenoh.open(tls_client("world.json5", ep, "world", pw["world"], ca)) as world,
            zenoh.open(tls_client("agent.json5", ep, "robot1", pw["robot1"], ca)) as robot1,
        ):
            inbox = Inbox()
            sub = world.declare_subscriber(keys.all_robots("act"), inbox)
            try:
                probe(robot1, keys.act(1), inbox)
                put(robot1, keys.act(2), b"spoofed")
                put(robot1, keys.act(1), b"own")
                assert wait_for(lambda: inbox.count(keys.act(1)) == 1, 60.0)
                time.sleep(SETTLE_S)
                assert inbox.count(keys.act(2)) == 0
            finally:
                sub.undeclare()
        for name, user in (("dashboard", "dashboard"), ("operator", "operator")):
            zenoh.open(tls_client(f"{name}.json5", ep, user, pw[user], ca)).close()
        # no CA (zenoh then trusts only the public web roots), another CA, a wrong password,
        # plain tcp: all refused
        other = tmp_path / "other"
        subprocess.run(
            ["sh", str(TLS / "make-dev-certs.sh"), str(other), "127.0.0.1"],
            capture_output=True,
            timeout=60,
            check=True,
        )
        bad = tmp_path / "bad.password"
        bad.write_text("wrong\n")
        for label, conf in (
            ("no CA", tls_client("agent.json5", ep, "robot1", pw["robot1"], None)),
            ("another CA", tls_client("agent.json5", ep, "robot1", pw["robot1"], other / "ca.pem")),
            ("wrong password", tls_client("agent.json5", ep, "robot1", bad, ca)),
            (
                "plain tcp",
                client_conf(
                    MULTI / "agent.json5",
                    f"tcp/127.0.0.1:{port}",
                    "robot1",
                    pw["robot1"],
                    timeout_ms=3000,
                ),
            ),
        ):
            with pytest.raises(zenoh.ZError):
                zenoh.open(conf)
                pytest.fail(f"{label}: connected")


# --- swarm-twin router as a process --------------------------------------------------------


def _router_process(args: list[str], tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "router.log"
    with open(log, "w") as f:
        p = subprocess.Popen(
            [sys.executable, "-m", "twin.launch", "router", *args],
            cwd=ROOT,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    return p, log


def _wait_listening(p: subprocess.Popen, log: Path) -> str:
    assert wait_for(lambda: "listening on" in log.read_text() or p.poll() is not None, 30.0)
    text = log.read_text()
    assert "listening on" in text, text
    return text


def test_router_command_serves_clients_and_stops_cleanly_on_sigterm(tmp_path, run_id):
    creds, pw = write_credentials(tmp_path)
    ep = free_tcp_endpoint()
    p, log = _router_process(
        ["-c", str(MULTI / "router.json5"), "--credentials", str(creds), "-l", ep], tmp_path
    )
    try:
        text = _wait_listening(p, log)
        assert ep in text and "user/password auth, access control on" in text, text
        keys = Keys(run_id)
        with (
            zenoh.open(client_conf(MULTI / "world.json5", ep, "world", pw["world"])) as world,
            zenoh.open(client_conf(MULTI / "agent.json5", ep, "robot4", pw["robot4"])) as r4,
        ):
            inbox = Inbox()
            sub = world.declare_subscriber(keys.act(4), inbox)
            probe(r4, keys.act(4), inbox)
            sub.undeclare()
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=15) == 0, log.read_text()
        assert "stopped" in log.read_text()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    with pytest.raises(ProcessLookupError):  # nothing of its group is left
        os.killpg(p.pid, 0)


def test_router_command_defaults_to_loopback(tmp_path):
    """No flags: tcp/127.0.0.1:7447 (skipped if another process holds that port)."""
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", 7447))
        except OSError:
            pytest.skip("127.0.0.1:7447 is in use here")
    p, log = _router_process([], tmp_path)
    try:
        assert "tcp/127.0.0.1:7447" in _wait_listening(p, log)
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=15) == 0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def test_router_command_names_a_bad_flag(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "twin.launch", "router", "--credentials", str(tmp_path / "missing")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "--credentials" in p.stderr, p.stderr
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "agent",
            "--id",
            "1",
            "--user",
            "robot1",
            "--password-file",
            str(tmp_path / "missing"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "--password-file" in p.stderr, p.stderr


# --- a whole run through the shipped multi-host configs ------------------------------------


def test_lockstep_run_through_the_acl_router_equals_one_host(tmp_path):
    """Router, world and agents as separate processes logged in with their identities on
    loopback: the access-control table lets the whole protocol through (the results equal a
    plain single-host run); tests/system/test_netns.py does the same across network namespaces."""
    from test_netns import deployed_run, single_host_run

    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    deployed = deployed_run(tmp_path, "127.0.0.1", port)
    assert json.dumps(deployed, sort_keys=True) == json.dumps(
        single_host_run(tmp_path), sort_keys=True
    )


def test_maintain_with_a_wrong_password_gives_up(deployment, tmp_path):
    bad = tmp_path / "bad.password"
    bad.write_text("wrong\n")
    t0 = time.monotonic()
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.launch",
            "maintain",
            "--robot",
            "1",
            "-c",
            str(MULTI / "operator.json5"),
            "-e",
            deployment.endpoint,
            "--user",
            "operator",
            "--password-file",
            str(bad),
            "--timeout",
            "2",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    took = time.monotonic() - t0
    assert p.returncode == 2 and "cannot reach the world" in p.stderr, p.stderr
    print(f"maintain with a wrong password exited {p.returncode} after {took:.1f} s")
