"""The twin's scene in viser, drawn batched: one node per kind of thing, not per thing.

Static (drawn once from :func:`twin.protocol.site.layout`): corridor walls and the zone's outline,
the charging/maintenance zone, the reference beacon. Per tick (only positions, colours and
visibility change): the remaining soil blocks (one batched mesh, rewritten only when ``soil_face_x``
changes), the robots (one batched mesh: heading and a colour for the controller state), where
each agent believes it is, each robot's sensing range as a ring (one instanced mesh), the comm
chain as one ``add_line_segments`` node (broken links red), and a label per robot with its fault
flags.
"""

from __future__ import annotations

import math

import numpy as np
import viser

from dashboard.chain import DASHES, LINK_BROKEN, LINK_OK, comm_chain_segments, dashed
from dashboard.labels import label_height_m, label_size, label_text, place_labels
from twin.protocol import params as P
from twin.protocol.site import Layout
from twin.protocol.wire import AgentState, WorldState

Z_FLOOR = 0.0
BEACON_TEXT = "beacon"
LABEL_MOVE_M = 0.02  # a label moves when its place has moved this far (m)
ROBOT_HEIGHT = 0.08
BLOCK_HEIGHT = 0.12
CIRCLE_SEGMENTS = 48
#: Width of the sensing-range ring as a share of its radius: the ring is one instanced mesh
#: scaled by each robot's range (3 cm at the full 2.5 m, 6 mm at the 0.5 m floor).
RING_WIDTH_SHARE = 0.012

#: RGB per controller state (``robot_agent.controller`` state names)
STATE_COLOURS: dict[str, tuple[int, int, int]] = {
    "leave_zone": (120, 190, 255),
    "to_face": (40, 110, 230),
    "excavate": (240, 140, 20),
    "return": (40, 170, 80),
    "deposit": (20, 180, 170),
    "recharge": (240, 210, 40),
    "maintenance": (150, 80, 220),
    "wait_operator": (230, 40, 200),
    "lost": (220, 40, 40),
    "dead": (60, 60, 60),
    "agent_lost": (150, 150, 150),  # the world has no word from its agent: greyed
    "immobile": (120, 70, 40),
}
UNKNOWN_COLOUR = (200, 200, 200)
SOIL_COLOUR = (150, 105, 60)


def _robot_mesh(radius: float = P.ROBOT_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """A flat disc with a nose along +x (so heading shows from above): vertices, faces."""
    ring = [(1.5 * radius, 0.0)]
    for k in range(13):
        a = math.radians(35 + k * (290 / 12))
        ring.append((radius * math.cos(a), radius * math.sin(a)))
    n = len(ring)
    top = [(x, y, ROBOT_HEIGHT) for x, y in ring] + [(0.0, 0.0, ROBOT_HEIGHT)]
    bottom = [(x, y, 0.0) for x, y in ring] + [(0.0, 0.0, 0.0)]
    verts = np.array(top + bottom, dtype=np.float32)
    c_top, c_bot = n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces.append((c_top, i, j))  # top, counter-clockwise seen from above
        faces.append((c_bot, n + 1 + j, n + 1 + i))
        faces.append((i, n + 1 + i, n + 1 + j))  # side
        faces.append((i, n + 1 + j, j))
    return verts, np.array(faces, dtype=np.uint32)


def _ring_mesh(segments: int = CIRCLE_SEGMENTS) -> tuple[np.ndarray, np.ndarray]:
    """A flat annulus of outer radius 1 in the z = 0 plane: vertices, faces (seen from above)."""
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    inner = 1.0 - RING_WIDTH_SHARE
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    verts = np.concatenate([ring, ring * [inner, inner, 1.0]]).astype(np.float32)
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces.append((i, segments + i, segments + j))
        faces.append((i, segments + j, j))
    return verts, np.array(faces, dtype=np.uint32)


def _box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A unit cube centred at the origin: vertices, faces."""
    v = np.array(
        [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32
    )
    f = [
        (0, 1, 3),
        (0, 3, 2),
        (4, 6, 7),
        (4, 7, 5),
        (0, 4, 5),
        (0, 5, 1),
        (2, 3, 7),
        (2, 7, 6),
        (0, 2, 6),
        (0, 6, 4),
        (1, 5, 7),
        (1, 7, 3),
    ]
    return v, np.array(f, dtype=np.uint32)


def _yaw(heading: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) of rotations by ``heading`` about +z."""
    h = np.asarray(heading, dtype=np.float64) / 2.0
    return np.stack([np.cos(h), np.zeros_like(h), np.zeros_like(h), np.sin(h)], axis=1)


class SwarmScene:
    """Scene nodes of one run; :meth:`update` sets what changed since the last tick.

    Args:
        server: the viser server.
        layout: the site (from the run's ``RunConfig``).
        n_robots: swarm size.
    """

    def __init__(self, server: viser.ViserServer, layout: Layout, n_robots: int):
        self.server = server
        self.layout = layout
        self.n = n_robots
        self._faces: tuple[float, ...] | None = None
        self._labels: list[str] = [""] * n_robots
        self._label_at: list[tuple[float, float]] = [(math.inf, math.inf)] * n_robots
        self._ranges_at: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._label_h = label_height_m(self.layout.x_end - self.layout.zone_x_min)
        bw, bh = label_size(BEACON_TEXT, self._label_h)
        bx, by = P.BEACON_XY
        self._beacon_box = (bx - bw / 2, by - 0.08 - bh, bx + bw / 2, by - 0.08)
        self._draw_site()
        self._draw_soil()
        self._draw_robots()

    # --- drawn once ----------------------------------------------------------------------------

    def _draw_site(self) -> None:
        s, lay = self.server.scene, self.layout
        s.set_up_direction("+z")
        # Seen from above, the default environment map washes the colours out: flat, even light.
        s.configure_environment_map(None)
        s.configure_default_lights(enabled=False)
        s.add_light_ambient("/light/ambient", intensity=1.2)
        s.add_light_directional("/light/sun", intensity=1.5, position=(0.0, 0.0, 10.0))
        cx = 0.5 * (lay.zone_x_min + lay.x_end)
        span = lay.x_end - lay.zone_x_min
        self.server.initial_camera.position = (cx, -0.01, 0.9 * span)
        self.server.initial_camera.look_at = (cx, 0.0, 0.0)
        self.server.initial_camera.up = (0.0, 1.0, 0.0)
        walls = np.array(
            [[(a[0], a[1], 0.05), (b[0], b[1], 0.05)] for a, b in lay.walls()], dtype=np.float32
        )
        s.add_line_segments("/site/walls", walls, (30, 30, 30), thickness=0.03)
        zone_len = -lay.zone_x_min
        s.add_box(
            "/site/maintenance_zone",
            color=(250, 230, 120),
            dimensions=(zone_len, 2 * lay.zone_half_width, 0.005),
            position=(lay.zone_x_min / 2.0, 0.0, Z_FLOOR),
            opacity=0.5,
            cast_shadow=False,
            receive_shadow=False,
        )
        exc = np.array(
            [[(lay.x_soil, -lay.half_width, 0.01), (lay.x_soil, lay.half_width, 0.01)]],
            dtype=np.float32,
        )
        s.add_line_segments("/site/excavation_zone_start", exc, (200, 160, 120), thickness=0.01)
        bx, by = P.BEACON_XY
        s.add_icosphere("/site/beacon", radius=0.05, color=(255, 200, 0), position=(bx, by, 0.05))
        s.add_label(
            "/site/beacon_label",
            BEACON_TEXT,
            position=(bx, by - 0.08, 0.1),
            anchor="top-center",
        )

    def _draw_soil(self) -> None:
        lay = self.layout
        cols = np.arange(lay.n_cols)
        rows = np.arange(lay.n_rows)
        cc, rr = np.meshgrid(cols, rows)
        self._block_x = lay.x_soil + (cc.ravel() + 0.5) * P.BLOCK_SIZE
        self._block_row = rr.ravel()
        y = np.array([lay.row_centre(int(r)) for r in self._block_row])
        pos = np.stack([self._block_x, y, np.full_like(y, BLOCK_HEIGHT / 2)], axis=1)
        v, f = _box_mesh()
        n = len(pos)
        self.total_blocks = self.remaining = n
        self._block_full = np.tile([P.BLOCK_SIZE * 0.94, P.BLOCK_SIZE * 0.94, BLOCK_HEIGHT], (n, 1))
        self.soil = self.server.scene.add_batched_meshes_simple(
            "/soil",
            v,
            f,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (n, 1)),
            batched_positions=pos.astype(np.float32),
            batched_scales=self._block_full.astype(np.float32),
            batched_colors=SOIL_COLOUR,
            lod="off",
            cast_shadow=False,
        )

    def _draw_robots(self) -> None:
        s, n = self.server.scene, self.n
        v, f = _robot_mesh()
        self.robots = s.add_batched_meshes_simple(
            "/robots",
            v,
            f,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (n, 1)),
            batched_positions=np.zeros((n, 3), dtype=np.float32),
            batched_colors=np.tile(UNKNOWN_COLOUR, (n, 1)).astype(np.uint8),
            lod="off",
        )
        self.beliefs = s.add_point_cloud(
            "/beliefs",
            np.zeros((n, 3), dtype=np.float32),
            np.tile((255, 255, 255), (n, 1)).astype(np.uint8),
            point_size=0.05,
            point_shape="circle",
        )
        self.belief_error = s.add_line_segments(
            "/belief_error",
            np.zeros((n, 2, 3), dtype=np.float32),
            (120, 120, 120),
            thickness=0.008,
        )
        # One instanced ring (positions and scales per robot), not n x 48 line segments: a
        # refresh sends 2 small arrays, and a software-rendered browser draws one mesh.
        rv, rf = _ring_mesh()
        self.ranges = s.add_batched_meshes_simple(
            "/sensing_range",
            rv,
            rf,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (n, 1)),
            batched_positions=np.zeros((n, 3), dtype=np.float32),
            batched_scales=np.full((n, 3), 1e-4, dtype=np.float32),
            batched_colors=(90, 160, 255),
            lod="off",
            side="double",
            cast_shadow=False,
            receive_shadow=False,
        )
        # off until asked for (the dashboard's "sensing ranges" box): five 2.5 m rings
        # dominate a 2 m site and hide the chain
        self.ranges.visible = False
        self.comm_chain = s.add_line_segments(
            "/comm_chain",
            np.zeros((n * DASHES, 2, 3), dtype=np.float32),
            np.tile(LINK_OK, (n * DASHES, 2, 1)).astype(np.uint8),
            thickness=0.035,
        )
        self.labels = self._draw_labels(n)

    def _draw_labels(self, n: int) -> list:
        """A label per robot, placed each tick (dashboard.labels)."""
        return [
            self.server.scene.add_label(
                f"/labels/robot_{r}",
                f"R{r}",
                position=(0.0, 0.0, 0.2),
                anchor="center-center",  # (placed by their boxes' centres)
            )
            for r in range(1, n + 1)
        ]

    # --- per tick --------------------------------------------------------------------------------

    def update(self, world: WorldState | None, agents: dict[int, AgentState]) -> None:
        """Set positions, colours and visibility from the latest ground truth and beliefs."""
        if world is None:
            return
        robots = [r for r in world.robots if isinstance(r, dict)][: self.n]
        if len(robots) < self.n:
            return
        self._update_soil(world.soil_face_x, world.soil_face_mass)
        xy = np.array([[float(r.get("x", 0.0)), float(r.get("y", 0.0))] for r in robots])
        heading = np.array([float(r.get("heading_rad", 0.0)) for r in robots])
        alive = np.array([bool(r.get("alive", True)) for r in robots])
        responsive = [bool(r.get("responsive", True)) for r in robots]
        range_m = np.array([float(r.get("range_m", 0.0)) for r in robots])
        pos = np.column_stack([xy, np.full(self.n, Z_FLOOR)]).astype(np.float32)
        colours = []
        for i in range(self.n):
            a = agents.get(i + 1)
            state = "dead" if not alive[i] else (a.state if a is not None else "")
            if alive[i] and not responsive[i]:
                state = "agent_lost"
            colours.append(STATE_COLOURS.get(state, UNKNOWN_COLOUR))
        self.robots.batched_positions = pos
        self.robots.batched_wxyzs = _yaw(heading).astype(np.float32)
        self.robots.batched_colors = np.array(colours, dtype=np.uint8)
        self._update_beliefs(xy, agents)
        self._ranges_at = (xy, range_m, alive)
        self._update_ranges(xy, range_m, alive)
        self.comm_chain.points, self.comm_chain.colors = dashed(
            *comm_chain_segments(xy, range_m, alive, agents)
        )
        texts = [
            label_text(i + 1, r, agents.get(i + 1), bool(alive[i]), responsive[i])
            for i, r in enumerate(robots)
        ]
        boxes = place_labels(
            [(float(x), float(y)) for x, y in xy], texts, [self._beacon_box], self._label_h
        )
        for i, (text, box) in enumerate(zip(texts, boxes, strict=True)):
            if text != self._labels[i]:
                self.labels[i].text = text
                self._labels[i] = text
            at = (0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3]))
            last = self._label_at[i]
            # (a label is a scene node of its own: a message and a re-render in the browser
            # each; a robot crawls under a centimetre a refresh, so most refreshes send none)
            if abs(at[0] - last[0]) + abs(at[1] - last[1]) >= LABEL_MOVE_M:
                self.labels[i].position = (at[0], at[1], 0.2)
                self._label_at[i] = at

    def _update_soil(self, face_x: list, face_mass: list) -> None:
        key = tuple(face_x) + tuple(face_mass)
        if key == self._faces or len(face_x) != self.layout.n_rows:
            return
        self._faces = key
        fx = np.asarray(face_x, dtype=np.float64)[self._block_row]
        left = self._block_x - P.BLOCK_SIZE / 2  # the block's near edge
        remaining = left >= fx - 1e-6
        scales = self._block_full.copy()
        # The face block shrinks in height with its remaining mass; dug blocks vanish.
        face = np.abs(left - fx) < 1e-6
        mass = np.asarray(face_mass, dtype=np.float64)[self._block_row]
        scales[face, 2] *= np.clip(mass[face], 0.05, 1.0)
        scales[~remaining] = 1e-4
        self.remaining = int(remaining.sum())
        self.soil.batched_scales = scales.astype(np.float32)

    def _update_beliefs(self, xy: np.ndarray, agents: dict[int, AgentState]) -> None:
        belief = xy.copy()
        colours = np.tile((255, 255, 255), (self.n, 1))
        for i in range(self.n):
            a = agents.get(i + 1)
            if a is not None:
                belief[i] = (a.x, a.y)
                if not a.localised:
                    colours[i] = LINK_BROKEN
        z = np.full((self.n, 1), ROBOT_HEIGHT + 0.02)
        pts = np.hstack([belief, z]).astype(np.float32)
        self.beliefs.points = pts
        self.beliefs.colors = colours.astype(np.uint8)
        truth = np.hstack([xy, z]).astype(np.float32)
        self.belief_error.points = np.stack([truth, pts], axis=1)

    def show_ranges(self, on: bool) -> None:
        """Show or hide the sensing ranges; shown, they are drawn at once where the robots
        last were (a paused replay sends no new state to draw them with)."""
        self.ranges.visible = on
        if on and self._ranges_at is not None:
            self._update_ranges(*self._ranges_at)

    def _update_ranges(self, xy: np.ndarray, range_m: np.ndarray, alive: np.ndarray) -> None:
        if not self.ranges.visible:
            return  # (off by default: the browser need not move rings it does not draw)
        r = np.where(alive, range_m, 1e-4)  # the dead sense nothing: their ring vanishes
        self.ranges.batched_positions = np.column_stack([xy, np.full(self.n, 0.02)]).astype(
            np.float32
        )
        self.ranges.batched_scales = np.column_stack([r, r, np.ones(self.n)]).astype(np.float32)
