"""One robot's controller process core: sensor frame and peer messages in, commands out.

Pure and deterministic: no transport, no wall clock; all randomness comes from
``np.random.default_rng([config.seed, robot_id])``. The same frames and peer messages in the
same order give the same outputs, bit for bit. The agent imports only the published model
(``twin.protocol.params``, ``twin.protocol.equations``, ``twin.protocol.wire``,
``twin.protocol.config``, ``twin.protocol.site``), never the world: it knows its own
:class:`~twin.protocol.wire.SenseFrame` and its neighbours'
:class:`~twin.protocol.wire.Peer` messages, nothing else.

Per step: PFDDR records the draws of the previous act, the localiser predicts and corrects, the
handshake runs at peer ticks (every step with averaged handshake states), completed maintenance
clears flags, the drive watch reads the encoders (``robot_agent.drive_watch``), then the
controller acts. At peer ticks (``tick % PEER_EVERY == 0``) the agent also emits its peer
message (self-estimated state, 10 Hz) and its telemetry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from robot_agent.controller import DEAD, IMMOBILE, MOVING, Controller
from robot_agent.detectors.factory import make_detector
from robot_agent.drive_watch import DriveWatch
from robot_agent.localisation import ChainLocaliser
from twin.protocol import params as P
from twin.protocol import site
from twin.protocol.config import RunConfig
from twin.protocol.wire import Act, AgentState, Peer, SenseFrame

_COORD_LIMIT = 1e4


@dataclass(slots=True)
class AgentOutput:
    """What one control step produces.

    Attributes:
        act: the commands of this tick (every step).
        peer: the peer message, on ticks with ``tick % PEER_EVERY == 0``, else None.
        state: the telemetry message, on the same ticks as ``peer``, else None.
    """

    act: Act
    peer: Peer | None
    state: AgentState | None


def _coord(v: float) -> float:
    return min(_COORD_LIMIT, max(-_COORD_LIMIT, v))


class RobotAgent:
    """The robot agent: localisation, PFDDR and the tunnelling controller of one robot.

    Args:
        robot_id: the robot (1-based).
        config: the run; ``pfddr`` switches fault flagging, ``seed`` seeds the agent.
    """

    def __init__(self, robot_id: int, config: RunConfig):
        self.robot_id = robot_id
        self.config = config
        self.rng = np.random.default_rng([config.seed, robot_id])
        lay = site.layout(config.robots, config.tunnel_width_m, config.soil_length_m)
        two_way = config.fix_links == "two_way"
        self.localisation = ChainLocaliser(robot_id, lay.home_slot(robot_id), two_way)
        self.pfddr = make_detector(robot_id, config)  # the paper's PFDDR by default
        self.controller = Controller(robot_id, config, self.rng)
        self._wheel_cmd = (0.0, 0.0)
        self.drive = DriveWatch()  # do its own wheels still move it? (its encoders)
        self._tool_check = False  # the previous act ran the dig tool as a self-diagnosis check
        # optional detector hooks (robot_agent.detectors.factory): the check's draws, the localiser
        self._record_check = getattr(self.pfddr, "tool_check", None)
        self._after_loc = getattr(self.pfddr, "after_localisation", None)
        # the paper's PFDDR may handshake every step (RunConfig.handshake_states); the others not
        self._handshake_every_step = getattr(self.pfddr, "averaged_handshakes", False)
        self._state = self.controller.task

    @property
    def state(self) -> str:
        """The controller state reported at the last step."""
        return self._state

    def step(self, sense: SenseFrame, peers: Mapping[int, Peer]) -> AgentOutput:
        """Advance one control step.

        Args:
            sense: this robot's frame of this tick.
            peers: the latest peer message of each other robot (those of the last peer tick).
        """
        tick = sense.tick
        peer_tick = tick % P.PEER_EVERY == 0
        loc = self.localisation
        pf = self.pfddr
        if sense.alive:
            self._sense(sense, peers, tick, peer_tick, loc, pf)
        self.controller.immobile = self.drive.immobile
        left, right, dig, deposit, charge, state = self.controller.step(sense, loc, pf.flags, peers)
        if self.drive.immobile and state in MOVING:
            state = IMMOBILE  # others pass it as an obstacle (robot_agent.drive_watch)
        self._wheel_cmd = (left, right)
        self._tool_check = self.controller.checking
        self._state = state
        alive = state != DEAD
        localised = loc.localised and alive
        flags = list(pf.flags)
        act = Act(tick, self.robot_id, [left, right], dig, deposit, charge, flags, localised, state)
        if not peer_tick:
            return AgentOutput(act, None, None)
        return self._with_peer_messages(act, sense, tick, state, flags, localised, alive, loc, pf)

    def _sense(
        self, sense: SenseFrame, peers: Mapping[int, Peer], tick: int, peer_tick: bool, loc, pf
    ) -> None:
        """A living robot's frame taken in: PFDDR's observations, localisation, the handshake
        on peer ticks, and the drive watch."""
        if sense.serviced:
            pf.serviced(sense.serviced, tick)
            if any(s.startswith("motor") for s in sense.serviced):
                self.drive.reset()  # its motors are as new
        pf.observe(sense, self._wheel_cmd)
        if self._tool_check and self._record_check is not None:
            self._record_check(sense)
        loc.update(sense, peers)
        if self._after_loc is not None:
            self._after_loc(loc)
        if peer_tick or self._handshake_every_step:
            pf.handshake(sense, peers)
        self.drive.observe(self._wheel_cmd, sense.wheel_mps)

    def _with_peer_messages(
        self,
        act: Act,
        sense: SenseFrame,
        tick: int,
        state: str,
        flags: list,
        localised: bool,
        alive: bool,
        loc,
        pf,
    ) -> AgentOutput:
        """On a peer tick: the act with this robot's peer message and its telemetry."""
        hops = loc.hops if localised else 255
        x, y, heading = _coord(loc.x), _coord(loc.y), loc.heading
        battery = sense.battery
        peer = Peer(
            tick=tick,
            robot=self.robot_id,
            x=x,
            y=y,
            heading_rad=heading,
            localised=localised,
            hops=hops,
            heard=list(loc.heard) if alive else [],
            state=state,
            flags=flags,
            battery=battery,
        )
        telemetry = AgentState(
            tick=tick,
            t=sense.t,
            robot=self.robot_id,
            state=state,
            x=x,
            y=y,
            heading_rad=heading,
            localised=localised,
            hops=hops,
            battery=battery,
            payload=sense.payload,
            flags=flags,
            pfddr=pf.enabled,
            medians=pf.medians(),
            thresholds=dict(pf.thresholds),
            fill=pf.fill(),
        )
        return AgentOutput(act, peer, telemetry)
