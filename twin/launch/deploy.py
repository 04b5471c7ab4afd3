"""The deploy file of ``swarm-twin up --deploy FILE``: what one host runs, parsed and checked.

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

Every child's command line is parsed at once (:func:`parse_deploy`), so a typo fails before
anything starts; :mod:`twin.launch.supervisor` runs the processes.
"""

from __future__ import annotations

import contextlib
import io
import os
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
    if (
        not isinstance(value, list)
        or not value
        or not all(type(r) is int and 1 <= r <= MAX_ROBOT_ID for r in value)
    ):
        raise DeployError(
            f"{where}: must be a count or a non-empty list of robot ids in "
            f"[1, {MAX_ROBOT_ID}], got {value!r}"
        )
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
    from twin.launch.cli import build_parser, subcommands

    return name in subcommands(build_parser())


def _parse_host(data: dict[str, Any]) -> tuple[str, list[str], str | None]:
    """The [host] table: (run_id, zenoh flags for the others, topic prefix)."""
    from twin.protocol.config import ConfigError, _check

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
    return run_id, host_zenoh, prefix


def _parse_restart(data: dict[str, Any]) -> RestartPolicy:
    """The [restart] table: the supervisor's back-off, each key in its range."""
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
        raise DeployError(
            f"restart.backoff_max_s: must be >= backoff_initial_s "
            f"({values['backoff_initial_s']:g}), got {values['backoff_max_s']:g}"
        )
    return RestartPolicy(**values)


def _parse_process(
    where: str, p: Any, check_cli: bool, run_id: str, host_zenoh: list[str], prefix: str | None
) -> list[ProcessSpec]:
    """One [[process]] table checked: its process, or one per robot for kind = "agent"."""
    if not isinstance(p, dict):
        raise DeployError(f"{where}: must be a table ([[process]])")
    _unknown(where, p, _PROCESS_KEYS)
    kind = p.get("kind")
    if kind not in KINDS:
        raise DeployError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "router" and check_cli and not _has_command("router"):
        raise DeployError(
            f"{where}.kind: 'router' needs the `swarm-twin router` command, "
            "which this install lacks; allowed here: world, agent, dashboard"
        )
    args = _strings(f"{where}.args", p.get("args", []))
    # the router serves the others: [host] zenoh (how to reach it) is not its own
    zflags = _strings(f"{where}.zenoh", p.get("zenoh", [] if kind == "router" else host_zenoh))
    for a in args + zflags:
        if a.split("=", 1)[0] in _RESERVED_ARGS:
            raise DeployError(
                f"{where}.args: {a.split('=', 1)[0]} is set by the supervisor "
                "(use [host] run_id / prefix, process.robots)"
            )
    restart = p.get("restart", "on-failure")
    if restart not in RESTART_POLICIES:
        raise DeployError(
            f"{where}.restart: must be one of {', '.join(RESTART_POLICIES)}, got {restart!r}"
        )
    if "robots" in p and kind != "agent":
        raise DeployError(f'{where}.robots: only for kind = "agent", not {kind!r}')
    name = p.get("name", kind)
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise DeployError(f"{where}.name: must be a non-empty word, got {name!r}")
    common = [*zflags, *(["--prefix", prefix] if prefix else [])]
    if kind == "agent":
        robots = _robots(f"{where}.robots", p.get("robots", 1))
        # "{id}" in a flag is the robot's id: --user robot{id} logs each in as itself
        new = [
            ProcessSpec(
                f"{name}-{r}",
                kind,
                tuple(
                    a.replace("{id}", str(r))
                    for a in ("agent", "--id", str(r), "--run-id", run_id, *common, *args)
                ),
                restart,
            )
            for r in robots
        ]
    elif kind == "router":
        new = [ProcessSpec(name, kind, ("router", *zflags, *args), restart)]
    else:
        new = [ProcessSpec(name, kind, (kind, "--run-id", run_id, *common, *args), restart)]
    return new


def parse_deploy(data: dict[str, Any], check_cli: bool = True) -> Deployment:
    """A :class:`Deployment` from the TOML tables; raises :class:`DeployError`."""
    _unknown("deploy", data, ("host", "process", "restart"))
    run_id, host_zenoh, prefix = _parse_host(data)
    policy = _parse_restart(data)

    tables = data.get("process", [])
    if not isinstance(tables, list) or not tables:
        raise DeployError("process: at least one [[process]] table is needed")
    specs: list[ProcessSpec] = []
    for i, p in enumerate(tables):
        where = f"process[{i}]"
        new = _parse_process(where, p, check_cli, run_id, host_zenoh, prefix)
        for spec in new:
            if any(s.name == spec.name for s in specs):
                raise DeployError(
                    f"{where}.name: {spec.name!r} is used twice; names must be "
                    'unique (set name = "...")'
                )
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
