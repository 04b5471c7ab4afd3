"""The world's soil: the blocks of each row's face, their placement as bodies, what a robot's
tool touches and digs, and the tunnel's depth.

A mixin of :class:`twin.world.world.World`, which holds the state (declared in
:class:`twin.world.host.WorldHost`).
"""

from __future__ import annotations

import math

import pymunk

from twin.protocol import params as P
from twin.world.host import WorldHost
from twin.world.sensing import FAR_BOX, tool_contact


class Soil(WorldHost):
    """The soil faces, rows of blocks; mixed into the world."""

    def _face_x(self, row: int) -> float:
        return self.layout.x_soil + self._face[row] * P.BLOCK_SIZE

    def _place_soil(self, row: int) -> None:
        """(Re)build row ``row``'s static box from its face to the end of the corridor."""
        lay, k = self.layout, len(self._wall_boxes) + row
        if (old := self._soil_shapes[row]) is not None:
            self._space.remove(old)
            self._soil_shapes[row] = None
        if self._face[row] < lay.n_cols:
            (y0, y1), x0 = lay.row_y(row), self._face_x(row)
            bb = pymunk.BB(x0, y0, lay.x_end, y1)
            shape = pymunk.Poly.create_box_bb(self._space.static_body, bb)
            shape.elasticity = shape.friction = 0.0
            self._space.add(shape)
            self._soil_shapes[row] = shape
            self.sensors.set_box(k, (x0, y0, lay.x_end, y1))
        else:
            self.sensors.set_box(k, FAR_BOX)
        self._faces = [
            (r, self._face[r], self._face_x(r), *lay.row_y(r))
            for r in range(lay.n_rows)
            if self._face[r] < lay.n_cols
        ]
        self._min_face_x = min((f[2] for f in self._faces), default=math.inf)

    def _excavated(self, i: int, row: int) -> None:
        self._face[row] += 1
        self._face_mass[row] = P.BLOCK_MASS if self._face[row] < self.layout.n_cols else 0.0
        self._place_soil(row)
        self.metrics.blocks[i] += 1  # credited to the robot that took the last of it
        self._event("block_excavated", i + 1, f"row {row} block {self._face[row] - 1}")

    def _tool_contact(self, x: float, y: float, c: float, s: float) -> tuple[int, int]:
        if x + P.ROBOT_RADIUS * c + P.TOOL_REACH < self._min_face_x:
            return (-1, -1)  # nowhere near the soil: the common case, kept cheap
        return tool_contact(x, y, c, s, self._faces)

    def soil_faces(self) -> list[tuple[float, float]]:
        """Per row: x of its face (x_end once dug through) and the face block's remaining mass."""
        return [(self._face_x(r), self._face_mass[r]) for r in range(self.layout.n_rows)]

    def tunnel_depth_m(self) -> float:
        """Depth of the tunnel dug so far: the excavated area over the corridor's width, i.e. the
        mean advance of the rows' faces from the initial face (docs/model.md)."""
        dug = sum(self._face) - self._dug * self.layout.n_rows
        return round(dug * P.BLOCK_SIZE / self.layout.n_rows, 9)

    def tunnel_max_depth_m(self) -> float:
        """How far the deepest row's face has advanced from the initial face (x_soil, or the
        face of a tunnel found dug: ``tunnel_dug_m``)."""
        return round((max(self._face) - self._dug) * P.BLOCK_SIZE, 9)
