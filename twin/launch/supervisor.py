"""``swarm-twin up --deploy FILE``: start and supervise the processes of one host.

The deploy file (TOML) says what this host runs::

    [host]
    run_id = "site1"                       # every world, agent and dashboard joins this run
    zenoh = ["-e", "tcp/10.0.0.1:7447"]    # zenoh flags of every process (a process may override)

    [[process]]
    kind = "world"                         # router | world | agent | dashboard
    args = ["--scenario", "combined", "--clock", "realtime"]

    [[process]]
    kind = "agent"
    robots = [1, 2, 3]                     # one agent process per robot (or a count: 3 = 1..3)
    args = ["--user", "robot{id}"]         # "{id}" in an agent's flags is its robot id

    [restart]
    backoff_initial_s = 0.5                # first restart delay
    backoff_factor = 2                     # each further consecutive crash multiplies it...
    backoff_max_s = 30                     # ...up to this
    reset_after_s = 60                     # a process that stayed up this long starts afresh

Each process is ``python -m twin.launch <kind> ...`` in its own process group (Ctrl-C reaches only
the supervisor, which then stops them in reverse order) and dies with the supervisor
(PR_SET_PDEATHSIG), so no process outlives it even if it is SIGKILLed. A process that crashes
(non-zero exit or a signal) is restarted after an exponential back-off; one that ends normally
(a world whose run ended, its agents) is not, unless ``restart = "always"``. Every start, exit
and restart is reported on stderr, and a summary when the supervisor stops.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KINDS = ("router", "world", "agent", "dashboard")
RESTART_POLICIES = ("on-failure", "always", "never")
_HOST_KEYS = ("run_id", "zenoh", "prefix")
_PROCESS_KEYS = ("name", "kind", "args", "zenoh", "robots", "restart")
# field -> (default, lowest, highest)
_RESTART_RULES: dict[str, tuple[float, float, float]] = {
    "backoff_initial_s": (0.5, 0.01, 3600.0),
    "backoff_max_s": (30.0, 0.01, 86400.0),
    "backoff_factor": (2.0, 1.0, 100.0),
    "reset_after_s": (60.0, 0.1, 86400.0),
    "stop_grace_s": (5.0, 0.0, 600.0),
}
# flags the supervisor sets itself from [host]: a process repeating them would split the run
_RESERVED_ARGS = ("--run-id", "--prefix", "--id", "--log-level")


class DeployError(ValueError):
    """A deploy file that cannot be run; the text names the field and what it allows."""


@dataclass(frozen=True)
class RestartPolicy:
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 30.0
    backoff_factor: float = 2.0
    reset_after_s: float = 60.0
    stop_grace_s: float = 5.0

    def delay(self, failures: int) -> float:
        """Back-off before restart number ``failures`` (1 = first crash in a row)."""
        d = self.backoff_initial_s * self.backoff_factor ** max(0, failures - 1)
        return min(d, self.backoff_max_s)


@dataclass(frozen=True)
class ProcessSpec:
    name: str
    kind: str
    argv: tuple[str, ...]  # after ``python -m twin.launch``
    restart: str = "on-failure"


@dataclass(frozen=True)
class Deployment:
    run_id: str
    processes: tuple[ProcessSpec, ...]
    restart: RestartPolicy = field(default_factory=RestartPolicy)


# --- the deploy file ---------------------------------------------------------------------------


def _strings(where: str, value: Any) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise DeployError(f"{where}: must be a list of strings, got {value!r}")
    return list(value)


def _unknown(where: str, table: dict, allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise DeployError(f"{where}.{key}: unknown key; allowed: {', '.join(allowed)}")


def _robots(where: str, value: Any) -> list[int]:
    from twin.protocol.wire import MAX_ROBOT_ID

    if type(value) is int:
        if not 1 <= value <= MAX_ROBOT_ID:
            raise DeployError(f"{where}: a count must be in [1, {MAX_ROBOT_ID}], got {value}")
        return list(range(1, value + 1))
    if (not isinstance(value, list) or not value
            or not all(type(r) is int and 1 <= r <= MAX_ROBOT_ID for r in value)):
        raise DeployError(f"{where}: must be a count or a non-empty list of robot ids in "
                          f"[1, {MAX_ROBOT_ID}], got {value!r}")
    if len(set(value)) != len(value):
        raise DeployError(f"{where}: robot ids repeat: {value!r}")
    return list(value)


def _check_cli(where: str, argv: list[str]) -> None:
    """Parse the child's command line now, so a typo fails at once and names its flag."""
    from twin.launch.cli import build_parser

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(argv)
    except SystemExit as e:
        if e.code:
            lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
            why = lines[-1].split("error: ", 1)[-1] if lines else "invalid arguments"
            raise DeployError(f"{where}: {why} (in: swarm-twin {' '.join(argv)})") from None


def _has_command(name: str) -> bool:
    from twin.launch.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    return name in sub


def parse_deploy(data: dict[str, Any], check_cli: bool = True) -> Deployment:
    """A :class:`Deployment` from the TOML tables; raises :class:`DeployError`."""
    from twin.protocol.config import ConfigError, _check

    _unknown("deploy", data, ("host", "process", "restart"))
    host = data.get("host", {})
    if not isinstance(host, dict):
        raise DeployError("host: must be a table ([host])")
    _unknown("host", host, _HOST_KEYS)
    run_id = host.get("run_id", "default")
    try:
        _check("run_id", run_id)
    except ConfigError as e:
        raise DeployError(f"host.{e}") from None
    host_zenoh = _strings("host.zenoh", host.get("zenoh", []))
    prefix = host.get("prefix")
    if prefix is not None and (not isinstance(prefix, str) or not prefix):
        raise DeployError(f"host.prefix: must be a non-empty string, got {prefix!r}")

    rtable = data.get("restart", {})
    if not isinstance(rtable, dict):
        raise DeployError("restart: must be a table ([restart])")
    _unknown("restart", rtable, tuple(_RESTART_RULES))
    values = {}
    for key, (default, lo, hi) in _RESTART_RULES.items():
        v = rtable.get(key, default)
        if type(v) not in (int, float) or not lo <= v <= hi:
            raise DeployError(f"restart.{key}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
        values[key] = float(v)
    if values["backoff_max_s"] < values["backoff_initial_s"]:
        raise DeployError(f"restart.backoff_max_s: must be >= backoff_initial_s "
                          f"({values['backoff_initial_s']:g}), got {values['backoff_max_s']:g}")
    policy = RestartPolicy(**values)

    tables = data.get("process", [])
    if not isinstance(tables, list) or not tables:
        raise DeployError("process: at least one [[process]] table is needed")
    specs: list[ProcessSpec] = []
    for i, p in enumerate(tables):
        where = f"process[{i}]"
        if not isinstance(p, dict):
            raise DeployError(f"{where}: must be a table ([[process]])")
        _unknown(where, p, _PROCESS_KEYS)
        kind = p.get("kind")
        if kind not in KINDS:
            raise DeployError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
        if kind == "router" and check_cli and not _has_command("router"):
            raise DeployError(f"{where}.kind: 'router' needs the `swarm-twin router` command, "
                              "which this install lacks; allowed here: world, agent, dashboard")
        args = _strings(f"{where}.args", p.get("args", []))
        # the router serves the others: [host] zenoh (how to reach it) is not its own
        zflags = _strings(f"{where}.zenoh",
                          p.get("zenoh", [] if kind == "router" else host_zenoh))
        for a in args + zflags:
            if a.split("=", 1)[0] in _RESERVED_ARGS:
                raise DeployError(f"{where}.args: {a.split('=', 1)[0]} is set by the supervisor "
                                  "(use [host] run_id / prefix, process.robots)")
        restart = p.get("restart", "on-failure")
        if restart not in RESTART_POLICIES:
            raise DeployError(f"{where}.restart: must be one of {', '.join(RESTART_POLICIES)}, "
                              f"got {restart!r}")
        if "robots" in p and kind != "agent":
            raise DeployError(f"{where}.robots: only for kind = \"agent\", not {kind!r}")
        name = p.get("name", kind)
        if not isinstance(name, str) or not name or any(c.isspace() for c in name):
            raise DeployError(f"{where}.name: must be a non-empty word, got {name!r}")
        common = [*zflags, *(["--prefix", prefix] if prefix else [])]
        if kind == "agent":
            robots = _robots(f"{where}.robots", p.get("robots", 1))
            # "{id}" in a flag is the robot's id: --user robot{id} logs each in as itself
            new = [ProcessSpec(f"{name}-{r}", kind,
                               tuple(a.replace("{id}", str(r)) for a in
                                     ("agent", "--id", str(r), "--run-id", run_id, *common, *args)),
                               restart)
                   for r in robots]
        elif kind == "router":
            new = [ProcessSpec(name, kind, ("router", *zflags, *args), restart)]
        else:
            new = [ProcessSpec(name, kind, (kind, "--run-id", run_id, *common, *args), restart)]
        for spec in new:
            if any(s.name == spec.name for s in specs):
                raise DeployError(f"{where}.name: {spec.name!r} is used twice; names must be "
                                  "unique (set name = \"...\")")
            if check_cli:
                _check_cli(where, list(spec.argv))
            specs.append(spec)
    return Deployment(run_id=run_id, processes=tuple(specs), restart=policy)


def load_deploy(path: str | os.PathLike, check_cli: bool = True) -> Deployment:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise DeployError(f"--deploy: no such file {str(path)!r}") from None
    except tomllib.TOMLDecodeError as e:
        raise DeployError(f"--deploy {path}: not valid TOML: {e}") from None
    return parse_deploy(data, check_cli=check_cli)


# --- supervision -------------------------------------------------------------------------------


def _die_with_parent() -> None:  # in the child, between fork and exec
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return "exited normally" if rc == 0 else f"exited with code {rc}"


@dataclass
class Child:
    spec: ProcessSpec
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    restart_at: float | None = None  # monotonic time of the pending restart
    starts: int = 0
    failures: int = 0  # crashes in a row (reset once it stays up reset_after_s)
    last_exit: str = "-"


class Supervisor:
    """Starts the deployment's processes, restarts crashed ones, stops them all at the end."""

    def __init__(self, deployment: Deployment, *, log_level: str = "WARNING",
                 out=None, poll_s: float = 0.05):
        self.deployment = deployment
        self.policy = deployment.restart
        self.children = [Child(s) for s in deployment.processes]
        self.log_level = log_level
        self.out = out or sys.stderr
        self.poll_s = poll_s
        self._stopping = False

    def report(self, text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        print(f"[{stamp}] up: {text}", file=self.out, flush=True)

    def _env(self) -> dict[str, str]:
        root = str(Path(__file__).resolve().parent.parent)  # this checkout, wherever cwd is
        path = os.environ.get("PYTHONPATH")
        return dict(os.environ, SWARM_TWIN_LOG=self.log_level,
                    PYTHONPATH=root + (os.pathsep + path if path else ""))

    def _start(self, ch: Child) -> None:
        argv = [sys.executable, "-m", "twin.launch", "--log-level", self.log_level, *ch.spec.argv]
        linux = sys.platform.startswith("linux")
        ch.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, env=self._env(),
                                   process_group=0,
                                   preexec_fn=_die_with_parent if linux else None)
        ch.started_at = time.monotonic()
        ch.restart_at = None
        ch.starts += 1
        what = "restarted" if ch.starts > 1 else "started"
        self.report(f"{what} {ch.spec.name} (pid {ch.proc.pid}): "
                    f"swarm-twin {' '.join(ch.spec.argv)}")

    def _exited(self, ch: Child, rc: int, now: float) -> None:
        up_s = now - ch.started_at
        ch.last_exit = describe_exit(rc)
        pid = ch.proc.pid if ch.proc else "?"
        ch.proc = None
        crashed = rc != 0
        again = ch.spec.restart == "always" or (crashed and ch.spec.restart == "on-failure")
        if not again or self._stopping:
            self.report(f"{ch.spec.name} (pid {pid}) {ch.last_exit} after {up_s:.1f} s; "
                        "not restarted")
            return
        if up_s >= self.policy.reset_after_s:
            ch.failures = 0
        ch.failures += 1 if crashed else 0
        delay = self.policy.delay(max(1, ch.failures))
        ch.restart_at = now + delay
        self.report(f"{ch.spec.name} (pid {pid}) {ch.last_exit} after {up_s:.1f} s; "
                    f"restart in {delay:.2f} s (crash {ch.failures} in a row)")

    def step(self) -> bool:
        """One supervision pass; False once nothing runs and nothing is due to restart."""
        now = time.monotonic()
        for ch in self.children:
            if ch.proc is not None:
                rc = ch.proc.poll()
                if rc is not None:
                    self._exited(ch, rc, now)
            if ch.proc is None and ch.restart_at is not None and now >= ch.restart_at:
                self._start(ch)
        return any(ch.proc is not None or ch.restart_at is not None for ch in self.children)

    def stop_all(self) -> None:
        """SIGTERM in reverse start order (agents before the world, the router last), then
        SIGKILL whatever outlives the grace period: no process is left behind."""
        self._stopping = True
        running = [ch for ch in reversed(self.children) if ch.proc is not None]
        for ch in self.children:
            ch.restart_at = None
        for ch in running:
            with contextlib.suppress(ProcessLookupError):
                ch.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.policy.stop_grace_s
        for ch in running:
            try:
                rc = ch.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                ch.proc.kill()
                rc = ch.proc.wait()
                self.report(f"{ch.spec.name} (pid {ch.proc.pid}) ignored SIGTERM; killed")
            self._exited(ch, rc, time.monotonic())

    def summary(self) -> str:
        lines = [f"summary of run {self.deployment.run_id!r}:"]
        for ch in self.children:
            lines.append(f"  {ch.spec.name:<16} starts {ch.starts:3d}  restarts "
                         f"{max(0, ch.starts - 1):3d}  last: {ch.last_exit}")
        return "\n".join(lines)

    def run(self) -> int:
        """Supervise until every process has ended for good, or until Ctrl-C / SIGTERM."""
        interrupted = False
        try:
            for ch in self.children:
                self._start(ch)
            while self.step():
                time.sleep(self.poll_s)
        except KeyboardInterrupt:
            interrupted = True
            self.report("stopping on request")
        finally:
            # a second Ctrl-C must not cut the clean-up short (the children would be orphaned
            # until PDEATHSIG reaches them)
            main_thread = threading.current_thread() is threading.main_thread()
            sigs = (signal.SIGINT, signal.SIGTERM) if main_thread else ()
            old = {s: signal.signal(s, signal.SIG_IGN) for s in sigs}
            try:
                self.stop_all()
            finally:
                for s, h in old.items():
                    signal.signal(s, h)
            print(self.summary(), file=self.out, flush=True)
        if interrupted:
            return 0
        return 0 if all(ch.last_exit in ("-", "exited normally") for ch in self.children) else 1


def main(path: str, log_level: str = "WARNING") -> int:
    try:
        deployment = load_deploy(path)
    except DeployError as e:
        print(f"swarm-twin up: {e}", file=sys.stderr)
        return 2
    return Supervisor(deployment, log_level=log_level).run()
