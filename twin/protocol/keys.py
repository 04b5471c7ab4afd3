"""Key expressions of one run: every key of swarm-twin's bus (the key space: twin.protocol.wire)."""

from __future__ import annotations

DEFAULT_PREFIX = "swarm/@v1"
MAX_ROBOT_ID = 1000


class Keys:
    """Key expressions of one run. ``Keys("run7").sense(3)`` -> ``swarm/@v1/run7/robot/3/sense``."""

    def __init__(self, run: str = "default", prefix: str = DEFAULT_PREFIX):
        for name, value in (("run", run), ("prefix", prefix)):
            if not value or any(c in value for c in "*$?#") or value.strip("/") != value:
                raise ValueError(
                    f"{name} {value!r} must be a non-empty key expression chunk without "
                    "wildcards and without leading or trailing '/'"
                )
        if "/" in run:
            raise ValueError(f"run {run!r} must be a single chunk (no '/')")
        self.run = run
        self.prefix = prefix
        self.root = f"{prefix}/{run}"

    def _robot(self, robot: int, leaf: str) -> str:
        return f"{self.root}/robot/{robot}/{leaf}"

    def sense(self, robot: int) -> str:
        return self._robot(robot, "sense")

    def act(self, robot: int) -> str:
        return self._robot(robot, "act")

    def peer(self, robot: int) -> str:
        return self._robot(robot, "peer")

    def state(self, robot: int) -> str:
        return self._robot(robot, "state")

    def all_robots(self, leaf: str) -> str:
        """Wildcard over every robot, e.g. ``all_robots("act")``."""
        return f"{self.root}/robot/*/{leaf}"

    @property
    def world_state(self) -> str:
        return f"{self.root}/world/state"

    @property
    def world_events(self) -> str:
        return f"{self.root}/world/events"

    @property
    def world_run(self) -> str:
        return f"{self.root}/world/run"

    @property
    def world_results(self) -> str:
        return f"{self.root}/world/results"

    @property
    def replay_cmd(self) -> str:
        return f"{self.root}/replay/cmd"

    @property
    def replay_status(self) -> str:
        return f"{self.root}/replay/status"

    @property
    def world_config(self) -> str:
        return f"{self.root}/world/config"

    @property
    def cmd_maintain(self) -> str:
        return f"{self.root}/world/cmd/maintain"

    @property
    def cmd_control(self) -> str:
        return f"{self.root}/world/cmd/control"

    @property
    def alive_world(self) -> str:
        return f"{self.root}/alive/world"

    def alive_robot(self, robot: int) -> str:
        return f"{self.root}/alive/robot/{robot}"

    @property
    def alive_robots(self) -> str:
        return f"{self.root}/alive/robot/*"

    def alive_dashboard(self, name: str) -> str:
        return f"{self.root}/alive/dashboard/{name}"

    def robot_id(self, key: str) -> int | None:
        """The robot id of ``<root>/robot/<id>/<leaf>`` or ``<root>/alive/robot/<id>``, else None.

        Only keys of this run count, and only ASCII decimal ids in [1, MAX_ROBOT_ID].
        """
        key = str(key)
        head = self.root + "/"
        if not key.startswith(head):
            return None
        parts = key[len(head) :].split("/")
        if len(parts) != 3:
            return None
        if parts[0] == "robot":
            token = parts[1]
        elif parts[0] == "alive" and parts[1] == "robot":
            token = parts[2]
        else:
            return None
        if not (token.isascii() and token.isdigit() and len(token) <= 6):
            return None
        n = int(token)
        return n if 1 <= n <= MAX_ROBOT_ID else None
