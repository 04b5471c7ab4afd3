"""A run as Foxglove's well-known messages, made from its bus messages as they are recorded.

Beside the bus's own channels a recording has (message encoding ``json``, the schemas Foxglove
publishes, vendored in ``foxglove_schemas/``):

- ``/scene/site`` (``foxglove.SceneUpdate``): the corridor and zone walls, the charging and
  maintenance zone, the beacon; from each ``RunInfo`` whose site differs from the last;
- ``/scene/soil`` (``foxglove.SceneUpdate``): every remaining soil block (the face block of
  each row as high as its remaining mass), from each ``WorldState`` whose faces moved;
- ``/scene/robots`` (``foxglove.SceneUpdate``): an entity per robot (``robot/<id>``), a disc
  with a nose along its heading, coloured by its state, labelled with its id, from each
  ``WorldState`` (ground truth, 10 Hz);
- ``/tf`` (``foxglove.FrameTransforms``): frame ``robot<id>`` in frame ``world`` for every
  robot, from each ``WorldState``;
- ``/log`` (``foxglove.Log``): each world ``Event``.

Each update holds the whole of what its topic shows, so Foxglove's seek (the latest message of
each topic) draws the scene right. Frame ``world`` is the site's: x along the tunnel, 0 at its
mouth (``twin.protocol.site``). These channels are views: a replay does not publish them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import cache
from importlib import resources
from typing import Any

from twin.protocol import params as P
from twin.protocol.site import layout

SITE, SOIL, ROBOTS, TF, LOG = "/scene/site", "/scene/soil", "/scene/robots", "/tf", "/log"
SCENE_UPDATE, FRAME_TRANSFORMS, FOXGLOVE_LOG = (
    "foxglove.SceneUpdate",
    "foxglove.FrameTransforms",
    "foxglove.Log",
)
WORLD_FRAME = "world"
HEIGHT_M = 0.08  # a robot's and a wall's height; a block's is BLOCK_SIZE
#: foxglove.LogLevel of each event kind (the rest are INFO)
WARNING_EVENTS = ("fault_raised", "robot_depleted", "agent_lost", "command_refused")
STATE_COLOURS = {  # rgb of a robot: why it is not simply at work
    "dead": (0.25, 0.25, 0.25),
    "unresponsive": (0.6, 0.6, 0.6),
    "waiting_operator": (0.9, 0.15, 0.8),
    "maintenance": (0.6, 0.3, 0.85),
    "working": (0.15, 0.45, 0.9),
}
Topic = tuple[str, str, dict[str, Any]]  # (topic, schema name, message)


@cache
def schema(name: str) -> bytes:
    """The JSON Schema text of Foxglove's ``name`` (``foxglove.SceneUpdate``, ...)."""
    file = name.removeprefix("foxglove.") + ".json"
    return (resources.files(__package__) / "foxglove_schemas" / file).read_bytes()


def stamp(ns: int) -> dict[str, int]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
    }


def _rgba(rgb: tuple[float, float, float], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def _entity(ns: int, entity_id: str, **primitives: list) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` in the world frame, every field set (the schema needs them)."""
    out: dict[str, Any] = {
        "timestamp": stamp(ns),
        "frame_id": WORLD_FRAME,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},  # until replaced
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        out[kind] = primitives.get(kind, [])
    out["models"] = []
    return out


def _cube(x: float, y: float, z: float, size: tuple[float, float, float], rgba) -> dict:
    return {
        "pose": _pose(x, y, z),
        "size": {"x": size[0], "y": size[1], "z": size[2]},
        "color": rgba,
    }


def site_entity(ns: int, config: dict[str, Any]) -> dict[str, Any]:
    """Walls, zone and beacon of the run's site (its config's robots and dimensions)."""
    lay = layout(
        int(config.get("robots", P.N_ROBOTS)),
        float(config.get("tunnel_width_m", P.CORRIDOR_WIDTH)),
        float(config.get("soil_length_m", P.SOIL_LENGTH)),
    )
    points = [{"x": x, "y": y, "z": HEIGHT_M / 2} for segment in lay.walls() for (x, y) in segment]
    walls = {
        "type": 2,  # LINE_LIST: a segment per pair of points
        "pose": _pose(0.0, 0.0),
        "thickness": 0.03,
        "scale_invariant": False,
        "points": points,
        "color": _rgba((0.85, 0.85, 0.85)),
        "colors": [],
        "indices": [],
    }
    zx, zy = lay.zone_x_min, lay.zone_half_width
    zone = _cube(zx / 2, 0.0, 0.001, (-zx, 2 * zy, 0.002), _rgba((0.3, 0.8, 0.4), 0.3))
    bx, by = P.BEACON_XY
    beacon = {
        "pose": _pose(bx, by, 0.05),
        "size": {"x": 0.06, "y": 0.06, "z": 0.06},
        "color": _rgba((1.0, 0.9, 0.1)),
    }
    return _entity(ns, "site", lines=[walls], cubes=[zone], spheres=[beacon])


def soil_entity(
    ns: int, config: dict[str, Any], face_x: list[float], face_mass: list[float]
) -> dict[str, Any]:
    """The remaining blocks: in each row, from its face block (as high as its remaining mass)
    to the corridor's end."""
    lay = layout(
        int(config.get("robots", P.N_ROBOTS)),
        float(config.get("tunnel_width_m", P.CORRIDOR_WIDTH)),
        float(config.get("soil_length_m", P.SOIL_LENGTH)),
    )
    b, colour = P.BLOCK_SIZE, _rgba((0.59, 0.41, 0.24))
    cubes = []
    for row, (fx, mass) in enumerate(zip(face_x, face_mass, strict=False)):
        y = lay.row_centre(row)
        for k in range(max(0, round((lay.x_end - fx) / b))):
            h = b * (mass if k == 0 else 1.0)
            x = fx + k * b + b / 2
            cubes.append(_cube(x, y, h / 2, (b * 0.96, b * 0.96, h), colour))
    return _entity(ns, "soil", cubes=cubes)


def _robot_colour(robot: dict[str, Any]) -> tuple[float, float, float]:
    if not robot.get("alive", True):
        return STATE_COLOURS["dead"]
    if not robot.get("responsive", True):
        return STATE_COLOURS["unresponsive"]
    if robot.get("waiting_operator"):
        return STATE_COLOURS["waiting_operator"]
    if robot.get("maintenance"):
        return STATE_COLOURS["maintenance"]
    return STATE_COLOURS["working"]


def robot_entity(ns: int, robot: dict[str, Any]) -> dict[str, Any]:
    """Robot ``robot`` (a ``WorldState.robots`` map): a disc, a nose, its id above it."""
    x, y, yaw = robot.get("x", 0.0), robot.get("y", 0.0), robot.get("heading_rad", 0.0)
    colour, r = _rgba(_robot_colour(robot)), P.ROBOT_RADIUS
    body = {
        "pose": _pose(x, y, HEIGHT_M / 2, yaw),
        "size": {"x": 2 * r, "y": 2 * r, "z": HEIGHT_M},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": colour,
    }
    nose = {
        "pose": _pose(x, y, HEIGHT_M + 0.01, yaw),
        "shaft_length": r,
        "shaft_diameter": 0.02,
        "head_length": 0.05,
        "head_diameter": 0.05,
        "color": _rgba((1.0, 1.0, 1.0)),
    }
    label = {
        "pose": _pose(x, y, HEIGHT_M + 0.12),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": _rgba((1.0, 1.0, 1.0)),
        "text": str(robot.get("id", "?")),
    }
    return _entity(ns, f"robot/{robot.get('id')}", cylinders=[body], arrows=[nose], texts=[label])


def transforms(ns: int, robots: list[dict[str, Any]]) -> dict[str, Any]:
    """``foxglove.FrameTransforms``: each robot's frame in the world's."""
    out = []
    for robot in robots:
        pose = _pose(robot.get("x", 0.0), robot.get("y", 0.0), 0.0, robot.get("heading_rad", 0.0))
        out.append(
            {
                "timestamp": stamp(ns),
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": f"robot{robot.get('id')}",
                "translation": pose["position"],
                "rotation": pose["orientation"],
            }
        )
    return {"transforms": out}


def log(ns: int, event: dict[str, Any]) -> dict[str, Any]:
    """``foxglove.Log`` of a world ``Event``."""
    kind, robot, detail = event.get("kind", ""), event.get("robot", 0), event.get("detail", "")
    about = f" robot {robot}" if robot else ""
    return {
        "timestamp": stamp(ns),
        "level": 3 if kind in WARNING_EVENTS else 2,  # WARNING, INFO
        "message": f"{kind}{about}" + (f": {detail}" if detail else ""),
        "name": "world",
        "file": "",
        "line": 0,
    }


class Scene:
    """The Foxglove messages each recorded bus message adds (:meth:`views`)."""

    def __init__(self) -> None:
        self._config: dict[str, Any] | None = None
        self._site: tuple | None = None
        self._faces: tuple | None = None

    def views(self, kind: str, value: dict[str, Any], ns: int) -> Iterator[Topic]:
        """``(topic, schema name, message)`` for a message of wire class ``kind`` at ``ns``."""
        if kind == "RunInfo" and type(value.get("config")) is dict:
            self._config = value["config"]
            site = tuple(self._config.get(k) for k in ("robots", "tunnel_width_m", "soil_length_m"))
            if site != self._site:
                self._site = site
                yield SITE, SCENE_UPDATE, _update([site_entity(ns, self._config)])
        elif kind == "WorldState":
            robots = [r for r in value.get("robots", ()) if type(r) is dict]
            faces = (tuple(value.get("soil_face_x", ())), tuple(value.get("soil_face_mass", ())))
            if faces != self._faces and self._config is not None:
                self._faces = faces
                soil = soil_entity(ns, self._config, list(faces[0]), list(faces[1]))
                yield SOIL, SCENE_UPDATE, _update([soil])
            yield ROBOTS, SCENE_UPDATE, _update([robot_entity(ns, r) for r in robots])
            yield TF, FRAME_TRANSFORMS, transforms(ns, robots)
        elif kind == "Event":
            yield LOG, FOXGLOVE_LOG, log(ns, value)


def _update(entities: list[dict[str, Any]]) -> dict[str, Any]:
    return {"deletions": [], "entities": entities}
