"""The world: ground truth of one run, stepped like a gymnasium ``Env``.

``World(config).reset()`` returns the tick-0 sensor frames (``reset(seed=s)`` starts another
episode of the same config with seed ``s``, gymnasium's convention); ``step(acts)`` applies every
robot's commands for one control step (``DT``), advances physics, soil, power, wear and
maintenance, and returns the frames of the new tick. Pure: no transport, no clock, no rendering.
All randomness comes from one numpy generator seeded in :meth:`World.reset`, drawn in fixed-size
blocks in a fixed order, so the same config and seed give bit-identical runs.

Model readings are MODEL_NOTES.md's; where this module decides something the paper leaves open,
the comment says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pymunk

from twin.protocol import equations, site
from twin.protocol import params as P
from twin.protocol.config import RunConfig
from twin.protocol.wire import Act, SenseFrame, WorldState, wrap_angle
from twin.world.degradation import (
    EXCAVATION,
    MOTOR_LEFT,
    MOTOR_RIGHT,
    SENSOR,
    Degradation,
    Maintenance,
    scenario_rates,
)
from twin.world.metrics import Metrics
from twin.world.operations import Operations
from twin.world.sensing import Sensors, dead_frame, segments_to_boxes
from twin.world.soil import Soil
from twin.world.stalls import StallWatch
from twin.world.watches import Watches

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
_BX, _BY = P.BEACON_XY  # the beacon: its reply says whether it heard a robot (negative: silent)
_speed_factor, _wheel_power = equations.wheel_speed_factor, equations.wheel_power
_sensing_power, _excavation_power = equations.sensing_power, equations.excavation_power
# skip pymunk's per-attribute __setattr__ hook (ignore: mypy takes a class's property for a getter)
_set_velocity = pymunk.Body.velocity.fset  # type: ignore[attr-defined]
_set_angular_velocity = pymunk.Body.angular_velocity.fset  # type: ignore[attr-defined]


class World(Operations, Soil, Watches):
    """The excavation site, its soil and its robots. Call :meth:`reset` before :meth:`step`.

    Args:
        config: the run.
    """

    seed: int | None  # the episode's (None before reset)
    _out: list[tuple[list[float], list[float], bool, list[str]]]  # per robot, for its frame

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

    def reset(self, *, seed: int | None = None) -> dict[int, SenseFrame]:
        """Start the run afresh; returns the frames of tick 0, keyed by robot id 1..n.

        The seed is the config's unless ``seed`` is given (keyword only, as gymnasium's
        ``Env.reset``): callers name a seed only to leave the config's."""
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
        self._dug = site.dug_columns(self.config.tunnel_dug_m)  # the tunnel as found
        self._face = [self._dug] * lay.n_rows
        self._face_mass = [P.BLOCK_MASS] * lay.n_rows
        self._soil_shapes: list[pymunk.Shape | None] = [None] * lay.n_rows
        self.sensors = Sensors(n, np.vstack([self._wall_boxes, np.zeros((lay.n_rows, 4))]))
        for row in range(lay.n_rows):
            self._place_soil(row)
        self._add_robots(space, lay, n)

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

    def _add_robots(self, space: pymunk.Space, lay, n: int) -> None:
        """Each robot's body at its home slot, driven through velocity joints by a kinematic
        body that carries the commanded motion; added to ``space`` in robot order."""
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

        excavating = self._dig(i, dc, load, z, k) if dig and load < 1.0 else False
        if deposit and in_zone and self.payload[i] > 0.0:
            self.metrics.mass_deposited += self.payload[i]
            self.payload[i] = 0.0
        charging = charge and in_zone and stopped
        if charging:
            battery = min(1.0, battery + P.RECHARGE_RATE * _DT)
            if not self._charging[i]:
                self.metrics.recharges[i] += 1  # one recharge per charging session
        self._charging[i] = charging

        if self._drive_or_deplete(i, battery, dl, dr):
            dl = dr = 0.0
        serviced = self._advance_service(i, maint)
        self._out[i] = ([dl, dr], [pl, pr, ps, pe], excavating, serviced)

    def _dig(self, i: int, dc, load: float, z: list[float], k: int) -> bool:
        """The tool at the face of the row it touches takes soil into the payload; whether it
        excavated (it touches none, or not that row's face: it did not)."""
        row, face = self._contact[i]
        if row >= 0 and self._face[row] == face:
            rate = equations.excavation_rate(dc[EXCAVATION], z[k + 6]) * _DT
            amount = min(rate, 1.0 - load, self._face_mass[row])
            self.payload[i] = min(1.0, load + amount)
            self._face_mass[row] -= amount
            if self._face_mass[row] <= 1e-9:
                self._excavated(i, row)
            return True
        return False

    def _drive_or_deplete(self, i: int, battery: float, dl: float, dr: float) -> bool:
        """The step's battery level kept and the commanded motion handed to the robot's drive;
        True when the battery is depleted (the robot dies, a fixed obstacle for the run)."""
        if battery <= 0.0:  # depleted: a fixed obstacle for the rest of the run
            self.battery[i] = 0.0
            self._die(i)
            return True
        self.battery[i] = battery
        if dl or dr or self._moving[i]:  # a parked robot's drive is already at rest
            v, th, drive = 0.5 * (dl + dr), self._th[i], self._drives[i]
            _set_velocity(drive, (v * math.cos(th), v * math.sin(th)))
            _set_angular_velocity(drive, (dr - dl) / P.WHEEL_BASE)
            self._moving[i] = bool(dl or dr)
        return False

    def _advance_service(self, i: int, maint: Maintenance) -> list:
        """One step of the robot's maintenance; the subsystem serviced in it, if any (in a list:
        this step's frame reports it, once)."""
        serviced = []
        if maint.queue[i]:
            done = maint.advance(i, self.degradation)
            if done is not None:
                serviced.append(done)  # reported in this step's frame, once
                # Repaired as of the frame that reports it: the step's end, not its start.
                self.metrics.repaired(i + 1, done, (self.tick + 1) * P.DT)
                self._event("maintenance_done", i + 1, done)
        return serviced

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

    # --- soil ---------------------------------------------------------------------------------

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
                (xs[i] - _BX) ** 2 + (ys[i] - _BY) ** 2 < emit[i + 1] * abs(emit[i + 1]),  # heard
            )  # fmt: skip
        return frames

    # --- operator and transport hooks ---------------------------------------------------------

    # --- ground truth and results -------------------------------------------------------------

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
        assert self.seed is not None  # (set by reset, as the degradation is)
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
