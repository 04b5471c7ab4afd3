"""The state of :class:`twin.world.world.World` that its mixins share, declared.

The world's mixins (:mod:`twin.world.operations`, :mod:`twin.world.soil`,
:mod:`twin.world.watches`) work on state the world holds: it sets every attribute below (in
``__init__`` and ``reset``). :class:`WorldHost`, their common base, declares those attributes and
the methods one mixin calls on another, so that each mixin is checked against them (mypy); at
run time it holds nothing and adds nothing to any lookup.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pymunk

from twin.protocol.site import Layout
from twin.protocol.wire import Event
from twin.world.degradation import Degradation, Maintenance
from twin.world.metrics import Metrics
from twin.world.sensing import Sensors
from twin.world.stalls import StallWatch


class WorldHost:
    """What the world's mixins use of it (per robot: lists indexed by robot id - 1)."""

    n: int  # robots
    layout: Layout
    tick: int
    degradation: Degradation
    maintenance: Maintenance
    metrics: Metrics
    sensors: Sensors
    _auto: bool  # maintenance mode auto (else operator)
    _events: list[Event]  # raised since the last drain_events()
    # the robots
    alive: list[bool]
    responsive: list[bool]  # its agent answers
    recall: list[bool]
    payload: list[float]
    _x: list[float]
    _y: list[float]
    _th: list[float]
    _request: list[tuple[str, ...]]  # flagged subsystems, in the agent's order
    _localised: list[bool]  # as its agent last reported
    _state: list[str]  # the controller state its agent last reported
    _charging: list[bool]
    _waiting: list[bool]  # for the operator's maintenance
    _moving: list[bool]  # its drive carries a commanded motion
    _contact: list[tuple[int, int]]  # (row, face index) its tool touches
    _chain: list[bool]  # connected to the beacon at the last peer tick
    _stranded_tick: list[int]  # when it last stood in the corridor for a person
    # physics
    _space: pymunk.Space
    _bodies: list[pymunk.Body]
    _drives: list[pymunk.Body]  # kinematic bodies carrying the commanded motion
    _wall_boxes: np.ndarray
    # soil, per row
    _face: list[int]  # index of the face block
    _dug: int  # blocks of each row dug before the run (RunConfig.tunnel_dug_m)
    _face_mass: list[float]  # its remaining mass
    _soil_shapes: list[pymunk.Shape | None]
    # watches
    deadlocks: StallWatch
    unlocalised_stalls: StallWatch
    immobile_stalls: StallWatch
    stranded: int  # episodes
    stranded_ticks: int

    if TYPE_CHECKING:

        @property
        def t(self) -> float: ...  # the world's

        def _event(self, kind: str, robot: int, detail: str) -> None: ...  # operations'

        def _tool_contact(
            self, x: float, y: float, c: float, s: float
        ) -> tuple[int, int]: ...  # soil's
