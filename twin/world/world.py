"""The world: ground truth of one run, stepped like a gymnasium ``Env``.

``World(config).reset(seed)`` returns the tick-0 sensor frames; ``step(acts)`` applies every
robot's commands for one control step (``DT``), advances physics, soil, power, wear and
maintenance, and returns the frames of the new tick. Pure: no transport, no clock, no rendering.
All randomness comes from one numpy generator seeded in :meth:`World.reset`, drawn in fixed-size
blocks in a fixed order, so the same config and seed give bit-identical runs.

Model readings are MODEL_NOTES.md's; where this module decides something the paper leaves open,
the comment says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pymunk

from twin.protocol import equations, site
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Act, Event, SenseFrame, WorldState, wrap_angle
from twin.world.degradation import (
    COEFFS,
    EXCAVATION,
    MOTOR_LEFT,
    MOTOR_RIGHT,
    SENSOR,
    SUBSYSTEM_COEFFS,
    Degradation,
    Maintenance,
    scenario_rates,
)
from twin.world.metrics import Metrics, chain_connected
from twin.world.sensing import FAR_BOX, Sensors, dead_frame, segments_to_boxes, tool_contact
from twin.world.stalls import IMMOBILE, TRAVELLING, WAIT_OPERATOR, StallWatch

#: Stands in the corridor for a person less than this apart are one ``stranded`` episode.
STRANDED_GAP_S = 5.0
_STRANDED_GAP_TICKS = round(STRANDED_GAP_S / P.DT)

#: A wheel commanded below this counts as stopped (for charging and maintenance: "parked").
STOPPED_MPS = 1e-3
#: The drive's force and torque limits. Wheel speeds act through velocity constraints solved
#: together with the contacts (setting body.velocity before space.step would integrate the
#: position before contacts are solved and drive robots into walls); these limits let a robot
#: reach any commanded speed within one step while contacts always win.
DRIVE_FORCE_N, DRIVE_TORQUE_NM = 100.0, 10.0
#: Normal draws per robot and step, robot-major: wheel speed l, r; wheel power l, r; sensing
#: power; excavation power; excavation rate. Then per robot heading and emitter range, then the
#: range and bearing noise of every (receiver, emitter) pair.
_Z_ACT, _Z_SENSE = 7, 2
_TAU = 2.0 * math.pi
_REACH = P.ROBOT_RADIUS + P.TOOL_REACH
_V_MAX, _DT = P.V_MAX, P.DT
_speed_factor, _wheel_power = equations.wheel_speed_factor, equations.wheel_power
_sensing_power, _excavation_power = equations.sensing_power, equations.excavation_power
_set_velocity = pymunk.Body.velocity.fset  # skips pymunk's per-attribute __setattr__ hook
_set_angular_velocity = pymunk.Body.angular_velocity.fset


class World:
    """The excavation site, its soil and its robots. Call :meth:`reset` before :meth:`step`.

    Args:
        config: the run.
    """

    def __init__(self, config: RunConfig):
        self.config = config
        self.n = config.robots
        self.layout = site.layout(config.robots, config.tunnel_width_m, config.soil_length_m)
        self._end_tick = round(config.duration / P.DT)
        self._nz = self.n * (_Z_ACT + _Z_SENSE) + 2 * self.n * (self.n + 1)
        self._wall_boxes = segments_to_boxes(self.layout.walls())
        self._auto = config.maintenance == "auto"
        self._zone_x_min, self._zone_half = self.layout.zone_x_min, self.layout.zone_half_width
        self.tick, self.done, self.seed = 0, False, None

    @property
    def t(self) -> float:
        return self.tick * P.DT

    # --- lifecycle -------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> dict[int, SenseFrame]:
        """Start the run afresh; returns the frames of tick 0, keyed by robot id 1..n."""
        n, lay, cfg = self.n, self.layout, self.config
        self.seed = cfg.seed if seed is None else int(seed)
        self._rng = np.random.default_rng(self.seed)
        # Drawn in every scenario so that all scenarios of one seed share one noise stream.
        combined = self._rng.uniform(cfg.combined_rate_min, cfg.combined_rate_max, (n, 3))
        self.degradation = Degradation(scenario_rates(cfg, combined.tolist()), cfg.dc_step)
        self.maintenance = Maintenance(n, round(P.MAINTENANCE_S / P.DT))
        self.metrics = Metrics(n)
        self.tick, self.done, self._events = 0, False, []

        self._space = space = pymunk.Space()
        space.collision_slop = 5e-4  # pymunk's default (0.1) is meant for pixels; we are in metres
        # The accelerated solvers (AVX2, ...) order contacts differently: host-dependent results.
        space.solver_mode = pymunk.SolverMode.BASELINE
        for a, b in lay.walls():  # shapes are added in a fixed order: determinism
            seg = pymunk.Segment(space.static_body, a, b, 0.0)
            seg.elasticity = seg.friction = 0.0
            space.add(seg)
        # Soil is dug only at each row's face, so a row is its face index and the face block's
        # remaining mass; pymunk and the ray caster hold one static box per row, face to end.
        self._face = [0] * lay.n_rows
        self._face_mass = [P.BLOCK_MASS] * lay.n_rows
        self._soil_shapes: list[pymunk.Shape | None] = [None] * lay.n_rows
        self.sensors = Sensors(n, np.vstack([self._wall_boxes, np.zeros((lay.n_rows, 4))]))
        for row in range(lay.n_rows):
            self._place_soil(row)
        self._bodies, self._drives, self._joints = [], [], []
        moment = pymunk.moment_for_circle(P.ROBOT_MASS_KG, 0.0, P.ROBOT_RADIUS)
        for rid in range(1, n + 1):
            body = pymunk.Body(P.ROBOT_MASS_KG, moment)
            body.position, body.angle = lay.home_slot(rid), 0.0
            shape = pymunk.Circle(body, P.ROBOT_RADIUS)
            shape.elasticity = shape.friction = 0.0
            drive = pymunk.Body(body_type=pymunk.Body.KINEMATIC)  # carries the commanded motion
            pivot = pymunk.PivotJoint(drive, body, (0.0, 0.0), (0.0, 0.0))
            gear = pymunk.GearJoint(drive, body, 0.0, 1.0)
            pivot.max_bias = gear.max_bias = 0.0  # velocity constraints only
            pivot.max_force, gear.max_force = DRIVE_FORCE_N, DRIVE_TORQUE_NM
            space.add(body, shape, drive, pivot, gear)
            self._bodies.append(body)
            self._drives.append(drive)
            self._joints.append((drive, pivot, gear))

        self.battery, self.payload = [1.0] * n, [0.0] * n
        self.alive, self.responsive = [True] * n, [True] * n
        self._request: list[tuple[str, ...]] = [()] * n  # flagged subsystems, agent's order
        self._localised = [True] * n
        self._state = [""] * n  # the controller state each agent last reported
        self.deadlocks, self.unlocalised_stalls = StallWatch(), StallWatch()
        self.immobile_stalls = StallWatch()
        # robots standing in the corridor for a person (barred or trapped among dead robots):
        # out of the deadlock watch, so counted here, episodes and robot-seconds
        self._stranded_tick, self.stranded, self.stranded_ticks = [-(10**9)] * n, 0, 0
        self._charging, self._waiting, self._moving = [False] * n, [False] * n, [False] * n
        self._contact = [(-1, -1)] * n  # (row, face index) the tool touches at this tick
        self.recall = [False] * n  # operator recall: the robot goes home and stays
        self._out = [([0.0, 0.0], [0.0, 0.0, 0.0, 0.0], False, []) for _ in range(n)]
        frames = self._frames(self._rng.standard_normal(self._nz))
        self._chain = self._chain_state()
        return frames

    def step(self, acts: Mapping[int, Act]) -> dict[int, SenseFrame]:
        """Apply each robot's act for this tick, advance ``DT``, return the new tick's frames.

        A robot without an act (or whose agent is unresponsive) holds still: wheels 0, no
        digging, depositing or charging, and keeps its previous maintenance request. Motion goes
        through pymunk's solver, so it takes effect over the next step (one tick of latency).
        """
        assert hasattr(self, "_rng"), "Call reset before using step method."
        if self.done:
            raise RuntimeError(f"the run is over at tick {self.tick}; call reset to start again")
        z = self._rng.standard_normal(self._nz)
        za = z[: self.n * _Z_ACT].tolist()
        for i in range(self.n):
            if self.alive[i]:
                self._step_robot(i, acts.get(i + 1), za, i * _Z_ACT)
        self._space.step(P.DT)
        self.tick += 1
        if self.tick % P.DEGRADE_EVERY == 0:
            u = self._rng.random(self.degradation.draws_per_second()).tolist()
            self.degradation.second(u, self.alive)
        self.done = self.tick >= self._end_tick
        frames = self._frames(z)
        if self.tick % P.PEER_EVERY == 0:  # as often as the agents share state: cheap enough
            self._count_chain_breaks()
            self._watch_stalls()
        return frames

    # --- one robot's control step --------------------------------------------------------------

    def _step_robot(self, i: int, act: Act | None, z: list[float], k: int) -> None:
        dc, maint = self.degradation.dc[i], self.maintenance
        if act is None or not self.responsive[i]:
            vl = vr = 0.0
            dig = deposit = charge = False
            self._state[i] = ""
        else:
            vl, vr = act.wheel_mps
            vl = _V_MAX if vl > _V_MAX else -_V_MAX if vl < -_V_MAX else vl
            vr = _V_MAX if vr > _V_MAX else -_V_MAX if vr < -_V_MAX else vr
            dig, deposit, charge = act.excavate, act.deposit, act.charge
            if act.maintenance_request or self._request[i]:
                self._new_request(i, act.maintenance_request)
            if self._localised[i] and not act.localised:
                self.metrics.localisation_losses[i] += 1
            self._localised[i] = act.localised
            self._state[i] = act.state
        if not self._localised[i]:
            self.metrics.time_unlocalised[i] += 1
        x, y = self._x[i], self._y[i]
        in_zone = self._zone_x_min <= x <= 0.0 and -self._zone_half <= y <= self._zone_half
        if maint.queue[i]:  # under maintenance: the robot cannot move or dig
            vl = vr = 0.0
            dig = False
        stopped = -STOPPED_MPS < vl < STOPPED_MPS and -STOPPED_MPS < vr < STOPPED_MPS
        waiting = False
        if self._request[i] and not maint.queue[i] and in_zone and stopped:
            if self._auto:
                self._start_service(i, self._request[i])
            else:
                waiting = True
        self._waiting[i] = waiting

        load = self.payload[i]
        dl = vl * _speed_factor(dc[MOTOR_LEFT], load, z[k]) if vl else 0.0
        dr = vr * _speed_factor(dc[MOTOR_RIGHT], load, z[k + 1]) if vr else 0.0
        pl = _wheel_power(abs(vl) / _V_MAX, load, dc[MOTOR_LEFT], z[k + 2]) if vl else 0.0
        pr = _wheel_power(abs(vr) / _V_MAX, load, dc[MOTOR_RIGHT], z[k + 3]) if vr else 0.0
        ps = _sensing_power(z[k + 4])
        pe = _excavation_power(dc[EXCAVATION], z[k + 5]) if dig else 0.0
        energy = (pl + pr + ps + pe) * _DT
        self.metrics.energy[i] += energy
        battery = self.battery[i] - energy

        excavating = False
        if dig and load < 1.0:
            row, face = self._contact[i]
            if row >= 0 and self._face[row] == face:
                excavating = True
                rate = equations.excavation_rate(dc[EXCAVATION], z[k + 6]) * _DT
                amount = min(rate, 1.0 - load, self._face_mass[row])
                self.payload[i] = min(1.0, load + amount)
                self._face_mass[row] -= amount
                if self._face_mass[row] <= 1e-9:
                    self._excavated(i, row)
        if deposit and in_zone and self.payload[i] > 0.0:
            self.metrics.mass_deposited += self.payload[i]
            self.payload[i] = 0.0
        charging = charge and in_zone and stopped
        if charging:
            battery = min(1.0, battery + P.RECHARGE_RATE * _DT)
            if not self._charging[i]:
                self.metrics.recharges[i] += 1  # one recharge per charging session
        self._charging[i] = charging

        if battery <= 0.0:  # depleted: a fixed obstacle for the rest of the run
            self.battery[i] = 0.0
            self._die(i)
            dl = dr = 0.0
        else:
            self.battery[i] = battery
            if dl or dr or self._moving[i]:  # a parked robot's drive is already at rest
                v, th, drive = 0.5 * (dl + dr), self._th[i], self._drives[i]
                _set_velocity(drive, (v * math.cos(th), v * math.sin(th)))
                _set_angular_velocity(drive, (dr - dl) / P.WHEEL_BASE)
                self._moving[i] = bool(dl or dr)
        serviced = []
        if maint.queue[i]:
            done = maint.advance(i, self.degradation)
            if done is not None:
                serviced.append(done)  # reported in this step's frame, once
                # Repaired as of the frame that reports it: the step's end, not its start.
                self.metrics.repaired(i + 1, done, (self.tick + 1) * P.DT)
                self._event("maintenance_done", i + 1, done)
        self._out[i] = ([dl, dr], [pl, pr, ps, pe], excavating, serviced)

    def _new_request(self, i: int, request: Sequence[str]) -> None:
        """Record subsystems newly flagged by robot ``i``: each is one detection."""
        req = tuple(dict.fromkeys(request))  # de-duplicated, in the agent's order
        old = self._request[i]
        if req != old:
            for s in req:
                if s not in old:
                    dc = self.degradation.value(i, s)  # true dc; motor: the worse wheel
                    rec = self.metrics.detection(i + 1, s, self.t, dc)
                    note = " (false alarm)" if rec["false_alarm"] else ""
                    self._event("fault_raised", i + 1, f"{s} at dc {dc:.2f}{note}")
            self._request[i] = req

    def _start_service(self, i: int, subsystems: Sequence[str]) -> None:
        """One maintenance visit: MAINTENANCE_S per subsystem, one after another."""
        self.maintenance.start(i, subsystems)
        self._waiting[i] = False
        self.metrics.maintenance_visits[i] += 1
        self._event("maintenance_started", i + 1, ", ".join(subsystems))

    def _die(self, i: int) -> None:
        self._space.remove(*self._joints[i])
        body = self._bodies[i]
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        body.body_type = pymunk.Body.KINEMATIC  # zero velocity, infinite mass: nothing moves it
        self.alive[i] = False
        self.metrics.depleted[i] = True
        self.maintenance.cancel(i)
        self._waiting[i] = self._charging[i] = False
        self._event("robot_depleted", i + 1, f"at x={self._x[i]:.2f} y={self._y[i]:.2f}")

    def _chain_state(self) -> list[bool]:
        """Ground-truth comm chain to the beacon per robot, on noiseless sensing ranges."""
        dcs, alive, resp = self.degradation.dc, self.alive, self.responsive
        ranges = [
            equations.sensing_range(dcs[i][SENSOR]) if alive[i] and resp[i] else -1.0
            for i in range(self.n)
        ]
        return chain_connected(self._x, self._y, ranges)

    def _count_chain_breaks(self) -> None:
        """A break: connected at the last peer tick, not now, and still emitting (the dead and
        unresponsive leave the chain without breaking it)."""
        new, old, alive, resp = self._chain_state(), self._chain, self.alive, self.responsive
        breaks = self.metrics.chain_breaks
        for i in range(self.n):
            if old[i] and not new[i] and alive[i] and resp[i]:
                breaks[i] += 1
        self._chain = new

    def _watch_stalls(self) -> None:
        """Feed the deadlock watches (twin.world.stalls): robots that want to move, localised or
        not, and those whose wheels can no longer move them."""
        moving, lost, stuck, queue = {}, {}, {}, self.maintenance.queue
        dcs, payload = self.degradation.dc, self.payload
        for i in range(self.n):
            state = self._state[i]
            if state == WAIT_OPERATOR and self.alive[i] and self._x[i] > 0.0:
                # one episode until it has moved on for STRANDED_GAP_S: a barrier judged on
                # jittering estimates of the bodies in it comes and goes from one message to
                # the next
                self.stranded += self.tick - self._stranded_tick[i] > _STRANDED_GAP_TICKS
                self._stranded_tick[i] = self.tick
                self.stranded_ticks += P.PEER_EVERY
            if not self.alive[i] or self._charging[i] or queue[i] or self._waiting[i]:
                continue
            wants = state in TRAVELLING or state == IMMOBILE
            if state == "lost" or (wants and not self._localised[i]):
                lost[i] = (self._x[i], self._y[i])
            elif wants:
                dc, load = dcs[i], payload[i]
                if min(_speed_factor(dc[MOTOR_LEFT], load),
                       _speed_factor(dc[MOTOR_RIGHT], load)) < P.IMMOBILE_SHARE:
                    stuck[i] = (self._x[i], self._y[i])
                else:
                    moving[i] = (self._x[i], self._y[i])
        self.deadlocks.observe(self.t, moving)
        self.unlocalised_stalls.observe(self.t, lost)
        self.immobile_stalls.observe(self.t, stuck)

    # --- soil ---------------------------------------------------------------------------------

    def _face_x(self, row: int) -> float:
        return self.layout.x_soil + self._face[row] * P.BLOCK_SIZE

    def _place_soil(self, row: int) -> None:
        """(Re)build row ``row``'s static box from its face to the end of the corridor."""
        lay, k = self.layout, len(self._wall_boxes) + row
        if self._soil_shapes[row] is not None:
            self._space.remove(self._soil_shapes[row])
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

    # --- frames -------------------------------------------------------------------------------

    def _frames(self, z: np.ndarray) -> dict[int, SenseFrame]:
        n, alive = self.n, self.alive
        xs, ys, ths = [], [], []
        for b in self._bodies:
            p = b.position
            xs.append(p.x)
            ys.append(p.y)
            ths.append(b.angle)
        self._x, self._y, self._th = xs, ys, ths
        zs = z[n * _Z_ACT : n * (_Z_ACT + _Z_SENSE)].tolist()
        th = np.array(ths)
        emit, dcs = [P.D_MAX], self.degradation.dc  # the beacon always emits at full range
        for i in range(n):
            ok = alive[i] and self.responsive[i]
            emit.append(equations.sensing_range(dcs[i][SENSOR], zs[2 * i + 1]) if ok else -1.0)
        zrb = z[n * (_Z_ACT + _Z_SENSE) :].reshape(2, n, n + 1)
        rb = self.sensors.range_and_bearing(xs, ys, th, emit, zrb, alive)
        prox = self.sensors.proximity(xs, ys, th)
        tick, t, frames, queue = self.tick, self.t, {}, self.maintenance.queue
        for i in range(n):
            if not alive[i]:  # the dead sense and emit nothing; their frame still goes out
                frames[i + 1] = dead_frame(tick, t, i + 1, self.payload[i])
                continue
            a = ths[i]
            if xs[i] + _REACH < self._min_face_x:  # nowhere near the soil: the common case
                contact = self._contact[i] = (-1, -1)
            else:
                contact = self._contact[i] = self._tool_contact(
                    xs[i], ys[i], math.cos(a), math.sin(a)
                )
            wheels, power, excavating, serviced = self._out[i]
            frames[i + 1] = SenseFrame(  # positional, in FRAME_FIELDS order: the hot path
                tick, t, i + 1, True, prox[i],
                (a + P.HEADING_NOISE_RAD * zs[2 * i] + math.pi) % _TAU - math.pi,
                wheels, self.battery[i], self.payload[i], contact[0] >= 0, excavating, power,
                rb[i], self._charging[i], list(queue[i]), serviced, self._waiting[i],
                self.recall[i],
                [],  # peers_expected: filled by the transport shell
            )  # fmt: skip
        return frames

    # --- operator and transport hooks ---------------------------------------------------------

    def set_responsive(self, robot: int, responsive: bool) -> None:
        """An agent died or froze (False): its body stops and it emits no ultrasound."""
        self._check_robot(robot)
        self.responsive[robot - 1] = bool(responsive)

    def service(self, robot: int, subsystems: Sequence[str] = ()) -> tuple[bool, str]:
        """Operator maintenance: service ``subsystems`` (empty: all flagged) of ``robot``.

        Accepted in either maintenance mode. Returns ``(True, "servicing motor, sensor")`` when
        service starts, else ``(False, reason)``.
        """
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        i = robot - 1
        in_zone = self.layout.in_zone(self._x[i], self._y[i])
        asked, refusal = self.maintenance.check(
            i, self.alive[i], in_zone, self._request[i], subsystems
        )
        if refusal:
            return False, f"robot {robot} {refusal}"
        self._start_service(i, asked)
        return True, f"servicing {', '.join(asked)}"

    @property
    def maintenance_mode(self) -> str:
        """``auto`` (parked robots are serviced on arrival) or ``operator`` (on command)."""
        return "auto" if self._auto else "operator"

    def set_maintenance_mode(self, mode: str) -> tuple[bool, str]:
        """Switch between ``auto`` and ``operator`` maintenance; robots already waiting for the
        operator are serviced at the next step once it is ``auto``."""
        if mode not in ("auto", "operator"):
            return False, f"unknown maintenance mode {mode!r} (auto or operator)"
        self._auto = mode == "auto"
        return True, f"maintenance {mode}"

    def set_recall(self, robot: int, on: bool) -> tuple[bool, str]:
        """Operator recall: robot ``robot``'s frames carry ``recall`` until it is withdrawn."""
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        if on and not self.alive[robot - 1]:
            return False, f"robot {robot} is depleted"
        self.recall[robot - 1] = bool(on)
        return True, f"robot {robot} {'recalled' if on else 'released'}"

    def inject_degradation(self, robot: int, subsystem: str, amount: float) -> tuple[bool, str]:
        """Demonstration: raise ``subsystem``'s dc (a PFDDR name, motor = both wheels, or one
        wheel's ``motor_left``/``motor_right``) of ``robot`` by ``amount``, capped at 1."""
        if not isinstance(robot, int) or not 1 <= robot <= self.n:
            return False, f"unknown robot {robot} (robots are 1..{self.n})"
        coeffs = SUBSYSTEM_COEFFS.get(subsystem)
        if coeffs is None and subsystem in COEFFS:
            coeffs = (COEFFS.index(subsystem),)
        if coeffs is None:
            return False, f"unknown subsystem {subsystem!r}"
        if not 0.0 < amount <= 1.0:
            return False, f"degradation {amount} must be in (0, 1]"
        if not self.alive[robot - 1]:
            return False, f"robot {robot} is depleted"
        dc = self.degradation.dc[robot - 1]
        for c in coeffs:
            dc[c] = min(1.0, dc[c] + amount)
        return True, f"robot {robot} {subsystem} dc now {max(dc[c] for c in coeffs):.2f}"

    def place(self, robot: int, x: float, y: float, heading_rad: float = 0.0) -> None:
        """Put a robot's body at a pose (scenario set-up, tests); the next frame shows it there."""
        self._check_robot(robot)
        i, body = robot - 1, self._bodies[robot - 1]
        body.position, body.angle = (x, y), heading_rad
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        self._drives[i].velocity, self._drives[i].angular_velocity = (0.0, 0.0), 0.0
        self._moving[i] = False
        self._space.reindex_shapes_for_body(body)
        self._x[i], self._y[i], self._th[i] = float(x), float(y), float(heading_rad)
        if self.alive[i]:
            c, s = math.cos(heading_rad), math.sin(heading_rad)
            self._contact[i] = self._tool_contact(x, y, c, s)

    def _check_robot(self, robot: int) -> None:
        if not 1 <= robot <= self.n:
            raise ValueError(f"unknown robot {robot} (robots are 1..{self.n})")

    def _event(self, kind: str, robot: int, detail: str) -> None:
        self._events.append(Event(self.tick, self.t, kind, robot, detail))

    def drain_events(self) -> list[Event]:
        """Events since the last call, oldest first."""
        out, self._events = self._events, []
        return out

    # --- ground truth and results -------------------------------------------------------------

    def soil_faces(self) -> list[tuple[float, float]]:
        """Per row: x of its face (x_end once dug through) and the face block's remaining mass."""
        return [(self._face_x(r), self._face_mass[r]) for r in range(self.layout.n_rows)]

    def tunnel_depth_m(self) -> float:
        """Depth of the tunnel dug so far: the excavated area over the corridor's width, i.e. the
        mean advance of the rows' faces from the initial face (docs/model.md)."""
        return round(sum(self._face) * P.BLOCK_SIZE / self.layout.n_rows, 9)

    def tunnel_max_depth_m(self) -> float:
        """How far the deepest row's face has advanced from the initial face (x_soil)."""
        return round(max(self._face) * P.BLOCK_SIZE, 9)

    def world_state(self) -> WorldState:
        """Ground truth now: robots, soil faces and running totals (``WorldState``)."""
        w, lay, robots = self, self.layout, []
        for i in range(w.n):
            x, y = w._x[i], w._y[i]
            robots.append(
                {
                    "id": i + 1,
                    "x": x,
                    "y": y,
                    "heading_rad": wrap_angle(w._th[i]),
                    "battery": w.battery[i],
                    "payload": w.payload[i],
                    "alive": w.alive[i],
                    "responsive": w.responsive[i],
                    "range_m": equations.sensing_range(w.degradation.dc[i][SENSOR]),  # noiseless
                    "in_zone": lay.in_zone(x, y),
                    "dc": w.degradation.as_dict(i),
                    "maintenance": list(w.maintenance.queue[i]),
                    "waiting_operator": w._waiting[i],
                }
            )
        faces = w.soil_faces()
        return WorldState(
            tick=w.tick,
            t=w.t,
            robots=robots,
            soil_face_x=[min(fx, lay.x_end) for fx, _ in faces],
            soil_face_mass=[min(1.0, max(0.0, m)) for _, m in faces],
            metrics=w.metrics.running(w.tunnel_depth_m()),
        )

    def results(self) -> dict:
        """The results body of the run so far (JSON-serialisable, host-independent)."""
        final_dc = [self.degradation.as_dict(i) for i in range(self.n)]
        out = self.metrics.results(
            self.config, self.seed, self.tick, final_dc, self.tunnel_depth_m()
        )
        out["tunnel_max_depth_m"] = self.tunnel_max_depth_m()
        out["deadlocks"], out["deadlocked_s"] = self.deadlocks.totals()
        out["unlocalised_stalls"], out["unlocalised_stalled_s"] = self.unlocalised_stalls.totals()
        out["immobile_stalls"], out["immobile_stalled_s"] = self.immobile_stalls.totals()
        out["stranded"] = self.stranded
        out["stranded_s"] = round(self.stranded_ticks * P.DT, 6)
        return out
